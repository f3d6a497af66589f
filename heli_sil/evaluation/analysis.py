"""Offline analysis of bags with MCAP readers only (no ROS graph, no rclpy).

Bags are streamed from the start with the non-seeking MCAP reader, so a file cut off
mid-write (no summary, no footer) still yields every complete record before the cut. A bag
lacking a needed topic, with gaps or cut off gets a message saying what is missing from when;
what is complete is still analysed. Works for this project's bags, for bags written by
rosbag2 and by ``rosbags`` with the same topics.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap_ros2.decoder import DecoderFactory
from numpy.typing import NDArray

from heli_core.metrics import mean_absolute_error_deg
from heli_sil.contract.cdr import (
    ENCAPSULATION,
    JointStateData,
    JointTrajectoryData,
    TrajectoryPointData,
    decode_joint_state,
    decode_joint_trajectory,
)
from heli_sil.contract.graph import (
    DIAGNOSTICS,
    GAIN_PARAMETER,
    JOINT_NAMES,
    JOINT_STATES,
    NN_VOLTAGES,
    PARAMETER_EVENTS,
    REFERENCE,
    REFERENCE_JOINTS,
    VOLTAGES,
    name_order,
    parse_command,
    stamp_ns,
)
from heli_sil.contract.rosbag import BagError, open_bag

Array = NDArray[np.float64]
NEEDED = (JOINT_STATES, REFERENCE)


@dataclass(frozen=True)
class BagTrajectory:
    """States paired with references (and commands) by stamp."""

    stamp_ns: NDArray[np.int64]
    angles_rad: Array  # (N, 3) [theta, phi, psi]
    reference_rad: Array  # (N, 2)
    volts: Array  # (N, 2), NaN where a state has no valid command in the bag
    nn_volts: Array  # (N,) NN part of each motor's command; NaN where not recorded
    source: tuple[str, ...] = ()  # (N,) frame_id of the command: which controller acted
    notes: tuple[str, ...] = ()  # what the reader had to work around (bag.open_bag's note)

    @property
    def time_s(self) -> Array:
        """Stamps in seconds."""
        return np.asarray(self.stamp_ns * 1e-9)

    def mae_deg(self) -> tuple[float, float]:
        """(theta, psi) MAE of eq. (45), degrees, over the paired samples."""
        mae = mean_absolute_error_deg(self.reference_rad, self.angles_rad[:, [0, 2]])
        return float(mae[0]), float(mae[1])


@dataclass
class BagReport:
    """What analysing one bag found."""

    path: str
    samples: int = 0
    duration_s: float = 0.0
    mae_theta_deg: float | None = None
    mae_psi_deg: float | None = None
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    run_info: dict[str, Any] | None = None
    segments: list[dict[str, Any]] = field(default_factory=list)  # per controller, parameters
    parameter_changes: list[dict[str, Any]] = field(default_factory=list)  # controllers' and
    # every other node's, from /parameter_events (time_s: the sample it came at)
    faults: list[dict[str, Any]] = field(default_factory=list)  # ERROR statuses in the bag

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(self.__dict__)


@dataclass
class _Collected:
    states: dict[int, tuple[float, ...]] = field(default_factory=dict)
    refs: dict[int, tuple[float, ...]] = field(default_factory=dict)
    cmds: dict[int, tuple[float, float]] = field(default_factory=dict)
    sources: dict[int, str] = field(default_factory=dict)
    nn: dict[int, float] = field(default_factory=dict)
    topics: set[str] = field(default_factory=set)
    truncated_after_ns: int | None = None
    read_error: str | None = None  # why reading stopped early (an MCAP or CDR error)
    messages: int = 0  # records read
    undecodable: dict[str, int] = field(default_factory=dict)  # per topic
    last_log_ns: int = 0
    faults: dict[tuple[str, str], int] = field(default_factory=dict)  # first stamp of each
    param_changes: list[tuple[int, str, tuple[str, ...]]] = field(default_factory=list)


ERROR_LEVEL = 2  # diagnostic_msgs/DiagnosticStatus.ERROR


def _level(value: Any) -> int:
    """A DiagnosticStatus level as int (decoders give int or a one-byte bytes)."""
    return value[0] if isinstance(value, bytes | bytearray) else int(value)


# The graph's own types are read with the project's CDR codecs (plain struct, no rclpy): the
# generic mcap_ros2 decoder builds a Python object per field and was 60 % of a 40 s bag's
# analysis (cProfile: 1.3 s of 2.2 s), the per-run cost a Monte Carlo through the graph pays.
# Anything else (another encoding, big endian, an unexpected schema) takes the generic path.
_FAST_SCHEMAS = {
    "sensor_msgs/msg/JointState": decode_joint_state,
    "trajectory_msgs/msg/JointTrajectory": decode_joint_trajectory,
}


def _as_joint_state(msg: Any) -> JointStateData:
    """A generically decoded sensor_msgs/JointState in the codec's plain form."""
    return JointStateData(stamp_ns(msg.header.stamp), str(msg.header.frame_id),
                          tuple(msg.name), tuple(msg.position), tuple(msg.velocity),
                          tuple(msg.effort))


