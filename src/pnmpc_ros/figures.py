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
        ax.plot(t, ee[:, 0, i], label=c)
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
