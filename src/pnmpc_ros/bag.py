"""rosbag2 bags in MCAP, written and read with the ``mcap`` library (rosbag2 is not on PyPI).

A bag is what ``ros2 bag record -s mcap`` writes on Jazzy: a folder with ``metadata.yaml``
(rosbag2 metadata version 9) and one ``.mcap`` file in the ``ros2`` profile, whose schemas
are ``ros2msg`` text with every dependency appended, whose channels are ``cdr`` and carry the
offered QoS and the type hash, and whose messages are chunked and compressed.

The writer is built to survive a SIGKILL: every finished chunk goes straight to the OS, and
``metadata.yaml`` is rewritten (atomically) after each one, so a killed recorder leaves a bag
that opens and holds everything but the chunk it was filling. The reader accepts such a
bag (no summary section) and says so; anything else that is not a rosbag2 MCAP bag gets a
:class:`BagError` that names the file and what is wrong with it.

No rclpy here: QoS travels as plain dicts in rosbag2's own keys (see :func:`qos_to_dict`).
"""

from __future__ import annotations

import json
import os
import re
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer

from .errors import SuiteError

METADATA_VERSION = 9
METADATA_FILE = "metadata.yaml"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
SERIALIZATION_FORMAT = "cdr"
ROS_DISTRO = "jazzy"
#: What separates a message definition from each of its dependencies (rosbag2, gencpp, Foxglove).
DEFINITION_SEPARATOR = "=" * 80
PRIMITIVES = frozenset(("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
                        "int32", "uint32", "int64", "uint64", "string", "wstring"))  # fmt: skip
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
#: rmw's "infinite" duration, as rosbag2 writes it in QoS YAML.
INFINITE = {"sec": 9223372036, "nsec": 854775807}
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: What the mcap library raises on a damaged or cut-off file.
MCAP_ERRORS = (McapError, EOFError, struct.error, ValueError, RuntimeError, KeyError)


class BagError(SuiteError):
    """A bag that is missing, unreadable, not a rosbag2 MCAP bag, or would be overwritten."""


# ---- message definitions ------------------------------------------------------------------


def _share_dirs() -> list[Path]:
    return [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, kind, name = _split_type(type_name)
    for share in _share_dirs():
        path = share / pkg / kind / f"{name}.{suffix}"
        if path.is_file():
            return path
    raise BagError(f"message type {type_name}: no {kind}/{name}.{suffix} in any AMENT_PREFIX_PATH share folder")


def _split_type(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise BagError(f"message type {type_name!r}: expected package/msg/Type")
    return parts[0], parts[1], parts[2]


def _field_types(text: str, package: str) -> list[str]:
    """The non-primitive field types of a .msg text as written there (``builtin_interfaces/Time``):
    a bare ``Type`` qualified with the package, ``Header`` as ``std_msgs/Header``."""
    out: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) < 2 or "=" in tokens[1] or (len(tokens) > 2 and tokens[2].startswith("=")):
            continue  # a constant: primitive by definition
        base = re.sub(r"\[.*\]$", "", tokens[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES:
            continue
        if base == "Header":
            base = "std_msgs/Header"
        pkg, _, name = base.rpartition("/")
        out.append(f"{pkg or package}/{name}")
    return out


def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition, as rosbag2 (Jazzy) writes it in a schema: the type's
    .msg text, then every dependency once, depth first and sorted at each level, each after
    a line of 80 ``=`` and ``MSG: pkg/Type``."""
    root = "/".join(_split_type(type_name))
    seen: set[str] = set()
    text = _interface_file(root, "msg").read_text()
    out = [text]

    def visit(t: str, body: str) -> None:
        for dep in sorted(set(_field_types(body, t.split("/")[0]))):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = _interface_file(dep, "msg").read_text()
            out.append(f"\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n{dep_text}")
            visit(dep, dep_text)

    visit(root, text)
    return "".join(out)


def type_hash(type_name: str) -> str:
    """The type's RIHS01 hash, as rosidl generated it next to the .msg (what rosbag2 records)."""
    root = "/".join(_split_type(type_name))
    try:
        hashes = json.loads(_interface_file(root, "json").read_text())["type_hashes"]
        return next(h["hash_string"] for h in hashes if h["type_name"] == root)
    except (BagError, KeyError, StopIteration, ValueError):
        return ""


# ---- QoS -----------------------------------------------------------------------------------

#: rosbag2's (Jazzy) QoS keys, in the order it writes them.
QOS_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
            "liveliness_lease_duration", "avoid_ros_namespace_conventions")  # fmt: skip


def qos_yaml(profiles: Sequence[dict[str, Any]]) -> str:
    """QoS profiles as the YAML text rosbag2 stores in a channel's ``offered_qos_profiles``
    (yaml-cpp's block style, no final newline)."""
    return yaml.safe_dump(_qos_list(profiles), sort_keys=False, default_flow_style=False).rstrip("\n")


def _qos_list(profiles: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: p[k] for k in QOS_KEYS} for p in profiles]


def parse_qos_yaml(text: str | list, where: str) -> list[dict[str, Any]]:
    """A channel's QoS text, or metadata.yaml's entry (a list from version 9, text before)."""
    try:
        data = text if isinstance(text, list) else (yaml.safe_load(text) if text else [])
    except yaml.YAMLError as exc:
        raise BagError(f"{where}: offered_qos_profiles is not YAML: {exc}") from None
    if not isinstance(data, list) or not all(isinstance(p, dict) for p in data):
        raise BagError(f"{where}: offered_qos_profiles is not a list of QoS profiles")
    return data


# ---- the bag's metadata --------------------------------------------------------------------


@dataclass
class TopicInfo:
    name: str
    type: str
    offered_qos: list[dict[str, Any]] = field(default_factory=list)
    type_hash: str = ""
    count: int = 0

    def metadata_entry(self) -> dict[str, Any]:
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": SERIALIZATION_FORMAT,
                "offered_qos_profiles": _qos_list(self.offered_qos),  # a list from version 9
                "type_description_hash": self.type_hash,
            },
            "message_count": self.count,
        }


