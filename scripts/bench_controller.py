#!/usr/bin/env python3
"""Time one PNMPC step (linearise, build and update the QP, solve) and check its accuracy.

Usage: python scripts/bench_controller.py [--horizons 5 10 20 40] [--duration 1.0] [--casadi]

1. Records the states of a real closed-loop run of the paper's scenario (the MuJoCo plant, the
   default PNMPC), from the 0.2 m offset: the transient, where the limits bind, and tracking.
2. For each horizon, replays those states through a fresh controller, pinned to one core and
   one BLAS thread, and reports median and p99 of the whole step and of the QP solve; first
   the steps alone, three passes, as a loop runs them, then each step followed by the checks
   below (which leave the next step colder caches).
3. Accuracy: every sampled QP is solved again by OSQP (the project's tuned settings) and by
   Clarabel (interior point, tight tolerances); the applied u_0 = F_s + du_0 of each is
   compared with DAQP's (exact, active set).
4. With --casadi: the same QPs through CasADi's Opti + IPOPT, as a do-mpc user would write
   them (the anchor), timed per solve.

A figure, not a test: these machines are noisy.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

# One BLAS thread: set before numpy loads its BLAS.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np

from bench_machine import describe
from plant_sim.plant import PlantSettings
from plant_sim.scenario.closed_loop import run_scenario
from pnmpc_core.controller import ControllerSettings, PnmpcController, even_blocking, load_controller_settings
from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.qp import INF, OsqpSolver, SolverSettings
from pnmpc_core.reference import make_reference


def record_states(model: RobotModel, settings: ControllerSettings, duration: float):
    res = run_scenario(model, PlantSettings(), settings, controller="pnmpc", duration_s=duration)
    a = res.arrays
    return list(zip(a["t"], a["q"], a["v"], a["bias"], strict=True))


def percentiles(x: list[float]) -> tuple[float, float]:
    arr = np.asarray(x) * 1e3
    return float(np.median(arr)), float(np.percentile(arr, 99))


def clarabel_solve(H, g, A, lo, hi):
    import clarabel
    import scipy.sparse as sp

    fin_hi = hi < INF / 2
    fin_lo = lo > -INF / 2
    Aineq = np.vstack([A[fin_hi], -A[fin_lo]])
    b = np.concatenate([hi[fin_hi], -lo[fin_lo]])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-11
    solver = clarabel.DefaultSolver(
        sp.csc_matrix(np.triu(H)), g, sp.csc_matrix(Aineq), b, [clarabel.NonnegativeConeT(len(b))], s
    )
    sol = solver.solve()
    return np.array(sol.x)


class CasadiQp:
    """The QP as a do-mpc/CasADi user writes it: Opti, parameters, IPOPT."""

    def __init__(self, nu: int, m: int) -> None:
        import casadi as ca

        self.ca = ca
        opti = ca.Opti()
        self.x = opti.variable(nu)
        self.H = opti.parameter(nu, nu)
        self.g = opti.parameter(nu)
        self.A = opti.parameter(m, nu)
        self.lo = opti.parameter(m)
        self.hi = opti.parameter(m)
        opti.minimize(0.5 * ca.mtimes([self.x.T, self.H, self.x]) + ca.dot(self.g, self.x))
        opti.subject_to(opti.bounded(self.lo, ca.mtimes(self.A, self.x), self.hi))
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-10, "sb": "yes"})
        self.opti = opti

    def solve(self, H, g, A, lo, hi):
        o = self.opti
        o.set_value(self.H, H)
        o.set_value(self.g, g)
        o.set_value(self.A, A)
        o.set_value(self.lo, np.maximum(lo, -1e19))
        o.set_value(self.hi, np.minimum(hi, 1e19))
        return np.array(o.solve().value(self.x)).ravel()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", type=int, nargs="+", default=[5, 10, 20, 40])
    ap.add_argument("--duration", type=float, default=1.0, help="seconds of the paper scenario to sample")
    ap.add_argument("--casadi", action="store_true", help="also time CasADi + IPOPT (pip install casadi)")
    ap.add_argument("--casadi-samples", type=int, default=60)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    cfg = default_config_dir()
    model = RobotModel.from_yaml(cfg / "robot.yaml")
    base = dataclasses.replace(load_controller_settings(cfg / "controller.yaml"), deadline_s=0.0)
    print(f"machine: {describe()}, numpy {np.__version__}")
    print("load average (1, 5, 15 min): {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    print(f"recording {args.duration:g} s of the paper scenario ...", flush=True)
    states = record_states(model, base, args.duration)
    mu0 = initial_task_pose(model)
    print(f"{len(states)} states; one core\n")
    print(
        "| Np | blocking | step median (ms) | step p99 (ms) | DAQP solve median (ms) | DAQP solve p99 (ms) "
        "| OSQP solve median / p99 (ms) | OSQP not solved | OSQP u_0 rel. err. max (median) "
        "| Clarabel u_0 rel. err. max |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    cpu_lines: list[str] = []
    alone_lines: list[str] = []
    for Np in args.horizons:
        s = dataclasses.replace(base, horizon=Np, blocking=even_blocking(Np))
        # The steps alone first, as a control loop runs them: nothing else between two steps
        # (below, every step is followed by OSQP, Clarabel and CasADi on its QP, which evict the
        # caches the next step finds warm in a loop). Three passes over the states.
        lone = PnmpcController(model, s, make_reference(s.reference, model.layout, mu0))
        lone_wall, lone_cpu = [], []
        for _ in range(3):
            for k, (t, q, v, d) in enumerate(states):
                w0, c0 = time.perf_counter(), time.thread_time()
                lone.step(float(t), q, v, d if k else None)
                lone_cpu.append(time.thread_time() - c0)
                lone_wall.append(time.perf_counter() - w0)
        (wm, wp), (cm_, cp_) = percentiles(lone_wall), percentiles(lone_cpu)
        alone_lines.append(
            f"Np = {Np}, the steps alone (3 x {len(states)}): median {wm:.3f} ms, p99 {wp:.3f} ms "
            f"(CPU {cm_:.3f} / {cp_:.3f} ms)"
        )
        ctl = PnmpcController(model, s, make_reference(s.reference, model.layout, mu0))
        osqp_s = SolverSettings(
            backend="osqp",
            eps_abs=base.solver.eps_abs,
            eps_rel=base.solver.eps_rel,
            max_iter=base.solver.max_iter,
            polish=base.solver.polish,
        )
        osqp = OsqpSolver(np.ones((ctl.nu, ctl.nu), bool), ctl.A_mask, osqp_s)
        steps, solves, err_osqp, err_cl, osqp_t, cpu = [], [], [], [], [], []
        osqp_fail = 0
        casadi = CasadiQp(ctl.nu, ctl.A_mask.shape[0]) if (args.casadi and Np == 10) else None
        casadi_t, casadi_err = [], []
        for k, (t, q, v, d) in enumerate(states):
            c0 = time.thread_time()
            out = ctl.step(float(t), q, v, d if k else None)
            cpu.append(time.thread_time() - c0)
            dg = out.diagnostics
            steps.append(dg.step_time_s)
            solves.append(dg.solve_time_s)
            if ctl.last_qp is None or dg.fallback:
                continue
            H, g, A, lo, hi = ctl.last_qp
            n = ctl.n
            u_exact = out.F  # the applied task force, from DAQP
            scale = np.linalg.norm(u_exact)
            r = osqp.solve(H, g, A, lo, hi, time_limit_s=0.0)
            if r.solved:
                err_osqp.append(np.linalg.norm(out.F_s + ctl.T_blk @ r.x[:n] - u_exact) / scale)
                osqp_t.append(r.solve_time_s)
            else:
                osqp_fail += 1
            if k % 5 == 0:
                xc = clarabel_solve(H, g, A, lo, hi)
                err_cl.append(np.linalg.norm(out.F_s + ctl.T_blk @ xc[:n] - u_exact) / scale)
            if casadi is not None and len(casadi_t) < args.casadi_samples and k % 5 == 0:
                t0 = time.perf_counter()
                xi = casadi.solve(H, g, A, lo, hi)
                casadi_t.append(time.perf_counter() - t0)
                casadi_err.append(np.linalg.norm(out.F_s + ctl.T_blk @ xi[:n] - u_exact) / scale)
        sm, sp99 = percentiles(steps)
        qm, qp99 = percentiles(solves)
        eo = np.asarray(err_osqp)
        om, op99 = percentiles(osqp_t)
        print(
            f"| {Np} | {list(s.blocking)} | {sm:.3f} | {sp99:.3f} | {qm:.3f} | {qp99:.3f} "
            f"| {om:.3f} / {op99:.3f} | {osqp_fail} of {osqp_fail + len(eo)} | {eo.max():.1e} ({np.median(eo):.1e}) "
            f"| {max(err_cl):.1e} |",
            flush=True,
        )
        cm_, cp_ = percentiles(cpu)
        cpu_lines.append(f"Np = {Np}: step CPU time median {cm_:.3f} ms, p99 {cp_:.3f} ms")
        if casadi_t:
            cm, cp = percentiles(casadi_t)
            print(
                f"\nCasADi Opti + IPOPT, Np = {Np}, {len(casadi_t)} of the same QPs: "
                f"median {cm:.2f} ms, p99 {cp:.2f} ms, "
                f"u_0 rel. err. max {max(casadi_err):.1e}; PNMPC step median is {cm / sm:.0f}x faster\n"
            )
            alone_lines[-1] += f"; {cm / wm:.0f}x faster than CasADi + IPOPT's median"
    # CPU time of the step's thread: on a shared machine, the wall figures above also hold the
    # time other processes had the core.
    print("\n".join(cpu_lines))
    print("\n".join(alone_lines))
    print("load average at the end (1, 5, 15 min): {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
