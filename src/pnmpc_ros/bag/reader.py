"""Reading a rosbag2 MCAP bag: its metadata checked, its messages in log-time order.

The reader accepts a bag whose recorder was killed (no summary section) and says so; anything
else that is not a rosbag2 MCAP bag gets a :class:`BagError` that names the file and what is
wrong with it.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, McapRecord, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from .errors import BagError
from .metadata import (
    MESSAGE_ENCODING,
    METADATA_FILE,
    METADATA_VERSION,
    PROFILE,
    SCHEMA_ENCODING,
    TopicInfo,
    parse_qos_yaml,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: What the mcap library raises on a damaged or cut-off file.
MCAP_ERRORS = (McapError, EOFError, struct.error, ValueError, RuntimeError, KeyError)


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
            raise BagError(
                f"bag {self.path}: is a file; a rosbag2 bag is a folder with {METADATA_FILE} and a .mcap file"
            )
        meta_path = self.path / METADATA_FILE
        _require(meta_path.is_file(), str(self.path), f"no {METADATA_FILE} (not a rosbag2 bag)")
        try:
            doc = yaml.safe_load(meta_path.read_text())
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise BagError(f"{meta_path}: not valid YAML: {exc}") from None
        info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            raise BagError(f"{meta_path}: no rosbag2_bagfile_information (not a rosbag2 bag)")
        version = info.get("version")
        _require(
            isinstance(version, int) and 1 <= version <= METADATA_VERSION,
            str(meta_path),
            f"metadata version {version!r} is not one this reader knows (1..{METADATA_VERSION})",
        )
        _require(
            info.get("storage_identifier") == "mcap",
            str(meta_path),
            f"storage {info.get('storage_identifier')!r}: only mcap bags are read",
        )
        files = info.get("relative_file_paths")
        if not (isinstance(files, list) and len(files) >= 1 and all(isinstance(f, str) for f in files)):
            raise BagError(f"{meta_path}: relative_file_paths is not a list of file names")
        _require(len(files) == 1, str(meta_path), f"{len(files)} files: split bags are not supported")
        self.file = self.path / files[0]
        _require(self.file.is_file(), str(meta_path), f"lists {files[0]}, which is missing")
        self.summary = self._scan()

    # The file is read twice at most: once here (channels, counts, completeness), once per iteration.
    @contextmanager
    def _open_stream(self) -> Iterator[BinaryIO]:
        with open(self.file, "rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagError(f"{self.file}: not an MCAP file (bad magic)")
            f.seek(0)
            yield f

    def _complete(self, f: BinaryIO) -> bool:
        size = os.fstat(f.fileno()).st_size
        if size < 2 * len(MCAP_MAGIC) + 1 + 8 + 20:
            return False
        f.seek(size - len(MCAP_MAGIC))
        ok = f.read() == MCAP_MAGIC
        f.seek(0)
        return ok

    def _records(self, f: BinaryIO) -> Iterator[McapRecord]:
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
            # the cut-off tail: what came before it stands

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
            _require(
                ch.message_encoding == MESSAGE_ENCODING, where, f"message encoding {ch.message_encoding!r}, not cdr"
            )
            schema = schemas.get(ch.schema_id)
            if schema is None or schema.encoding != SCHEMA_ENCODING:
                raise BagError(f"{where}: schema missing or not ros2msg")
            qos = parse_qos_yaml(ch.metadata.get("offered_qos_profiles", ""), where)
            topics[ch.topic] = TopicInfo(
                ch.topic, schema.name, qos, ch.metadata.get("topic_type_hash", ""), counts.get(cid, 0)
            )
            self._channel_topic[cid] = (ch.topic, schema.name)
        return BagSummary(topics, start or 0, end, self._complete_flag, self.file, size, chunks, compression)

    def _check_header(self, f: BinaryIO) -> None:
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
            raise BagError(
                f"bag {self.path}: no topic {', '.join(unknown)} (it has {', '.join(sorted(self.summary.topics))})"
            )
        return list(topics)

    def messages(self, topics: Sequence[str] | None = None, start_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (ties in file order), optionally only some topics, from a time on."""
        wanted = set(self.require_topics(topics))
        with self._open_stream() as f:
            if self.summary.complete:
                try:
                    it = SeekingReader(f).iter_messages(topics=sorted(wanted), start_time=start_ns, log_time_order=True)
                    for _schema, ch, msg in it:
                        topic, type_name = self._channel_topic[ch.id]  # every channel has its schema: see _scan
                        yield BagMessage(topic, type_name, msg.data, msg.log_time, msg.publish_time, msg.sequence)
                except MCAP_ERRORS as exc:
                    raise BagError(f"{self.file}: corrupt MCAP: {exc}") from None
                return
            # After a crash there is no index: read linearly, then order by log time.
            msgs = []
            for rec in self._records(f):
                if isinstance(rec, Message) and rec.channel_id in self._channel_topic:
                    topic, type_name = self._channel_topic[rec.channel_id]
                    if topic in wanted and (start_ns is None or rec.log_time >= start_ns):
                        msgs.append(
                            BagMessage(topic, type_name, rec.data, rec.log_time, rec.publish_time, rec.sequence)
                        )
            msgs.sort(key=lambda mm: mm.log_time_ns)
            yield from msgs