def _as_trajectory(msg: Any) -> JointTrajectoryData:
    """A generically decoded trajectory_msgs/JointTrajectory in the codec's plain form."""
    return JointTrajectoryData(
        stamp_ns(msg.header.stamp), str(msg.header.frame_id), tuple(msg.joint_names),
        tuple(TrajectoryPointData(tuple(p.positions), (), (), (), stamp_ns(p.time_from_start))
              for p in msg.points))


class _Decoders:
    """Per channel: the fast codec for the graph's types, the generic decoder otherwise."""

    def __init__(self) -> None:
        self._factory = DecoderFactory()
        self._by_channel: dict[int, Any] = {}

    def decode(self, schema: Any, channel: Any, data: bytes) -> Any:
        if channel.id not in self._by_channel:
            self._by_channel[channel.id] = self._choose(schema, channel)
        return self._by_channel[channel.id](data)

    def _choose(self, schema: Any, channel: Any) -> Any:
        name = schema.name if schema is not None else ""
        fast = _FAST_SCHEMAS.get(name) if channel.message_encoding == "cdr" else None
        generic = (self._factory.decoder_for(channel.message_encoding, schema)
                   if schema is not None else None)
        if generic is None and fast is None:
            raise ValueError(f"{channel.topic}: no decoder for encoding "
                             f"{channel.message_encoding!r}, schema {name!r}")
        convert = _as_trajectory if "Trajectory" in name else _as_joint_state

        def decode(data: bytes) -> Any:
            if fast is not None and data[:4] == ENCAPSULATION:  # little-endian CDR
                return fast(data)
            msg = generic(data) if generic is not None else None
            return msg if fast is None else convert(msg)
        return decode


def _pick(names: tuple[str, ...], values: tuple[float, ...], wanted: tuple[str, ...]
          ) -> tuple[float, ...] | None:
    """``values`` in the order of ``wanted``, matched by name.

    None when a name is missing or the lengths differ: messages may list joints in any order.
    """
    order = name_order(names, wanted)  # by_name's matching, without an array per message
    if order is None or len(values) != len(names):
        return None
    return tuple(values[i] for i in order)


def _collect(path: Path, commands: bool = True) -> _Collected:
    """What the bag holds of the analysed topics (``commands``: /voltages and the rest too)."""
    out = _Collected()
    topics = {JOINT_STATES, REFERENCE}
    if commands:
        topics |= {VOLTAGES, NN_VOLTAGES, DIAGNOSTICS, PARAMETER_EVENTS}
    decoders = _Decoders()
    with path.open("rb") as fh:
        reader = NonSeekingReader(fh)
        try:
            # file order, not log-time order: sorting would buffer everything and lose it all
            # at a cut; pairing is by stamp anyway
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                out.messages += 1
                out.topics.add(channel.topic)
                out.last_log_ns = max(out.last_log_ns, message.log_time)
                if channel.topic not in topics:
                    continue  # not decoded at all
                try:
                    msg = decoders.decode(schema, channel, message.data)
                except (ValueError, struct.error, IndexError, TypeError):
                    # a message that is not its type (a malformed command was recorded as
                    # received): counted, and the reading goes on
                    out.undecodable[channel.topic] = out.undecodable.get(channel.topic, 0) + 1
                    continue
                if channel.topic == JOINT_STATES:
                    q = _pick(tuple(msg.name), tuple(msg.position), JOINT_NAMES)
                    if q is not None:
                        out.states.setdefault(msg.stamp_ns, q)
                elif channel.topic == REFERENCE:
                    names = tuple(msg.joint_names)
                    for point in msg.points:  # point j: the sample at stamp + time_from_start
                        r = _pick(names, tuple(point.positions), REFERENCE_JOINTS)
                        if r is not None:
                            out.refs.setdefault(msg.stamp_ns + point.time_from_start_ns, r)
                elif channel.topic == VOLTAGES:
                    volts, _ = parse_command(list(msg.name), list(msg.effort))
                    if volts is not None and msg.stamp_ns not in out.cmds:  # what was applied
                        out.cmds[msg.stamp_ns] = volts
                        out.sources[msg.stamp_ns] = msg.frame_id
                elif channel.topic == NN_VOLTAGES and len(msg.effort) >= 1:
                    out.nn.setdefault(msg.stamp_ns, float(msg.effort[0]))
                elif channel.topic == PARAMETER_EVENTS and (names := tuple(
                        str(p.name) for p in msg.changed_parameters
                        if p.name != GAIN_PARAMETER)):  # the gain follows the change
                    out.param_changes.append((message.log_time, str(msg.node), names))
                elif channel.topic == DIAGNOSTICS:
                    for status in msg.status:
                        if _level(status.level) >= ERROR_LEVEL:
                            out.faults.setdefault((str(status.name), str(status.message)),
                                                  stamp_ns(msg.header.stamp))
        except (McapError, EOFError, struct.error, ValueError) as err:
            out.truncated_after_ns = out.last_log_ns
            out.read_error = f"{type(err).__name__}: {err}"
    if out.messages == 0 and out.read_error is not None:  # nothing came out of it at all
        size = path.stat().st_size
        what = ("an empty file" if size == 0 else "cut off before its first complete message"
                if out.read_error.startswith("EndOfFile") else "not a readable MCAP file")
        raise BagError(f"{path}: {what} ({size} bytes; {out.read_error})")
    return out


