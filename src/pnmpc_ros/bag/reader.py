"""Reading a rosbag2 MCAP bag: its metadata checked, its messages in log-time order.

The file is walked and checked by :mod:`.scan` (every chunk's CRC, the data section's and the
summary's, the message indexes), not read on trust: a damaged chunk is skipped and named in
``summary.damage`` with the messages it took with it, and the rest reads. A bag whose recorder
was killed (no summary, maybe a cut-off last chunk) reads up to its last whole record, and says
so. What is not a rosbag2 MCAP bag at all, or whose metadata.yaml is unreadable, too large or
uses YAML anchors, gets a :class:`BagError` that names the file and what is wrong with it.
"""

from __future__ import annotations

import heapq
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Message

from .errors import BagError
from .metadata import (
    MESSAGE_ENCODING,
    METADATA_FILE,
    METADATA_VERSION,
    PROFILE,
    SCHEMA_ENCODING,
    TopicInfo,
    parse_qos_yaml,
    read_metadata_yaml,
)
from .scan import Bad, ChunkRef, Damage, Scan, read_chunk, scan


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
    topics: dict[str, TopicInfo]  # counts: the messages that can be read
    start_ns: int
    end_ns: int
    complete: bool  # the file has its summary (the recorder finished); False after a crash
    file: Path
    size_bytes: int
    chunks: int  # sound chunks
    compression: str
    chunks_damaged: int = 0
    damage: list[str] = field(default_factory=list)  # one line per damaged part, naming it
    #: Messages per topic that the summary (or, without one, metadata.yaml) counts and the file
    #: no longer holds: in damaged chunks, or (a bag without summary) in its cut-off tail.
    lost: dict[str, int] = field(default_factory=dict)
    expected_from: str = ""  # "the summary", "metadata.yaml" or "" (nothing to compare with)
    tail_bytes: int = 0  # bytes of a cut-off tail, after the last whole record
    unverified_chunks: int = 0  # chunks without a CRC (another writer's)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def damaged(self) -> bool:
        return bool(self.damage)

    def warnings(self) -> list[str]:
        """What a command says on stderr about this bag's damage: each damaged part, then the total."""
        out = [f"{self.file}: {d}" for d in self.damage]
        if self.damage and self.expected_from:
            n = sum(self.lost.values())
            out.append(
                f"{self.file}: {n} of {n + self.message_count} messages lost in all "
                f"({self.expected_from} counts {n + self.message_count}; {self.message_count} read)"
            )
        return out


def warn_damage(command: str, summary: BagSummary) -> None:
    """Each damaged part of the bag on stderr, a line each: what every command says before it
    goes on with the rest (the damage policy, README's Bags section)."""
    for line in summary.warnings():
        print(f"pnmpc {command}: warning: {line}", file=sys.stderr)


def _require(cond: bool, where: str, what: str) -> None:
    if not cond:
        raise BagError(f"{where}: {what}")


