"""The PNMPC controller: the QP against its closed form, the passivity constraint, fallbacks."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from conftest import CONFIG, write_yaml
from pnmpc_core.controller import (
    ControllerSettings,
    PassivitySettings,
    PnmpcController,
    load_controller_settings,
)
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, initial_task_pose, task_kinematics
from pnmpc_core.qp import SolverSettings
from pnmpc_core.reference import HoldReference, ReferenceSettings, make_reference
from pnmpc_core.task_space import task_dynamics


def _controller(model: RobotModel, **kw) -> PnmpcController:
    s = dataclasses.replace(ControllerSettings(deadline_s=0.0), **kw)
    return PnmpcController(model, s, make_reference(s.reference, model.layout, initial_task_pose(model)))


def _near_reference_state(model: RobotModel, rng: np.random.Generator, scale: float = 1e-3):
    """Close to the initial pose, slowly moving: no actuator limit can bind."""
    q, v = model.initial_state()
    q[7:] += rng.normal(0.0, scale, model.layout.n_q - 7)
    v = rng.normal(0.0, 10 * scale, model.layout.n_v)
    return q, v


def _closed_form_first_move(ctl: PnmpcController, td, x0: np.ndarray) -> np.ndarray:
    """Eq 22b, mended: U = -(B^T K B + W)^-1 B^T K A x0 over the stacked, blocked horizon.

    Built here by brute force (unit inputs through the recursion), not with the controller's
    condensing code.
    """
    n, Np, Ts = ctl.n, ctl.Np, ctl.Ts
    Ad, Bd = ctl.prediction_matrices(td)
    nx, nu = 2 * n, ctl.nu
    A_bar = np.zeros((Np * nx, nx))
    B_bar = np.zeros((Np * nx, nu))
    x = np.eye(nx)
    for j in range(Np):
        x = Ad @ x
        A_bar[j * nx : (j + 1) * nx] = x
    for col in range(nu):
        U = np.zeros(nu)
        U[col] = 1.0
        xj = np.zeros(nx)
        for j in range(Np):
            b = ctl.node_block[j]
            xj = Ad @ xj + Bd @ U[b * n : (b + 1) * n]
            B_bar[j * nx : (j + 1) * nx, col] = xj
    w = ctl.settings.weights
    K = np.zeros((nx, nx))
    K[:n, :n] = w.position * ctl.R
    K[n:, n:] = w.velocity * ctl.Lambda0
    K_bar = np.kron(np.eye(Np), Ts * K)
    if ctl.uses_terminal:  # V(x_Np) = 1/2 x^T blockdiag(R, Lambda) x
        K_bar[-nx:, -nx:][:n, :n] += ctl.R
        K_bar[-nx:, -nx:][n:, n:] += td.Lambda
    W_bar = np.zeros((nu, nu))
    for b, count in enumerate(ctl.blocks):
        W_bar[b * n : (b + 1) * n, b * n : (b + 1) * n] = Ts * count * w.input * np.linalg.inv(ctl.Lambda0)
    U = -np.linalg.solve(B_bar.T @ K_bar @ B_bar + W_bar, B_bar.T @ K_bar @ A_bar @ x0)
    return U[:n]


@pytest.mark.parametrize("variant", ["pnmpc", "nmpc"])
@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_unconstrained_qp_solution_equals_the_closed_form(model: RobotModel, variant: str, backend: str) -> None:
    ctl = _controller(
        model, variant=variant, solver=SolverSettings(backend=backend), reference=ReferenceSettings(kind="hold")
    )
    ctl.imposes_passivity = False  # the closed form has no inequality: switch the one row off
    rng = np.random.default_rng(10)
    for k in range(3):
        q, v = _near_reference_state(model, rng, scale=1e-5)  # small enough that no limit binds
        out = ctl.step(0.002 * k, q, v)
        assert not out.diagnostics.fallback
        assert not out.diagnostics.saturated
        td = task_dynamics(model, ctl.ws, q, v)
        du0 = _closed_form_first_move(ctl, td, np.concatenate([out.e, out.edot]))
        du0_qp = out.F - out.F_s
        tol = 1e-7 if backend == "daqp" else 1e-3
        assert np.linalg.norm(du0_qp - du0) <= tol * np.linalg.norm(du0)
        assert np.linalg.norm(du0) > 1e-3 * np.linalg.norm(out.F_s)  # the QP does change F_s


def test_terminal_law_satisfies_the_passivity_constraint_at_random_states(model: RobotModel) -> None:
    ctl = _controller(model, variant="passivity", passivity=PassivitySettings(rho=0.1, nu_p=0.0))
    rng = np.random.default_rng(11)
    for k in range(20):
        q, v = _near_reference_state(model, rng, scale=0.05)
        d = ctl.step(0.002 * k, q, v).diagnostics
        if not d.saturated:
            assert d.passivity_margin >= -1e-12 * d.passivity_scale
            # w = -K_d z exactly, so w^T z = -z^T K_d z < -rho z^T z
            assert d.supply_rate < 0


def test_passivity_constraint_holds_on_every_applied_input_of_the_paper_transient(model: RobotModel) -> None:
    """The first 0.6 s of eq 23 from the 0.2 m offset, controller and true plant in the loop."""
    from plant_sim.plant import PlantSettings
    from plant_sim.scenario.closed_loop import run_scenario
    from plant_sim.scenario.metrics import passivity_violations

    s = load_controller_settings(CONFIG / "controller.yaml")
    # A lightly damped stage cost (velocity weight 1), under which the optimiser pushes against the
    # constraint: with the default (10) it never binds on this scenario (docs/results.md).
    s = dataclasses.replace(
        s, deadline_s=0.0, passivity=PassivitySettings(rho=0.05), weights=dataclasses.replace(s.weights, velocity=1.0)
    )
    res = run_scenario(model, PlantSettings(), s, controller="pnmpc", duration_s=0.6)
    a = res.arrays
    assert passivity_violations(a) == 0
    assert res.metrics["fallback_samples"] == 0
    # Not vacuous: the constraint binds on some samples (margin ~ 0) and z is not zero.
    binding = np.abs(a["passivity_margin"]) <= 1e-6 * np.maximum(a["passivity_scale"], 1e-300)
    assert binding.sum() >= 1


def test_nonzero_nu_p_uses_cuts_and_still_holds(model: RobotModel) -> None:
    # F_s stays feasible only for nu_p <= 1 / lambda_max(K_d) ~ 4.7e-4 with the default gains
    ctl = _controller(model, passivity=PassivitySettings(rho=0.0, nu_p=2e-4, cuts=4))
    rng = np.random.default_rng(12)
    checked = 0
    for k in range(10):
        q, v = _near_reference_state(model, rng, scale=0.02)
        d = ctl.step(0.002 * k, q, v).diagnostics
        if not (d.fallback or d.saturated):
            assert d.passivity_margin >= -1e-9 * d.passivity_scale
            checked += 1
    assert checked >= 5


def test_solver_failure_falls_back_to_the_terminal_law_and_is_flagged(model: RobotModel) -> None:
    ctl = _controller(model, solver=SolverSettings(backend="osqp", max_iter=1, check_termination=1, polish=False))
    q, v = _near_reference_state(model, np.random.default_rng(13), scale=0.05)
    out = ctl.step(0.0, q, v)
    assert out.diagnostics.fallback
    assert "not solved" in out.diagnostics.fallback_reason
    td = task_dynamics(model, ctl.ws, q, v)
    tau_s = np.clip(td.J.T @ out.F_s - 20.0 * td.N.T @ (td.M @ v), -model.torque_limits, model.torque_limits)
    np.testing.assert_allclose(out.tau, tau_s, atol=1e-9)


def test_a_solve_past_its_deadline_falls_back(model: RobotModel) -> None:
    ctl = _controller(model, deadline_s=1e-9)
    q, v = _near_reference_state(model, np.random.default_rng(14))
    d = ctl.step(0.0, q, v).diagnostics
    assert d.fallback
    assert d.fallback_reason.startswith("deadline")


def test_bad_bias_input_is_rejected(model: RobotModel) -> None:
    ctl = _controller(model)
    q, v = model.initial_state()
    with pytest.raises(PnmpcError, match="bias d must be 36 finite values"):
        ctl.step(0.0, q, v, d=np.full(36, np.nan))


def test_model_output_gives_the_same_step_as_the_bias_formed_from_it(model: RobotModel) -> None:
    """step(y_m=...) forms d = y - y_m from its own task state: the same as passing that d."""
    from pnmpc_core.process_model import ProcessModel, bias

    q, v = _near_reference_state(model, np.random.default_rng(21))
    y_m = ProcessModel(model, 0.002).output(*_near_reference_state(model, np.random.default_rng(22)))
    pm = ProcessModel(model, 0.002)
    d = bias(model, pm.output(q, v), y_m)
    a, b = _controller(model), _controller(model)
    for _ in range(3):  # the bias filter's state follows along too
        ta, tb = a.step(0.0, q, v, d).tau, b.step(0.0, q, v, y_m=y_m).tau
        np.testing.assert_allclose(tb, ta, rtol=0, atol=1e-12 * np.abs(ta).max())
    with pytest.raises(PnmpcError, match="model output y_m must be 36 finite values"):
        b.step(0.0, q, v, y_m=np.zeros(5))
    with pytest.raises(PnmpcError, match="not both"):
        b.step(0.0, q, v, d, y_m=y_m)


def test_new_gains_act_from_the_next_step_as_if_configured_from_the_start(model: RobotModel) -> None:
    from pnmpc_core.controller import GainSettings

    g = GainSettings(omega=12.0, zeta=0.7, null_space_damping=5.0)
    q, v = _near_reference_state(model, np.random.default_rng(23))
    changed, fresh, old = _controller(model), _controller(model, gains=g), _controller(model)
    before = changed.step(0.0, q, v).tau
    changed.set_gains(g)
    after, want = changed.step(0.0, q, v).tau, fresh.step(0.0, q, v).tau
    np.testing.assert_allclose(after, want, rtol=0, atol=1e-9 * np.abs(want).max())
    assert np.abs(after - before).max() > 1e-3 * np.abs(before).max()  # and the change did change it
    np.testing.assert_allclose(old.step(0.0, q, v).tau, before, rtol=0, atol=1e-12 * np.abs(before).max())
    tight = _controller(model, passivity=PassivitySettings(rho=0.1))  # the default gains admit it
    with pytest.raises(PnmpcError, match="exclude the terminal law F_s itself"):
        tight.set_gains(GainSettings(omega=1e-3, zeta=1e-3, null_space_damping=1.0))


def test_controller_settings_errors_name_file_and_key(tmp_path) -> None:
    cases = [
        (
            {"horizon": 10, "blocking": [1, 3, 5]},
            "blocking: block lengths [1, 3, 5] must be >= 1 and sum to horizon = 10",
        ),
        ({"variant": "mpc"}, "variant: must be one of"),
        ({"gains": {"omega": -1.0}}, "gains.omega: must be positive"),
        ({"passivity": {"rho": 1.0, "nu_p": 1.0}}, "passivity.nu_p: 4 rho nu_p = 4 > 1"),
        ({"solver": {"backend": "cplex"}}, "solver.backend: must be one of"),
        ({"weights": {"inputs": 1.0}}, "weights.inputs: unknown key"),
    ]
    for data, msg in cases:
        path = write_yaml(tmp_path / "controller.yaml", data)
        with pytest.raises(PnmpcError, match=re.escape(f"{path}: {msg}")):
            load_controller_settings(path)


def test_rho_that_excludes_the_terminal_law_is_refused_at_start(model: RobotModel) -> None:
    with pytest.raises(PnmpcError, match="exclude the terminal law F_s itself"):
        _controller(model, passivity=PassivitySettings(rho=100.0))


def test_shipped_controller_config_loads_and_reference_starts_at_papers_offset(model: RobotModel) -> None:
    s = load_controller_settings(CONFIG / "controller.yaml")
    assert s.variant == "pnmpc"
    assert s.horizon == sum(s.blocking)
    ref = make_reference(s.reference, model.layout, initial_task_pose(model))
    mu_r, _mud_r, _mudd_r = ref.sample(np.array([0.0]))
    np.testing.assert_allclose(mu_r[0, 6:9], [0.4, 0.25 + 0.04 * np.sin(1.6), 0.5])
    ws = model.create_workspace()
    q, v = model.initial_state()
    task_kinematics(model, ws, q, v)
    assert np.linalg.norm(ws.mu[6:9] - mu_r[0, 6:9]) == pytest.approx(0.2, abs=1e-3)  # the 0.2 m offset
    # velocity and acceleration are the derivatives of the position
    h = 1e-6
    t = np.array([0.3])
    num_v = (ref.sample(t + h)[0] - ref.sample(t - h)[0]) / (2 * h)
    num_a = (ref.sample(t + h)[1] - ref.sample(t - h)[1]) / (2 * h)
    np.testing.assert_allclose(ref.sample(t)[1], num_v, atol=1e-6)
    np.testing.assert_allclose(ref.sample(t)[2], num_a, atol=1e-5)
    hold = HoldReference(model.layout, ws.mu)
    assert np.all(hold.sample(np.array([1.0]))[1] == 0.0)


def test_the_bias_filter_keeps_its_time_constant_when_only_some_samples_bring_a_bias(model: RobotModel) -> None:
    """The suite's controller in realtime answers some samples on a held bias (no y_m in yet):
    a bias sample then stands for every sample since the last one, and the estimate follows a
    step of the true bias as fast as when every sample brings its own."""
    every, half = _controller(model), _controller(model)
    n, Ts = every.n, every.Ts
    tau = every.settings.bias.filter_time_constant_s
    d = np.zeros(2 * n)
    d[n:] = 1e-3 * Ts  # an acceleration bias of 1e-3 on every task coordinate
    steps = round(2 * tau / Ts)
    for k in range(steps + 1):
        every.update_bias(d, k * Ts)
        if k % 2 == 0:
            half.update_bias(d, k * Ts)
    exact = 1e-3 * (1.0 - math.exp(-steps * Ts / tau))  # the continuous first-order response
    assert every.a_b[0] == pytest.approx(exact, rel=0.1)
    assert half.a_b[0] == pytest.approx(every.a_b[0], rel=0.05)  # one weight per bias sample: 23 % low
