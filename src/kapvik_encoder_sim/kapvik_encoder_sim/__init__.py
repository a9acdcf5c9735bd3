"""Simulated load-side magnetic encoders of the Kapvik arm: noisy JointState from the true state."""
