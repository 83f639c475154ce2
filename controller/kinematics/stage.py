"""The paper's work stage: a vertical cylinder on the world z axis (table to specimen-holder top).

Its own light module (no numba), so that the console and the Foxglove views draw the default stage from
the numbers the platform model uses (:class:`~controller.kinematics.platform.Platform`, a rig file's
``[stage]`` overrides both)."""

STAGE_RADIUS = 0.05  # m
STAGE_TOP_Z = 0.10  # m
