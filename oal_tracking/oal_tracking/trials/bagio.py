"""rosbag2 (MCAP) bags written and read with the `rosbags` library, killed-recorder safe.

Why a split bag of short segments, and how it is read: docs/recording.md.
"""

from __future__ import annotations

import os
import shutil
import struct
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

#: The project's topics (COMMON.md interface contract) and their message types.
KNOWN_TOPICS: dict[str, str] = {
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/mocap/midline": "sensor_msgs/msg/PointCloud2",
    "/mocap/body_pose": "geometry_msgs/msg/PoseStamped",
    "/gait_state": "diagnostic_msgs/msg/DiagnosticArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/controller/decisions": "diagnostic_msgs/msg/DiagnosticArray",  # oal_control.decision_codec
}

PARTIAL_DIR = ".partial"
METADATA = "metadata.yaml"
MCAP_MAGIC = b"\x89MCAP0\r\n"  # begins and ends every MCAP file (MCAP specification)
DEFAULT_FLUSH_PERIOD_S = 1.0
DEFAULT_MIN_FREE_BYTES = 64 * 1024 * 1024


class BagError(RuntimeError):
    """A bag cannot be written or read; the message names the path and the reason."""


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The ROS 2 Jazzy message typestore of `rosbags` (definitions and type hashes)."""
    # rosbags at first use (its import and typestore take about 0.1 s)
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@lru_cache(maxsize=64)
def _type_info(msgtype: str) -> tuple[Any, str]:
    """(MessageDefinition, RIHS01 type hash) of a Jazzy message type, as ros2 bag stores them."""
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    store = typestore()
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return MessageDefinition(MessageDefinitionFormat.MSG, text), store.hash_rihs01(msgtype)


def _dump(data: Any) -> str:
    """YAML text, with libyaml's emitter when PyYAML has it (10x faster than pure Python)."""
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return str(yaml.dump(data, Dumper=dumper, sort_keys=False, default_flow_style=False))


def topic_key(name: str) -> str:
    """Fully qualified topic name: ``joint_states`` -> ``/joint_states``."""
    name = name.strip()
    if not name:
        raise ValueError("empty topic name")
    return name if name.startswith("/") else "/" + name


def resolve_topics(names: Iterable[str], types: Mapping[str, str] | None = None) -> dict[str, str]:
    """Map topic names to message types: the known topics, plus explicit types.

    A name may carry its type as ``topic:pkg/msg/Type``; ``types`` maps more.
    Raises ValueError naming a topic whose type is unknown or a type the Jazzy
    typestore does not have.
    """
    extra = {topic_key(k): v for k, v in (types or {}).items()}
    store = typestore()
    out: dict[str, str] = {}
    for raw in names:
        raw, _, given = raw.partition(":")
        key = topic_key(raw)
        msgtype = given.strip() or extra.get(key) or KNOWN_TOPICS.get(key)
        if msgtype is None:
            known = ", ".join(sorted(KNOWN_TOPICS))
            raise ValueError(f"topic {raw!r}: type unknown (known topics: {known}); give its type explicitly")
        if msgtype not in store.fielddefs:
            raise ValueError(f"topic {raw!r}: message type {msgtype!r} is not a ROS 2 Jazzy type")
        out[key] = msgtype
    if not out:
        raise ValueError("no topics to record")
    return out


def check_writable(output_dir: Path, bag_name: str, min_free_bytes: int = DEFAULT_MIN_FREE_BYTES) -> Path:
    """Check before a trial that ``output_dir/bag_name`` can be created and written.

    Refuses (BagError) when the bag directory exists already (a bag is never
    overwritten), the output directory cannot be created or written, or the disk
    holding it has less than ``min_free_bytes`` free. Returns the bag path.
    """
    if not bag_name or "/" in bag_name or bag_name in (".", ".."):
        raise BagError(f"bag name {bag_name!r}: must be a plain directory name (no '/')")
    output_dir = Path(output_dir).expanduser()
    bag = output_dir / bag_name
    if bag.exists() or bag.is_symlink():
        raise BagError(f"{bag} exists already; refusing to overwrite it (choose another trial name)")
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BagError(f"output directory {output_dir} cannot be created: {exc.strerror or exc}") from None
    if not output_dir.is_dir():
        raise BagError(f"output directory {output_dir} is not a directory")
    probe = output_dir / f".oal-write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as exc:
        raise BagError(f"output directory {output_dir} is not writable: {exc.strerror or exc}") from None
    free = shutil.disk_usage(output_dir).free
    if free < min_free_bytes:
        raise BagError(
            f"disk holding {output_dir} has {free / 1e6:.1f} MB free, "
            f"less than the {min_free_bytes / 1e6:.1f} MB a trial needs"
        )
    return bag


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)


