"""Figures of a run, in the spirit of the paper's Figs 3-4/6.

Built on matplotlib's object API with the Agg canvas (no display, no pyplot state), from
the arrays of ``trajectory.npz``, so a recorded run can be plotted the same way.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pnmpc_core.euler import euler132_from_rotation
from pnmpc_core.model import TaskLayout, base_rotation


def _joint_subset(dof: int) -> list[int]:
    """The paper plots joints 3-5 (0-based 2..4); a shorter arm shows all its joints."""
    return [2, 3, 4] if dof >= 5 else list(range(dof))


def overview_figure(
    arrays: dict[str, np.ndarray],
    layout: TaskLayout,
    path: str | Path,
    *,
    title: str,
    conservation: dict[str, np.ndarray] | None = None,
) -> Path:
    """Base motion, the first arm's end effector and joints 3-5, torques, contact force."""
    t = arrays["t"]
    q, v, tau = arrays["q"], arrays["v"], arrays["tau"]
    ee = arrays["ee_position"]
    arm_q, arm_v = layout.arm_q[0], layout.arm_v[0]
    dof = arm_q.stop - arm_q.start
    sub = _joint_subset(dof)
    arm = layout.arm_names[0]

    fig = Figure(figsize=(13, 10), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 2)
    fig.suptitle(title)

    ax = axes[0, 0]
    for i, c in enumerate("xyz"):
        ax.plot(t, q[:, i], label=c)
    ax.set(title="spacecraft position R_c", xlabel="t (s)", ylabel="m")
    ax.legend()

    ax = axes[0, 1]
    euler = np.array([euler132_from_rotation(base_rotation(qk)) for qk in q])
    for i in range(3):
        ax.plot(t, np.degrees(euler[:, i]), label=f"a{i + 1}")
    ax.set(title="spacecraft attitude (1-3-2 Euler)", xlabel="t (s)", ylabel="deg")
    ax.legend()

    ax = axes[1, 0]
    for i, c in enumerate("xyz"):
        ax.plot(t, ee[:, i], label=c)
    ax.set(title=f"{arm} end-effector position (world)", xlabel="t (s)", ylabel="m")
    ax.legend()

    ax = axes[1, 1]
    for k in sub:
        ax.plot(t, q[:, arm_q.start + k], label=f"joint {k + 1}")
    ax.set(title=f"{arm} joint angles", xlabel="t (s)", ylabel="rad")
    ax.legend()

    ax = axes[2, 0]
    for k in sub:
        ax.plot(t, v[:, arm_v.start + k], label=f"joint {k + 1}")
    ax.set(title=f"{arm} joint rates", xlabel="t (s)", ylabel="rad/s")
    ax.legend()

    ax = axes[2, 1]
    for k in sub:
        ax.plot(t, tau[:, arm_v.start + k], label=f"joint {k + 1}")
    ax.plot(t, np.linalg.norm(tau[:, 0:3], axis=1), "k--", label="|F_c| (N)")
    ax.set(title="applied joint torques and base force", xlabel="t (s)", ylabel="N m, N")
    ax.legend()

    ax = axes[3, 0]
    if conservation:
        for name, series in conservation.items():
            ax.semilogy(t, np.maximum(np.abs(series), 1e-17), label=name)
        ax.set(title="relative drift of conserved quantities", xlabel="t (s)", ylabel="|x - x0| / |x0|")
        ax.legend()
    else:
        ax.set_axis_off()

    ax = axes[3, 1]
    f = arrays["contact_force"]
    for i, c in enumerate("xyz"):
        ax.plot(t, f[:, i], label=f"f_{c}")
    ax.set(title="contact force on the sliding end effector (world)", xlabel="t (s)", ylabel="N")
    ax.legend()

    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


