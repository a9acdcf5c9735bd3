"""Simulated load-side magnetic encoders of the Kapvik arm.

Noisy sensor_msgs/JointState readings from the plant's true state.
"""
