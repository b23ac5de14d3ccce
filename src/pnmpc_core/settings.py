"""Strict loading of frozen settings dataclasses from YAML.

Every component has one settings dataclass. It is built from a YAML mapping by
:func:`from_mapping`, which rejects unknown keys, missing keys and wrong types, and
names the file and the dotted key in every message. Field-level checks that go beyond
the type (ranges, lengths, physics) live in each dataclass's ``__post_init__`` and
raise :class:`SettingsValueError`, which the loader re-raises with the file and key;
:func:`check_range` and :func:`check_each` state a number's bounds in one wording.

Every YAML file is read by :func:`load_yaml` (the configs here, and exported for the ROS params
file and a bag's metadata), which refuses what ``yaml.safe_load`` would take silently or choke
on: anything but a regular file (a named pipe is refused before it is opened), more than
:data:`MAX_FILE_BYTES`, bytes that are not UTF-8 or characters YAML does not allow, duplicate
keys, nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_NODES` nodes once aliases are
expanded (an alias bomb), recursive aliases (and, where asked, any anchor or alias), more than
one document, and numbers too long to read. Each refusal is one line naming the file, and the
key and line where there is one.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml
from yaml.constructor import SafeConstructor
from yaml.events import (
    AliasEvent,
    Event,
    MappingEndEvent,
    MappingStartEvent,
    ScalarEvent,
    SequenceEndEvent,
    SequenceStartEvent,
    StreamEndEvent,
)
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode
from yaml.resolver import Resolver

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


# ---- bounds: one wording for every number a setting may take ---------------------------------

#: The longest simulated time any setting or command-line option may ask for: a day.
DAY_S = 86400.0


def bound_text(x: float) -> str:
    """A bound as the messages and docstrings write it: 200, 0.002, 1e-12, 1e6."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    if x == int(x) and abs(x) < 1e5:
        return str(int(x))
    text = f"{x:g}"
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + ("-" if m[1] == "-" else "") + m[2], text)