@dataclass
class _Segment:
    """One closed storage file of the split bag."""

    name: str
    start_ns: int
    end_ns: int
    counts: dict[str, int]

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


@dataclass
class _OpenSegment:
    name: str
    writer: Any
    connections: dict[str, Any]
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int = 2**63 - 1
    end_ns: int = 0


class BagWriter:
    """Write a rosbag2 MCAP bag as short segments, so a killed writer leaves a readable bag.

    ``write()`` takes CDR bytes (as a raw rclpy subscription delivers them or
    ``typestore().serialize_cdr`` makes them). ``poll()`` flushes when the
    flush period has passed; ``flush()`` forces it; ``close()`` flushes and
    removes the staging directory. Not thread-safe: call from one thread.
    """

    def __init__(self, path: str | Path, topics: Mapping[str, str], *,
                 flush_period_s: float = DEFAULT_FLUSH_PERIOD_S,
                 min_free_bytes: int = DEFAULT_MIN_FREE_BYTES,
                 custom_data: Mapping[str, str] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not flush_period_s > 0:
            raise ValueError(f"flush_period_s must be > 0, got {flush_period_s!r}")
        self.path = Path(path)
        self.name = self.path.name
        self.topics = {topic_key(k): v for k, v in topics.items()}
        self.flush_period_s = float(flush_period_s)
        self.min_free_bytes = int(min_free_bytes)
        self.custom_data = dict(custom_data or {})
        self._clock = clock
        self._segments: list[_Segment] = []
        # running totals and pre-rendered YAML of the closed segments, so that a flush costs
        # the same after an hour of recording as after a second
        self._totals: dict[str, int] = dict.fromkeys(self.topics, 0)
        self._start_ns = 2**63 - 1
        self._end_ns = 0
        self._paths_yaml: list[str] = []
        self._files_yaml: list[str] = []
        self._open: _OpenSegment | None = None
        self._last_flush = clock()
        self._closed = False
        self._opened = False

    # -- lifecycle -------------------------------------------------------
    def open(self) -> BagWriter:
        """Create the bag directory (never overwriting) and an initial metadata.yaml."""
        check_writable(self.path.parent, self.name, self.min_free_bytes)
        try:
            self.path.mkdir(mode=0o755)
        except FileExistsError:
            raise BagError(f"{self.path} exists already; refusing to overwrite it") from None
        (self.path / PARTIAL_DIR).mkdir()
        self._opened = True
        self._write_metadata()
        self._last_flush = self._clock()
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def message_count(self) -> int:
        closed = sum(self._totals.values())
        return closed + (sum(self._open.counts.values()) if self._open else 0)

    def topic_counts(self) -> dict[str, int]:
        """Messages per topic in the closed (saved) segments."""
        return dict(self._totals)

    @property
    def segment_count(self) -> int:
        return len(self._segments)

    # -- writing ---------------------------------------------------------
    def _new_segment(self) -> _OpenSegment:
        # rosbags' MCAP storage writer, driven directly: rosbags.rosbag2.Writer would do the
        # same plus three YAML dumps (ruamel) per segment, most of the cost of a flush.
        from rosbags.interfaces import Connection, ConnectionExtRosbag2
        from rosbags.rosbag2.enums import CompressionMode
        from rosbags.rosbag2.storage_mcap import McapWriter

        name = f"{self.name}_{len(self._segments)}"
        stage = self.path / PARTIAL_DIR / name
        stage.mkdir()
        writer = McapWriter(stage, CompressionMode.NONE)  # writes <stage>/<name>.mcap
        conns: dict[str, Any] = {}
        added: set[str] = set()
        for i, (topic, msgtype) in enumerate(self.topics.items()):
            msgdef, digest = _type_info(msgtype)
            conn = Connection(id=i + 1, topic=topic, msgtype=msgtype, msgdef=msgdef, digest=digest,
                              msgcount=0, ext=ConnectionExtRosbag2(serialization_format="cdr",
                                                                   offered_qos_profiles=[]), owner=None)
            if msgtype not in added:
                writer.add_msgtype(conn)
                added.add(msgtype)
            writer.add_connection(conn, "[]")
            conns[topic] = conn
        return _OpenSegment(name=name, writer=writer, connections=conns, counts=dict.fromkeys(self.topics, 0))

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one CDR-serialized message received at ``timestamp_ns`` (ns since epoch)."""
        if not self._opened or self._closed:
            raise BagError(f"{self.path}: bag is not open for writing")
        key = topic if topic in self.topics else topic_key(topic)
        if key not in self.topics:
            raise BagError(f"{self.path}: topic {key!r} was not declared (declared: {sorted(self.topics)})")
        seg = self._open
        if seg is None:
            seg = self._open = self._new_segment()
        ts = int(timestamp_ns)
        seg.writer.write(seg.connections[key], ts, data)
        seg.counts[key] += 1
        if ts < seg.start_ns:
            seg.start_ns = ts
        if ts > seg.end_ns:
            seg.end_ns = ts

    def poll(self) -> bool:
        """Flush if the flush period has passed; True when a segment was closed."""
        if self._clock() - self._last_flush >= self.flush_period_s:
            return self.flush()
        return False

    def flush(self) -> bool:
        """Close the open segment into the bag and rewrite metadata.yaml.

        Raises BagError when the disk has fallen below the free-space minimum
        (after the segment is safely in the bag).
        """
        self._last_flush = self._clock()
        seg, self._open = self._open, None
        if seg is None:
            return False
        seg_meta = self._metadata([_Segment(seg.name, seg.start_ns, seg.end_ns, dict(seg.counts))])
        seg.writer.close(9, _dump(seg_meta["rosbag2_bagfile_information"]).strip())
        staged_dir = self.path / PARTIAL_DIR / seg.name
        final = self.path / f"{seg.name}.mcap"
        staged = staged_dir / f"{seg.name}.mcap"
        _fsync(staged)
        staged.replace(final)
        shutil.rmtree(staged_dir)
        self._add_closed(_Segment(seg.name, seg.start_ns, seg.end_ns, dict(seg.counts)))
        self._write_metadata()
        free = shutil.disk_usage(self.path).free
        if free < self.min_free_bytes:
            raise BagError(f"disk holding {self.path} is nearly full ({free / 1e6:.1f} MB free); "
                           "recording stopped, the bag holds everything up to now")
        return True

    def close(self) -> None:
        """Flush the last segment and remove the staging directory."""
        if self._closed or not self._opened:
            self._closed = True
            return
        try:
            self.flush()
        finally:
            self._closed = True
            shutil.rmtree(self.path / PARTIAL_DIR, ignore_errors=True)

    # -- metadata --------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        """The rosbag2 v9 ``metadata.yaml`` mapping for the closed segments."""
        return self._metadata(self._segments)

    def _metadata(self, segs: list[_Segment]) -> dict[str, Any]:
        start = min((s.start_ns for s in segs), default=0)
        end = max((s.end_ns for s in segs), default=0)
        return {
            "rosbag2_bagfile_information": {
                "version": 9,
                "storage_identifier": "mcap",
                "relative_file_paths": [f"{s.name}.mcap" for s in segs],
                "duration": {"nanoseconds": max(0, end - start)},
                "starting_time": {"nanoseconds_since_epoch": start},
                "message_count": sum(s.message_count for s in segs),
                "topics_with_message_count": [
                    {
                        "topic_metadata": {
                            "name": topic,
                            "type": msgtype,
                            "serialization_format": "cdr",
                            "offered_qos_profiles": [],
                            "type_description_hash": _type_info(msgtype)[1],
                        },
                        "message_count": sum(s.counts.get(topic, 0) for s in segs),
                    }
                    for topic, msgtype in self.topics.items()
                ],
                "compression_format": "",
                "compression_mode": "",
                "files": [
                    {
                        "path": f"{s.name}.mcap",
                        "starting_time": {"nanoseconds_since_epoch": s.start_ns},
                        "duration": {"nanoseconds": max(0, s.end_ns - s.start_ns)},
                        "message_count": s.message_count,
                    }
                    for s in segs
                ],
                "custom_data": self.custom_data or None,
                "ros_distro": os.environ.get("ROS_DISTRO", "jazzy"),
            }
        }

    def _add_closed(self, seg: _Segment) -> None:
        self._segments.append(seg)
        for t, n in seg.counts.items():
            self._totals[t] = self._totals.get(t, 0) + n
        self._start_ns = min(self._start_ns, seg.start_ns)
        self._end_ns = max(self._end_ns, seg.end_ns)
        entry = self._metadata([seg])["rosbag2_bagfile_information"]
        self._paths_yaml.append(_indent(_dump(entry["relative_file_paths"]), 2))
        self._files_yaml.append(_indent(_dump(entry["files"]), 2))

    def _write_metadata(self) -> None:
        """metadata.yaml of all closed segments: the scalars dumped, the lists from the cache."""
        info = self._metadata([])["rosbag2_bagfile_information"]
        if self._segments:
            info["duration"] = {"nanoseconds": max(0, self._end_ns - self._start_ns)}
            info["starting_time"] = {"nanoseconds_since_epoch": self._start_ns}
            info["message_count"] = sum(self._totals.values())
            for entry in info["topics_with_message_count"]:
                entry["message_count"] = self._totals[entry["topic_metadata"]["name"]]
        del info["relative_file_paths"], info["files"]
        parts = ["rosbag2_bagfile_information:\n", _indent(_dump(info), 2)]
        parts += ["  relative_file_paths:", " []\n" if not self._segments else "\n", *self._paths_yaml]
        parts += ["  files:", " []\n" if not self._segments else "\n", *self._files_yaml]
        _write_atomic(self.path / METADATA, "".join(parts))


def _indent(text: str, n: int) -> str:
    pad = " " * n
    return "".join(pad + line if line.strip() else line for line in text.splitlines(keepends=True))


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------
@dataclass
class BagContents:
    """Messages of a bag, per topic, in receive-time order: (timestamp_ns, message)."""

    path: Path
    topics: dict[str, str]  # topic -> msgtype, every topic the bag declares
    counts: dict[str, int]  # topic -> message count in metadata
    messages: dict[str, list[tuple[int, Any]]]
    unfinished_segment: bool = False  # the recorder stopped without closing (e.g. SIGKILL)

    def require(self, *topics: str) -> None:
        """Raise BagError naming every required topic that is absent or empty."""
        missing = [t for t in map(topic_key, topics) if not self.messages.get(t)]
        if missing:
            have = ", ".join(f"{t} ({self.counts.get(t, 0)} msgs)" for t in sorted(self.topics)) or "none"
            raise BagError(f"{self.path}: bag has no messages on {', '.join(missing)}; topics in the bag: "
                           f"{have}")


def _bad_storage_file(bag: Path) -> str | None:
    """``<file> (truncated: ...)`` for the first .mcap of the bag without MCAP's magic at both ends."""
    for f in sorted(bag.glob("*.mcap")):
        try:
            size = f.stat().st_size
            with f.open("rb") as fh:
                head = fh.read(len(MCAP_MAGIC))
                fh.seek(max(0, size - len(MCAP_MAGIC)))
                tail = fh.read(len(MCAP_MAGIC))
        except OSError as exc:
            return f"{f} ({exc.strerror or exc})"
        if head != MCAP_MAGIC:
            return f"{f} (not an MCAP file: no MCAP magic at its start)"
        if tail != MCAP_MAGIC:
            return f"{f} (truncated: {size} bytes, no MCAP magic at its end)"
    return None


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> BagContents:
    """Read (and deserialize) the messages of a rosbag2 bag directory.

    ``topics`` limits decoding to those topics (fully qualified or not). Raises
    BagError with a specific message for a path that is not a bag.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if not p.is_dir():
        raise BagError(f"{p}: not a rosbag2 bag (a bag is a directory with metadata.yaml and .mcap files)")
    if not (p / METADATA).is_file():
        hint = ""
        if (p / PARTIAL_DIR).is_dir():
            hint = " (the recorder was stopped before its first flush; nothing was saved)"
        raise BagError(f"{p}: not a rosbag2 bag: {METADATA} missing{hint}")
    wanted = None if topics is None else {topic_key(t) for t in topics}
    store = typestore()
    try:
        with Reader(p) as reader:
            declared = {c.topic: c.msgtype for c in reader.connections}
            counts = {c.topic: c.msgcount for c in reader.connections}
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            out: dict[str, list[tuple[int, Any]]] = {c.topic: [] for c in conns}
            for conn, stamp, raw in reader.messages(connections=conns):
                out[conn.topic].append((stamp, store.deserialize_cdr(raw, conn.msgtype)))
    except ReaderError as exc:
        raise BagError(f"{_bad_storage_file(p) or p}: not a readable rosbag2 bag: {exc}") from None
    except (KeyError, ValueError, TypeError, AssertionError, IndexError, struct.error) as exc:
        raise BagError(f"{_bad_storage_file(p) or p}: corrupt bag contents: {exc!r}") from None
    except OSError as exc:
        raise BagError(f"{_bad_storage_file(p) or p}: cannot read bag: {exc}") from None
    partial = p / PARTIAL_DIR
    unfinished = partial.is_dir() and any(partial.iterdir())
    return BagContents(path=p, topics=declared, counts=counts, messages=out, unfinished_segment=unfinished)
