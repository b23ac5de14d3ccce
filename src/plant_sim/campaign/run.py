"""Running a campaign on Dask: one task per run, rows written as they finish, resumable.

:func:`run_one` is the task: it rebuilds its run from the row alone, runs it and returns the row
with its outcome (a run that raises comes back as a row with status ``error``). The driver,
:func:`run_campaign`, submits every run the table lacks to a ``LocalCluster`` (one worker per
core by default) or to an existing scheduler, and appends each finished row; a task whose worker
died is recorded with status ``worker_died``. Killed at any moment and started again with the
same spec and folder, it runs only what the table lacks.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import socket
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel

from ..errors import PlantError
from ..scenario.closed_loop import run_scenario
from ..scenario.metrics import settling_time
from .sampling import campaign_rows, controller_settings, plant_settings, row_config
from .spec import CampaignSpec, SuccessCriteria
from .table import TableWriter, compact, done_ids, read_table

#: What a campaign's folder holds besides the table.
SPEC_FILE = "campaign.json"

RESULT_COLUMNS = (
    "status",  # ok | error | worker_died
    "error",
    "success",
    "diverged",
    "nonfinite",
    "limit_exceeded",
    "rms_m",
    "max_error_m",
    "initial_error_m",
    "settling_time_s",
    "fallback_samples",
    "passivity_violations",
    "passivity_binding_samples",
    "saturated_samples",
    "peak_joint_rate_rad_s",
    "peak_contact_force_n",
    "wall_time_s",
    "worker",
    "session",
)


@functools.lru_cache(maxsize=4)
def _model(path: str) -> RobotModel:
    """The robot model, built once per worker process for each robot config."""
    return RobotModel.from_yaml(path)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except ValueError:  # not on a Dask worker: a plain loop
        return f"{socket.gethostname()}:{os.getpid()}"


def _blank(row: dict[str, Any]) -> dict[str, Any]:
    out = dict(row)
    for c in RESULT_COLUMNS:
        out.setdefault(c, None)
    out.update(success=False, diverged=False, nonfinite=False, limit_exceeded=False, error="")
    return out


def outcome(
    arrays: dict[str, np.ndarray], metrics: dict[str, Any], model: RobotModel, criteria: SuccessCriteria
) -> dict[str, Any]:
    """A run's figures of merit and whether it succeeded (:class:`SuccessCriteria`)."""
    t = arrays["t"]
    err = np.linalg.norm(arrays["ee_position"] - arrays["ee_reference"], axis=1)
    steady = t >= criteria.steady_from_s - 1e-9
    finite = all(np.all(np.isfinite(arrays[k])) for k in ("q", "v", "tau", "ee_position"))
    rms = float(np.sqrt(np.mean(err[steady] ** 2))) if steady.any() else None
    settle = settling_time(t, err, criteria.settled_m)
    # the joints' position limits as the model has them (its q past the base's 7, in q's order)
    lower, upper = model.pin_model.lowerPositionLimit[7:], model.pin_model.upperPositionLimit[7:]
    q_joints = arrays["q"][:, 7:]
    beyond = bool(np.any(q_joints > upper) or np.any(q_joints < lower))
    rate = float(np.abs(arrays["v"][:, 6:]).max())
    limit_exceeded = beyond or rate > criteria.max_joint_rate_rad_s
    success = bool(
        finite and settle is not None and rms is not None and rms < criteria.rms_below_m and not limit_exceeded
    )
    return {
        "status": "ok",
        "success": success,
        "nonfinite": not finite,
        "limit_exceeded": limit_exceeded,
        "rms_m": rms,
        "max_error_m": float(err[steady].max()) if steady.any() else None,
        "initial_error_m": float(err[0]),
        "settling_time_s": settle,
        "fallback_samples": int(metrics["fallback_samples"]),
        "passivity_violations": int(metrics["passivity_violations"]),
        "passivity_binding_samples": metrics.get("passivity_binding_samples"),
        "saturated_samples": int(metrics["saturated_samples"]),
        "peak_joint_rate_rad_s": rate,
        "peak_contact_force_n": float(metrics["peak_contact_force_n"]),
    }


def run_one(row: dict[str, Any], criteria: dict[str, float]) -> dict[str, Any]:
    """The task: the run of ``row`` (rebuilt from the row alone), its row with the outcome.

    Never raises for what the run does: an exception is the row's ``status: error`` with its
    text (a diverging plant also sets ``diverged``).
    """
    wall0 = time.perf_counter()
    out = _blank(row)
    try:
        model = _model(str(row_config(row, "robot")))
        result = run_scenario(
            model,
            plant_settings(row),
            controller_settings(row),
            controller=row["controller"],
            duration_s=row["duration_s"],
            initial_velocity_seed=row["initial_velocity_seed"],
        )
        out.update(outcome(result.arrays, result.metrics, model, SuccessCriteria(**criteria)))
    except Exception as exc:  # the row records it; the campaign goes on
        out["status"] = "error"
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["diverged"] = isinstance(exc, PlantError) and "diverged" in str(exc)
        if not isinstance(exc, (PlantError, PnmpcError)):  # not one of ours: keep where it came from
            out["error"] += "\n" + "".join(traceback.format_exception(exc)[-3:])
    out["wall_time_s"] = time.perf_counter() - wall0
    out["worker"] = _worker_name()
    return out


