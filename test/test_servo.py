"""The servo (pnmpc_core.servo): the PNMPC's input at the loop rate from a plan.

- with a fresh plan at every tick it is the full-rate controller, to 1e-9;
- with a stale plan (or none) it is F_s alone, and says so;
- its applied input never violates eq 15 (randomised states and plans, hypothesis);
- in the offline split loop (MPC every 4th tick, servo at every tick) it tracks the paper's
  scenario to the controller's own targets, with the limits enforced;
- a late plan is played from the tick it is taken: with plans 1-4 ticks late it tracks as lockstep.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from conftest import CONFIG, random_state
from plant_sim.plant import Measurement, Plant, load_plant_settings
from plant_sim.runner import run
from plant_sim.scenario.split_loop import run_split_scenario
from pnmpc_core.control_computer import ControlComputer
from pnmpc_core.controller import ControllerSettings, PassivitySettings, PnmpcController, load_controller_settings
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, initial_task_pose, mass_matrix
from pnmpc_core.plan import Plan
from pnmpc_core.qp import DaqpSolver, SolverSettings
from pnmpc_core.reference import make_reference
from pnmpc_core.safety import safe_damping_torque
from pnmpc_core.servo import Servo, ServoSettings, project_box_halfspace

#: An applied input violates eq 15 when its margin is below this fraction of its terms' size:
#: the project's one definition (plant_sim.scenario.metrics.passivity_violations).
VIOLATION_REL = 1e-9


@pytest.fixture(scope="module")
def settings() -> ControllerSettings:
    # No deadline: the comparison must not depend on how busy the machine is.
    return dataclasses.replace(load_controller_settings(CONFIG / "controller.yaml"), deadline_s=0.0)


def _ball_settings(model: RobotModel, settings: ControllerSettings) -> ControllerSettings:
    """rho, nu_p > 0 that still admit F_s: K_d - nu_p K_d^2 >= rho I."""
    probe = PnmpcController(model, settings, make_reference(settings.reference, model.layout, initial_task_pose(model)))
    k = np.linalg.eigvalsh(probe.K_d)
    nu_p = 0.5 / k[-1]
    rho = 0.25 * k[0]
    return dataclasses.replace(settings, passivity=PassivitySettings(rho=rho, nu_p=nu_p, cuts=4))


def _pair(model: RobotModel, settings: ControllerSettings) -> tuple[PnmpcController, Servo]:
    ref = make_reference(settings.reference, model.layout, initial_task_pose(model))
    return PnmpcController(model, settings, ref), Servo(model, settings, ref)


def test_plan_maps_each_node_to_its_block_and_ends_with_the_horizon() -> None:
    plan = Plan(t=1.0, sample_time_s=0.002, blocking=(1, 3, 6), du=np.zeros((3, 2)), a_b=np.zeros(2))
    blocks = [plan.block_at(1.0 + 0.002 * j) for j in range(11)]
    assert blocks == [0, 1, 1, 1, 2, 2, 2, 2, 2, 2, None]
    assert plan.block_at(1.0 + 0.0005) == 0  # between nodes: the block of the node before
    assert plan.block_at(0.999) is None
    with pytest.raises(PnmpcError, match="du must be 3 blocks"):
        Plan(t=0.0, sample_time_s=0.002, blocking=(1, 3, 6), du=np.zeros((2, 2)), a_b=np.zeros(2))


def test_servo_with_a_fresh_plan_at_every_tick_is_the_full_rate_controller(model: RobotModel, settings) -> None:
    """Along the full-rate loop's transient (the limits reached, eq 15 imposed), the servo given
    each sample's plan at that sample's state gives the controller's input."""
    ctl, servo = _pair(model, settings)
    ws = servo.create_workspace()
    computer = ControlComputer(model, ctl)
    plant = Plant(model.description, load_plant_settings(CONFIG / "plant.yaml"), joint_order=model.layout.joint_names)
    plant.reset(*model.initial_state())
    gaps: list[float] = []
    at_limit: list[bool] = []

    def control(t: float, meas: Measurement) -> np.ndarray:
        q, v = meas.q(), meas.v()
        tau = computer(t, q, v)
        assert ctl.last is not None
        so = servo.step(ws, t, q, v, ctl.last.plan)
        gaps.append(float(np.max(np.abs(so.tau - tau))))
        at_limit.append(bool(np.any(np.abs(tau) >= model.torque_limits * (1 - 1e-6))))
        return tau

    run(plant, control, duration_s=0.4, control_period_s=settings.sample_time_s)
    assert any(at_limit)  # the comparison covers the limits
    assert max(gaps) <= 1e-9
    assert ws.stale_ticks == 0
    assert ws.ticks == len(gaps)


