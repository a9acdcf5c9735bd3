"""MCAP recording of the Kapvik arm graph in rosbag2's layout.

The bag writer and reader (bag_writer, bag_reader), the ROS 2 message schemas
(mcap_schema), the recorder and replay nodes, /tf from the true joint states (tf_cdr) and
plots of recorded runs (plot).
"""