class BagReader:
    """A rosbag2 MCAP bag, opened for reading: its metadata checked, its file walked and checked,
    its messages in log-time order.

    A bag whose recorder was killed (no summary section, maybe a cut-off last record) still
    reads: everything up to the last complete record is returned, and ``summary.complete`` is
    False. A damaged chunk is skipped: ``summary.damage`` names it.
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
        doc = read_metadata_yaml(meta_path)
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
        self.scan = scan_bag_file(self.file)
        self.summary = self._summarize(metadata_counts(info))

    def _summarize(self, from_metadata: dict[str, int] | None) -> BagSummary:
        s = self.scan
        topics: dict[str, TopicInfo] = {}
        self._channel_topic: dict[int, tuple[str, str]] = {}
        for cid, ch in sorted(s.channels.items()):
            where = f"{self.file}: channel {ch.topic}"
            _require(
                ch.message_encoding == MESSAGE_ENCODING, where, f"message encoding {ch.message_encoding!r}, not cdr"
            )
            schema = s.schemas.get(ch.schema_id)
            if schema is None or schema.encoding != SCHEMA_ENCODING:
                raise BagError(f"{where}: schema missing or not ros2msg")
            qos = parse_qos_yaml(ch.metadata.get("offered_qos_profiles", ""), where)
            topics[ch.topic] = TopicInfo(
                ch.topic, schema.name, qos, ch.metadata.get("topic_type_hash", ""), s.counts.get(cid, 0)
            )
            self._channel_topic[cid] = (ch.topic, schema.name)
        topic_of = {cid: ch.topic for cid, ch in s.channels.items()}
        expected: dict[str, int] | None = None
        expected_from = ""
        if s.summary_counts is not None:
            expected, expected_from = {}, "the summary"
            for cid, n in s.summary_counts.items():
                name = topic_of.get(cid, f"channel {cid}")
                expected[name] = expected.get(name, 0) + n
        elif from_metadata is not None:
            expected, expected_from = from_metadata, METADATA_FILE
        lost = {}
        for name, n in (expected or {}).items():
            have = topics[name].count if name in topics else 0
            if n > have:
                lost[name] = n - have
        return BagSummary(
            topics,
            s.start_ns or 0,
            s.end_ns,
            s.complete,
            self.file,
            s.size,
            len(s.chunks),
            s.compression,
            chunks_damaged=s.chunks_damaged,
            damage=[d.describe(topic_of) for d in s.damage],
            lost=lost,
            expected_from=expected_from,
            tail_bytes=s.tail_bytes,
            unverified_chunks=s.unverified_chunks,
        )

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

    def messages(
        self,
        topics: Sequence[str] | None = None,
        start_ns: int | None = None,
        on_damage: Callable[[str], None] | None = None,
    ) -> Iterator[BagMessage]:
        """Messages in log-time order (ties in file order), optionally only some topics, from a
        time on: merged chunk by chunk, each chunk read (and its CRC checked) again as its turn
        comes. A chunk that no longer checks out (the file changed since it was opened) is
        skipped, added to ``summary.damage`` and passed to ``on_damage``."""
        wanted_topics = set(self.require_topics(topics))
        wanted = {cid for cid, (topic, _type) in self._channel_topic.items() if topic in wanted_topics}
        first = -1 if start_ns is None else start_ns
        # Each item: (log time, kind, file offset, index in chunk, payload); a chunk (kind 0) is
        # opened when its first time comes up, before messages of that time (kind 1).
        heap: list[tuple[int, int, int, int, Any]] = [
            (ref.start_ns, 0, ref.offset, 0, ref)
            for ref in self.scan.chunks
            if ref.end_ns >= first and wanted.intersection(ref.counts)
        ]
        heap += [
            (msg.log_time, 1, offset, 0, msg)
            for offset, msg in self.scan.loose
            if msg.channel_id in wanted and msg.log_time >= first
        ]
        heapq.heapify(heap)
        while heap:
            _t, kind, offset, _i, item = heapq.heappop(heap)
            if kind == 0:
                for i, msg in enumerate(self._chunk_messages(item, on_damage)):
                    if msg.channel_id in wanted and msg.log_time >= first:
                        heapq.heappush(heap, (msg.log_time, 1, offset, i, msg))
                continue
            msg = item
            topic, type_name = self._channel_topic[msg.channel_id]
            yield BagMessage(topic, type_name, msg.data, msg.log_time, msg.publish_time, msg.sequence)

    def _chunk_messages(self, ref: ChunkRef, on_damage: Callable[[str], None] | None) -> list[Message]:
        try:
            return read_chunk(self.file, ref).messages
        except (Bad, OSError) as exc:
            lost = dict(ref.counts)
            topic_of = {cid: topic for cid, (topic, _type) in self._channel_topic.items()}
            line = Damage(ref.offset, f"chunk {ref.index} at offset {ref.offset}", f"{exc}; skipped", lost)
            text = line.describe(topic_of)
            self.summary.damage.append(text)
            if on_damage is not None:
                on_damage(f"{self.file}: {text}")
            return []


def scan_bag_file(file: Path) -> Scan:
    """The walked file, refused unless it is an MCAP file of the ros2 profile."""
    s = scan(file)
    if s.header.profile != PROFILE:
        raise BagError(f"{file}: MCAP profile {s.header.profile!r}, not {PROFILE!r} (not a rosbag2 bag)")
    return s


def metadata_counts(info: dict[str, Any]) -> dict[str, int] | None:
    """Messages per topic as metadata.yaml counts them (None when it does not say)."""
    entries = info.get("topics_with_message_count")
    if not isinstance(entries, list):
        return None
    out: dict[str, int] = {}
    for e in entries:
        meta = e.get("topic_metadata") if isinstance(e, dict) else None
        name = meta.get("name") if isinstance(meta, dict) else None
        count = e.get("message_count") if isinstance(e, dict) else None
        if not isinstance(name, str) or not isinstance(count, int):
            return None
        out[name] = count
    return out
