"""What the recorder records, and when, without rclpy: its subscriptions' order and its bags.

The recorder node (heli_sil.ros.recorder) subscribes when ``SubscriptionPlan`` says and hands
every message's CDR to ``Recording``, which writes the bytes unchanged into a rosbag2-layout
MCAP bag (heli_sil.contract.rosbag). ``log_time`` is the message's own stamp (header stamp, or
the clock value on /clock): simulated time, the same for the same seed, so a bag is
reproducible; rosbag2 would write the receive time. A message whose bytes hold no stamp is
kept (nothing lost) at the last stamp, and counted. A bag that cannot be written (disk full)
stops the recording: the records before stay readable.
"""

from __future__ import annotations

import json
import signal
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from heli_core.config import ConfigError
from heli_sil.contract.cdr import leading_stamp_ns
from heli_sil.contract.graph import (
    JOINT_STATES,
    PARAMETER_EVENTS,
    RECORDED_TOPICS,
    REFERENCE,
    TOPIC_TYPES,
    require_known_topics,
)
from heli_sil.contract.rosbag import BagWriter

# The recorder's settings, all read-only parameters: name -> (default, description).
SETTINGS: dict[str, tuple[object, str]] = {
    "bag_dir": ("", "bag directory to create (must not exist)"),
    "topics": (RECORDED_TOPICS,
               "topics to record (types from the graph contract; the run summary has no "
               "stamp: not by default; /parameter_events at the last sample's stamp)"),
    "run_info": ("{}", "JSON stored in the bag: seed, scenario, parameters, version"),
    "drain_s": (0.5, "after SIGINT, stop when no message came for this long [unit: s]"),
    "max_drain_s": (3.0, "bound on the drain after SIGINT [unit: s]"),
    "flush_period_s": (0.2, "write the open chunk to the file this often, so that a killed "
                       "recorder loses at most this much wall time [unit: s]"),
    "min_publishers": ([0], "per topic of `topics`: how many publishers each must have "
                       "matched before /joint_states is read (the orchestrator sets the run's "
                       "writers); [0]: none"),
    "publisher_wait_s": (20.0, "bound on that wait; then it records what it has, with a "
                         "warning [unit: s]"),
}


class Note(NamedTuple):
    """A line for the recorder's log; ``error``: at error level, else a (throttled) warning."""

    text: str
    error: bool = False


@dataclass
class StopRequest:
    """What a signal asks of the recorder: stop (SIGINT, SIGTERM), and drain (SIGINT only)."""

    requested: bool = False
    drain: bool = True

    def on_signal(self, signum: int, _frame: object) -> None:
        """A signal handler: SIGTERM ends at once, and a SIGINT after it does not drain."""
        self.requested = True
        if signum == signal.SIGTERM:
            self.drain = False


class SubscriptionPlan:
    """Which topics to subscribe to, in which order.

    A run: the reference goes out once, ahead, to whoever is matched then; the plant's gate
    does not see that match (an external controller need not read /reference). So the
    recorder reads the reference first and subscribes to the rest, /joint_states among them,
    only once it has it: the plant, waiting for the recorder's /joint_states reader, cannot
    start a run whose reference the bag would lack. /joint_states comes last, once every
    other topic has matched the writers the run has (``min_publishers``, per topic of
    ``topics``; [0]: none): endpoint discovery between two nodes was seen to take 2.3 s more
    now and then, and a run that started meanwhile lost the commands of the controller not
    yet heard (and in a swap the incoming one waited for the recorder: samples went at 0 V).
    After ``publisher_wait_s`` it records what comes, with a warning. A session has the run
    protocol's readiness instead: everything at once.
    """

    def __init__(self, topics: Sequence[str], min_publishers: Sequence[int], session: bool,
                 publisher_wait_s: float) -> None:
        require_known_topics(topics)
        if list(min_publishers) != [0] and len(min_publishers) != len(topics):
            raise ValueError(f"min_publishers has {len(min_publishers)} entries for "
                             f"{len(topics)} topics")
        self.topics = list(topics)
        self._min_publishers = (dict(zip(topics, min_publishers, strict=True))
                                if list(min_publishers) != [0] else {})
        self.publisher_wait_s = publisher_wait_s
        self._later = [t for t in topics if t != REFERENCE] if (
            not session and REFERENCE in topics) else []
        self.first = [REFERENCE] if self._later else list(topics)
        self._waiting_since: float | None = None

    def next(self, reference_received: bool, publisher_counts: Callable[[], dict[str, int]],
             now_s: float) -> tuple[list[str], Note | None]:
        """(the topics to subscribe to now, a warning); ``publisher_counts()`` of those so far.

        Once the reference is in: the others but /joint_states; then /joint_states, once
        every topic subscribed has its publishers (or the wait is over).
        """
        if not self._later or not reference_received:
            return [], None
        if self._waiting_since is None:
            topics = [t for t in self._later if t != JOINT_STATES]
            self._later = [t for t in self._later if t == JOINT_STATES]
            self._waiting_since = now_s
            return topics, None
        counts = publisher_counts()
        short = {t: (n, self._min_publishers.get(t, 0)) for t, n in counts.items()
                 if n < self._min_publishers.get(t, 0)}
        if not short:
            topics, self._later = self._later, []
            return topics, None
        if now_s - self._waiting_since > self.publisher_wait_s:
            topics, self._later = self._later, []
            return topics, Note(f"after {self.publisher_wait_s} s these topics have not matched "
                                f"all their publishers (have, want): {short}; recording what "
                                "comes")
        return [], None