def test_servo_reproduces_the_controller_at_random_states_and_mends_only_its_violations(
    model: RobotModel, settings
) -> None:
    """Near the scenario's start (joints perturbed, moving): where the controller's applied input
    meets eq 15 the servo's is the same to 1e-9; where clipping took the controller's out of it
    (a fallback to F_s beyond the limits), the servo's meets it."""
    rng = np.random.default_rng(3)
    ctl, servo = _pair(model, settings)
    ws = servo.create_workspace()
    q0, _ = model.initial_state()
    same = mended = 0
    for _ in range(40):
        q = q0.copy()
        q[7:] += rng.normal(0.0, 0.3, model.layout.n_q - 7)
        v = rng.normal(0.0, rng.uniform(0.01, 1.0), model.layout.n_v)
        t = float(rng.uniform(0.0, 5.0))
        out = ctl.step(t, q, v)
        so = servo.step(ws, t, q, v, out.plan)
        np.testing.assert_allclose(so.F_s, out.F_s, rtol=0, atol=1e-9)
        d, sd = out.diagnostics, so.diagnostics
        if d.passivity_margin >= -VIOLATION_REL * d.passivity_scale:
            np.testing.assert_allclose(so.tau, out.tau, rtol=0, atol=1e-9)
            assert not sd.projected
            same += 1
        else:
            assert sd.projected
            assert sd.infeasible or sd.passivity_margin >= -VIOLATION_REL * sd.passivity_scale
            mended += 1
    assert same >= 20


