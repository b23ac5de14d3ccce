"""Strict loading of frozen settings dataclasses from YAML.

Every component has one settings dataclass. It is built from a YAML mapping by
:func:`from_mapping`, which rejects unknown keys, missing keys and wrong types, and
names the file and the dotted key in every message. Field-level checks that go beyond
the type (ranges, lengths, physics) live in each dataclass's ``__post_init__`` and
raise :class:`SettingsValueError`, which the loader re-raises with the file and key.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

from .errors import PnmpcError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


class SettingsValueError(ValueError):
    """Raised inside ``__post_init__``; ``key`` is relative to the dataclass."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key
        self.message = message


def _join(prefix: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{prefix}[{key}]"
    return f"{prefix}.{key}" if prefix else key


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, key: str, source: str) -> Any:
    origin = get_origin(tp)
    if origin is Union or origin is types.UnionType:
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        if len(non_none) == 1:
            return _convert(value, non_none[0], key, source)
        raise PnmpcError(f"{source}: {key}: unsupported union type {tp}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, source=source, prefix=key)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise PnmpcError(f"{source}: {key}: expected a list, got {type(value).__name__} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], _join(key, i), source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise PnmpcError(f"{source}: {key}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, _join(key, i), source) for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if origin is dict:
        ktp, vtp = get_args(tp)
        if not isinstance(value, dict):
            raise PnmpcError(f"{source}: {key}: expected a mapping, got {type(value).__name__}")
        return {_convert(k, ktp, key, source): _convert(v, vtp, _join(key, str(k)), source) for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PnmpcError(f"{source}: {key}: expected a number, got {type(value).__name__} {value!r}")
        out = float(value)
        if not math.isfinite(out):
            raise PnmpcError(f"{source}: {key}: must be finite, got {value!r}")
        return out
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise PnmpcError(f"{source}: {key}: expected an integer, got {type(value).__name__} {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise PnmpcError(f"{source}: {key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise PnmpcError(f"{source}: {key}: expected a string, got {type(value).__name__} {value!r}")
        return value
    if typing.get_origin(tp) is typing.Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise PnmpcError(f"{source}: {key}: must be one of {list(allowed)}, got {value!r}")
        return value
    raise PnmpcError(f"{source}: {key}: unsupported field type {_type_name(tp)}")


def from_mapping(cls: type[T], data: Any, *, source: str = "<settings>", prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``data``, strictly."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        where = prefix or "top level"
        raise PnmpcError(f"{source}: {where}: expected a mapping, got {type(data).__name__}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(map(str, data)) - set(fields))
    if unknown:
        raise PnmpcError(f"{source}: {_join(prefix, unknown[0])}: unknown key (allowed: {', '.join(sorted(fields))})")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key = _join(prefix, name)
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise PnmpcError(f"{source}: {key}: missing value")
            continue
        kwargs[name] = _convert(data[name], hints[name], key, source)
    try:
        return cls(**kwargs)
    except SettingsValueError as exc:
        raise PnmpcError(f"{source}: {_join(prefix, exc.key)}: {exc.message}") from None


def load_yaml(path: str | Path) -> Any:
    """Read one YAML file; a missing file or a syntax error names the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PnmpcError(f"{p}: no such file") from None
    except OSError as exc:
        raise PnmpcError(f"{p}: cannot read: {exc.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise PnmpcError(f"{p}: not valid YAML: {exc}") from None


def load_settings(cls: type[T], path: str | Path, *, section: str | None = None) -> T:
    """Load ``cls`` from the YAML file ``path`` (optionally from one top-level section)."""
    data = load_yaml(path)
    if section is not None:
        if not isinstance(data, dict) or section not in data:
            raise PnmpcError(f"{path}: {section}: missing section")
        data = data[section]
    return from_mapping(cls, data, source=str(path), prefix=section or "")
