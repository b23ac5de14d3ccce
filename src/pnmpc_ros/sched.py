"""SCHED_FIFO for a whole process, as ros2_control's controller manager asks for it."""

from __future__ import annotations

import os


def set_fifo_priority(priority: int) -> str | None:
    """Put every thread of this process (DDS's included) under SCHED_FIFO at ``priority``.

    Threads started later inherit the policy. Returns None, or why the kernel refused (no root
    or CAP_SYS_NICE, no realtime budget in this cgroup): the caller warns and runs on.
    """
    param = os.sched_param(priority)
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, param)
    except (OSError, AttributeError) as exc:
        return str(exc)
    return None
