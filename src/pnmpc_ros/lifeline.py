"""A started process ends with the process that started it.

The start script runs every node (and the ``--record`` recorder) in a session of its own, so a
Ctrl-C at the terminal reaches the script alone and the script stops them in order. If the script
itself is killed outright (SIGKILL, the OOM killer), nothing would stop them: they would run on,
and keep the ROS domain busy. So the script puts its pid in the child's environment
(:data:`PARENT_PID_VAR`), and the child, first thing, calls :func:`die_with_parent`: the kernel
sends it SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``, Linux), and if the parent is
already gone (it died between the fork and the prctl) the child leaves at once.

The death signal follows the parent *thread* that forked the child: the start script starts its
processes from its main thread, which lives until the script exits.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

#: The pid of the process that started this one, set by the start script in the child's environment.
PARENT_PID_VAR = "PNMPC_PARENT_PID"
#: Set by the start script for a node: the file descriptor a refusal to start is written to instead
#: of stderr, so that the script reports the refusal itself, once.
ERROR_FD_VAR = "PNMPC_ERROR_FD"
#: What stops a node or the script: Ctrl-C and SIGTERM.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_parent: list[int] = []  # the start script's pid, once die_with_parent has read it


def child_env(env: dict[str, str]) -> dict[str, str]:
    """``env`` for a process this one starts, naming this process as the parent to die with."""
    return {**env, PARENT_PID_VAR: str(os.getpid())}


def die_with_parent(name: str, sig: signal.Signals = signal.SIGTERM) -> None:
    """When started by the start script (:data:`PARENT_PID_VAR` set): get ``sig`` when the parent
    dies, and exit at once (status 0, a line on stderr naming ``name``) if it has died already.
    Run by hand (the variable unset), nothing changes. Call it after the handler of ``sig`` is
    installed, before any slow work."""
    expected = os.environ.pop(PARENT_PID_VAR, None)  # not passed on to what this process starts
    if not expected or not expected.isdigit():
        return
    _parent[:] = [int(expected)]
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            err = ctypes.get_errno()
            print(f"{name}: warning: prctl(PR_SET_PDEATHSIG) failed: {os.strerror(err)}", file=sys.stderr)
    # After the prctl: a parent that dies from now on sends the signal; one that died before has
    # left this process to another parent (init, or a subreaper).
    if orphaned():
        print(f"{name}: the start script (pid {expected}) is gone; exiting", file=sys.stderr, flush=True)
        os._exit(0)


def orphaned() -> bool:
    """Has the start script that started this process died? (False when run by hand.) Then
    nobody waits for a clean exit: the process may skip its shutdown (rcl's context shutdown was
    seen to take 2-3 s when the script's participant died outright)."""
    return bool(_parent) and os.getppid() != _parent[0]
