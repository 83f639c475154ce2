"""The camera images of a recorded run (MCAP ``/camera/compressed``) as image files, for labelling.

Each ``foxglove.CompressedImage`` is written byte for byte (no re-encoding) as
``t<log time [s], 6 + 6 digits>.jpg`` (e.g. ``t000012.345678.jpg``) (``.png`` for PNG frames), so names sort by time. The file is
read leniently (a run still being written or killed: every frame up to the damage) and streamed,
one frame in memory at a time.
"""

from __future__ import annotations

import os
from pathlib import Path

CAMERA_TOPIC = "/camera/compressed"
EXTENSIONS = {"jpeg": ".jpg", "jpg": ".jpg", "png": ".png"}


def camera_frames(path: str | Path):
    """Yield ``(log_time_ns, format, data)`` of every camera frame of the MCAP run at ``path``."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap_protobuf.decoder import DecoderFactory

    schemas, cams = {}, {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel) and rec.topic == CAMERA_TOPIC:
                    cams[rec.id] = DecoderFactory().decoder_for(rec.message_encoding, schemas.get(rec.schema_id))
                elif isinstance(rec, Message) and cams.get(rec.channel_id) is not None:
                    img = cams[rec.channel_id](rec.data)
                    yield rec.log_time, str(img.format).lower(), bytes(img.data)
        except Exception:  # noqa: BLE001 - truncated file: the frames read so far
            return


def write_frames(path: str | Path, out: str | Path, every: int = 1) -> list[Path]:
    """Write every ``every``-th camera frame of the run at ``path`` into the folder ``out`` (made
    at the first frame); returns the files written. Frames in formats other than JPEG / PNG are skipped."""
    out = Path(out)
    written = []
    for k, (t_ns, fmt, data) in enumerate(camera_frames(path)):
        if k % every or fmt not in EXTENSIONS:
            continue
        out.mkdir(parents=True, exist_ok=True)
        p = out / f"t{t_ns // 1_000_000_000:06d}.{t_ns // 1000 % 1_000_000:06d}{EXTENSIONS[fmt]}"
        tmp = p.with_name("." + p.name + ".tmp")
        tmp.write_bytes(data)
        os.replace(tmp, p)
        written.append(p)
    return written
