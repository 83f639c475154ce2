"""Foxglove's view of a run: the well-known messages (``foxglove.FrameTransforms``, ``SceneUpdate``,
``CameraCalibration``, ``ImageAnnotations``, ...) built with the ``foxglove-sdk`` from what the
controller knows, for the MCAP recording and the live WebSocket bridge alike (docs/foxglove.md)."""
