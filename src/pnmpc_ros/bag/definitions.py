"""Message definitions as rosbag2 stores them in a bag's schemas: the ``ros2msg`` text with every
dependency appended, and the type's RIHS01 hash, both read from the ament index."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from .errors import BagError

#: What separates a message definition from each of its dependencies (rosbag2, gencpp, Foxglove).
DEFINITION_SEPARATOR = "=" * 80
PRIMITIVES = frozenset(
    (
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    )
)


def _share_dirs() -> list[Path]:
    return [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, kind, name = split_type(type_name)
    for share in _share_dirs():
        path = share / pkg / kind / f"{name}.{suffix}"
        if path.is_file():
            return path
    raise BagError(f"message type {type_name}: no {kind}/{name}.{suffix} in any AMENT_PREFIX_PATH share folder")


def split_type(type_name: str) -> tuple[str, str, str]:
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
    root = "/".join(split_type(type_name))
    seen: set[str] = set()
    text = _interface_file(root, "msg").read_text()
    out = [text]

    def visit(t: str, body: str) -> None:
        for dep in sorted(set(_field_types(body, t.split("/", maxsplit=1)[0]))):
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
    root = "/".join(split_type(type_name))
    try:
        hashes: list[dict[str, str]] = json.loads(_interface_file(root, "json").read_text())["type_hashes"]
        return next(h["hash_string"] for h in hashes if h["type_name"] == root)
    except (BagError, KeyError, StopIteration, ValueError):
        return ""
