"""LSPB trajectory planner between named configurations of the Kapvik arm, with its ROS 2 service and action."""
