"""Robot drivers (RobotDriver protocol: simulator, ROS 2 over Zenoh) and camera sources."""