def metadata_document(file_name: str, topics: Sequence[TopicInfo], start_ns: int, end_ns: int,
                      compression: str) -> dict[str, Any]:  # fmt: skip
    """``metadata.yaml`` as rosbag2_storage writes version 9."""
    count = sum(t.count for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [t.metadata_entry() for t in topics],
            # Compression is MCAP's own, per chunk: rosbag2's file/message compression stays off.
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],  # fmt: skip
            "custom_data": {"pnmpc.chunk_compression": compression},
            "ros_distro": ROS_DISTRO,
        }
    }


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def check_new_bag_dir(path: Path) -> None:
    """A bag may be created here: nothing there yet, and its parent is a folder."""
    if path.exists():
        raise BagError(f"bag {path}: already exists (a bag is never overwritten; choose a new name)")
    if path.parent.exists() and not path.parent.is_dir():
        raise BagError(f"bag {path}: {path.parent} is not a folder")
    if not path.parent.is_dir():
        raise BagError(f"bag {path}: parent folder {path.parent} does not exist")


def prepare_bag_dir(path: Path) -> Path:
    """Create a new bag folder: refuse an existing one, name a missing parent or an unwritable place."""
    check_new_bag_dir(path)
    try:
        path.mkdir()
    except OSError as exc:
        raise BagError(f"bag {path}: cannot create it: {exc.strerror}") from None
    return path


# ---- writing -------------------------------------------------------------------------------


class BagWriter:
    """One rosbag2 MCAP bag being written. Not thread-safe: one thread adds messages."""

    def __init__(self, path: str | Path, *, compression: str = "zstd", chunk_size: int = 1 << 20) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f"compression {compression!r}: choose one of {', '.join(COMPRESSIONS)}")
        if chunk_size < 1:
            raise BagError(f"chunk size {chunk_size}: must be >= 1 byte")
        self.path = prepare_bag_dir(Path(path))
        self.file_name = f"{self.path.name}_0.mcap"
        self.compression = compression
        self.chunk_size = chunk_size
        self._pending = 0  # bytes in the chunk being filled
        self._file = open(self.path / self.file_name, "wb")
        # The chunks are cut here, not by mcap (its limit is set out of reach): each one is
        # flushed to the OS as it closes, so a SIGKILL loses only the chunk being filled.
        self._mcap = Writer(self._file, chunk_size=1 << 62, compression=COMPRESSIONS[compression],
                            index_types=IndexType.ALL)  # fmt: skip
        self._mcap.start(profile=PROFILE, library="pnmpc rosbag2-compatible recorder (mcap-python)")
        self.topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": self._metadata_yaml(inner=True)})
        self.write_metadata()

    def add_topic(self, name: str, type_name: str, offered_qos: Sequence[dict[str, Any]] = ()) -> None:
        if name in self.topics:
            return
        type_name = "/".join(_split_type(type_name))
        if type_name not in self._schemas:
            self._schemas[type_name] = self._mcap.register_schema(
                name=type_name, encoding=SCHEMA_ENCODING, data=message_definition(type_name).encode())
        info = TopicInfo(name, type_name, list(offered_qos), type_hash(type_name))
        self._channels[name] = self._mcap.register_channel(
            topic=name, message_encoding=MESSAGE_ENCODING, schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_yaml(info.offered_qos), "topic_type_hash": info.type_hash})
        self.topics[name] = info
        self.write_metadata()

    def add_message(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int = 0) -> None:
        info = self.topics[topic]
        self._mcap.add_message(self._channels[topic], log_time=log_time_ns, data=data,
                               publish_time=publish_time_ns, sequence=sequence & 0xFFFFFFFF)  # fmt: skip
        info.count += 1
        self._pending += len(data) + 31  # the message record's header
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
        if self._pending >= self.chunk_size:
            self.flush()

    def flush(self) -> None:
        """Close the chunk being filled, hand it to the OS and bring metadata.yaml up to date."""
        self._mcap.flush()
        self._pending = 0
        self.write_metadata()

    def _metadata_yaml(self, inner: bool = False) -> str:
        doc = metadata_document(self.file_name, list(self.topics.values()), self._start_ns or 0, self._end_ns,
                                self.compression)  # fmt: skip
        if inner:  # the MCAP "rosbag2" metadata record holds the document without its wrapper
            doc = doc["rosbag2_bagfile_information"]
        return yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)

    def write_metadata(self) -> None:
        _write_atomically(self.path / METADATA_FILE, self._metadata_yaml())

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": self._metadata_yaml(inner=True)})
        self._mcap.finish()
        self._file.flush()
        self._file.close()
        self.write_metadata()

    @property
    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self.topics.items()}

    @property
    def bytes_written(self) -> int:
        return (self.path / self.file_name).stat().st_size


