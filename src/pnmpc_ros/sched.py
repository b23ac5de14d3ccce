"""SCHED_FIFO and CPU affinity for a whole process, as ros2_control's controller manager asks for
the one and a realtime partition of the cores the other."""

from __future__ import annotations

import os

from .errors import SuiteError


def set_fifo_priority(priority: int, *, reset_on_fork: bool = False) -> str | None:
    """Put every thread of this process (DDS's included) under SCHED_FIFO at ``priority``.

    Threads started later inherit the policy; with ``reset_on_fork``, processes started later do
    not (they begin on the normal scheduler and ask for their own). Returns None, or why the
    kernel refused (no root or CAP_SYS_NICE, no realtime budget in this cgroup): the caller warns
    and runs on.
    """
    param = os.sched_param(priority)
    policy = os.SCHED_FIFO | (os.SCHED_RESET_ON_FORK if reset_on_fork else 0)
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(tid), policy, param)
    except (OSError, AttributeError) as exc:
        return str(exc)
    return None


def parse_cpu_list(text: str) -> frozenset[int]:
    """The CPUs of a list as Linux writes them ("1", "0,2", "1-3"; "" is none); SuiteError naming
    the part that is not one, or a CPU this machine does not have."""
    cpus: set[int] = set()
    n = os.cpu_count() or 1
    for part in (p.strip() for p in text.split(",")) if text.strip() else ():
        lo, sep, hi = part.partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise SuiteError(f"{part!r} is not a CPU number or a range of them (like 1 or 0-3)") from None
        if first < 0 or last < first:
            raise SuiteError(f"{part!r} is not a CPU number or a range of them (like 1 or 0-3)")
        if last >= n:
            raise SuiteError(f"CPU {last} does not exist: this machine has CPUs 0-{n - 1}")
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


def cpu_list_text(cpus: frozenset[int] | set[int]) -> str:
    """``cpus`` as Linux lists them, runs joined: {0, 1, 2, 5} is "0-2,5"."""
    runs: list[list[int]] = []
    for c in sorted(cpus):
        if runs and c == runs[-1][1] + 1:
            runs[-1][1] = c
        else:
            runs.append([c, c])
    return ",".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)


def set_cpu_affinity(cpus: frozenset[int]) -> str | None:
    """Run every thread of this process (DDS's included) on ``cpus`` only; threads and processes
    started later inherit it. Returns None, or why the kernel refused (CPUs outside this
    process's cpuset): the caller warns and runs on every CPU it had."""
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(tid), cpus)
    except OSError as exc:
        return str(exc)
    return None
