"""CDR bytes of the graph's hot messages, without building rclpy message objects.

A rclpy publisher takes bytes (``publish(bytes)``) and a raw subscription hands them over, so
the nodes can skip the Python <-> C message conversion that dominated their cost per sample
(py-spy: ``Publisher.publish`` 30-36 % of the plant and the controllers). The wire types stay
the standard messages: anything that reads ROS 2 reads these bytes (tests compare every codec
with rclpy's serializer and the bags with rosbags).

Layout: the 4-byte encapsulation header (CDR, little endian: 00 01 00 00), then the fields in
order with classic CDR alignment counted from the end of that header: 4 for int32/uint32 and
sequence lengths, 8 for float64. A string is a uint32 length (with its terminating NUL), the
bytes and the NUL. Unlike ``rclpy.serialization.serialize_message``, nothing is padded after
the last field (it pads an empty trailing float64 sequence to 8, which the rosbags reader
rejects); the bytes are what a raw subscription receives.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from heli_core.errors import HeliSilError

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE


class CdrError(HeliSilError, ValueError):
    """Bytes that are not the expected message."""


class _Writer:
    def __init__(self) -> None:
        self.parts: list[bytes] = [ENCAPSULATION]
        self.size = 0  # bytes after the encapsulation header

    def align(self, n: int) -> None:
        pad = -self.size % n
        if pad:
            self.parts.append(b"\x00" * pad)
            self.size += pad

    def raw(self, data: bytes) -> None:
        self.parts.append(data)
        self.size += len(data)

    def uint32(self, value: int) -> None:
        self.align(4)
        self.raw(struct.pack("<I", value))

    def time(self, stamp_ns: int) -> None:
        self.align(4)
        self.raw(struct.pack("<iI", stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000))

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.uint32(len(data))
        self.raw(data)

    def strings(self, texts: Sequence[str]) -> None:
        self.uint32(len(texts))
        for t in texts:
            self.string(t)

    def doubles(self, values: Sequence[float]) -> None:
        self.uint32(len(values))
        if len(values):
            self.align(8)
            self.raw(struct.pack(f"<{len(values)}d", *values))

    def bytes(self) -> bytes:
        return b"".join(self.parts)


class _Reader:
    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[:2] != b"\x00\x01":
            raise CdrError("not little-endian CDR (encapsulation "
                           f"{data[:4].hex() if len(data) >= 4 else data.hex()})")
        self.data, self.pos = memoryview(data)[4:], 0

    def align(self, n: int) -> None:
        self.pos += -self.pos % n

    def take(self, fmt: str, size: int) -> tuple:  # type: ignore[type-arg]
        if self.pos + size > len(self.data):
            raise CdrError(f"message cut off at byte {self.pos + 4}")
        values = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += size
        return values

    def uint32(self) -> int:
        self.align(4)
        return int(self.take("<I", 4)[0])

    def time(self) -> int:
        self.align(4)
        sec, nanosec = self.take("<iI", 8)
        return int(sec) * 1_000_000_000 + int(nanosec)

    def string(self) -> str:
        n = self.uint32()
        if n == 0 or self.pos + n > len(self.data):
            raise CdrError(f"bad string of length {n} at byte {self.pos + 4}")
        text = bytes(self.data[self.pos:self.pos + n - 1]).decode("utf-8")
        self.pos += n
        return text

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.uint32())]

    def doubles(self) -> tuple[float, ...]:
        n = self.uint32()
        if n == 0:
            return ()
        self.align(8)
        return self.take(f"<{n}d", 8 * n)


class JointStateData(NamedTuple):
    """sensor_msgs/JointState as plain values."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def encode_joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = (),
                       frame_id: str = "") -> bytes:
    """CDR of a sensor_msgs/JointState."""
    w = _Writer()
    w.time(stamp_ns)
    w.string(frame_id)
    w.strings(names)
    for values in (position, velocity, effort):
        w.doubles(values)
    return w.bytes()


