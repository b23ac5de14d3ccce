"""The machine a benchmark ran on, for the line each benchmark prints first.

The same benchmark differs by 2x between two of our VMs (an Intel Xeon on 2026-12-12/15, an
AMD EPYC on 2026-12-21, docs/performance.md), and ``platform`` names neither: the CPU model
comes from /proc/cpuinfo.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (Linux), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe() -> str:
    """CPU model, cores and Python: 'AMD EPYC (x86_64), 2 cores, Python 3.11.7'."""
    return f"{cpu_model()} ({platform.machine()}), {os.cpu_count()} cores, Python {platform.python_version()}"