def paper_figure(
    arrays: dict[str, np.ndarray], layout: TaskLayout, path: str | Path, *, title: str, arm: str = "left"
) -> Path:
    """The paper's Figs 3, 4 and 6 (A-H) for one run."""
    t = arrays["t"]
    p, r = arrays["ee_position"], arrays["ee_reference"]
    vel, vref = arrays["ee_velocity"], arrays["ee_velocity_reference"]
    a_idx = layout.arm_index(arm)
    arm_q, arm_v = layout.arm_q[a_idx], layout.arm_v[a_idx]
    sub = _joint_subset(arm_q.stop - arm_q.start)
    fig = Figure(figsize=(13, 12), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots(4, 2)
    fig.suptitle(title)
    for i, c in enumerate("xyz"):
        (line,) = ax[0, 0].plot(t, p[:, i], label=c)
        ax[0, 0].plot(t, r[:, i], "--", color=line.get_color(), lw=0.8)
    ax[0, 0].set(title=f"(A) {arm} end-effector position (solid) and reference (dashed)", xlabel="t (s)", ylabel="m")
    ax[0, 0].legend()
    for k, (i, c) in enumerate(((0, "x"), (1, "y"))):
        a = ax[0, 1] if k == 0 else ax[1, 0]
        a.plot(t, 1e3 * (p[:, i] - r[:, i]))
        a.set(title=f"({'BC'[k]}) tracking error in {c}", xlabel="t (s)", ylabel="mm")
        a.set_yscale("symlog", linthresh=1e-3)
        a.grid(True, which="both", lw=0.3)
    for i, c in enumerate("xyz"):
        (line,) = ax[1, 1].plot(t, vel[:, i], label=c)
        ax[1, 1].plot(t, vref[:, i], "--", color=line.get_color(), lw=0.8)
    ax[1, 1].set(title="(D) end-effector velocity (solid) and reference (dashed)", xlabel="t (s)", ylabel="m/s")
    ax[1, 1].legend()
    for k in sub:
        ax[2, 0].plot(t, arrays["q"][:, arm_q.start + k], label=f"joint {k + 1}")
        ax[2, 1].plot(t, arrays["v"][:, arm_v.start + k], label=f"joint {k + 1}")
        ax[3, 0].plot(t, arrays["tau"][:, arm_v.start + k], label=f"joint {k + 1}")
    ax[2, 0].set(title="(E) joint angles", xlabel="t (s)", ylabel="rad")
    ax[2, 1].set(title="(F) joint rates", xlabel="t (s)", ylabel="rad/s")
    ax[3, 0].set(title="(G) joint torques (applied)", xlabel="t (s)", ylabel="N m")
    for a in (ax[2, 0], ax[2, 1], ax[3, 0]):
        a.legend()
    f = arrays["contact_force"]
    for i, c in enumerate("xyz"):
        ax[3, 1].plot(t, f[:, i], label=f"f_{c}")
    ax[3, 1].set(title="(H) end-effector contact force (world)", xlabel="t (s)", ylabel="N")
    ax[3, 1].legend()
    return _save(fig, path)


def storage_figure(arrays: dict[str, np.ndarray], path: str | Path, *, title: str) -> Path:
    """V, the supply rate w^T z and the passivity margin; solve times and fallbacks."""
    t = arrays["t"]
    fig = Figure(figsize=(12, 8), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots(2, 2)
    fig.suptitle(title)
    ax[0, 0].semilogy(t, np.maximum(arrays["V"], 1e-16))
    ax[0, 0].set(title="storage function V = 1/2 edot' Lambda edot + 1/2 e' R e", xlabel="t (s)", ylabel="J")
    ax[0, 1].plot(t, arrays["supply_rate"])
    ax[0, 1].set(title="supply rate w' z (applied input)", xlabel="t (s)", ylabel="W")
    ax[0, 1].set_yscale("symlog", linthresh=1e-6)
    ax[1, 0].plot(t, arrays["passivity_margin"])
    ax[1, 0].axhline(0.0, color="k", lw=0.5)
    ax[1, 0].set(title="passivity margin (-rho z'z - nu_p w'w) - w'z  (>= 0 holds)", xlabel="t (s)", ylabel="W")
    ax[1, 0].set_yscale("symlog", linthresh=1e-6)
    ax[1, 1].plot(t, 1e3 * arrays["solve_time_s"], lw=0.6, label="QP solve")
    ax[1, 1].plot(t, 1e3 * arrays["step_time_s"], lw=0.6, label="whole step")
    fb = arrays["fallback"].astype(bool)
    if fb.any():
        ax[1, 1].plot(t[fb], 1e3 * arrays["step_time_s"][fb], "rx", label="fallback to F_s")
    ax[1, 1].set(title="controller time per sample", xlabel="t (s)", ylabel="ms")
    ax[1, 1].set_yscale("log")
    ax[1, 1].legend()
    return _save(fig, path)


def comparison_figure(runs: dict[str, dict[str, np.ndarray]], path: str | Path, *, title: str) -> Path:
    """The paper's Figs 5 and 7: tracking errors of every variant, x and y, and the norm."""
    fig = Figure(figsize=(12, 10), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots(3, 1)
    fig.suptitle(title)
    for name, a in runs.items():
        t = a["t"]
        d = a["ee_position"] - a["ee_reference"]
        ax[0].plot(t, 1e3 * d[:, 0], label=name, lw=0.9)
        ax[1].plot(t, 1e3 * d[:, 1], label=name, lw=0.9)
        ax[2].semilogy(t, np.maximum(1e3 * np.linalg.norm(d, axis=1), 1e-6), label=name, lw=0.9)
    ax[0].set(title="(A) tracking error in x", xlabel="t (s)", ylabel="mm")
    ax[1].set(title="(B) tracking error in y", xlabel="t (s)", ylabel="mm")
    ax[2].set(title="position error norm", xlabel="t (s)", ylabel="mm")
    ax[2].axhline(1.0, color="k", lw=0.5, ls="--")
    for a in ax[:2]:
        a.set_yscale("symlog", linthresh=1e-3)
        a.grid(True, which="both", lw=0.3)
    for a in ax:
        a.legend()
    return _save(fig, path)
