"""Replay of a recorded run on the bus, as the controller that recorded it would publish it
(``fovcam runs replay``; docs/foxglove.md, docs/wire.md)."""
