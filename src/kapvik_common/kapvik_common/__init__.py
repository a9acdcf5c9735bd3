"""Node runtime of the Kapvik arm stack, as nav2_util is for nav2.

What every node needs apart from the robot and the math: its main() (node_main), the QoS
profiles (qos), stamp conversions (stamps), JointState conversion (joint_state_io), the
intra-process bus (intra_process) and the wire formats (cdr, trajectory_io).
"""
