"""``pnmpc bag reindex BAG_DIR``: give a bag whose recorder died its summary back, as
``ros2 bag reindex`` does.

A recorder killed outright (SIGKILL, a power cut, a full disk) leaves a file without summary and
footer, maybe with a cut-off last chunk: the ``mcap`` stream reader and ``pnmpc`` read it, but
rosbags and rosbag2 refuse it. Reindexing writes every message that reached the disk (each
sound chunk, checked, into a chunk of its own) to a new file beside it, with every index and CRC
and the summary, then puts it in the old one's place in one rename; ``metadata.yaml`` is written
anew from what the file holds. If anything fails, the original file is left as it was.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mcap.records import Message

from .errors import BagError
from .metadata import (
    METADATA_FILE,
    TopicInfo,
    dump_yaml,
    metadata_document,
    parse_qos_yaml,
    read_metadata_yaml,
)
from .reader import scan_bag_file
from .scan import Bad, ChunkRef, Scan, read_chunk
from .writer import COMPRESSIONS, LIBRARY, open_mcap


@dataclass
class ReindexReport:
    file: Path
    counts: dict[str, int]  # messages per topic in the new file
    chunks: int  # in the new file
    chunks_damaged: int  # in the old one, skipped
    tail_bytes: int  # dropped from a cut-off tail
    old_size: int
    new_size: int
    was_complete: bool
    damage: list[str] = field(default_factory=list)  # one line per damaged part of the old file


def bag_file(bag: Path) -> Path:
    """The bag's MCAP file: the one metadata.yaml names, else (metadata.yaml missing or
    unreadable, as after a crash at the wrong moment) the only ``.mcap`` file in the folder."""
    if not bag.is_dir():
        raise BagError(f"bag {bag}: {'does not exist' if not bag.exists() else 'is not a folder'}")
    with contextlib.suppress(BagError, AttributeError, TypeError, IndexError):
        info = read_metadata_yaml(bag / METADATA_FILE)["rosbag2_bagfile_information"]
        named = bag / info["relative_file_paths"][0]
        if isinstance(info["relative_file_paths"][0], str) and named.is_file():
            return named
    found = sorted(bag.glob("*.mcap"))
    if len(found) != 1:
        raise BagError(
            f"bag {bag}: {len(found)} .mcap files and no readable {METADATA_FILE} naming one: "
            "which one to reindex is not clear"
        )
    return found[0]


def reindex(bag: Path, *, force: bool = False, on_damage: Callable[[str], None] | None = None) -> ReindexReport:
    """Rewrite ``bag``'s MCAP file with its summary, and its metadata.yaml; :class:`BagError` if
    it is complete already (unless ``force``) or the rewrite fails (the original then stays)."""
    file = bag_file(bag)
    s = scan_bag_file(file)
    topic_of = {cid: ch.topic for cid, ch in s.channels.items()}
    damage = [d.describe(topic_of) for d in s.damage]
    if s.complete and not force:
        raise BagError(
            f"bag {bag}: {file.name} is complete (it has its summary and footer): nothing to reindex "
            "(--force rewrites it anyway" + (f", without its {s.chunks_damaged} damaged chunks)" if damage else ")")
        )
    compression = s.compression if s.compression in COMPRESSIONS else "zstd"
    old_size = s.size
    fd, tmp_name = tempfile.mkstemp(dir=bag, prefix=f".{file.name}.", suffix=".reindex")
    tmp = Path(tmp_name)
    meta_tmp = bag / f".{METADATA_FILE}.reindex"
    try:
        with os.fdopen(fd, "wb") as out:
            os.fchmod(out.fileno(), file.stat().st_mode & 0o7777)  # the old file's mode, not mkstemp's 0600
            topics, start, end = _write(out, file, s, compression, damage, on_damage)
            meta = metadata_document(file.name, list(topics.values()), start or 0, end, compression)
            out.flush()
            os.fsync(out.fileno())
        with open(meta_tmp, "w") as f:
            f.write(dump_yaml(meta))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, file)
        os.replace(meta_tmp, bag / METADATA_FILE)
        _sync_dir(bag)
    except BaseException as exc:
        for leftover in (tmp, meta_tmp):
            with contextlib.suppress(OSError):
                leftover.unlink()
        if isinstance(exc, OSError):
            why = f"{exc.strerror} (errno {exc.errno})" if exc.strerror else str(exc)
            raise BagError(f"bag {bag}: reindexing failed: {why}; {file.name} is left as it was") from None
        raise
    return ReindexReport(
        file,
        {name: t.count for name, t in topics.items()},
        len(s.chunks) + (1 if s.loose else 0),
        s.chunks_damaged,
        s.tail_bytes,
        old_size,
        file.stat().st_size,
        s.complete,
        damage,
    )


def _write(
    out: BinaryIO,
    file: Path,
    s: Scan,
    compression: str,
    damage: list[str],
    on_damage: Callable[[str], None] | None,
) -> tuple[dict[str, TopicInfo], int | None, int]:
    """Every readable message of ``s`` into ``out`` (chunk by chunk, as they were); the topics
    with their counts, and the first and last log time written."""
    library = s.header.library if s.header.library.startswith(LIBRARY) else LIBRARY
    mcap = open_mcap(out, compression, library)
    schema_ids: dict[int, int] = {}
    channels: dict[int, tuple[int, TopicInfo]] = {}  # old channel id -> (new id, its topic)
    topics: dict[str, TopicInfo] = {}
    for cid, ch in sorted(s.channels.items()):
        schema = s.schemas.get(ch.schema_id)
        if schema is not None and schema.id not in schema_ids:
            schema_ids[schema.id] = mcap.register_schema(schema.name, schema.encoding, schema.data)
        new_id = mcap.register_channel(ch.topic, ch.message_encoding, schema_ids.get(ch.schema_id, 0), ch.metadata)
        info = TopicInfo(
            ch.topic,
            schema.name if schema is not None else "",
            parse_qos_yaml(ch.metadata.get("offered_qos_profiles", ""), f"{file}: channel {ch.topic}"),
            ch.metadata.get("topic_type_hash", ""),
        )
        topics.setdefault(ch.topic, info)
        channels[cid] = (new_id, topics[ch.topic])
    # In file order, each chunk read (and checked) again only when its turn comes.
    units: list[tuple[int, ChunkRef | Message]] = [*s.loose, *((ref.offset, ref) for ref in s.chunks)]
    units.sort(key=lambda u: u[0])
    start: int | None = None
    end = 0
    for _offset, unit in units:
        messages = [unit] if isinstance(unit, Message) else _chunk_messages(file, unit, damage, on_damage)
        for m in messages:
            if m.channel_id not in channels:
                continue  # its channel record is lost (the scan counted these as damage)
            new_id, info = channels[m.channel_id]
            mcap.add_message(new_id, m.log_time, m.data, m.publish_time, m.sequence)
            info.count += 1
            start = m.log_time if start is None else min(start, m.log_time)
            end = max(end, m.log_time)
        mcap.flush()  # one chunk per chunk of the old file
    # The "rosbag2" metadata record, as the recorder writes it when it closes a bag.
    mcap.add_metadata("rosbag2", {"serialized_metadata": _inner(file.name, topics, start, end, compression)})
    mcap.finish()
    return topics, start, end


def _chunk_messages(
    file: Path, ref: ChunkRef, damage: list[str], on_damage: Callable[[str], None] | None
) -> list[Message]:
    try:
        return read_chunk(file, ref).messages
    except Bad as exc:  # it changed since the scan
        line = f"chunk {ref.index} at offset {ref.offset}: {exc}; skipped"
        damage.append(line)
        if on_damage is not None:
            on_damage(f"{file}: {line}")
        return []


def _inner(name: str, topics: dict[str, TopicInfo], start: int | None, end: int, compression: str) -> str:
    doc = metadata_document(name, list(topics.values()), start or 0, end, compression)
    return dump_yaml(doc["rosbag2_bagfile_information"])


def _sync_dir(path: Path) -> None:
    """The renames on disk too (a crash right after reindexing keeps them)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
