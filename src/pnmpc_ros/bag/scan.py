"""A bag's MCAP file walked record by record, everything that can be checked checked.

The ``mcap`` library trusts what it reads: its seeking reader checks no chunk CRC unless asked,
never the summary's, skips unknown records quietly, and stops at the first damaged byte. This
module reads the file the way a recovery tool must:

* every chunk is decompressed and its CRC checked, its records parsed strictly, its time range
  compared with its messages, and the message indexes after it compared with its content;
* the data section's CRC (``DataEnd``) and the summary's (``Footer``) are checked;
* a damaged chunk is skipped, named (index and file offset) with the messages it held (from its
  message indexes, when they survived), and the walk goes on at the next chunk that checks out
  (found with the summary's chunk index, or by searching the bytes);
* a file cut short (a recorder killed, a disk full) is read up to its last whole record, and the
  bytes of the cut-off tail are counted.

Only a file whose start is unreadable (magic, header record) raises :class:`BagError`; everything
else is reported in :class:`Scan`.
"""

from __future__ import annotations

import mmap
import re
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import get_chunk_data_stream

from .errors import BagError

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEAD = 9  # opcode (1 byte) and length (8)
FOOTER_LEN = RECORD_HEAD + 20
DATA_END_LEN = RECORD_HEAD + 4
#: An uncompressed chunk above this is taken for a damaged size field (mcap's own record limit).
MAX_CHUNK_BYTES = 4 << 30
COMPRESSIONS = ("", "zstd", "lz4")
#: Records of the data section (the summary's are damage there).
DATA_OPS = frozenset(
    (
        Opcode.SCHEMA,
        Opcode.CHANNEL,
        Opcode.MESSAGE,
        Opcode.CHUNK,
        Opcode.MESSAGE_INDEX,
        Opcode.ATTACHMENT,
        Opcode.METADATA,
        Opcode.DATA_END,
    )
)
#: Where a chunk record may start: its opcode, length, three times and a CRC, then a known compression.
_CHUNK_START = re.compile(rb"\x06.{36}(?:\x04\x00\x00\x00zstd|\x03\x00\x00\x00lz4|\x00\x00\x00\x00)", re.DOTALL)
_DATA_END_START = b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00"


class Bad(Exception):
    """A record that does not parse or does not check out: what is wrong with it."""


