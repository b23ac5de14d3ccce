#!/usr/bin/env python3
"""Campaign throughput: runs per hour on 1 and 2 Dask workers, and Dask's overhead per run
against a plain loop of the same runs.

Usage: python scripts/bench_campaign.py [--spec config/campaign.yaml] [--plants 4] [--duration 3]
       [--overhead-runs 12] [--json out.json]

1. Cost of one run per controller: the first plants of the spec, each controller, in a plain
   loop in this process (median wall per run).
2. Runs per hour: the same runs as ``pnmpc campaign`` does them (a LocalCluster, one task per
   run, rows written to Parquet), with 1 and then 2 workers, cluster start-up counted apart.
3. Overhead: cheap runs (F_s, 0.5 s) in a plain loop and on a 1-worker cluster, interleaved A/B;
   the overhead per run is (cluster wall - loop wall) / runs, start-up excluded, and is compared
   with the wall of a 10 s PNMPC run.
A figure, not a test: print ``uptime``'s load average beside it (the machine is shared).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# One BLAS thread, as Dask's nanny gives its workers (distributed.nanny.pre-spawn-environ): set
# before numpy loads its BLAS, so that the plain loop and the workers compute alike. (A 1 s PNMPC
# run with OpenBLAS's default threads took 14 s instead of 1.9 s on this machine at load 9.)
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

from bench_machine import describe
from plant_sim.campaign.run import plain_loop, run_campaign
from plant_sim.campaign.sampling import campaign_rows
from plant_sim.campaign.spec import CampaignSpec, load_spec
from plant_sim.campaign.table import read_table
from pnmpc_core.description import default_config_dir


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f}"


def _campaign(spec: CampaignSpec, workers: int) -> dict[str, Any]:
    """A whole campaign in a fresh folder; wall with and without the cluster's start-up."""
    with tempfile.TemporaryDirectory() as tmp:
        started: list[float] = []
        t0 = time.perf_counter()

        def log(text: str) -> None:
            if text.startswith("LocalCluster"):
                started.append(time.perf_counter())

        result = run_campaign(spec, Path(tmp) / "c", workers=workers, log=log)
        wall = time.perf_counter() - t0
        table = read_table(Path(tmp) / "c")
        in_tasks = sum(table.column("wall_time_s").to_pylist()) if table is not None else 0.0
    start_up = (started[0] - t0) if started else 0.0
    runs = result.ran
    return {
        "workers": workers,
        "runs": runs,
        "wall_s": wall,
        "start_up_s": start_up,
        "runs_per_hour": 3600.0 * runs / (wall - start_up),
        "in_tasks_s": in_tasks,
        "load": _load(),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(default_config_dir() / "campaign.yaml"))
    ap.add_argument("--plants", type=int, default=4, help="plants per throughput campaign (each by every controller)")
    ap.add_argument("--duration", type=float, default=None, help="simulated s per run (default: the spec's)")
    ap.add_argument("--overhead-runs", type=int, default=12)
    ap.add_argument("--reps", type=int, default=3, help="A/B repetitions of the overhead measurement")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    spec = load_spec(args.spec)
    duration = args.duration or spec.duration_s
    steady = min(spec.success.steady_from_s, 0.5 * duration)
    base = dataclasses.replace(
        spec, runs=args.plants, duration_s=duration, success=dataclasses.replace(spec.success, steady_from_s=steady)
    )
    object.__setattr__(base, "source", spec.source)
    out: dict[str, Any] = {"machine": f"{platform.node()}: {describe()}", "python": sys.version.split()[0]}
    print(f"machine: {out['machine']}, load {_load()}", flush=True)

    # 1. one run per controller, plain loop (the first plant)
    rows = campaign_rows(dataclasses.replace(base, runs=1))
    per = {}
    for r in plain_loop(rows, base):
        per[r["controller"]] = r["wall_time_s"]
        print(f"  {r['controller']:>10}: {r['wall_time_s']:.2f} s wall for {duration:g} s ({r['status']})", flush=True)
    out["one_run_wall_s"] = per
    out["one_run_load"] = _load()
    out["duration_s"] = duration

    # 2. throughput with 1 and 2 workers
    if not args.skip_throughput:
        out["throughput"] = []
        for workers in (1, 2):
            t = _campaign(base, workers)
            out["throughput"].append(t)
            print(
                f"  {workers} worker(s): {t['runs']} runs in {t['wall_s']:.1f} s (start-up {t['start_up_s']:.1f} s): "
                f"{t['runs_per_hour']:.0f} runs/h, load {t['load']}",
                flush=True,
            )

    # 3. Dask overhead per run: cheap runs, plain loop vs 1-worker cluster, interleaved
    cheap = dataclasses.replace(
        base,
        runs=args.overhead_runs,
        controllers=("passivity",),
        duration_s=0.5,
        success=dataclasses.replace(base.success, steady_from_s=0.25),
    )
    object.__setattr__(cheap, "source", spec.source)
    cheap_rows = campaign_rows(cheap)
    loops, dasks, inside = [], [], []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        plain_loop(cheap_rows, cheap)
        loops.append(time.perf_counter() - t0)
        d = _campaign(cheap, 1)
        dasks.append(d["wall_s"] - d["start_up_s"])
        inside.append(d["wall_s"] - d["start_up_s"] - d["in_tasks_s"])
    n = len(cheap_rows)
    # Two estimates: against the plain loop (A/B, each at its best of the reps: the least
    # disturbed by the machine's other load), and within the campaign itself (its wall less the
    # time the tasks measured inside the worker: scheduling, transfer, the Parquet rows).
    ab = (min(dasks) - min(loops)) / n
    within = statistics.median(inside) / n
    ten = per.get("pnmpc", 0.0) * 10.0 / duration
    out["overhead"] = {
        "runs": n,
        "loop_wall_s": loops,
        "dask_wall_s": dasks,
        "dask_outside_tasks_s": inside,
        "per_run_ab_s": ab,
        "per_run_within_s": within,
        "pnmpc_10s_run_wall_s": ten,
        "load": _load(),
    }
    print(
        f"  overhead per run, {n} cheap runs x {args.reps}: loop {min(loops):.2f} s (best), 1-worker cluster "
        f"{min(dasks):.2f} s (best): {1e3 * ab:.0f} ms per run; within the campaign {1e3 * within:.0f} ms per run"
        + (f"; a 10 s PNMPC run takes {ten:.1f} s wall here ({100 * max(ab, within) / ten:.2f} %)" if ten else "")
        + f", load {_load()}",
        flush=True,
    )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
