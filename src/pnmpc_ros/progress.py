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
        self._last = -1.0

    def update(self, fraction: float) -> None:
        if not self.enabled:
            return
        fraction = min(max(fraction, 0.0), 1.0)
        if fraction - self._last < 0.005 and fraction < 1.0:
            return
        self._last = fraction
        filled = int(round(self.width * fraction))
        elapsed = time.monotonic() - self._start
        eta = elapsed * (1.0 - fraction) / fraction if fraction > 0 else float("nan")
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}%  {elapsed:6.1f}s  eta {eta:6.1f}s")
        self.stream.flush()

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
