"""The start script with a short stall limit, and optionally a main thread that hangs, for the tests.

python stalled_start.py STALL_S [--hang] -- ARGS...

Runs ``pnmpc start ARGS`` with :data:`pnmpc_ros.start.script.STALL_S` set to STALL_S. With
--hang, the script's watch blocks for good once the run is up ("nodes up" printed), as a call
into rclpy that never returns would: the watchdog must end the script, with the stacks.
"""

from __future__ import annotations

import sys
import threading

from pnmpc_ros.start import script


def _hang_once_up(poll):  # type: ignore[no-untyped-def]
    def hanging_poll(self):  # type: ignore[no-untyped-def]
        if self.up:
            threading.Event().wait()  # never set
        return poll(self)

    return hanging_poll


def main() -> int:
    sep = sys.argv.index("--")
    own, args = sys.argv[1:sep], sys.argv[sep + 1 :]
    script.STALL_S = float(own[0])
    if "--hang" in own:
        script.Run.poll = _hang_once_up(script.Run.poll)  # type: ignore[method-assign]
    return script.main(args)


if __name__ == "__main__":
    sys.exit(main())