# ---- reading -------------------------------------------------------------------------------


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    sequence: int


@dataclass
class BagSummary:
    topics: dict[str, TopicInfo]
    start_ns: int
    end_ns: int
    complete: bool  # the file has its summary (the recorder finished); False after a crash
    file: Path
    size_bytes: int
    chunks: int
    compression: str

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())


def _require(cond: bool, where: str, what: str) -> None:
    if not cond:
        raise BagError(f"{where}: {what}")


class BagReader:
    """A rosbag2 MCAP bag, opened for reading: its metadata checked, its messages in log-time order.

    A bag whose recorder was killed (no summary section, maybe a cut-off last record) still
    reads: everything up to the last complete record is returned, and ``summary.complete`` is
    False.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"bag {self.path}: does not exist")
        if self.path.is_file():
            raise BagError(f"bag {self.path}: is a file; a rosbag2 bag is a folder with {METADATA_FILE} and a .mcap file")
        meta_path = self.path / METADATA_FILE
        _require(meta_path.is_file(), str(self.path), f"no {METADATA_FILE} (not a rosbag2 bag)")
        try:
            doc = yaml.safe_load(meta_path.read_text())
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise BagError(f"{meta_path}: not valid YAML: {exc}") from None
        info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        _require(isinstance(info, dict), str(meta_path), "no rosbag2_bagfile_information (not a rosbag2 bag)")
        version = info.get("version")
        _require(isinstance(version, int) and 1 <= version <= METADATA_VERSION, str(meta_path),
                 f"metadata version {version!r} is not one this reader knows (1..{METADATA_VERSION})")  # fmt: skip
        _require(info.get("storage_identifier") == "mcap", str(meta_path),
                 f"storage {info.get('storage_identifier')!r}: only mcap bags are read")  # fmt: skip
        files = info.get("relative_file_paths")
        _require(isinstance(files, list) and len(files) >= 1 and all(isinstance(f, str) for f in files),
                 str(meta_path), "relative_file_paths is not a list of file names")  # fmt: skip
        _require(len(files) == 1, str(meta_path), f"{len(files)} files: split bags are not supported")
        self.file = self.path / files[0]
        _require(self.file.is_file(), str(meta_path), f"lists {files[0]}, which is missing")
        self.summary = self._scan()

    # The file is read twice at most: once here (channels, counts, completeness), once per iteration.
    def _open_stream(self) -> Any:
        f = open(self.file, "rb")
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            f.close()
            raise BagError(f"{self.file}: not an MCAP file (bad magic)")
        f.seek(0)
        return f

    def _complete(self, f: Any) -> bool:
        size = os.fstat(f.fileno()).st_size
        if size < 2 * len(MCAP_MAGIC) + 1 + 8 + 20:
            return False
        f.seek(size - len(MCAP_MAGIC))
        ok = f.read() == MCAP_MAGIC
        f.seek(0)
        return ok

    def _records(self, f: Any) -> Iterator[Any]:
        """Records in file order, chunks opened (and counted in ``self._chunks_seen``); stops
        quietly where a crash cut the file off."""
        reader = StreamReader(f, skip_magic=False, emit_chunks=True, validate_crcs=True)
        self._chunks_seen = 0
        self._compression_seen = "none"
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    inner = breakup_chunk(rec, validate_crc=True)
                    self._chunks_seen += 1
                    self._compression_seen = rec.compression or "none"
                    yield from inner
                else:
                    yield rec
        except MCAP_ERRORS as exc:
            if self._complete_flag:  # a finished file must read to its end
                raise BagError(f"{self.file}: corrupt MCAP: {exc}") from None
            pass  # the cut-off tail: what came before it stands

    def _scan(self) -> BagSummary:
        with self._open_stream() as f:
            self._complete_flag = self._complete(f)
            size = os.fstat(f.fileno()).st_size
            if self._complete_flag:
                try:
                    summary = SeekingReader(f).get_summary()
                except MCAP_ERRORS as exc:
                    raise BagError(f"{self.file}: corrupt MCAP summary: {exc}") from None
                f.seek(0)
            else:
                summary = None
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            counts: dict[int, int] = {}
            self._check_header(f)
            start, end, chunks = None, 0, 0
            compression = "none"
            if summary is not None and summary.statistics is not None:
                schemas, channels = dict(summary.schemas), dict(summary.channels)
                counts = dict(summary.statistics.channel_message_counts)
                if summary.statistics.message_count:
                    start, end = summary.statistics.message_start_time, summary.statistics.message_end_time
                chunks = summary.statistics.chunk_count
                compression = next((c.compression for c in summary.chunk_indexes), "none") or "none"
            else:
                for rec in self._records(f):
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Message):
                        counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
                        start = rec.log_time if start is None else min(start, rec.log_time)
                        end = max(end, rec.log_time)
                    elif isinstance(rec, Footer):
                        break
                chunks, compression = self._chunks_seen, self._compression_seen
        topics: dict[str, TopicInfo] = {}
        self._channel_topic: dict[int, tuple[str, str]] = {}
        for cid, ch in channels.items():
            where = f"{self.file}: channel {ch.topic}"
            _require(ch.message_encoding == MESSAGE_ENCODING, where, f"message encoding {ch.message_encoding!r}, not cdr")
            schema = schemas.get(ch.schema_id)
            _require(schema is not None and schema.encoding == SCHEMA_ENCODING, where, "schema missing or not ros2msg")
            qos = parse_qos_yaml(ch.metadata.get("offered_qos_profiles", ""), where)
            topics[ch.topic] = TopicInfo(ch.topic, schema.name, qos, ch.metadata.get("topic_type_hash", ""),
                                         counts.get(cid, 0))  # fmt: skip
            self._channel_topic[cid] = (ch.topic, schema.name)
        return BagSummary(topics, start or 0, end, self._complete_flag, self.file, size, chunks, compression)

    def _check_header(self, f: Any) -> None:
        """The first record must be the header of the ros2 profile."""
        try:
            rec = next(iter(StreamReader(f, skip_magic=False).records), None)
        except MCAP_ERRORS as exc:
            raise BagError(f"{self.file}: corrupt MCAP header: {exc}") from None
        f.seek(0)
        profile = rec.profile if isinstance(rec, Header) else None
        if profile != PROFILE:
            raise BagError(f"{self.file}: MCAP profile {profile!r}, not {PROFILE!r} (not a rosbag2 bag)")

    def require_topics(self, topics: Sequence[str] | None) -> list[str]:
        """``topics`` (every topic of the bag when None), each checked to be in the bag."""
        if not topics:
            return sorted(self.summary.topics)
        unknown = [t for t in topics if t not in self.summary.topics]
        if unknown:
            raise BagError(f"bag {self.path}: no topic {', '.join(unknown)} "
                           f"(it has {', '.join(sorted(self.summary.topics))})")  # fmt: skip
        return list(topics)

    def messages(self, topics: Sequence[str] | None = None, start_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (ties in file order), optionally only some topics, from a time on."""
        wanted = set(self.require_topics(topics))
        with self._open_stream() as f:
            if self.summary.complete:
                try:
                    it = SeekingReader(f).iter_messages(topics=sorted(wanted), start_time=start_ns, log_time_order=True)
                    for _schema, ch, msg in it:
                        yield BagMessage(ch.topic, _schema.name, msg.data, msg.log_time, msg.publish_time, msg.sequence)
                except MCAP_ERRORS as exc:
                    raise BagError(f"{self.file}: corrupt MCAP: {exc}") from None
                return
            # After a crash there is no index: read linearly, then order by log time.
            msgs = []
            for rec in self._records(f):
                if isinstance(rec, Message) and rec.channel_id in self._channel_topic:
                    topic, type_name = self._channel_topic[rec.channel_id]
                    if topic in wanted and (start_ns is None or rec.log_time >= start_ns):
                        msgs.append(BagMessage(topic, type_name, rec.data, rec.log_time, rec.publish_time, rec.sequence))
            msgs.sort(key=lambda mm: mm.log_time_ns)
            yield from msgs
