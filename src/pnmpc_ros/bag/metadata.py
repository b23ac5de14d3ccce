"""A bag's metadata: rosbag2's constants, ``metadata.yaml`` (version 9), the QoS text of a
channel, and the bag folder's creation rules. No rclpy here: QoS travels as plain dicts in
rosbag2's own keys (``bag.qos`` converts them)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import BagError

METADATA_VERSION = 9
METADATA_FILE = "metadata.yaml"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
SERIALIZATION_FORMAT = "cdr"
ROS_DISTRO = "jazzy"
#: rmw's "infinite" duration, as rosbag2 writes it in QoS YAML.
INFINITE = {"sec": 9223372036, "nsec": 854775807}


# ---- QoS -----------------------------------------------------------------------------------

#: rosbag2's (Jazzy) QoS keys, in the order it writes them.
QOS_KEYS = (
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
)


# ---- YAML, both ways: no anchors or aliases (rosbag2's yaml-cpp writes none), bounded input --


class _Dumper(yaml.SafeDumper):
    """Never an anchor, even for an object that appears twice (rosbag2 writes none, and the
    reader refuses them)."""

    def ignore_aliases(self, _data: Any) -> bool:
        return True


class _Loader(yaml.SafeLoader):
    """The safe loader without anchors and aliases (so no "billion laughs"), nested at most
    ``MAX_DEPTH`` deep (so no recursion blow-up)."""

    MAX_DEPTH = 32

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise yaml.composer.ComposerError(
                None, None, "anchors and aliases (& and *) are not allowed here", event.start_mark
            )
        if self._depth >= self.MAX_DEPTH:
            raise yaml.composer.ComposerError(None, None, f"nested deeper than {self.MAX_DEPTH}", event.start_mark)
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False)


def load_yaml(text: str) -> Any:
    """YAML as the bag code reads it: plain data, no anchors or aliases, bounded depth
    (:class:`yaml.YAMLError` otherwise)."""
    return yaml.load(text, Loader=_Loader)


#: metadata.yaml of a bag is a few kB per topic: one this large is not one (or an attack).
METADATA_MAX_BYTES = 1 << 20


def read_metadata_yaml(path: Path) -> Any:
    """A bag's metadata.yaml, parsed: refused (:class:`BagError` naming it) when larger than
    1 MiB, not UTF-8, not YAML, or using anchors and aliases."""
    try:
        with open(path, "rb") as f:
            raw = f.read(METADATA_MAX_BYTES + 1)
    except OSError as exc:
        raise BagError(f"{path}: cannot read it: {exc.strerror}") from None
    if len(raw) > METADATA_MAX_BYTES:
        raise BagError(f"{path}: larger than {METADATA_MAX_BYTES} bytes (1 MiB); not a bag's metadata")
    try:
        return load_yaml(raw.decode())
    except UnicodeDecodeError:
        raise BagError(f"{path}: not UTF-8 text") from None
    except yaml.YAMLError as exc:
        raise BagError(f"{path}: not valid YAML: {_yaml_error(exc)}") from None


def _yaml_error(exc: yaml.YAMLError) -> str:
    """PyYAML's message on one line, without its '<unicode string>' for a name (the caller names the file)."""
    return " ".join(str(exc).replace('in "<unicode string>", ', "at ").split())


def qos_yaml(profiles: Sequence[dict[str, Any]]) -> str:
    """QoS profiles as the YAML text rosbag2 stores in a channel's ``offered_qos_profiles``
    (yaml-cpp's block style, no final newline)."""
    return dump_yaml(_qos_list(profiles)).rstrip("\n")


def _qos_list(profiles: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: p[k] for k in QOS_KEYS} for p in profiles]


def parse_qos_yaml(text: str | list, where: str) -> list[dict[str, Any]]:
    """A channel's QoS text, or metadata.yaml's entry (a list from version 9, text before)."""
    try:
        data = text if isinstance(text, list) else (load_yaml(text) if text else [])
    except yaml.YAMLError as exc:
        raise BagError(f"{where}: offered_qos_profiles is not YAML: {_yaml_error(exc)}") from None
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


def metadata_document(
    file_name: str, topics: Sequence[TopicInfo], start_ns: int, end_ns: int, compression: str
) -> dict[str, Any]:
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
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": {"pnmpc.chunk_compression": compression},
            "ros_distro": ROS_DISTRO,
        }
    }


def write_atomically(path: Path, text: str) -> None:
    """``text`` into ``path`` through a temporary file beside it: ``path`` is the old text or the
    new one, never a part; a failed write (a full disk) leaves the old one and no temporary file."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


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
