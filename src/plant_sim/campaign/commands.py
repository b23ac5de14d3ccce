"""``pnmpc campaign``: load the spec, run what the table lacks, write the report (the CLI in
pnmpc_ros only parses the arguments and draws the progress bar)."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from pathlib import Path
from types import FrameType

from pnmpc_core.errors import PnmpcError

from .report import write_report
from .run import run_campaign
from .sampling import replay
from .spec import load_spec
from .table import read_table


def _terminate(_sig: int, _frame: FrameType | None) -> None:
    raise KeyboardInterrupt  # SIGTERM as Ctrl-C: the rows finished so far are written


def campaign(
    spec_path: str,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    replay_id: str | None = None,
    runs: int | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> int:
    """Run the campaign of ``spec_path`` in ``out`` (or print a row's replay command); 0 once
    the table is complete. ``log`` takes the progress lines (default: stderr)."""
    _log = log or _stderr
    spec = load_spec(spec_path, runs=runs)
    if replay_id is not None:
        table = read_table(out)
        rows = [] if table is None else [r for r in table.to_pylist() if r["run_id"] == replay_id]
        if not rows:
            raise PnmpcError(f"--replay {replay_id}: no such run in {out}")
        print(replay(rows[0], out / "replay"))
        return 0
    signal.signal(signal.SIGTERM, _terminate)
    try:
        result = run_campaign(spec, out, workers=workers, scheduler=scheduler, on_progress=on_progress, log=_log)
    except KeyboardInterrupt:  # the rows so far are in the table: report them, then stop
        if read_table(out) is not None:
            _log(f"interrupted; wrote {write_report(spec, out)} from the rows so far")
        raise
    _log(
        f"ran {result.ran} runs in {result.wall_time_s:.1f} s ({result.failed} failed); "
        f"table: {result.already_done + result.ran} of {result.total} runs"
    )
    report = write_report(spec, out)
    _log(f"wrote {report}")
    return 0 if result.complete else 1


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)
