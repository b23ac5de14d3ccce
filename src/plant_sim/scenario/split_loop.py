"""The paper's scenario in split mode, offline: the PNMPC every few ticks, the servo at every tick.

The lockstep counterpart of ``pnmpc start --mode realtime --servo``: the plant and the servo run
at the loop period (the controller's sample time), the MPC solves every ``mpc_every`` ticks at
the state of that tick and hands its plan to the servo, which applies F_s(x) + du_plan(t) with
the actuator limits and the passivity constraint on every tick (pnmpc_core.servo). The process
model runs at every tick on the applied input, so the bias the MPC folds in at its samples is
the same one-sample d = y - y_m as in the full-rate loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from pnmpc_core.controller import ControllerSettings, PnmpcController
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.plan import Plan
from pnmpc_core.process_model import ProcessModel, bias
from pnmpc_core.reference import make_reference
from pnmpc_core.servo import Servo, ServoDiagnostics, ServoSettings

from ..errors import PlantError
from ..plant import Measurement, Plant, PlantSettings
from ..runner import run
from .closed_loop import ScenarioResult, add_tracking_arrays
from .metrics import scenario_metrics


@dataclass
class _LoopState:
    k: int = 0  # tick index
    plan: Plan | None = None  # the newest plan
    taken_at: float | None = None  # the first tick the newest plan was applied at (s)
    prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (q, v, tau) of the last tick
    in_flight: list[tuple[int, Plan]] = field(default_factory=list)  # (tick it arrives at, plan)


#: The most ticks between two MPC solves (the plan must still cover them: see the horizon).
MPC_EVERY_MAX = 200
#: The most ticks a plan may be held back on its way to the servo.
PLAN_DELAY_MAX = 200


def run_split_scenario(
    model: RobotModel,
    plant_settings: PlantSettings,
    controller_settings: ControllerSettings,
    *,
    mpc_every: int,
    duration_s: float,
    servo_settings: ServoSettings | None = None,
    plan_delay_ticks: tuple[int, int] = (0, 0),
    plan_delay_seed: int = 0,
    play_from: Literal["taken", "stamp"] = "taken",
    on_progress: Callable[[float], None] | None = None,
) -> ScenarioResult:
    """Run the split loop; arrays and metrics as ``pnmpc simulate`` writes them, plus the servo's
    per-tick ``plan_age_s``, ``stale`` and ``projected``.

    ``plan_delay_ticks`` (lo, hi): each plan reaches the servo that many ticks after its sample,
    drawn uniformly from lo..hi (seeded by ``plan_delay_seed``), as DDS and a busy controller
    deliver them in the suite; a plan older than the one held is dropped, as the plant does.
    ``play_from``: the servo counts a plan's blocks from the tick it first applies it (``taken``,
    the suite's servo) or from the plan's stamp (``stamp``, for comparison).
    """
    if not 1 <= mpc_every <= MPC_EVERY_MAX:
        raise PlantError(f"mpc_every = {mpc_every}: must be 1..{MPC_EVERY_MAX} ticks")
    lo, hi = plan_delay_ticks
    if not 0 <= lo <= hi <= PLAN_DELAY_MAX:
        raise PlantError(f"plan_delay_ticks = {plan_delay_ticks}: need 0 <= lo <= hi <= {PLAN_DELAY_MAX}")
    if play_from not in ("taken", "stamp"):
        raise PlantError(f"play_from = {play_from!r}: must be 'taken' or 'stamp'")
    rng = np.random.default_rng(plan_delay_seed)
    plant = Plant(model.description, plant_settings, joint_order=model.layout.joint_names)
    q0, v0 = model.initial_state()
    plant.reset(q0, v0)
    reference = make_reference(controller_settings.reference, model.layout, initial_task_pose(model))
    ctl = PnmpcController(model, controller_settings, reference)
    servo = Servo(model, controller_settings, reference, servo_settings)
    sws = servo.create_workspace()
    process = ProcessModel(model, controller_settings.sample_time_s)
    diags: list[ServoDiagnostics] = []
    solve_times: list[float] = []
    loop = _LoopState()

    def control(t: float, meas: Measurement) -> np.ndarray:
        q, v = meas.q(), meas.v()
        if loop.k % mpc_every == 0:
            d = None
            if loop.prev is not None:
                y_m = process.output(*process.predict(*loop.prev))
                d = bias(model, process.output(q, v), y_m)
            out = ctl.step(t, q, v, d)
            assert out.plan is not None
            loop.in_flight.append((loop.k + int(rng.integers(lo, hi + 1)), out.plan))
            loop.in_flight.sort(key=lambda a: a[0])
            solve_times.append(out.diagnostics.step_time_s)
        while loop.in_flight and loop.in_flight[0][0] <= loop.k:
            plan = loop.in_flight.pop(0)[1]
            if loop.plan is None or plan.t > loop.plan.t:
                loop.plan, loop.taken_at = plan, t
        so = servo.step(sws, t, q, v, loop.plan, taken_at=loop.taken_at if play_from == "taken" else None)
        diags.append(so.diagnostics)
        loop.prev = (q.copy(), v.copy(), so.tau.copy())
        loop.k += 1
        return so.tau

    wall0 = time.perf_counter()
    traj = run(
        plant,
        control,
        duration_s=duration_s,
        control_period_s=controller_settings.sample_time_s,
        on_progress=on_progress,
    )
    wall = time.perf_counter() - wall0
    arrays = traj.arrays()
    add_tracking_arrays(model, controller_settings, reference, arrays)
    for name in ("supply_rate", "passivity_margin", "passivity_scale", "plan_age_s"):
        arrays[name] = np.array([getattr(d, name) for d in diags])
    for name in ("stale", "projected", "saturated", "constraint_imposed", "infeasible"):
        arrays[name] = np.array([getattr(d, name) for d in diags])
    arrays["fallback"] = arrays["stale"]
    arrays["mpc_step_time_s"] = np.asarray(solve_times)
    metrics = scenario_metrics(arrays, controller=f"{controller_settings.variant} split (MPC every {mpc_every})")
    metrics["wall_time_s"] = wall
    metrics["realtime_factor"] = float(arrays["t"][-1] / wall) if wall > 0 else None
    metrics["tracked_arm"] = controller_settings.reference.arm
    metrics["mpc_every"] = mpc_every
    metrics["plan_delay_ticks"] = [lo, hi]
    metrics["play_from"] = play_from
    metrics["servo_projections"] = int(arrays["projected"].sum())
    metrics["servo_infeasible"] = int(arrays["infeasible"].sum())
    metrics["plan_age_max_s"] = float(np.nanmax(arrays["plan_age_s"]))
    return ScenarioResult(arrays=arrays, metrics=metrics, wall_time_s=wall)
