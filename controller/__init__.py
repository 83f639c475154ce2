"""fovcam controller side: kinematics, constraints, controllers, simulator, tracker, bus.

Importing this package (or ``controller.bus``, ``controller.kinematics.dq``) never imports torch or proxsuite.
"""

__version__ = "0.1.0"
