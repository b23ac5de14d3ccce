"""Writing a run's outputs: the URDF, trajectory.npz, metrics.json and the figures, the same for
every source of a run (``pnmpc simulate``, ``pnmpc start --out``, ``pnmpc plot``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pnmpc_core.model import RobotModel, kinetic_energy, momentum_world

from .figures import overview_figure, paper_figure, storage_figure


def conservation(model: RobotModel, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    ws = model.create_workspace()
    E = np.array([kinetic_energy(model, ws, qk, vk) for qk, vk in zip(q, v, strict=True)])
    P = [momentum_world(model, ws, qk, vk) for qk, vk in zip(q, v, strict=True)]
    L = np.array([p[0] for p in P])
    H = np.array([p[1] for p in P])

    def rel(x: np.ndarray) -> np.ndarray:
        x0 = x[0]
        scale = np.linalg.norm(x0) if np.ndim(x0) else abs(x0)
        diff = np.linalg.norm(x - x0, axis=1) if x.ndim == 2 else np.abs(x - x0)
        return diff / scale if scale > 0 else diff

    return {"kinetic energy": rel(E), "linear momentum": rel(L), "angular momentum": rel(H)}


def write_run(out: Path, model: RobotModel, arrays: dict[str, np.ndarray], metrics: dict, title: str) -> dict:
    metrics = dict(metrics)
    (out / "robot.urdf").write_text(model.urdf)
    np.savez_compressed(out / "trajectory.npz", allow_pickle=True, **arrays)
    if metrics["controller"] == "zero":  # coasting: momentum and energy must be conserved
        drift = conservation(model, arrays["q"], arrays["v"])
        for key, series in drift.items():
            metrics[f"{key.replace(' ', '_')}_max_relative_drift"] = float(series.max())
        overview_figure(arrays, model.layout, out / "overview.png", title=title, conservation=drift)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    if metrics["controller"] != "zero":
        paper_figure(arrays, model.layout, out / "tracking.png", title=title, arm=metrics["tracked_arm"])
        storage_figure(arrays, out / "passivity.png", title=title)
    return metrics
