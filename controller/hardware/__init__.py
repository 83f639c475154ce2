"""Robot drivers: the :class:`~controller.hardware.interface.RobotDriver` protocol and its implementations."""