def read_trajectory(bag: str | os.PathLike[str], commands: bool = True) -> BagTrajectory:
    """Pair each /joint_states sample with the /reference and /voltages of the same stamp.

    ``commands=False`` leaves the commands out (``volts`` and ``nn_volts`` NaN): what a MAE
    needs, read in half the time (a Monte Carlo through the graph reads one bag per run).
    """
    bag = Path(bag)
    files = open_bag(bag)
    traj = _pair(bag, _collect(files.mcap, commands))
    return traj if files.note is None else replace(traj, notes=(files.note,))


def _pair(bag: Path, c: _Collected) -> BagTrajectory:
    stamps = sorted(s for s in c.states if s in c.refs)
    if not stamps:
        missing = [t for t in NEEDED if t not in c.topics]
        if missing:
            raise BagError(f"{bag}: lacks {', '.join(missing)} (has: "
                           f"{', '.join(sorted(c.topics)) or 'no messages'})")
        raise BagError(f"{bag}: no {JOINT_STATES} sample has a {REFERENCE} of the same stamp")
    nan2 = (np.nan, np.nan)
    return BagTrajectory(
        stamp_ns=np.array(stamps, dtype=np.int64),
        angles_rad=np.array([c.states[s] for s in stamps]),
        reference_rad=np.array([c.refs[s] for s in stamps]),
        volts=np.array([c.cmds.get(s, nan2) for s in stamps]),
        nn_volts=np.array([c.nn.get(s, np.nan) for s in stamps]),
        source=tuple(c.sources.get(s, "") for s in stamps))


def _runs(sorted_stamps: list[int], period_ns: int) -> list[tuple[int, int, int]]:
    """Gaps in a sorted stamp list: (last stamp before, first stamp after, samples missing)."""
    gaps = []
    for a, b in zip(sorted_stamps, sorted_stamps[1:], strict=False):
        missing = int(round((b - a) / period_ns)) - 1
        if missing > 0:
            gaps.append((a, b, missing))
    return gaps


def analyze_bag(bag: str | os.PathLike[str]) -> BagReport:
    """Read one bag and report its MAE and everything that is missing or wrong in it."""
    return read_analysed(bag)[0]


