"""rosbag2-compatible MCAP bags (the layout ``ros2 bag record -s mcap`` writes in Jazzy).

A bag is a directory ``<name>/`` with ``metadata.yaml`` (rosbag2 version 9) and
``<name>_0.mcap``: profile ``ros2``, one ``ros2msg`` schema per type (the .msg text, then
every dependency once, depth-first in sorted order, each behind a line of 80 '=' and
``MSG: pkg/Type``), one ``cdr`` channel per topic with ``offered_qos_profiles`` and
``topic_type_hash`` metadata, and a ``rosbag2`` metadata record. Messages are stored as the
exact CDR bytes received. No rclpy here: message definitions and type hashes are read from
the ``.msg``/``.json`` files the ROS wheels install under ``<prefix>/share``.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType, Writer

from heli_core.errors import HeliSilError

DISTRO = "jazzy"
BAG_VERSION = 9
INFINITE_SEC, INFINITE_NSEC = 9223372036, 854775807


class BagError(HeliSilError, RuntimeError):
    """A bag cannot be written or read; the message says why."""


def _share_dirs() -> list[Path]:
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
            if p]
    return [*dirs, Path(sys.prefix) / "share"]


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, _, name = _split_type(type_name)
    for share in _share_dirs():
        path = share / pkg / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    raise BagError(f"no {suffix} file for {type_name} under {[str(d) for d in _share_dirs()]}")


def _split_type(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], "msg", parts[2]
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    raise BagError(f"not a message type name: {type_name!r}")


def _dependencies(type_name: str) -> list[str]:
    from rosidl_adapter.parser import parse_message_file  # installed with the ROS wheels

    pkg, _, _ = _split_type(type_name)
    spec = parse_message_file(pkg, str(_interface_file(type_name, ".msg")))
    deps = {f"{f.type.pkg_name}/{f.type.type}" for f in spec.fields
            if not f.type.is_primitive_type()}
    return sorted(deps)


@cache
def message_definition(type_name: str) -> str:
    """The ros2msg schema text rosbag2 stores for ``type_name`` (``pkg/msg/Type``)."""
    seen: set[str] = set()

    def text_with_deps(name: str) -> str:
        text = _interface_file(name, ".msg").read_text(encoding="utf-8")
        for dep in _dependencies(name):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + "=" * 80 + f"\nMSG: {dep}\n" + text_with_deps(dep)
        return text

    return text_with_deps(type_name)


@cache
def type_hash(type_name: str) -> str:
    """RIHS01 type hash from the .json beside the .msg."""
    pkg, _, name = _split_type(type_name)
    data = json.loads(_interface_file(type_name, ".json").read_text(encoding="utf-8"))
    full = f"{pkg}/msg/{name}"
    for entry in data["type_hashes"]:
        if entry["type_name"] == full:
            return str(entry["hash_string"])
    raise BagError(f"no type hash for {full}")


def qos_profile_dict(reliable: bool = True, transient_local: bool = False, depth: int = 10,
                     keep_all: bool = False) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's version-9 form (string enums)."""
    infinite = {"sec": INFINITE_SEC, "nsec": INFINITE_NSEC}
    return {
        "history": "keep_all" if keep_all else "keep_last",
        "depth": depth,
        "reliability": "reliable" if reliable else "best_effort",
        "durability": "transient_local" if transient_local else "volatile",
        "deadline": dict(infinite),
        "lifespan": dict(infinite),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(infinite),
        "avoid_ros_namespace_conventions": False,
    }


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: list[dict[str, Any]]
    channel_id: int
    count: int = 0


