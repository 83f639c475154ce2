"""``fovcam twin``: a separate process that plays a rig's hardware on the bus, for hardware-in-the-loop runs.

:mod:`.robot` the robots behind their ROS 2 bridge (JointState out, Float64MultiArray velocities in),
:mod:`.render` the microscope camera (rendered frames as CompressedImage), :mod:`.truth` what only the
twin knows (the real tip against the real camera), :mod:`.run` the process that joins them on Zenoh.
"""
