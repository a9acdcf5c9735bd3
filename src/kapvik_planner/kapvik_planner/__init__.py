"""LSPB trajectory planner of the Kapvik arm.

Trajectories between named configurations, with the ROS 2 service and action.
"""
