"""A progress bar for long runs: drawn on a terminal, silent when output is not one."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """``with ProgressBar("simulate") as bar: bar.update(fraction)``."""

    def __init__(self, label: str, *, stream: TextIO | None = None, width: int = 32) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self._start = time.monotonic()
        self._last_draw = 0.0

    def update(self, fraction: float) -> None:
        if not self.enabled:
            return
        fraction = min(max(fraction, 0.0), 1.0)
        now = time.monotonic()
        if now - self._last_draw < 0.1 and fraction < 1.0:  # redraw at most 10 times a second
            return
        self._last_draw = now
        filled = round(self.width * fraction)
        elapsed = now - self._start
        eta = f"{elapsed * (1.0 - fraction) / fraction:6.1f}s" if fraction > 0 else "   --"
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}%  {elapsed:6.1f}s  eta {eta}")
        self.stream.flush()

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
