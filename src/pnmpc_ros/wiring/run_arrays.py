"""A run recorded as messages (by the start script, or in a bag) turned into the arrays of
``pnmpc simulate``, so the same metrics and figures come out of every source."""

from __future__ import annotations

from typing import Any

import numpy as np

from pnmpc_core.model import RobotModel, task_kinematics

from . import messages as m
from . import topology as topo

DIAG_FLOATS = ("V", "supply_rate", "passivity_margin", "passivity_scale")


def run_topics(arm: str) -> dict[str, topo.Topic]:
    """The topics a run is made of, by the key :func:`run_arrays` expects them under."""
    return {
        "js": topo.JOINT_STATES,
        "odom": topo.BASE_ODOM,
        "ee": topo.ee_pose_topic(arm),
        "contact": topo.CONTACT,
        "cmd": topo.COMMAND,
        "ref": topo.REFERENCE_TOPIC,
        "diag": topo.DIAGNOSTICS,
    }


def run_arrays(model: RobotModel, msgs: dict[str, list[Any]], arm: str) -> tuple[dict[str, np.ndarray], int]:
    """Arrays per sample (every sample whose messages are all there, matched by stamp; a
    repeated sample counts once), and how many samples were incomplete."""
    lay = model.layout
    rec: dict[str, dict[int, Any]] = {}
    for key, seq in msgs.items():
        rec[key] = {}
        for msg in seq:
            rec[key].setdefault(m.from_stamp(msg.header.stamp), msg)
    rec["diag"] = {k: {kv.key: kv.value for kv in msg.status[0].values} for k, msg in rec.get("diag", {}).items()}
    stamps = sorted(rec.get("js", {}))
    # The reference comes as windows; each point is stamped by its window (overlapping windows
    # hold the same values for a sample: they are computed from its integer stamp).
    refs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for start in sorted(rec.get("ref", {})):
        msg = rec["ref"][start]
        mu, mud, _ = m.parse_reference(lay, msg)
        refs.update((ns, (mu[j], mud[j])) for j, ns in enumerate(m.reference_stamps(msg)))
    need = ("odom", "ee", "contact", "cmd", "diag")
    full = [ns for ns in stamps if ns in refs and all(ns in rec.get(k, {}) for k in need)]
    pos = lay.ee_position_slice(lay.arm_index(arm))
    out: dict[str, list[Any]] = {
        k: []
        for k in (
            "t",
            "q",
            "v",
            "tau",
            "contact_force",
            "ee_position",
            "ee_reference",
            "ee_velocity_reference",
            "fallback",
            "solve_time_s",
            "step_time_s",
            "constraint_imposed",
            *DIAG_FLOATS,
        )
    }
    for ns in full:
        q, v = m.state_from_msgs(lay, rec["js"][ns], rec["odom"][ns])
        mu_r, mud_r = refs[ns]
        p = rec["ee"][ns].pose.position
        f = rec["contact"][ns].wrench.force
        d = rec["diag"][ns]
        out["t"].append(ns * 1e-9)
        out["q"].append(q)
        out["v"].append(v)
        out["tau"].append(m.parse_command(lay, rec["cmd"][ns]))
        out["contact_force"].append([f.x, f.y, f.z])
        out["ee_position"].append([p.x, p.y, p.z])
        out["ee_reference"].append(mu_r[pos])
        out["ee_velocity_reference"].append(mud_r[pos])
        out["fallback"].append(d.get("fallback") == "True")
        out["constraint_imposed"].append(d.get("constraint_imposed") == "True")
        out["solve_time_s"].append(float(d.get("solve_time_ms", "nan")) * 1e-3)
        out["step_time_s"].append(float(d.get("step_time_ms", "nan")) * 1e-3)
        for k in DIAG_FLOATS:
            out[k].append(float(d.get(k, "nan")))
    arrays = {k: np.asarray(v) for k, v in out.items()}
    ws = model.create_workspace()
    ee_vel = np.zeros((len(full), 3))
    for i, (q, v) in enumerate(zip(arrays["q"], arrays["v"], strict=True)):
        task_kinematics(model, ws, q, v)
        ee_vel[i] = ws.mudot[pos]
    arrays["ee_velocity"] = ee_vel
    return arrays, len(stamps) - len(full)