def test_servo_with_a_stale_plan_gives_F_s_and_counts_it(model: RobotModel, settings) -> None:
    rng = np.random.default_rng(4)
    ctl, servo = _pair(model, settings)
    law = PnmpcController(model, dataclasses.replace(settings, variant="passivity"), ctl.reference)
    ws = servo.create_workspace()
    q, _ = model.initial_state()
    q[7:] += rng.normal(0.0, 0.1, model.layout.n_q - 7)
    v = rng.normal(0.0, 0.05, model.layout.n_v)
    ctl.a_b = rng.normal(0.0, 0.01, model.layout.n_task)
    plan = ctl.step(0.5, q, v).plan
    assert plan is not None
    assert np.abs(plan.du).max() > 0
    assert np.abs(plan.a_b).max() > 0
    law.a_b = plan.a_b.copy()  # F_s with the plan's bias estimate
    for t, reason in ((0.5 + plan.horizon_s, "older than its horizon"), (0.4, "from the future")):
        so = servo.step(ws, t, q, v, plan)
        ref = law.step(t, q, v)
        assert so.diagnostics.stale
        assert reason in so.diagnostics.stale_reason
        assert not so.diagnostics.projected  # F_s meets eq 15 by itself (K_d >= rho I)
        np.testing.assert_allclose(so.tau, ref.tau, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(so.du, 0.0)
    assert servo.step(ws, 0.5, q, v, None).diagnostics.stale_reason == "no plan"
    assert ws.stale_ticks == 3
    assert ws.counts_by_reason == {"plan older than its horizon": 1, "plan from the future": 1, "no plan": 1}
    # one tick short of the horizon the plan's last block still applies
    so = servo.step(ws, 0.5 + plan.horizon_s - 0.5 * plan.sample_time_s, q, v, plan)
    assert not so.diagnostics.stale
    assert so.diagnostics.block == len(plan.blocking) - 1


def test_servo_takes_a_shorter_plan_age_limit_from_its_settings(model: RobotModel, settings) -> None:
    ref = make_reference(settings.reference, model.layout, initial_task_pose(model))
    servo = Servo(model, settings, ref, ServoSettings(max_plan_age_s=0.004))
    ws = servo.create_workspace()
    q, v = model.initial_state()
    plan = Plan(t=0.0, sample_time_s=0.002, blocking=settings.blocking, du=np.zeros((3, 18)), a_b=np.zeros(18))
    assert not servo.step(ws, 0.002, q, v, plan).diagnostics.stale
    assert servo.step(ws, 0.004, q, v, plan).diagnostics.stale


def test_a_late_plan_is_played_from_the_tick_it_is_taken_and_goes_stale_by_its_stamp(
    model: RobotModel, settings
) -> None:
    """Taken three ticks after its stamp, a plan applies its first block first (not the block its
    stamp points to), and it still goes stale one horizon after its stamp."""
    ref = make_reference(settings.reference, model.layout, initial_task_pose(model))
    servo = Servo(model, settings, ref)
    ws = servo.create_workspace()
    q, v = model.initial_state()
    Ts, n = 0.002, model.layout.n_task
    du = np.arange(1.0, 4.0)[:, None] * np.ones((3, n))  # block b has du = b + 1
    plan = Plan(t=0.0, sample_time_s=Ts, blocking=(1, 3, 6), du=du, a_b=np.zeros(n))
    taken = 3 * Ts
    blocks = [servo.step(ws, taken + j * Ts, q, v, plan, taken_at=taken).diagnostics.block for j in range(7)]
    assert blocks == [0, 1, 1, 1, 2, 2, 2]  # by the stamp alone: [1, 2, 2, 2, 2, 2, 2]
    assert [servo.step(ws, taken + j * Ts, q, v, plan).diagnostics.block for j in range(2)] == [1, 2]
    so = servo.step(ws, taken, q, v, plan, taken_at=taken)
    np.testing.assert_array_equal(so.du, du[0])
    assert servo.step(ws, plan.horizon_s, q, v, plan, taken_at=taken).diagnostics.stale
    assert ws.counts_by_reason == {"plan older than its horizon": 1}


@pytest.mark.parametrize(("play_from", "tracks"), [("taken", True), ("stamp", False)])
def test_split_loop_with_plans_one_to_four_ticks_late_tracks_when_each_is_played_from_when_it_is_taken(
    model: RobotModel, settings, play_from: str, tracks: bool
) -> None:
    """The suite's servo gets its plans 1-4 ticks after their samples (DDS, a busy controller).
    Played from their stamps, a late plan's first moves are never applied, and its later blocks
    act on a state they were not planned for: the loop then tracks 50x worse than lockstep (and
    diverges for longer delays). Played from the tick it is taken, it tracks as lockstep does."""
    split = dataclasses.replace(settings, blocking=(2, 2, 6))  # scripts/bench_suite.py's split blocks at 500 Hz
    plant = load_plant_settings(CONFIG / "plant.yaml")
    m = run_split_scenario(
        model, plant, split, mpc_every=1, duration_s=3.0, plan_delay_ticks=(1, 4), play_from=play_from
    ).metrics
    assert m["passivity_violations"] == 0
    assert m["servo_infeasible"] == 0
    if tracks:
        assert m["rms_position_error_m"] <= 1e-5  # lockstep: 0.0051 mm
        assert m["settling_time_s"] is not None
        assert m["settling_time_s"] <= 1.0
    else:
        assert m["rms_position_error_m"] > 1e-4


@pytest.mark.parametrize("ball", [False, True], ids=["half-space (nu_p = 0)", "ball (rho, nu_p > 0)"])
@given(seed=st.integers(0, 2**32 - 1), du_scale=st.floats(1e-3, 1e3), age=st.floats(0.0, 0.0199))
def test_servo_applied_input_never_violates_passivity(model: RobotModel, settings, ball, seed, du_scale, age) -> None:
    cs = _ball_settings(model, settings) if ball else settings
    _, servo = _pair(model, cs)
    ws = servo.create_workspace()
    rng = np.random.default_rng(seed)
    q, v = random_state(model, rng)
    v *= rng.uniform(0.0, 0.2)
    n = model.layout.n_task
    plan = Plan(
        t=1.0,
        sample_time_s=cs.sample_time_s,
        blocking=cs.blocking,
        du=rng.normal(0.0, du_scale, (len(cs.blocking), n)),
        a_b=rng.normal(0.0, 0.1, n),
    )
    so = servo.step(ws, 1.0 + age, q, v, plan)
    d = so.diagnostics
    assert not d.stale
    assert np.all(np.abs(so.tau) <= model.torque_limits)
    if not d.infeasible:
        assert d.passivity_margin >= -VIOLATION_REL * d.passivity_scale
        assert ws.violations == 0
    else:  # not even the nearest torque within the limits meets it (F_s itself is out of them):
        assert d.saturated  # the safe command, which can only take energy out
        np.testing.assert_allclose(
            so.tau, safe_damping_torque(mass_matrix(model, model.create_workspace(), q), v, model.torque_limits)
        )


def test_servo_projects_only_an_input_that_violates_and_counts_it(model: RobotModel, settings) -> None:
    """Holding the start pose while moving slowly (nothing near a limit): du = 2 (z^T K_d z / z^T z) z
    gives w^T z = z^T K_d z > 0, a violation, which is projected onto w^T z = 0; -du is left alone."""
    cs = dataclasses.replace(settings, reference=dataclasses.replace(settings.reference, kind="hold"))
    _, servo = _pair(model, cs)
    ws = servo.create_workspace()
    q, _ = model.initial_state()
    v = 1e-3 * np.random.default_rng(6).normal(size=model.layout.n_v)
    n = model.layout.n_task
    z = servo.step(ws, 0.0, q, v, None).edot
    du = 2.0 * float(z @ servo.K_d @ z) / float(z @ z) * z
    for sign, projected in ((+1.0, True), (-1.0, False)):
        plan = Plan(t=0.0, sample_time_s=0.002, blocking=(1, 3, 6), du=np.tile(sign * du, (3, 1)), a_b=np.zeros(n))
        so = servo.step(ws, 0.0, q, v, plan)
        d = so.diagnostics
        assert not d.saturated
        assert d.projected is projected
        assert d.passivity_margin >= -VIOLATION_REL * d.passivity_scale
        if projected:  # onto the boundary, not past it
            assert abs(d.passivity_margin) <= 1e-9 * d.passivity_scale
    assert ws.projections == 1


@given(seed=st.integers(0, 2**32 - 1))
def test_box_halfspace_projection_is_the_nearest_feasible_point(seed) -> None:
    """Against DAQP on min |(y - x) / lim|^2 over the box and the half-space."""
    rng = np.random.default_rng(seed)
    m = 8
    lim = rng.uniform(0.5, 5.0, m)
    x = rng.normal(0.0, 4.0, m)
    a = rng.normal(size=m)
    a[rng.random(m) < 0.2] = 0.0
    if not a.any():
        a[0] = 1.0
    b = float(rng.normal(0.0, 2.0))
    y, feasible = project_box_halfspace(x, lim, a, b)
    s_min = -np.abs(a) @ lim  # the least a^T y in the box
    assert feasible == (s_min <= b)
    assert np.all(np.abs(y) <= lim)
    if not feasible:
        return
    assert a @ y <= b + 1e-9 * (1 + abs(b))
    W = np.diag(1.0 / lim**2)
    A = np.vstack([np.eye(m), a])
    lo = np.r_[-lim, -1e30]
    hi = np.r_[lim, b]
    res = DaqpSolver(SolverSettings()).solve(W, -W @ x, A, lo, hi, time_limit_s=0.0)
    assert res.solved
    assert res.x is not None
    np.testing.assert_allclose(y, res.x, rtol=0, atol=1e-7 * lim.max())


def test_split_loop_with_the_mpc_at_a_quarter_of_the_servo_rate_tracks_the_paper_scenario(
    model: RobotModel, settings
) -> None:
    """Plant and servo every 2 ms, the MPC every 8 ms (125 Hz): eq 23's targets, limits enforced."""
    plant = load_plant_settings(CONFIG / "plant.yaml")
    m = run_split_scenario(model, plant, settings, mpc_every=4, duration_s=3.0).metrics
    assert m["rms_position_error_m"] <= 1e-4
    assert m["settling_time_s"] is not None
    assert m["settling_time_s"] <= 1.0
    assert m["passivity_violations"] == 0
    assert m["fallback_samples"] == 0  # the plan was never stale
    assert m["servo_infeasible"] == 0
    assert m["peak_joint_torque_nm"] <= 50.0 + 1e-9
    assert m["peak_base_force_n"] <= 100.0 + 1e-9
    assert m["peak_joint_torque_nm"] == pytest.approx(50.0)  # they bound in the transient
    assert m["plan_age_max_s"] == pytest.approx(0.006)