OfferedQos = Callable[[str], list[dict[str, Any]]]  # a topic's publishers' QoS, as stored


class Recording:
    """A recorder's bag: at most one open (a session: one per run), flushed periodically.

    ``flush_period_s``: the open chunk is written to the file this often, so that a killed
    recorder loses at most this much wall time.
    """

    def __init__(self, flush_period_s: float, now_s: float) -> None:
        self.flush_period_s = flush_period_s
        self._flushed_at = now_s
        self.writer: BagWriter | None = None  # in a session: between runs, none
        self._added: set[str] = set()
        self.outside_runs = 0  # a session's messages that came while no bag was open
        self.write_error: str | None = None  # set when the bag cannot be written (disk full)
        self.last_stamp_ns = 0  # of the last message written
        self.malformed = 0  # messages whose bytes hold no stamp (recorded all the same)

    def open(self, bag_dir: str, run_info: str) -> None:
        """Start a bag (a session's run: the one before is finished first)."""
        try:
            json.loads(run_info)  # reject invalid JSON at start-up
        except json.JSONDecodeError as err:
            raise ConfigError(f"run_info is not JSON: {err}") from None
        if self.writer is not None:
            self.writer.close()
        if not bag_dir or Path(bag_dir).exists():
            raise ConfigError(f"the bag directory must be given and must not exist: "
                              f"{bag_dir!r}")
        self.writer = BagWriter(Path(bag_dir), custom_data={"heli_sil_run_info": run_info})
        self._added = set()

    def close(self) -> str:
        """Finish the bag; what it holds."""
        if self.writer is None:
            return "no bag open"
        self.writer.close()
        counts = self.writer.message_counts()
        self.writer = None
        return f"bag closed: {sum(counts.values())} messages {counts}"

    def finish(self) -> Note | None:
        """At exit: finish the open bag, if any (also after a write error: what it can)."""
        if self.writer is None:
            return None
        try:
            return Note(self.close())
        except OSError as err:  # no room for the summary: the records before it stay
            if self.write_error is not None:
                return None  # said already
            return Note(f"could not finish the bag ({err.strerror or err}); its complete "
                        "records are readable (analyze)", error=True)

    def write(self, topic: str, data: bytes, now_s: float, offered_qos: OfferedQos
              ) -> list[Note]:
        """Record one message; what to log about it."""
        if self.writer is None:  # cannot happen in a session that follows the protocol
            self.outside_runs += 1
            return [Note(f"{self.outside_runs} messages came while no run's bag was open; not "
                         "recorded")]
        if self.write_error is not None:
            return []  # recording stopped: the graph is being stopped
        notes = []
        try:  # a parameter event's own stamp is its node's wall clock: at the last sample's
            t = self.last_stamp_ns if topic == PARAMETER_EVENTS else leading_stamp_ns(data)
        except ValueError:  # not the message it should be: kept (nothing lost), at the last time
            t = self.last_stamp_ns
            self.malformed += 1
            notes.append(Note(f"{self.malformed} message(s) on {topic} hold no stamp; recorded "
                              "at the last stamp"))
        try:
            if topic not in self._added:
                self.writer.add_topic(topic, TOPIC_TYPES[topic], offered_qos(topic))
                self._added.add(topic)
            self.writer.write(topic, bytes(data), t)
            self._flush_if_due(now_s)
            self.last_stamp_ns = t
        except OSError as err:  # the disk is full (or gone): one clear error, then stop
            notes.append(self._fail(err))
        return notes

    def flush_if_due(self, now_s: float) -> Note | None:
        """Flush the bag every ``flush_period_s`` (mcap keeps chunks in memory until then)."""
        try:
            self._flush_if_due(now_s)
        except OSError as err:
            return self._fail(err)
        return None

    def _flush_if_due(self, now_s: float) -> None:
        if self.writer is not None and now_s - self._flushed_at >= self.flush_period_s:
            self._flushed_at = now_s
            self.writer.flush()

    def _fail(self, err: OSError) -> Note:
        """The bag cannot be written: say it once; the recorder then stops."""
        self.write_error = (f"cannot write the bag ({err.strerror or err}) after t = "
                            f"{self.last_stamp_ns * 1e-9:.2f} s; recording stopped, the "
                            "records before stay readable (analyze)")
        return Note(self.write_error, error=True)
