"""Kapvik's live view: the ROS 2 graph served to Foxglove over its WebSocket protocol."""
