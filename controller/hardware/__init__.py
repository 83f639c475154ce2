"""Drivers and camera sources (simulator, ROS 2 over Zenoh, OpenCV)."""