@dataclass
class BagWriter:
    """Writes one bag directory; a context manager whose exit finishes the file."""

    directory: Path
    custom_data: dict[str, str] = field(default_factory=dict)
    chunk_size: int = 256 * 1024

    def __post_init__(self) -> None:
        self.directory = Path(self.directory)
        if self.directory.exists():
            raise BagError(f"{self.directory} exists already, not overwriting")
        self.directory.mkdir(parents=True)
        self.file_name = f"{self.directory.name}_0.mcap"
        self._fh: BinaryIO = (self.directory / self.file_name).open("wb")
        self._writer = Writer(self._fh, chunk_size=self.chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="heli-sil (mcap python)")
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._closed = False

    def add_topic(self, topic: str, type_name: str, offered_qos: list[dict[str, Any]]) -> None:
        """Register a topic (once) with its type and the QoS its publishers offer."""
        if topic in self._topics:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg",
                data=message_definition(type_name).encode("utf-8"))
        qos_text = yaml.safe_dump(offered_qos, sort_keys=False).rstrip("\n")
        channel = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_text, "topic_type_hash": type_hash(type_name)})
        self._topics[topic] = _Topic(topic, type_name, offered_qos, channel)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message."""
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f"topic {topic} was not added to the bag")
        self._writer.add_message(channel_id=t.channel_id, log_time=log_time_ns,
                                 publish_time=log_time_ns if publish_time_ns is None
                                 else publish_time_ns, data=data, sequence=t.count)
        t.count += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns,
                                                                        log_time_ns)
        self._end_ns = log_time_ns if self._end_ns is None else max(self._end_ns, log_time_ns)

    def flush(self) -> None:
        """Write the open chunk to the file now (a killed writer keeps what it flushed)."""
        self._writer.flush()  # type: ignore[no-untyped-call]  # mcap's own, unannotated

    def message_counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return {name: t.count for name, t in self._topics.items()}

    def _metadata(self) -> dict[str, Any]:
        start = self._start_ns or 0
        duration = (self._end_ns or 0) - start
        total = sum(t.count for t in self._topics.values())
        return {
            "version": BAG_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": t.name, "type": t.type_name, "serialization_format": "cdr",
                    "offered_qos_profiles": t.qos,
                    "type_description_hash": type_hash(t.type_name)},
                 "message_count": t.count}
                for t in sorted(self._topics.values(), key=lambda t: t.name)],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{"path": self.file_name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": total}],
            "custom_data": dict(self.custom_data),
            "ros_distro": DISTRO,
        }

    def close(self) -> None:
        """Finish the MCAP file (summary, metadata record) and write metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        meta = self._metadata()
        self._writer.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            meta, sort_keys=False)})
        self._writer.finish()  # type: ignore[no-untyped-call]  # mcap's own, unannotated
        self._fh.close()
        with (self.directory / "metadata.yaml").open("w", encoding="utf-8") as fh:
            yaml.safe_dump({"rosbag2_bagfile_information": meta}, fh, sort_keys=False)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


@dataclass(frozen=True)
class BagFiles:
    """What a reader takes from a bag on disk: its MCAP file and what its metadata says.

    ``note`` is one line when ``metadata.yaml`` could not be used (missing, cut off, empty,
    not a mapping, or naming files that are not there): the MCAP file is read without it.
    """

    mcap: Path
    info: dict[str, Any] = field(default_factory=dict)  # rosbag2_bagfile_information
    note: str | None = None

    @property
    def run_info(self) -> dict[str, Any] | None:
        """The run's description the recorder stored (custom_data), if any."""
        custom = self.info.get("custom_data")
        text = custom.get("heli_sil_run_info") if isinstance(custom, dict) else None
        try:
            info = json.loads(text) if isinstance(text, str) and text else None
        except ValueError:
            return None
        return info if isinstance(info, dict) else None


def open_bag(bag: str | os.PathLike[str]) -> BagFiles:
    """A bag directory's (or a lone .mcap file's) MCAP file and metadata (BagError if none).

    The metadata is a convenience: rosbag2 writes it last, so a killed recorder leaves none or
    a cut-off one. Whatever is wrong with it, the MCAP files in the directory are read
    instead and ``note`` says so; only a bag without any MCAP file is an error.
    """
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"{bag}: no such file or directory")
    folder = bag.parent if bag.is_file() else bag
    meta = folder / "metadata.yaml"
    info, problem = _metadata(meta)
    if bag.is_file():  # a lone .mcap file needs no metadata beside it
        return BagFiles(bag, info, f"{problem}: reading the MCAP file alone"
                        if problem and meta.exists() else None)
    named = info.get("relative_file_paths")
    if isinstance(named, list) and named and not all((bag / str(n)).is_file() for n in named):
        gone = [str(n) for n in named if not (bag / str(n)).is_file()]
        info, problem = {}, f"metadata.yaml names {', '.join(gone)}, which is not there"
    present = sorted(bag.glob("*.mcap"))
    if not present:
        raise BagError(f"{bag}: no .mcap file in the directory"
                       + (f" ({problem})" if problem else ""))
    if problem is None:
        return BagFiles(present[0], info)
    return BagFiles(present[0], info, problem if not meta.exists()
                    else f"{problem}: reading {present[0].name} without it")


def _metadata(path: Path) -> tuple[dict[str, Any], str | None]:
    """(rosbag2_bagfile_information, None), or ({}, why it cannot be used)."""
    if not path.is_file():
        return {}, "no metadata.yaml: the recorder did not finish this bag"
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        where = getattr(err, "problem_mark", None)
        at = f" at line {where.line + 1}" if where is not None else ""
        return {}, f"metadata.yaml is cut off or not YAML{at}"
    if data is None:
        return {}, "metadata.yaml is empty"
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        return {}, "metadata.yaml holds no rosbag2_bagfile_information mapping"
    return info, None