def read_analysed(bag: str | os.PathLike[str]) -> tuple[BagReport, BagTrajectory | None]:
    """``analyze_bag``'s report and ``read_trajectory``'s samples from one reading of the bag.

    The samples are None when the report has an error (a 238 s bag is 7 s of reading).
    """
    bag = Path(bag)
    report = BagReport(path=str(bag))
    try:
        files = open_bag(bag)
        report.run_info = files.run_info
        if files.note is not None:
            report.warnings.append(files.note)
        c = _collect(files.mcap)
    except (BagError, OSError) as err:
        report.error = str(err)
        return report, None
    if c.truncated_after_ns is not None:
        # the samples, not the log time: /reference goes out ahead (a 40 s run's whole
        # circle at start), so the last record's log time says nothing of where the run was
        paired = max((s for s in c.states if s in c.refs), default=None)
        where = (f"the paired samples end at t = {paired * 1e-9:.3f} s" if paired is not None
                 else f"complete records end at log time {c.truncated_after_ns * 1e-9:.3f} s")
        report.warnings.append(f"cut off mid-write: {where}; what follows is lost")
    for topic in (*NEEDED, VOLTAGES):
        if topic not in c.topics:
            report.warnings.append(f"lacks {topic}")
    for topic, n in sorted(c.undecodable.items()):
        report.warnings.append(f"{n} message(s) on {topic} are not its type (left out)")
    last_state = max(c.states) if c.states else None
    for (name, message), stamp in sorted(c.faults.items(), key=lambda item: item[1]):
        report.faults.append({"node": name, "time_s": stamp * 1e-9, "message": message,
                              "last_state_s": None if last_state is None
                              else last_state * 1e-9})
    try:
        traj = _pair(bag, c)
    except BagError as err:
        report.error = str(err)
        return report, None
    period = None
    if report.run_info is not None:
        period = int(round(report.run_info["scenario"]["sample_time_s"] * 1e9))
    states = sorted(c.states)
    if period is None and len(states) > 1:
        period = int(np.median(np.diff(states)))
    if period:
        for a, b, n in _runs(states, period):
            report.warnings.append(f"gap: no {JOINT_STATES} from t = {a * 1e-9:.3f} s to "
                                   f"{b * 1e-9:.3f} s ({n} samples)")
    if report.run_info is not None and period and states:
        planned_s = float(report.run_info.get("duration_s",
                                              report.run_info["scenario"]["duration_s"]))
        last_planned_ns = (int(round(planned_s * 1e9 / period)) - 1) * period
        if states[-1] < last_planned_ns - period // 2:
            report.warnings.append(
                f"ends early: the last {JOINT_STATES} is at t = {states[-1] * 1e-9:.3f} s of a "
                f"{planned_s:g} s run (the run stopped there; its log says why)")
    unpaired = sorted(s for s in c.states if s not in c.refs)
    if unpaired:
        report.warnings.append(f"{len(unpaired)} {JOINT_STATES} samples have no {REFERENCE} "
                               f"(first at t = {unpaired[0] * 1e-9:.3f} s); left out")
    if VOLTAGES in c.topics:
        unanswered = int(np.isnan(traj.volts[:, 0]).sum())
        if unanswered:
            first = traj.stamp_ns[np.isnan(traj.volts[:, 0])][0] * 1e-9
            report.warnings.append(f"{unanswered} states have no valid {VOLTAGES} command "
                                   f"(first at t = {first:.3f} s)")
    report.segments = segments(traj, c.param_changes)
    report.parameter_changes = [{"time_s": t * 1e-9, "node": n, "names": list(names)}
                                for t, n, names in c.param_changes]
    report.samples = len(traj.stamp_ns)
    report.duration_s = float((traj.stamp_ns[-1] - traj.stamp_ns[0]) * 1e-9)
    report.mae_theta_deg, report.mae_psi_deg = traj.mae_deg()
    return report, traj if files.note is None else replace(traj, notes=(files.note,))


def segments(traj: BagTrajectory,
             changes: Sequence[tuple[int, str, tuple[str, ...]]] = ()) -> list[dict[str, Any]]:
    """Runs of samples answered by the same controller under the same parameters, each MAE.

    A swap splits them, and so does a change of a controller's parameters (``changes``:
    (stamp, node, names) of /parameter_events, issue 38): from its first sample on.
    """
    if not any(traj.source):
        return []
    cuts: dict[int, list[str]] = {}  # sample index -> "node: names" of every change there
    for t, node, names in changes:
        if node.endswith("_controller"):
            cuts.setdefault(int(np.searchsorted(traj.stamp_ns, t)), []).append(
                f"{node}: {', '.join(names)}")
    out, start, changed = [], 0, None
    for k in range(1, len(traj.source) + 1):
        if k == len(traj.source) or traj.source[k] != traj.source[start] or k in cuts:
            err = np.abs(traj.reference_rad[start:k] - traj.angles_rad[start:k][:, [0, 2]])
            th, ps = np.rad2deg(err.mean(axis=0))
            out.append({"controller": traj.source[start] or "(no command)",
                        "from_s": float(traj.stamp_ns[start] * 1e-9),
                        "to_s": float(traj.stamp_ns[k - 1] * 1e-9), "samples": k - start,
                        "mae_theta_deg": float(th), "mae_psi_deg": float(ps),
                        "parameters_changed": changed})
            start, changed = k, "; ".join(cuts[k]) if k in cuts else None
    return out