def _criteria(spec: CampaignSpec) -> dict[str, float]:
    s = spec.success
    return {
        "settled_m": s.settled_m,
        "rms_below_m": s.rms_below_m,
        "steady_from_s": s.steady_from_s,
        "max_joint_rate_rad_s": s.max_joint_rate_rad_s,
    }


@dataclass
class CampaignResult:
    total: int
    already_done: int
    ran: int
    failed: int
    wall_time_s: float
    complete: bool


def prepare_folder(spec: CampaignSpec, out: Path) -> None:
    """Create ``out`` for the spec, or check that it holds a campaign of the same spec."""
    out.mkdir(parents=True, exist_ok=True)
    record = out / SPEC_FILE
    canonical = spec.canonical()
    if record.exists():
        try:
            held = json.loads(record.read_text())
        except (OSError, ValueError) as exc:
            raise PnmpcError(f"{record}: cannot be read ({exc}); not a campaign folder?") from None
        if held.get("digest") != spec.digest():
            raise PnmpcError(
                f"{out}: holds a campaign of another spec ({record}, digest {held.get('digest')}; "
                f"{spec.source or 'this spec'} has {spec.digest()}): give another --out"
            )
        return
    if any(out.iterdir()):
        raise PnmpcError(f"{out}: not empty and not a campaign folder (no {SPEC_FILE})")
    record.write_text(json.dumps({"digest": spec.digest(), "spec": canonical}, indent=2) + "\n")


def run_campaign(
    spec: CampaignSpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] = print,
) -> CampaignResult:
    """Run every run the table in ``out`` lacks; one Dask task each. Interrupt-safe."""
    prepare_folder(spec, out)
    wall0 = time.perf_counter()
    rows = campaign_rows(spec)
    done = done_ids(out)
    todo = [r for r in rows if r["run_id"] not in done]
    log(
        f"{len(rows)} runs ({spec.runs} plants x {len(spec.controllers)} controllers): {len(done)} in the table, "
        f"{len(todo)} to run"
    )
    failed = 0
    ran = 0
    if todo:
        ran, failed = _run_on_dask(
            spec, out, todo, workers=workers, scheduler=scheduler, on_progress=on_progress, log=log
        )
    complete = len(done_ids(out)) >= len(rows)
    if complete and len(list((out / "runs").glob("part-*.parquet"))) > 1:
        compact(out)
    return CampaignResult(len(rows), len(done), ran, failed, time.perf_counter() - wall0, complete)


def _run_on_dask(
    spec: CampaignSpec,
    out: Path,
    todo: list[dict[str, Any]],
    *,
    workers: int | None,
    scheduler: str | None,
    on_progress: Callable[[int, int], None] | None,
    log: Callable[[str], None],
) -> tuple[int, int]:
    import dask
    from distributed import Client, LocalCluster, as_completed
    from distributed.scheduler import KilledWorker

    session = uuid.uuid4().hex[:8]
    criteria = _criteria(spec)
    writer = TableWriter(out)
    ran = failed = 0
    # A task whose worker dies is not retried on another: it is recorded, and the campaign goes on.
    # Tasks are queued on the scheduler, not on the workers (the runs are long: nothing to gain
    # from a queue on the worker), so that a worker's death takes few runs with it.
    config = {
        "distributed.scheduler.allowed-failures": 0,
        "distributed.scheduler.worker-saturation": 1.0,
        "distributed.admin.tick.limit": "30s",
    }
    with dask.config.set(config):
        cluster = None
        if scheduler is None:
            n = workers or os.cpu_count() or 1
            try:
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            except Exception as exc:  # a worker process that could not start: one line, not Dask's traceback
                raise PnmpcError(
                    f"the LocalCluster of {n} workers did not start: {type(exc).__name__}: {exc}"
                ) from None
            log(f"LocalCluster: {n} worker{'s' if n > 1 else ''}, one thread each")
        try:
            with Client(cluster if cluster is not None else scheduler) as client:
                if cluster is None:
                    log(f"scheduler {scheduler}: {len(client.scheduler_info()['workers'])} workers")
                futures = {
                    client.submit(run_one, row, criteria, key=f"pnmpc-{spec.digest()}-{row['run_id']}", pure=False): row
                    for row in todo
                }
                try:
                    for future in as_completed(futures):
                        row = futures.pop(future)
                        try:
                            result = future.result()
                        except KilledWorker as exc:
                            result = _blank(row) | {"status": "worker_died", "error": f"KilledWorker: {exc}"}
                        except Exception as exc:  # anything else Dask hands back for the task
                            result = _blank(row) | {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
                        result["session"] = session
                        ran += 1
                        failed += result["status"] != "ok"
                        writer.add(result)
                        if on_progress is not None:
                            on_progress(ran, len(todo))
                finally:
                    writer.flush()
                    for f in futures:
                        f.cancel()
        finally:
            if cluster is not None:
                cluster.close()
    return ran, failed


def plain_loop(rows: list[dict[str, Any]], spec: CampaignSpec) -> list[dict[str, Any]]:
    """The same runs in this process, one after the other (what the benchmark compares with)."""
    criteria = _criteria(spec)
    return [run_one(r, criteria) for r in rows]


__all__ = ["CampaignResult", "outcome", "plain_loop", "read_table", "run_campaign", "run_one"]
