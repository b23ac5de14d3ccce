"""SCHED_FIFO for a whole process, as ros2_control's controller manager asks for it."""

from __future__ import annotations

import os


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
