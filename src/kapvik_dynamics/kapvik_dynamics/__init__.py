"""Kinematics, dynamics and the simulated plant of the Kapvik arm."""
