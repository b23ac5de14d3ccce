"""Command-line value types and the DDS options shared by the ``pnmpc`` commands: a bad value
is refused by argparse with a message that names the option (no traceback)."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

from .errors import SuiteError


def number(
    kind: type[int] | type[float], minimum: float, *, strict: bool, message: str, maximum: float | None = None
) -> Callable[[str], float | int]:
    """An argparse type: a finite int or float, >= (or > when strict) minimum and, when given,
    <= maximum. ``message`` states the whole rule; the error adds the text given."""
    noun = "an integer" if kind is int else "a number"

    def parse(text: str) -> float | int:
        shown = repr(text) if len(text) <= 40 else f"{text[:25]!r}... ({len(text)} characters)"
        try:
            x = kind(text)
        except ValueError:  # not a number, or an integer of more than 4300 digits
            raise argparse.ArgumentTypeError(f"not {noun}: {shown}") from None
        if not math.isfinite(x) or x < minimum or (strict and x == minimum) or (maximum is not None and x > maximum):
            raise argparse.ArgumentTypeError(f"{message}, got {shown}")
        return x

    return parse


positive_float = number(float, 0.0, strict=True, message="must be a positive finite number")
non_negative_float = number(float, 0.0, strict=False, message="must be a finite number >= 0")
positive_int = number(int, 1, strict=False, message="must be >= 1")
seed = number(int, 0, strict=False, message="must be >= 0")


#: The highest ROS domain id Fast DDS takes: a higher domain's ports do not fit in 16 bits.
DOMAIN_MAX = 232


def domain_id(text: str) -> int:
    x = number(int, 0, strict=False, message=f"must be 0..{DOMAIN_MAX}")(text)
    if x > DOMAIN_MAX:
        raise argparse.ArgumentTypeError(f"must be 0..{DOMAIN_MAX}, got {text!r}")
    return int(x)


def domain_block_error(first: int, count: int, what: str) -> str:
    """What is wrong with ``--domain-id first`` when ``what`` (a benchmark's runs) takes ``count``
    domains from it, one after the other; '' if they all are Fast DDS domains."""
    if 0 <= first <= DOMAIN_MAX - count + 1:
        return ""
    return f"--domain-id: {what} take {count} domains from it, and Fast DDS's go up to {DOMAIN_MAX}"


def add_dds_options(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--domain-id", type=domain_id, default=None, help="ROS_DOMAIN_ID (default: the environment's)")
    ap.add_argument("--localhost-only", action="store_true", help="limit DDS discovery to this machine")


def apply_dds_options(args: argparse.Namespace) -> None:
    """Before rclpy.init: the domain and discovery range the options ask for."""
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    if args.localhost_only:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def prepare_out(path: Path, overwrite: bool) -> Path:
    """Create the output folder; refuse a non-empty one (nothing is overwritten by surprise)."""
    if path.exists() and not path.is_dir():
        raise SuiteError(f"--out {path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise SuiteError(f"--out {path}: folder is not empty (pass --overwrite to replace its outputs)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".pnmpc-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise SuiteError(f"--out {path}: cannot write there: {exc.strerror}") from None
    return path
