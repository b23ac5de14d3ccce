"""Writing a rosbag2 MCAP bag with the ``mcap`` library (rosbag2 is not on PyPI).

A bag is what ``ros2 bag record -s mcap`` writes on Jazzy: a folder with ``metadata.yaml``
(rosbag2 metadata version 9) and one ``.mcap`` file in the ``ros2`` profile, whose schemas
are ``ros2msg`` text with every dependency appended, whose channels are ``cdr`` and carry the
offered QoS and the type hash, and whose messages are chunked and compressed.

The writer is built to survive a SIGKILL: every finished chunk goes straight to the OS, and
``metadata.yaml`` is rewritten (atomically) after each one, so a killed recorder leaves a bag
that opens and holds everything but the chunk it was filling (``pnmpc bag reindex`` then gives
it its summary back).

Every byte is under a CRC: each chunk's (``uncompressed_crc``), the data section's (``DataEnd``)
and the summary's (``Footer``), so the reader (``bag.scan``) detects a damaged byte anywhere.
A write that fails (a full disk) raises :class:`BagError` naming the bag and the OS error; the
file then holds the records written before it, and reads up to its last whole chunk.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import CompressionType, IndexType, Writer

from .definitions import message_definition, split_type, type_hash
from .errors import BagError
from .metadata import (
    MESSAGE_ENCODING,
    METADATA_FILE,
    PROFILE,
    SCHEMA_ENCODING,
    TopicInfo,
    dump_yaml,
    metadata_document,
    prepare_bag_dir,
    qos_yaml,
    write_atomically,
)

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
LIBRARY = "pnmpc rosbag2-compatible recorder (mcap-python)"


def open_mcap(file: BinaryIO, compression: str, library: str = LIBRARY) -> Writer:
    """An MCAP writer as this suite writes bags: the ``ros2`` profile, every index, and every CRC
    (chunks, data section, summary). Chunks are cut by the caller (``Writer.flush``): mcap's own
    limit is set out of reach."""
    mcap = Writer(
        file,
        chunk_size=1 << 62,
        compression=COMPRESSIONS[compression],
        index_types=IndexType.ALL,
        enable_crcs=True,
        enable_data_crcs=True,
    )
    mcap.start(profile=PROFILE, library=library)
    return mcap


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
        self.topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False
        # The file is closed again if the rest of the set-up fails, and is the writer's after it.
        with ExitStack() as on_failure, self._writing(self.file_name):
            self._file = on_failure.enter_context(open(self.path / self.file_name, "wb"))
            # The chunks are cut here, not by mcap: each one is flushed to the OS as it closes,
            # so a SIGKILL loses only the chunk being filled.
            self._mcap = open_mcap(self._file, compression)
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": self._metadata_yaml(inner=True)})
            self.write_metadata()
            on_failure.pop_all()

    @contextlib.contextmanager
    def _writing(self, name: str) -> Iterator[None]:
        """An OS error while writing ``name`` (a full disk, a lost mount) as a BagError that names
        the bag, the file and the error."""
        try:
            yield
        except OSError as exc:
            raise self._write_error(name, exc) from exc

    def _write_error(self, name: str, exc: OSError) -> BagError:
        why = f"{exc.strerror} (errno {exc.errno})" if exc.strerror else str(exc)
        return BagError(f"bag {self.path}: writing {name} failed: {why}")

    def add_topic(self, name: str, type_name: str, offered_qos: Sequence[dict[str, Any]] = ()) -> None:
        if name in self.topics:
            return
        type_name = "/".join(split_type(type_name))
        if type_name not in self._schemas:
            self._schemas[type_name] = self._mcap.register_schema(
                name=type_name, encoding=SCHEMA_ENCODING, data=message_definition(type_name).encode()
            )
        info = TopicInfo(name, type_name, list(offered_qos), type_hash(type_name))
        self._channels[name] = self._mcap.register_channel(
            topic=name,
            message_encoding=MESSAGE_ENCODING,
            schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_yaml(info.offered_qos), "topic_type_hash": info.type_hash},
        )
        self.topics[name] = info
        self.write_metadata()

    def add_message(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int = 0) -> None:
        info = self.topics[topic]
        try:
            self._mcap.add_message(
                self._channels[topic],
                log_time=log_time_ns,
                data=data,
                publish_time=publish_time_ns,
                sequence=sequence & 0xFFFFFFFF,
            )
        except OSError as exc:
            raise self._write_error(self.file_name, exc) from exc
        info.count += 1
        self._pending += len(data) + 31  # the message record's header
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
        if self._pending >= self.chunk_size:
            self.flush()

    def flush(self) -> None:
        """Close the chunk being filled, hand it to the OS and bring metadata.yaml up to date."""
        with self._writing(self.file_name):
            self._mcap.flush()
        self._pending = 0
        self.write_metadata()

    def _metadata_yaml(self, inner: bool = False) -> str:
        doc = metadata_document(
            self.file_name, list(self.topics.values()), self._start_ns or 0, self._end_ns, self.compression
        )
        if inner:  # the MCAP "rosbag2" metadata record holds the document without its wrapper
            doc = doc["rosbag2_bagfile_information"]
        return dump_yaml(doc)

    def write_metadata(self) -> None:
        with self._writing(METADATA_FILE):
            write_atomically(self.path / METADATA_FILE, self._metadata_yaml())

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with self._writing(self.file_name):
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": self._metadata_yaml(inner=True)})
            self._mcap.finish()
            self._file.flush()
            self._file.close()
        self.write_metadata()

    def abort(self) -> None:
        """After a failed write: let the file go without its summary (what reached the disk stays
        readable up to its last whole chunk; ``pnmpc bag reindex`` completes it)."""
        self._closed = True
        with contextlib.suppress(OSError):  # the buffered rest may not fit either
            self._file.close()

    @property
    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self.topics.items()}

    @property
    def bytes_written(self) -> int:
        return (self.path / self.file_name).stat().st_size
