"""Minimal CDR (XCDR1, little-endian) codec for the ROS 2 messages the robot and camera links carry.

``sensor_msgs/msg/JointState``, ``std_msgs/msg/Float64MultiArray``, ``sensor_msgs/msg/CompressedImage``
and ``sensor_msgs/msg/Image``, as zenoh-bridge-ros2dds
carries them: a 4-byte encapsulation header ``00 01 00 00`` (CDR_LE), then the fields with natural
alignment measured from the end of that header. Strings are a uint32 length (including the NUL),
the bytes and a NUL; sequences a uint32 count then the elements.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

CDR_LE = b"\x00\x01\x00\x00"


class CdrError(ValueError):
    """A payload is not a valid CDR encoding of the expected message."""


class _Writer:
    def __init__(self) -> None:
        self.buf = bytearray()

    def _align(self, n: int) -> None:
        self.buf += b"\x00" * (-len(self.buf) % n)

    def u32(self, x: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", x)

    def i32(self, x: int) -> None:
        self._align(4)
        self.buf += struct.pack("<i", x)

    def string(self, s: str) -> None:
        b = s.encode() + b"\x00"
        self.u32(len(b))
        self.buf += b

    def f64_seq(self, xs) -> None:
        xs = np.asarray(xs, dtype="<f8").reshape(-1)
        self.u32(xs.size)
        if xs.size:
            self._align(8)
            self.buf += xs.tobytes()

    def u8(self, x: int) -> None:
        self.buf += struct.pack("<B", x)

    def u8_seq(self, data: bytes) -> None:
        self.u32(len(data))
        self.buf += data

    def header(self, stamp: float, frame_id: str) -> None:
        """std_msgs/msg/Header: stamp (sec, nanosec) of ``stamp`` [s], ``frame_id``."""
        sec, nsec = stamp_parts(stamp)
        self.i32(sec)
        self.u32(nsec)
        self.string(frame_id)

    def bytes(self) -> bytes:
        return CDR_LE + bytes(self.buf)


class _Reader:
    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[:4] != CDR_LE:
            raise CdrError(f"expected CDR_LE encapsulation header {CDR_LE!r}, got {bytes(data[:4])!r}")
        self.buf, self.pos = memoryview(data)[4:], 0

    def _align(self, n: int) -> None:
        self.pos += -self.pos % n

    def _take(self, n: int) -> memoryview:
        if self.pos + n > len(self.buf):
            raise CdrError(f"payload truncated at byte {self.pos + 4} (needs {n} more)")
        v = self.buf[self.pos:self.pos + n]
        self.pos += n
        return v

    def u32(self) -> int:
        self._align(4)
        return struct.unpack("<I", self._take(4))[0]

    def i32(self) -> int:
        self._align(4)
        return struct.unpack("<i", self._take(4))[0]

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            return ""
        b = bytes(self._take(n))
        if b[-1:] != b"\x00":
            raise CdrError("string not NUL-terminated")
        return b[:-1].decode()

    def u8(self) -> int:
        return self._take(1)[0]

    def header(self) -> tuple[float, str]:
        """std_msgs/msg/Header: ``(stamp [s], frame_id)``."""
        sec, nsec = self.i32(), self.u32()
        return sec + 1e-9 * nsec, self.string()

    def u8_seq(self) -> bytes:
        return bytes(self._take(self.u32()))

    def f64_seq(self) -> np.ndarray:
        n = self.u32()
        if n == 0:
            return np.zeros(0)
        self._align(8)
        return np.frombuffer(bytes(self._take(8 * n)), dtype="<f8").astype(float)


@dataclass
class JointStateMsg:
    """sensor_msgs/msg/JointState: stamp (sec, nanosec), frame_id, name[], position[], velocity[], effort[]."""

    sec: int = 0
    nanosec: int = 0
    frame_id: str = ""
    name: list[str] = field(default_factory=list)
    position: np.ndarray = field(default_factory=lambda: np.zeros(0))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(0))
    effort: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def stamp(self) -> float:
        return self.sec + 1e-9 * self.nanosec

    def encode(self) -> bytes:
        w = _Writer()
        w.i32(self.sec)
        w.u32(self.nanosec)
        w.string(self.frame_id)
        w.u32(len(self.name))
        for s in self.name:
            w.string(s)
        for xs in (self.position, self.velocity, self.effort):
            w.f64_seq(xs)
        return w.bytes()

    @classmethod
    def decode(cls, data: bytes) -> JointStateMsg:
        r = _Reader(data)
        sec, nanosec, frame_id = r.i32(), r.u32(), r.string()
        names = [r.string() for _ in range(r.u32())]
        return cls(sec, nanosec, frame_id, names, r.f64_seq(), r.f64_seq(), r.f64_seq())


@dataclass
class Float64MultiArrayMsg:
    """std_msgs/msg/Float64MultiArray: layout (dim[] of (label, size, stride), data_offset), data[]."""

    data: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dims: list[tuple[str, int, int]] = field(default_factory=list)
    data_offset: int = 0

    def encode(self) -> bytes:
        w = _Writer()
        w.u32(len(self.dims))
        for label, size, stride in self.dims:
            w.string(label)
            w.u32(size)
            w.u32(stride)
        w.u32(self.data_offset)
        w.f64_seq(self.data)
        return w.bytes()

    @classmethod
    def decode(cls, data: bytes) -> Float64MultiArrayMsg:
        r = _Reader(data)
        dims = [(r.string(), r.u32(), r.u32()) for _ in range(r.u32())]
        offset = r.u32()
        return cls(r.f64_seq(), dims, offset)


def stamp_parts(stamp: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ROS time ``stamp`` [s]."""
    sec = int(stamp // 1)
    return sec, min(int(round((stamp - sec) * 1e9)), 999_999_999)


@dataclass
class CompressedImageMsg:
    """sensor_msgs/msg/CompressedImage: header (stamp [s], frame_id), ``format`` ("jpeg", "png" or
    image_transport's ``"<encoding>; jpeg compressed <encoding>"``), ``data`` (the encoded image)."""

    stamp: float = 0.0
    frame_id: str = ""
    format: str = "jpeg"
    data: bytes = b""

    def encode(self) -> bytes:
        w = _Writer()
        w.header(self.stamp, self.frame_id)
        w.string(self.format)
        w.u8_seq(self.data)
        return w.bytes()

    @classmethod
    def decode(cls, data: bytes) -> CompressedImageMsg:
        r = _Reader(data)
        stamp, frame_id = r.header()
        return cls(stamp, frame_id, r.string(), r.u8_seq())


@dataclass
class ImageMsg:
    """sensor_msgs/msg/Image: header (stamp [s], frame_id), ``height``, ``width`` [px], ``encoding``
    ("bgr8", "rgb8", "mono8"), ``is_bigendian``, ``step`` (bytes per row), ``data``."""

    stamp: float = 0.0
    frame_id: str = ""
    height: int = 0
    width: int = 0
    encoding: str = "bgr8"
    is_bigendian: int = 0
    step: int = 0
    data: bytes = b""

    def encode(self) -> bytes:
        w = _Writer()
        w.header(self.stamp, self.frame_id)
        w.u32(self.height)
        w.u32(self.width)
        w.string(self.encoding)
        w.u8(self.is_bigendian)
        w.u32(self.step)
        w.u8_seq(self.data)
        return w.bytes()

    @classmethod
    def decode(cls, data: bytes) -> ImageMsg:
        r = _Reader(data)
        stamp, frame_id = r.header()
        h, w, enc, big, step = r.u32(), r.u32(), r.string(), r.u8(), r.u32()
        out = cls(stamp, frame_id, h, w, enc, big, step, r.u8_seq())
        if len(out.data) != h * step:
            raise CdrError(f"Image data has {len(out.data)} bytes, height x step = {h * step}")
        return out