def show(value: Any, limit: int = 40) -> str:
    """``repr(value)``, shortened to ``limit`` characters (a 400-digit integer stays one short line)."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long for str()
        return f"<an integer of about {int(value.bit_length() * 0.30103) + 1} digits>"
    return text if len(text) <= limit else f"{text[: limit - 15]}...{text[-10:]} ({len(text)} characters)"


def range_rule(lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> str:
    """``must be ...`` for the closed (or, with ``lo_open``, half-open) interval [lo, hi]."""
    u = f" {unit}" if unit else ""
    if lo == 0 and lo_open:
        return f"must be positive and at most {bound_text(hi)}{u}"
    if lo == 0:
        return f"must be >= 0 and at most {bound_text(hi)}{u}"
    return f"must be in {'(' if lo_open else '['}{bound_text(lo)}, {bound_text(hi)}]{u}"


def check_range(
    key: str,
    value: float,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    unit: str = "",
    what: str = "",
    why: str = "",
) -> None:
    """SettingsValueError naming ``key`` unless lo <= value <= hi (lo < value with ``lo_open``).

    NaN fails every bound. ``what`` opens the message ("a scale factor must be ..."), ``why``
    follows the rule, in parentheses.
    """
    above_lo = value > lo if lo_open else value >= lo
    if above_lo and value <= hi:
        return
    rule = range_rule(lo, hi, lo_open=lo_open, unit=unit)
    raise SettingsValueError(key, f"{what + ' ' if what else ''}{rule}{f' ({why})' if why else ''}, got {show(value)}")


def check_each(key: str, values: Sequence[float], bound: float, *, unit: str = "") -> None:
    """SettingsValueError naming ``key[i]`` unless every |values[i]| <= bound."""
    u = f" {unit}" if unit else ""
    for i, x in enumerate(values):
        if not abs(x) <= bound:
            raise SettingsValueError(f"{key}[{i}]", f"must be within +-{bound_text(bound)}{u}, got {show(x)}")


def short_key(key: str, limit: int = 60) -> str:
    """A key as messages write it: itself, or its start when it is longer than ``limit``."""
    return key if len(key) <= limit else f"{key[: limit - 15]}... ({len(key)} characters)"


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
            raise PnmpcError(f"{source}: {key}: expected a list, got {type(value).__name__} {show(value)}")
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
            raise PnmpcError(f"{source}: {key}: expected a number, got {type(value).__name__} {show(value)}")
        try:
            out = float(value)
        except OverflowError:  # an integer beyond 1.8e308
            out = math.inf
        if not math.isfinite(out):
            raise PnmpcError(f"{source}: {key}: must be finite, got {show(value)}")
        return out
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise PnmpcError(f"{source}: {key}: expected an integer, got {type(value).__name__} {show(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise PnmpcError(f"{source}: {key}: expected true or false, got {show(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise PnmpcError(f"{source}: {key}: expected a string, got {type(value).__name__} {show(value)}")
        return value
    if typing.get_origin(tp) is typing.Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise PnmpcError(f"{source}: {key}: must be one of {list(allowed)}, got {show(value)}")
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
        raise PnmpcError(
            f"{source}: {_join(prefix, short_key(unknown[0]))}: unknown key (allowed: {', '.join(sorted(fields))})"
        )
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


# ---- reading YAML safely ---------------------------------------------------------------------

#: A config (or params file, or bag metadata) larger than this is refused unread: ours are ~5 KB.
MAX_FILE_BYTES = 1 << 20  # 1 MiB
#: Mappings and lists nested deeper than this are refused (ours nest 8 deep); aliases count.
MAX_DEPTH = 32
#: Nodes (scalars, lists, mappings) once every alias is expanded: bounds an alias bomb.
MAX_NODES = 100_000
#: A number written with more characters than this is refused (its reading is quadratic).
MAX_NUMBER_CHARS = 100

_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_STR_TAG = "tag:yaml.org,2002:str"
_MERGE_TAG = "tag:yaml.org,2002:merge"
#: What YAML 1.1 allows in a stream (its "printable" set); anything else is binary.
_NOT_PRINTABLE = re.compile("[^\x09\x0a\x0d\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _file_kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def read_text_file(path: str | Path, *, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``max_bytes`` long; PnmpcError naming
    the file otherwise. A named pipe or a device is refused before it is opened (nothing blocks)."""
    p = Path(path)
    limit = f"{max_bytes} bytes" + (" (1 MiB)" if max_bytes == 1 << 20 else "")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise PnmpcError(f"{p}: no such file") from None
    except OSError as exc:
        raise PnmpcError(f"{p}: cannot read: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise PnmpcError(f"{p}: is {_file_kind(st.st_mode)}, not a regular file")
    if st.st_size > max_bytes:
        raise PnmpcError(f"{p}: {st.st_size} bytes, more than the {limit} a YAML file here may have")
    try:
        # O_NONBLOCK: should the path have become a pipe since the stat, opening it cannot block.
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | os.O_NOCTTY)
    except OSError as exc:
        raise PnmpcError(f"{p}: cannot read: {exc.strerror}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise PnmpcError(f"{p}: is {_file_kind(os.fstat(fd).st_mode)}, not a regular file")
        chunks: list[bytes] = []
        size = 0
        while size <= max_bytes:  # the file may grow while it is read: read one byte past the limit
            chunk = os.read(fd, max_bytes + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise PnmpcError(f"{p}: cannot read: {exc.strerror}") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise PnmpcError(f"{p}: more than the {limit} a YAML file here may have")
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise PnmpcError(
            f"{p}: not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start} (line {line}); "
            "a YAML file here is UTF-8 text"
        ) from None


class _Resolver(Resolver):
    """YAML 1.1's implicit types, and YAML 1.2's floats without a dot (``1e-3``, ``1e400``) as
    numbers rather than strings (as ROS reads a params file)."""


_Resolver.add_implicit_resolver(
    _FLOAT_TAG, re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789")
)


class _Events(Protocol):
    def check_event(self, *choices: type[Event]) -> bool: ...
    def peek_event(self) -> Event: ...
    def get_event(self) -> Event: ...
    def dispose(self) -> None: ...


def _events(text: str) -> _Events:
    """libyaml's parser (its events only: nodes are composed here) or PyYAML's own."""
    if yaml.__with_libyaml__:
        from yaml._yaml import CParser

        parser: Any = CParser(text)
    else:
        parser = yaml.SafeLoader(text)
    events: _Events = parser
    return events


def _key_text(path: Sequence[str | int]) -> str:
    """A key path as messages write it (``arms[0].joints``); a very deep one by its two ends."""
    out = ""
    for k in path:
        out = _join(out, k if isinstance(k, int) else short_key(k))
    if len(out) > 100:
        out = f"{out[:60]}...{out[-30:]}"
    return out or "top level"


def _line(event: Event | Node) -> int:
    mark = event.start_mark
    return mark.line + 1 if mark is not None else 0


class _Composer:
    """Nodes from parser events, as PyYAML's Composer makes them, with the refusals of
    :func:`parse_yaml`, each naming the source, the key path and the line."""

    def __init__(self, events: _Events, source: str, *, aliases: bool) -> None:
        self.events = events
        self.source = source
        self.aliases = aliases
        self.resolver = _Resolver()
        self.keyer = SafeConstructor()  # to compare scalar keys as the constructed dict will
        self.anchors: dict[str, Node] = {}
        self.stats: dict[int, tuple[int, int]] = {}  # id(collection) -> (expanded nodes, expanded height)
        self.open: set[int] = set()  # collections being composed (an alias to one is recursive)
        self.path: list[str | int] = []
        self.paths: dict[int, tuple[str | int, ...]] = {}  # id(scalar) -> its key path
        self.depth = 0
        self.nodes = 0

    def key(self, tail: tuple[str | int, ...] = ()) -> str:
        return _key_text((*self.path, *tail))

    def refuse(self, event: Event | Node, message: str, key: str | None = None) -> PnmpcError:
        return PnmpcError(f"{self.source}: {key or self.key()}: line {_line(event)}: {message}")

    def count(self, n: int, event: Event | Node, alias: str | None = None) -> None:
        self.nodes += n
        if self.nodes > MAX_NODES:
            how = f" once alias *{alias} is expanded (an alias bomb?)" if alias else ""
            raise self.refuse(event, f"more than {MAX_NODES} YAML nodes{how}")

    def document(self) -> Node | None:
        ev = self.events
        ev.get_event()  # stream start
        node = None
        if not ev.check_event(StreamEndEvent):
            ev.get_event()  # document start
            node = self.node()
            ev.get_event()  # document end
        if not ev.check_event(StreamEndEvent):
            event = ev.get_event()
            raise PnmpcError(f"{self.source}: a second YAML document (line {_line(event)}): a file here holds one")
        return node

    def node(self) -> Node:
        ev = self.events
        if ev.check_event(AliasEvent):
            event = ev.get_event()
            name = getattr(event, "anchor", None) or "?"
            if not self.aliases:
                raise self.refuse(event, f"alias *{name}: anchors and aliases are not allowed in this file")
            target = self.anchors.get(name)
            if target is None:
                raise self.refuse(event, f"alias *{name} names no anchor before it")
            if id(target) in self.open:
                raise self.refuse(event, f"alias *{name} is inside the node it names (a recursive alias)")
            size, height = self.stats.get(id(target), (1, 0))
            self.count(size, event, alias=name)
            if self.depth + height > MAX_DEPTH:
                raise self.refuse(event, f"alias *{name} nests the file deeper than {MAX_DEPTH} levels")
            return target
        event = ev.peek_event()
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            if not self.aliases:
                raise self.refuse(event, f"anchor &{anchor}: anchors and aliases are not allowed in this file")
            if anchor in self.anchors:
                first = _line(self.anchors[anchor])
                raise self.refuse(event, f"anchor &{anchor} defined twice (first at line {first})")
        if ev.check_event(ScalarEvent):
            return self.scalar(anchor)
        if ev.check_event(SequenceStartEvent):
            return self.sequence(anchor)
        if ev.check_event(MappingStartEvent):
            return self.mapping(anchor)
        raise self.refuse(event, f"unexpected YAML event {type(event).__name__}")

    def _tag(self, event: Any, kind: type[Node], value: str | None) -> str:
        tag = event.tag
        if tag is None or tag == "!":
            tag = self.resolver.resolve(kind, value, event.implicit)
        return str(tag)

    def scalar(self, anchor: str | None) -> ScalarNode:
        event: Any = self.events.get_event()
        node = ScalarNode(
            self._tag(event, ScalarNode, event.value), event.value, event.start_mark, event.end_mark, style=event.style
        )
        if anchor is not None:
            self.anchors[anchor] = node
        self.count(1, event)
        self.paths[id(node)] = tuple(self.path)
        return node

    def _enter(self, node: Node, event: Event) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.refuse(event, f"nested deeper than {MAX_DEPTH} levels")
        self.count(1, event)
        self.open.add(id(node))

    def _leave(self, node: Node, children: list[Node]) -> None:
        stats = [self.stats.get(id(c), (1, 0)) for c in children]
        self.stats[id(node)] = (1 + sum(s for s, _ in stats), 1 + max((h for _, h in stats), default=0))
        self.open.discard(id(node))
        self.depth -= 1

    def sequence(self, anchor: str | None) -> SequenceNode:
        ev = self.events
        start: Any = ev.get_event()
        node = SequenceNode(
            self._tag(start, SequenceNode, None), [], start.start_mark, None, flow_style=start.flow_style
        )
        if anchor is not None:
            self.anchors[anchor] = node
        self._enter(node, start)
        items: list[Node] = node.value
        while not ev.check_event(SequenceEndEvent):
            self.path.append(len(items))
            items.append(self.node())
            self.path.pop()
        node.end_mark = ev.get_event().end_mark
        self._leave(node, items)
        return node

    def _identity(self, key: ScalarNode) -> Any:
        """What the constructed dict compares keys by: ``1``, ``0x1`` and ``true`` are one key."""
        if key.tag == _STR_TAG or len(key.value) > MAX_NUMBER_CHARS:
            return key.value
        constructor = SafeConstructor.yaml_constructors.get(key.tag)
        try:
            value = constructor(self.keyer, key) if constructor is not None else (key.tag, key.value)
            hash(value)
        except (ValueError, TypeError, OverflowError, yaml.YAMLError):
            return (key.tag, key.value)
        return value

    def mapping(self, anchor: str | None) -> MappingNode:
        ev = self.events
        start: Any = ev.get_event()
        node = MappingNode(self._tag(start, MappingNode, None), [], start.start_mark, None, flow_style=start.flow_style)
        if anchor is not None:
            self.anchors[anchor] = node
        self._enter(node, start)
        seen: dict[Any, int] = {}
        children: list[Node] = []
        pairs: list[tuple[Node, Node]] = node.value
        while not ev.check_event(MappingEndEvent):
            key = self.node()
            name: str = key.value if isinstance(key, ScalarNode) else "<a complex key>"
            if isinstance(key, ScalarNode) and key.tag != _MERGE_TAG:
                ident = self._identity(key)
                if ident in seen:
                    raise self.refuse(
                        key,
                        f"duplicate key (also at line {seen[ident]}; YAML would silently keep the last)",
                        self.key((name,)),
                    )
                seen[ident] = _line(key)
            self.path.append(name)
            value = self.node()
            self.path.pop()
            pairs.append((key, value))
            children += [key, value]
        node.end_mark = ev.get_event().end_mark
        self._leave(node, children)
        return node


class _Constructor(SafeConstructor):
    """SafeConstructor whose scalar failures (a 5000-digit integer, 2001-02-30) name the key."""

    def __init__(self, composer: _Composer) -> None:
        super().__init__()
        self.composer = composer

    def construct_object(self, node: Node, deep: bool = False) -> Any:
        if isinstance(node, ScalarNode) and node.tag in (_INT_TAG, _FLOAT_TAG) and len(node.value) > MAX_NUMBER_CHARS:
            raise self._refuse(node, f"a number of {len(node.value)} characters: too long to read")
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, OverflowError) as exc:
            kind = node.tag.rsplit(":", 1)[-1]
            raise self._refuse(node, f"cannot read {show(node.value)} as {kind}: {exc}") from None

    def _refuse(self, node: Node, message: str) -> PnmpcError:
        return self.composer.refuse(node, message, _key_text(self.composer.paths.get(id(node), ())))


def _one_line(text: str | None) -> str:
    return " ".join((text or "").split())


def _yaml_error(source: str, text: str, exc: yaml.YAMLError, key: str | None) -> PnmpcError:
    """One line for a parser's error; ``key`` is where composing had got to (if anywhere)."""
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        line = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        if "maximum nesting depth" in (exc.problem or ""):  # libyaml's own bound (1000) on flow nesting
            return PnmpcError(f"{source}: {key or 'top level'}: {line}: nested deeper than {MAX_DEPTH} levels")
        what = "; ".join(_one_line(t) for t in (exc.problem, exc.context) if t)
        where = "; ".join(t for t in (line, f"in {key}" if key else "") if t)
        return PnmpcError(f"{source}: not valid YAML: {what}{f' ({where})' if where else ''}")
    if isinstance(exc, yaml.reader.ReaderError):
        at = text.count("\n", 0, int(exc.position)) + 1
        return PnmpcError(f"{source}: not valid YAML: {_one_line(str(exc.reason))} (line {at})")
    return PnmpcError(f"{source}: not valid YAML: {_one_line(str(exc))}")


def parse_yaml(text: str, source: str, *, aliases: bool = True) -> Any:
    """The data of one YAML document, read with the refusals of :func:`load_yaml`; ``source``
    names the text in every message. ``aliases=False`` refuses any anchor or alias (a ROS params
    file: rcl does not read them either)."""
    bad = _NOT_PRINTABLE.search(text)
    if bad is not None:
        line = text.count("\n", 0, bad.start()) + 1
        column = bad.start() - (text.rfind("\n", 0, bad.start()) + 1) + 1
        raise PnmpcError(
            f"{source}: not valid YAML: character U+{ord(bad.group()):04X} is not allowed "
            f"(line {line}, column {column}); is it a binary file?"
        )
    events = _events(text)
    composer = _Composer(events, source, aliases=aliases)
    try:
        node = composer.document()
        return None if node is None else _Constructor(composer).construct_document(node)
    except yaml.YAMLError as exc:
        raise _yaml_error(source, text, exc, composer.key() if composer.path else None) from None
    except RecursionError:  # not reached within MAX_DEPTH; a last line of defence
        raise PnmpcError(f"{source}: nested too deeply to read") from None
    finally:
        events.dispose()


def load_yaml(path: str | Path, *, aliases: bool = True, max_bytes: int = MAX_FILE_BYTES) -> Any:
    """Read one YAML file safely (see the module's docstring); PnmpcError naming the file (and
    the key and line where there is one) for whatever it refuses."""
    p = Path(path)
    return parse_yaml(read_text_file(p, max_bytes=max_bytes), str(p), aliases=aliases)


def load_settings(cls: type[T], path: str | Path, *, section: str | None = None) -> T:
    """Load ``cls`` from the YAML file ``path`` (optionally from one top-level section).

    An empty file (nothing but comments) is refused: it is more likely a truncated file than a
    wish for every default, which ``{}`` says.
    """
    data = load_yaml(path)
    if data is None:
        fields = [f for f in dataclasses.fields(cls) if f.init]
        required = [
            f.name for f in fields if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]
        needs = f"required: {', '.join(required)}" if required else "or {} for every default"
        raise PnmpcError(
            f"{path}: empty file: it must hold a mapping of {cls.__name__} "
            f"(keys: {', '.join(f.name for f in fields)}; {needs})"
        )
    if section is not None:
        if not isinstance(data, dict) or section not in data:
            raise PnmpcError(f"{path}: {section}: missing section")
        data = data[section]
    return from_mapping(cls, data, source=str(path), prefix=section or "")