class _Cursor:
    """Strict little-endian field reader over one record's body."""

    def __init__(self, data: bytes, what: str) -> None:
        self.data, self.pos, self.what = data, 0, what

    def take(self, n: int) -> bytes:
        end = self.pos + n
        if n < 0 or end > len(self.data):
            raise Bad(f"{self.what}: a field runs past the end of the record")
        out = self.data[self.pos : end]
        self.pos = end
        return out

    def u16(self) -> int:
        value: int = struct.unpack("<H", self.take(2))[0]
        return value

    def u32(self) -> int:
        value: int = struct.unpack("<I", self.take(4))[0]
        return value

    def u64(self) -> int:
        value: int = struct.unpack("<Q", self.take(8))[0]
        return value

    def string(self) -> str:
        raw = self.take(self.u32())
        try:
            return raw.decode()
        except UnicodeDecodeError:
            raise Bad(f"{self.what}: a string is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        out: dict[str, str] = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        if self.pos != end:
            raise Bad(f"{self.what}: a map's length disagrees with its entries")
        return out

    def done(self) -> None:
        if self.pos != len(self.data):
            raise Bad(f"{self.what}: {len(self.data) - self.pos} bytes left over after its fields")


def parse_header(body: bytes) -> Header:
    c = _Cursor(body, "header record")
    header = Header(profile=c.string(), library=c.string())
    c.done()
    return header


def parse_schema(body: bytes) -> Schema:
    c = _Cursor(body, "schema record")
    sid = c.u16()
    name, encoding = c.string(), c.string()
    schema = Schema(id=sid, name=name, encoding=encoding, data=c.take(c.u32()))
    c.done()
    return schema


def parse_channel(body: bytes) -> Channel:
    c = _Cursor(body, "channel record")
    cid, sid = c.u16(), c.u16()
    topic, encoding = c.string(), c.string()
    channel = Channel(id=cid, schema_id=sid, topic=topic, message_encoding=encoding, metadata=c.string_map())
    c.done()
    return channel


def parse_message(body: bytes) -> Message:
    c = _Cursor(body, "message record")
    cid, seq, log_time, pub_time = c.u16(), c.u32(), c.u64(), c.u64()
    return Message(channel_id=cid, sequence=seq, log_time=log_time, publish_time=pub_time, data=c.take(len(body) - 22))


def parse_message_index(body: bytes) -> tuple[int, list[tuple[int, int]]]:
    c = _Cursor(body, "message index record")
    cid = c.u16()
    n = c.u32()
    if n % 16:
        raise Bad("message index record: its entries are not 16 bytes each")
    entries = [(c.u64(), c.u64()) for _ in range(n // 16)]
    c.done()
    return cid, entries


@dataclass
class ParsedChunk:
    """A chunk that checked out: its records, and per channel its message index entries."""

    start_ns: int
    end_ns: int
    compression: str
    crc_checked: bool
    schemas: list[Schema]
    channels: list[Channel]
    messages: list[Message]
    index: dict[int, list[tuple[int, int]]]  # channel -> (log time, offset in the chunk)


def parse_chunk(body: bytes) -> ParsedChunk:
    """A chunk record's body, decompressed and checked; :class:`Bad` says what is wrong."""
    c = _Cursor(body, "chunk")
    start, end, size, crc = c.u64(), c.u64(), c.u64(), c.u32()
    raw_compression = c.take(c.u32())
    compression = raw_compression.decode("ascii", "replace")
    if compression not in COMPRESSIONS:
        raise Bad(f"unknown compression {compression!r}")
    n = c.u64()
    if n != len(body) - c.pos:
        raise Bad(f"its record length ({len(body)} bytes) disagrees with its data length ({n} bytes)")
    data = c.take(n)
    if size > MAX_CHUNK_BYTES:
        raise Bad(f"uncompressed size {size} bytes is implausible")
    out = _decompress(data, compression, size)
    if len(out) != size:
        raise Bad(f"decompressed to {len(out)} bytes, not the {size} it records")
    if crc and zlib.crc32(out) != crc:
        raise Bad(f"CRC mismatch (recorded {crc:#010x}, computed {zlib.crc32(out):#010x})")
    chunk = ParsedChunk(start, end, compression, bool(crc), [], [], [], {})
    pos = 0
    while pos < len(out):
        if len(out) - pos < RECORD_HEAD:
            raise Bad("its last record is cut off")
        op, length = struct.unpack_from("<BQ", out, pos)
        rec_end = pos + RECORD_HEAD + length
        if rec_end > len(out):
            raise Bad(f"a record at offset {pos} inside it runs past its end")
        inner = out[pos + RECORD_HEAD : rec_end]
        if op == Opcode.MESSAGE:
            msg = parse_message(inner)
            chunk.messages.append(msg)
            chunk.index.setdefault(msg.channel_id, []).append((msg.log_time, pos))
        elif op == Opcode.SCHEMA:
            chunk.schemas.append(parse_schema(inner))
        elif op == Opcode.CHANNEL:
            chunk.channels.append(parse_channel(inner))
        else:
            raise Bad(f"a record with opcode {op:#04x} inside it (only schemas, channels and messages belong there)")
        pos = rec_end
    if chunk.messages:
        times = [m.log_time for m in chunk.messages]
        if (min(times), max(times)) != (start, end):
            raise Bad(f"its time range {start}..{end} disagrees with its messages' {min(times)}..{max(times)}")
    return chunk


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    try:
        if compression == "zstd":
            framed = zstandard.frame_content_size(data)
            if framed not in (-1, size):
                raise Bad(f"its zstd frame holds {framed} bytes, not the {size} it records")
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        if compression == "lz4":  # through mcap, which brings lz4 in (and has its types)
            chunk = Chunk(
                "lz4", data, message_end_time=0, message_start_time=0, uncompressed_crc=0, uncompressed_size=size
            )
            stream, length = get_chunk_data_stream(chunk)
            return stream.read(length)
    except (zstandard.ZstdError, McapError, RuntimeError, ValueError) as exc:
        raise Bad(f"{compression} data does not decompress ({exc})") from None
    return data


# ---- the walk -------------------------------------------------------------------------------


@dataclass
class ChunkRef:
    """A chunk that checked out, where it is and what it holds."""

    index: int  # among the chunk records of the file, in file order, from 0
    offset: int  # of its opcode byte
    end: int  # one past its record
    start_ns: int
    end_ns: int
    compression: str
    counts: dict[int, int]  # messages per channel id


@dataclass
class Damage:
    """Something in the file that did not check out. ``lost``: messages per channel id that it
    took with it (empty: none; None: how many is not known)."""

    offset: int
    where: str  # "chunk 3 at offset 12345", "data section", ...
    what: str
    lost: dict[int, int] | None = field(default_factory=dict)

    def describe(self, topic_of: dict[int, str]) -> str:
        if self.lost is None:
            tail = "the messages it held are lost (how many is not known)"
        elif not self.lost:
            tail = "no message lost"
        else:
            per = ", ".join(f"{topic_of.get(c, f'channel {c}')} {n}" for c, n in sorted(self.lost.items()))
            tail = f"{sum(self.lost.values())} messages lost ({per})"
        return f"{self.where}: {self.what}; {tail}"


@dataclass
class Scan:
    file: Path
    size: int
    header: Header
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)  # those that checked out, in file order
    chunks_damaged: int = 0
    unverified_chunks: int = 0  # chunks without a CRC (not written by this suite)
    loose: list[tuple[int, Message]] = field(default_factory=list)  # messages outside chunks: (offset, message)
    damage: list[Damage] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)  # readable messages per channel id
    start_ns: int | None = None
    end_ns: int = 0
    data_end: bool = False  # the writer closed its data section (DataEnd)
    summary_ok: bool = False  # the summary and footer are there and their CRC checks out
    tail_bytes: int = 0  # bytes after the last whole record: a cut-off tail (never damage)
    summary_counts: dict[int, int] | None = None  # messages per channel as a sound summary counts them

    @property
    def complete(self) -> bool:
        """The writer finished: data section closed, summary and footer there."""
        return self.data_end and self.summary_ok

    @property
    def compression(self) -> str:
        return next((c.compression for c in self.chunks), "") or "none"


def scan(path: Path) -> Scan:
    """Walk ``path``; :class:`BagError` only when its start (magic, header record) is unreadable."""
    try:
        with open(path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise BagError(f"{path}: not an MCAP file (bad magic)")
            with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                return _Walk(path, buf).run()
    except OSError as exc:
        raise BagError(f"{path}: cannot read it: {exc.strerror or exc}") from None


def read_chunk(path: Path, ref: ChunkRef) -> ParsedChunk:
    """A chunk the scan found sound, read and checked again (:class:`Bad` if it changed since)."""
    with open(path, "rb") as f:
        f.seek(ref.offset)
        record = f.read(ref.end - ref.offset)
    if len(record) != ref.end - ref.offset or record[0] != Opcode.CHUNK:
        raise Bad("the file changed since it was opened")
    return parse_chunk(record[RECORD_HEAD:])


class _Walk:
    def __init__(self, path: Path, buf: mmap.mmap) -> None:
        self.buf = buf
        self.size = len(buf)
        self.scan = Scan(path, self.size, Header("", ""))
        self.summary_chunks: list[tuple[int, dict[int, int]]] = []  # (offset, message index offsets)
        self.data_end_pos: int | None = None
        self.chunk_count = 0
        # What the message index records that follow belong to: a sound chunk, or a damaged one.
        self.current: tuple[ChunkRef, ParsedChunk] | Damage | None = None
        self.tail_damaged = False  # the file ends as a finished one would, but its end is damaged

    # ---- helpers

    def _u64(self, pos: int) -> int:
        value: int = struct.unpack_from("<Q", self.buf, pos)[0]
        return value

    def _record(self, pos: int) -> tuple[int, int] | None:
        """(opcode, end) of the record at ``pos``, or None if not even its head fits."""
        if self.size - pos < RECORD_HEAD:
            return None
        return self.buf[pos], pos + RECORD_HEAD + self._u64(pos + 1)

    def _crc(self, start: int, end: int) -> int:
        crc = 0
        with memoryview(self.buf) as view:
            for a in range(start, end, 1 << 24):
                with view[a : min(end, a + (1 << 24))] as piece:
                    crc = zlib.crc32(piece, crc)
        return crc

    def _tail_damage(self, offset: int, where: str, what: str) -> None:
        self.tail_damaged = True
        self._damage(offset, where, what, {})

    def _damage(self, offset: int, where: str, what: str, lost: dict[int, int] | None) -> Damage:
        d = Damage(offset, where, what, lost)
        self.scan.damage.append(d)
        return d

    # ---- the walk

    def run(self) -> Scan:
        s = self.scan
        rec = self._record(len(MAGIC))
        if rec is None or rec[0] != Opcode.HEADER or rec[1] > self.size:
            raise BagError(f"{s.file}: corrupt MCAP: no header record after the magic")
        try:
            s.header = parse_header(self.buf[len(MAGIC) + RECORD_HEAD : rec[1]])
        except Bad as exc:
            raise BagError(f"{s.file}: corrupt MCAP header: {exc}") from None
        self._read_tail()
        self._walk_data(rec[1])
        self._account()
        return s

    def _read_tail(self) -> None:
        """The footer and the summary, if the file ends with them and their CRC checks out."""
        s, buf = self.scan, self.buf
        fpos = self.size - len(MAGIC) - FOOTER_LEN
        if fpos < 2 * len(MAGIC):
            return
        ends_with_magic = buf[self.size - len(MAGIC) :] == MAGIC
        if buf[fpos : fpos + RECORD_HEAD] != b"\x02" + struct.pack("<Q", 20):
            if ends_with_magic:
                self._tail_damage(fpos, f"footer at offset {fpos}", "not a footer record; read without the summary")
            return  # else: no end at all (a recorder killed, a disk full): a cut-off file
        if not ends_with_magic:
            self._tail_damage(
                self.size - len(MAGIC), f"end of the file at offset {self.size - len(MAGIC)}", "bad magic"
            )
        summary_start, _offsets_start, summary_crc = struct.unpack_from("<QQI", buf, fpos + RECORD_HEAD)
        crc_start = summary_start or fpos
        where = f"summary at offset {crc_start}"
        if not len(MAGIC) < crc_start <= fpos:
            self._tail_damage(fpos, f"footer at offset {fpos}", "its summary offset is out of the file")
            return
        if summary_crc and self._crc(crc_start, fpos + RECORD_HEAD + 16) != summary_crc:
            self._tail_damage(crc_start, where, "CRC mismatch; read without the summary, from the chunks")
            return
        try:
            self._parse_summary(summary_start, fpos)
        except Bad as exc:
            self._tail_damage(crc_start, where, f"{exc}; read without the summary")
            s.schemas.clear()
            s.channels.clear()
            self.summary_chunks.clear()
            s.summary_counts = None
            return
        self.data_end_pos = crc_start - DATA_END_LEN  # checked at the end of the walk
        s.summary_ok = True

    def _parse_summary(self, start: int, end: int) -> None:
        s, pos = self.scan, start
        while start and pos < end:
            rec = self._record(pos)
            if rec is None or rec[1] > end:
                raise Bad(f"a record at offset {pos} runs past the footer")
            op, rec_end = rec
            body = self.buf[pos + RECORD_HEAD : rec_end]
            if op == Opcode.SCHEMA:
                schema = parse_schema(body)
                s.schemas[schema.id] = schema
            elif op == Opcode.CHANNEL:
                channel = parse_channel(body)
                s.channels[channel.id] = channel
            elif op == Opcode.STATISTICS:
                c = _Cursor(body, "statistics record")
                c.take(8 + 2 + 4 * 4 + 8 + 8)
                counts_end = c.u32() + c.pos
                counts = {}
                while c.pos < counts_end:
                    cid = c.u16()
                    counts[cid] = c.u64()
                c.done()
                s.summary_counts = counts
            elif op == Opcode.CHUNK_INDEX:
                c = _Cursor(body, "chunk index record")
                c.take(16)
                offset = c.u64()
                c.take(8)
                offsets_end = c.u32() + c.pos
                index_offsets = {}
                while c.pos < offsets_end:
                    cid = c.u16()
                    index_offsets[cid] = c.u64()
                self.summary_chunks.append((offset, index_offsets))
            elif op not in (Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET):
                raise Bad(f"a record with opcode {op:#04x} at offset {pos} does not belong in a summary")
            pos = rec_end
        self.summary_chunks.sort()

    def _walk_data(self, pos: int) -> None:
        s = self.scan
        limit = self.size if self.data_end_pos is None else self.data_end_pos
        while pos < limit:
            rec = self._record(pos)
            op, end = rec if rec is not None else (-1, self.size + 1)
            if op == Opcode.CHUNK:
                pos = self._chunk(pos, end, limit)
                if pos < 0:
                    return
                continue
            bad_end = op == Opcode.DATA_END and self.buf[pos : pos + RECORD_HEAD] != _DATA_END_START
            if op not in DATA_OPS or end > limit or bad_end:
                pos = self._bad_span(pos, op, end)
                if pos < 0:
                    return
                continue
            body = self.buf[pos + RECORD_HEAD : end]
            try:
                if op == Opcode.MESSAGE_INDEX:
                    self._message_index(pos, body)
                elif op == Opcode.SCHEMA:
                    schema = parse_schema(body)
                    s.schemas.setdefault(schema.id, schema)
                elif op == Opcode.CHANNEL:
                    channel = parse_channel(body)
                    s.channels.setdefault(channel.id, channel)
                elif op == Opcode.MESSAGE:
                    s.loose.append((pos, parse_message(body)))
                elif op == Opcode.DATA_END:
                    self._data_end(pos, body)
                    return
            except Bad as exc:
                self._damage(pos, f"the record at offset {pos}", str(exc), {})
            pos = end
        if self.data_end_pos is not None:  # the footer says the data section ends here
            rec = self._record(pos)
            self._data_end(pos, self.buf[pos + RECORD_HEAD : rec[1]] if rec else b"")

    def _plausible_end(self, end: int) -> bool:
        """Whether a record may end at ``end``: the file or data section ends there, or a record starts."""
        if end in (self.size, self.data_end_pos):
            return True
        rec = self._record(end)
        return rec is not None and rec[0] in DATA_OPS

    def _inner_end(self, pos: int) -> int | None:
        """Where the chunk record at ``pos`` ends by its own fields (compression name and data
        length), whatever its record length says; None if they do not fit in the file."""
        head = pos + RECORD_HEAD + 28
        if head + 4 > self.size:
            return None
        n = struct.unpack_from("<I", self.buf, head)[0]
        if n > 16 or head + 4 + n + 8 > self.size:
            return None
        return head + 4 + n + 8 + self._u64(head + 4 + n)

    def _chunk(self, pos: int, end: int, limit: int) -> int:
        """Check the chunk record at ``pos``; where to go on (-1: the walk is over)."""
        s = self.scan
        try:
            if end > limit:
                raise Bad(f"its record length ({end - pos - RECORD_HEAD} bytes) runs past the end of the data")
            parsed = parse_chunk(self.buf[pos + RECORD_HEAD : end])
        except Bad as exc:
            inner = self._inner_end(pos)
            # Only its record length is damaged when that length leads nowhere and the chunk's
            # own fields lead to a record. When both lead to one, the record length is believed:
            # a damaged data length can point at a later record by chance, and zstd decompresses
            # the frame and leaves the bytes after it, so the chunk would check out and the walk
            # jump over the records between in silence.
            sound_end = end <= limit and self._plausible_end(end)
            if inner is not None and inner != end and inner <= limit and not sound_end and self._plausible_end(inner):
                try:  # only its length field is damaged: the chunk itself may still check out
                    parsed = parse_chunk(self.buf[pos + RECORD_HEAD : inner])
                except Bad:
                    pass
                else:
                    self._damage(
                        pos,
                        f"chunk {self.chunk_count} at offset {pos}",
                        f"its record length is damaged ({end - pos - RECORD_HEAD} bytes; its fields say "
                        f"{inner - pos - RECORD_HEAD}); the chunk itself checks out and is read",
                        {},
                    )
                    return self._sound_chunk(pos, inner, parsed)
            if end > self.size and (inner is None or inner > self.size) and self.data_end_pos is None:
                return self._bad_span(pos, Opcode.CHUNK, end)  # cut off by the end of the file
            if end > limit or not self._plausible_end(end):  # find the next sound chunk
                return self._bad_span(pos, Opcode.CHUNK, end, str(exc))
            if s.summary_ok and all(start != pos for start, _o in self.summary_chunks):
                # not a chunk the summary knows: another record whose opcode was damaged
                after = f" (after chunk {self.chunk_count - 1})" if self.chunk_count else ""
                self.current = self._damage(pos, f"the record at offset {pos}{after}", f"{exc}; skipped", {})
                return end
            index = self.chunk_count
            self.chunk_count += 1
            s.chunks_damaged += 1
            where = f"chunk {index} at offset {pos}"
            self.current = self._damage(pos, where, f"{exc}; skipped", self._indexed_lost(pos))
            return end
        return self._sound_chunk(pos, end, parsed)

    def _sound_chunk(self, pos: int, end: int, parsed: ParsedChunk) -> int:
        s = self.scan
        ref = ChunkRef(self.chunk_count, pos, end, parsed.start_ns, parsed.end_ns, parsed.compression, {})
        self.chunk_count += 1
        for schema in parsed.schemas:
            s.schemas.setdefault(schema.id, schema)
        for channel in parsed.channels:
            s.channels.setdefault(channel.id, channel)
        for msg in parsed.messages:
            ref.counts[msg.channel_id] = ref.counts.get(msg.channel_id, 0) + 1
        s.unverified_chunks += not parsed.crc_checked
        s.chunks.append(ref)
        self.current = (ref, parsed)
        return end

    def _indexed_lost(self, pos: int) -> dict[int, int] | None:
        """A damaged chunk's messages per channel, from its message indexes at the offsets the
        summary gives (None without a sound summary: then the records after it tell)."""
        offsets = next((o for start, o in self.summary_chunks if start == pos), None)
        if offsets is None:
            return {} if not self.scan.summary_ok else None
        lost: dict[int, int] = {}
        for cid, at in offsets.items():
            rec = self._record(at)
            if rec is None or rec[0] != Opcode.MESSAGE_INDEX or rec[1] > self.size:
                return None
            try:
                _cid, entries = parse_message_index(self.buf[at + RECORD_HEAD : rec[1]])
            except Bad:
                return None
            lost[cid] = len(entries)
        return lost

    def _message_index(self, pos: int, body: bytes) -> None:
        cid, entries = parse_message_index(body)
        cur = self.current
        if isinstance(cur, Damage):  # the damaged chunk's messages, counted
            if not self.scan.summary_ok and cur.lost is not None:
                cur.lost[cid] = cur.lost.get(cid, 0) + len(entries)
            return
        if cur is None:
            raise Bad("a message index with no chunk before it")
        ref, parsed = cur
        if sorted(entries) != sorted(parsed.index.get(cid, [])):
            self._damage(
                pos,
                f"message index of channel {cid} at offset {pos} (after chunk {ref.index})",
                "disagrees with the chunk; the chunk's messages are intact (`pnmpc bag reindex --force` rewrites it)",
                {},
            )

    def _data_end(self, pos: int, body: bytes) -> None:
        s = self.scan
        s.data_end = True
        self.current = None
        if self.buf[pos : pos + RECORD_HEAD] != _DATA_END_START or len(body) != 4:
            self._damage(pos, f"data end at offset {pos}", "not a DataEnd record", {})
            return
        recorded = struct.unpack("<I", body)[0]
        damaged_before = any(d.offset < pos for d in s.damage)
        if recorded and not damaged_before and self._crc(0, pos) != recorded:
            self._damage(
                pos,
                "data section",
                "CRC mismatch: a byte outside the chunks (header, metadata or index records) is damaged; "
                "every chunk checked out",
                {},
            )
        if not s.summary_ok and not self.tail_damaged:
            # closed, but no footer: the writer died while writing the summary
            s.tail_bytes = self.size - (pos + DATA_END_LEN)

    def _bad_span(self, pos: int, op: int, end: int, why: str = "") -> int:
        """The record at ``pos`` is not a sound one: find where sound records start again; the
        position to go on from, or -1 when the walk is over."""
        s = self.scan
        nxt = self._resync(pos)
        if nxt is None and self.data_end_pos is None:
            rest = self.buf[pos:]
            if not why and (op < 0 or op in DATA_OPS or not rest.strip(b"\0")):
                s.tail_bytes = self.size - pos  # a record cut off by the end of the file: a killed writer
                return -1
        stop = nxt if nxt is not None else (self.data_end_pos if self.data_end_pos is not None else self.size)
        what = why or (f"opcode {op:#04x}, length {end - pos - RECORD_HEAD}: not a record" if op >= 0 else "cut off")
        what += f"; skipped to offset {stop}"
        chunks = [start for start, _o in self.summary_chunks if pos <= start < stop]
        if chunks or op == Opcode.CHUNK:
            lost: dict[int, int] | None = {}
            for start in chunks:
                part = self._indexed_lost(start)
                if part is None or lost is None:
                    lost = None
                    continue
                for cid, n in part.items():
                    lost[cid] = lost.get(cid, 0) + n
            if not chunks:
                lost = None  # a chunk the summary does not know, or no summary
            n = max(1, len(chunks))
            first = self.chunk_count
            self.chunk_count += n
            s.chunks_damaged += n
            names = f"chunk {first}" if n == 1 else f"chunks {first}-{first + n - 1}"
            self.current = self._damage(pos, f"{names} at offset {pos}", what, lost)
        else:
            after = f" (after chunk {self.chunk_count - 1})" if self.chunk_count else ""
            lost = {} if s.summary_ok else None
            self.current = self._damage(pos, f"the record at offset {pos}{after}", what, lost)
        return stop if nxt is not None or self.data_end_pos is not None else -1

    def _resync(self, pos: int) -> int | None:
        """The next offset after ``pos`` where a sound chunk (or the data end) starts."""
        candidates: Iterator[int]
        if self.scan.summary_ok:
            candidates = iter([start for start, _o in self.summary_chunks if start > pos])
        else:
            candidates = (m.start() for m in self._chunk_starts(pos + 1))
        for at in candidates:
            rec = self._record(at)
            if rec is None or rec[1] > self.size:
                continue
            try:
                parse_chunk(self.buf[at + RECORD_HEAD : rec[1]])
            except Bad:
                continue
            return at
        if self.data_end_pos is not None:
            return self.data_end_pos
        found = self.buf.find(_DATA_END_START, pos + 1)
        return found if found >= 0 else None

    def _chunk_starts(self, pos: int) -> Iterator[re.Match[bytes]]:
        while (m := _CHUNK_START.search(self.buf, pos)) is not None:
            yield m
            pos = m.start() + 1

    def _account(self) -> None:
        """Counts and times of what can be read; messages of channels that are nowhere defined
        (their record was in a damaged chunk) are damage too."""
        s = self.scan
        for ref in s.chunks:
            for cid, n in ref.counts.items():
                s.counts[cid] = s.counts.get(cid, 0) + n
            s.start_ns = ref.start_ns if s.start_ns is None else min(s.start_ns, ref.start_ns)
            s.end_ns = max(s.end_ns, ref.end_ns)
        for _pos, msg in s.loose:
            s.counts[msg.channel_id] = s.counts.get(msg.channel_id, 0) + 1
            s.start_ns = msg.log_time if s.start_ns is None else min(s.start_ns, msg.log_time)
            s.end_ns = max(s.end_ns, msg.log_time)
        orphans = {cid: n for cid, n in s.counts.items() if cid not in s.channels}
        for cid, n in orphans.items():
            del s.counts[cid]
            self._damage(
                self.size,
                f"channel {cid}",
                "its channel record is lost (it was in a damaged chunk): its messages cannot be read",
                {cid: n},
            )
        if orphans:  # the times of what is left
            s.start_ns, s.end_ns = None, 0
            for ref in s.chunks:
                if any(cid in s.counts for cid in ref.counts):
                    s.start_ns = ref.start_ns if s.start_ns is None else min(s.start_ns, ref.start_ns)
                    s.end_ns = max(s.end_ns, ref.end_ns)