class JointStateEncoder:
    """encode_joint_state for one fixed layout, with two struct packs (the hot paths).

    ``names`` and ``frame_id`` are fixed; the values go in ``field`` (position or effort),
    the other sequences empty. The bytes equal encode_joint_state's (a test compares).
    """

    _STAMP = struct.Struct("<iI")

    def __init__(self, names: Sequence[str], field: str, frame_id: str = "") -> None:
        if field not in ("position", "effort"):
            raise ValueError(f"field must be position or effort, got {field!r}")
        self.n = len(names)
        w = _Writer()
        w.time(0)
        w.string(frame_id)
        w.strings(names)
        if field == "effort":
            w.uint32(0)
            w.uint32(0)
        w.uint32(self.n)
        if self.n:
            w.align(8)
        head = w.bytes()
        self._middle = head[4 + 8:]  # after the encapsulation header and the stamp
        self._values = struct.Struct(f"<{self.n}d")
        self._tail = bytes(8) if field == "position" else b""  # two empty sequences

    def encode(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        """The message's CDR."""
        return b"".join((ENCAPSULATION, self._STAMP.pack(stamp_ns // 1_000_000_000,
                                                        stamp_ns % 1_000_000_000),
                         self._middle, self._values.pack(*values), self._tail))


_LAYOUTS: dict[bytes, tuple[struct.Struct, str, tuple[str, ...], str]] = {}
_STAMP = struct.Struct("<iI")
_EMPTY_TWO = bytes(8)  # the two empty sequences after a position-only JointState


def decode_joint_state(data: bytes) -> JointStateData:
    """The values of a sensor_msgs/JointState's CDR.

    A layout seen before (the same frame_id, names and field, the graph's case) is read with
    one struct unpack; anything else goes through the general reader.
    """
    for middle, (values, field, names, frame) in _LAYOUTS.items():
        end = 12 + len(middle) + values.size
        if data.startswith(middle, 12) and data.startswith(ENCAPSULATION) and len(data) >= end:
            sec, nanosec = _STAMP.unpack_from(data, 4)
            got = values.unpack_from(data, 12 + len(middle))
            if data[end:] == (_EMPTY_TWO if field == "position" else b""):
                return JointStateData(sec * 1_000_000_000 + nanosec, frame, names,
                                      got if field == "position" else (), (),
                                      got if field == "effort" else ())
    msg = _decode_joint_state(data)
    _learn(msg)
    return msg


def _learn(msg: JointStateData) -> None:
    """Remember the layout of a message with one non-empty sequence (at most 8 layouts)."""
    filled = [f for f in ("position", "velocity", "effort") if getattr(msg, f)]
    if len(_LAYOUTS) >= 8 or filled not in (["position"], ["effort"]):
        return
    enc = JointStateEncoder(msg.name, filled[0], msg.frame_id)
    if len(getattr(msg, filled[0])) == enc.n:
        _LAYOUTS[enc._middle] = (enc._values, filled[0], tuple(msg.name), msg.frame_id)


def _decode_joint_state(data: bytes) -> JointStateData:
    """The general reader of a sensor_msgs/JointState's CDR."""
    r = _Reader(data)
    stamp = r.time()
    frame = r.string()
    return JointStateData(stamp, frame, tuple(r.strings()), r.doubles(), r.doubles(),
                          r.doubles())


def encode_clock(stamp_ns: int) -> bytes:
    """CDR of a rosgraph_msgs/Clock."""
    w = _Writer()
    w.time(stamp_ns)
    return w.bytes()


class TrajectoryPointData(NamedTuple):
    """trajectory_msgs/JointTrajectoryPoint as plain values."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    effort: tuple[float, ...]
    time_from_start_ns: int


class JointTrajectoryData(NamedTuple):
    """trajectory_msgs/JointTrajectory as plain values."""

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPointData, ...]


def encode_joint_trajectory(stamp_ns: int, joint_names: Sequence[str],
                            points: Sequence[tuple[Sequence[float], Sequence[float],
                                                   Sequence[float], int]],
                            frame_id: str = "") -> bytes:
    """CDR of a trajectory_msgs/JointTrajectory.

    Points are (positions, velocities, accelerations, time_from_start in ns), no effort.
    """
    w = _Writer()
    w.time(stamp_ns)
    w.string(frame_id)
    w.strings(joint_names)
    w.uint32(len(points))
    for positions, velocities, accelerations, from_start_ns in points:
        for values in (positions, velocities, accelerations, ()):
            w.doubles(values)
        w.time(from_start_ns)  # builtin_interfaces/Duration: int32 sec, uint32 nanosec
    return w.bytes()


def decode_joint_trajectory(data: bytes) -> JointTrajectoryData:
    """The values of a trajectory_msgs/JointTrajectory's CDR.

    Points of one shape (the reference's horizon: thousands of them) are read as columns
    of one numpy view after the first is read field by field; any other goes point by point.
    """
    r = _Reader(data)
    stamp = r.time()
    frame = r.string()
    names = tuple(r.strings())
    n = r.uint32()
    points: list[TrajectoryPointData] = []
    if n:
        start = r.pos
        first, counts, values, time_at = _point(r)
        points.append(first)
        stride = r.pos - start
        uniform = _uniform_points(r, n - 1, stride, counts, values, time_at) if (
            n > 1 and stride % 8 == 0) else None
        if uniform is not None:
            points.extend(uniform)
        else:
            r.pos = start + stride
            points.extend(_point(r)[0] for _ in range(n - 1))
    return JointTrajectoryData(stamp, frame, names, tuple(points))


def _point(r: _Reader) -> tuple[TrajectoryPointData, list[tuple[int, int]],
                                list[tuple[int, int]], int]:
    """One JointTrajectoryPoint; with where its counts, values and time sit (from its start)."""
    start = r.pos
    counts, values, seqs = [], [], []
    for _ in range(4):  # positions, velocities, accelerations, effort
        r.align(4)
        k = r.uint32()
        counts.append((r.pos - 4 - start, k))
        if k:
            r.align(8)
            values.append((r.pos - start, k))
            seqs.append(r.take(f"<{k}d", 8 * k))
        else:
            seqs.append(())
    r.align(4)
    time_at = r.pos - start
    positions, velocities, accelerations, effort = seqs
    return (TrajectoryPointData(positions, velocities, accelerations, effort, r.time()), counts,
            values, time_at)


def _uniform_points(r: _Reader, n: int, stride: int, counts: list[tuple[int, int]],
                    values: list[tuple[int, int]], time_at: int
                    ) -> list[TrajectoryPointData] | None:
    """The ``n`` points after the first if all have its shape (None otherwise)."""
    if r.pos + n * stride > len(r.data):
        return None
    rows = np.frombuffer(r.data, np.uint8, n * stride, r.pos).reshape(n, stride)
    for at, k in counts:
        if not np.all(rows[:, at:at + 4].copy().view("<u4")[:, 0] == k):
            return None
    cols: list[list[tuple[float, ...]]] = []
    for at, k in values:
        block = rows[:, at:at + 8 * k].copy().view("<f8")
        cols.append([tuple(v) for v in block.tolist()])
    sec = rows[:, time_at:time_at + 4].copy().view("<i4")[:, 0].astype(np.int64)
    nsec = rows[:, time_at + 4:time_at + 8].copy().view("<u4")[:, 0].astype(np.int64)
    times = (sec * 1_000_000_000 + nsec).tolist()
    r.pos += n * stride
    seqs: list[Any] = []
    it = iter(cols)
    for _, k in counts:
        seqs.append(next(it) if k else [()] * n)
    return [TrajectoryPointData(*fields) for fields in zip(*seqs, times, strict=True)]


def leading_stamp_ns(data: bytes) -> int:
    """The stamp every graph topic starts with (Clock.clock or Header.stamp), read from CDR.

    After the 4-byte encapsulation header come int32 sec and uint32 nanosec, in the byte order
    the header's second byte names (1: little endian). Cheaper than deserialising each message.
    """
    if len(data) < 12:
        raise ValueError(f"a {len(data)}-byte message cannot hold a stamp")
    order = "<" if data[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(order + "iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)
