"""A run recorded as messages (by the start script, or in a bag) turned into the arrays of
``pnmpc simulate``, so the same metrics and figures come out of every source."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from pnmpc_core.model import RobotModel, task_kinematics

from . import messages as m
from . import topology as topo
from .authority import CommandAuthority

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


#: What a message that cannot be used raises when it is parsed: MessageError from the parsers, the
#: rest from fields a malformed message lacks or holds in the wrong form (an empty status list).
UNUSABLE = (m.MessageError, ValueError, TypeError, IndexError, KeyError, AttributeError, OverflowError)


def missing_samples(t: np.ndarray) -> int:
    """Samples absent between the first and the last of ``t`` (s), on the grid of its most common
    spacing: those a reader lost whole (a flood of messages, a starved process), which no
    incomplete count can name, since none of their messages came."""
    if len(t) < 3:
        return 0
    step = float(np.median(np.diff(t)))
    return round(float(t[-1] - t[0]) / step) + 1 - len(t)


def _by_stamp(seq: list[Any]) -> dict[int, list[Any]]:
    """Every message of one topic, by its header stamp, in the order they came."""
    out: dict[int, list[Any]] = {}
    for msg in seq:
        try:
            ns = m.from_stamp(msg.header.stamp)
        except UNUSABLE:
            continue
        out.setdefault(ns, []).append(msg)
    return out


def _first(candidates: list[Any], parse: Callable[[Any], Any]) -> Any | None:
    """What ``parse`` makes of the first of ``candidates`` it can use (None if of none): a sample's
    repeats and a message the plant refused (a malformed command with the same stamp) are skipped."""
    for msg in candidates:
        try:
            return parse(msg)
        except UNUSABLE:
            continue
    return None


def _diag_values(msg: Any) -> dict[str, str]:
    """The controller's status of a /diagnostics message, its numbers checked; ValueError if
    it has none (an empty status list) or a number does not parse."""
    ours = [st for st in msg.status if st.name == topo.CONTROLLER] or list(msg.status[:1])
    if not ours:
        raise ValueError("no status")
    d = {kv.key: kv.value for kv in ours[0].values}
    for k in ("solve_time_ms", "step_time_ms", *DIAG_FLOATS):
        float(d.get(k, "nan"))
    return d


def run_arrays(
    model: RobotModel, msgs: dict[str, list[Any]], arm: str, authority: CommandAuthority | None = None
) -> tuple[dict[str, np.ndarray], int]:
    """Arrays per sample (every sample whose messages are all there and usable, matched by
    stamp; a repeated sample counts once, and of several messages for one stamp the first usable
    one is taken), and how many samples were incomplete (a /joint_states stamp left out because
    a message is missing or none of its messages could be used). With the run's ``authority``, a
    command the controller did not sign is not usable: the one the plant applied is taken."""
    lay = model.layout
    authority = authority if authority is not None else CommandAuthority()

    def command(msg: Any) -> np.ndarray:
        why = authority.verify(msg)
        if why:
            raise m.MessageError(why)
        return m.parse_command(lay, msg)

    rec = {key: _by_stamp(seq) for key, seq in msgs.items()}
    stamps = sorted(rec.get("js", {}))
    # The reference comes as windows; each point is stamped by its window (overlapping windows
    # hold the same values for a sample: they are computed from its integer stamp).
    refs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for start in sorted(rec.get("ref", {})):
        for msg in rec["ref"][start]:
            try:
                mu, mud, _ = m.parse_reference(lay, msg)
                points = m.reference_stamps(msg)
            except UNUSABLE:
                continue
            refs.update((ns, (mu[j], mud[j])) for j, ns in enumerate(points))
            break

    def sample(ns: int) -> dict[str, Any] | None:
        """One sample's values, or None if a message is missing or unusable."""
        if ns not in refs:
            return None
        got: dict[str, Any] = {}
        for key in ("odom", "ee", "contact", "cmd", "diag"):
            if not rec.get(key, {}).get(ns):
                return None
        got["state"] = _first(
            [(js, od) for js in rec["js"][ns] for od in rec["odom"][ns]],
            lambda pair: m.state_from_msgs(lay, pair[0], pair[1]),
        )
        got["tau"] = _first(rec["cmd"][ns], command)
        got["diag"] = _first(rec["diag"][ns], _diag_values)
        p, f = rec["ee"][ns][0].pose.position, rec["contact"][ns][0].wrench.force
        got["ee"], got["force"] = [p.x, p.y, p.z], [f.x, f.y, f.z]
        return None if any(v is None for v in got.values()) else got

    full = [(ns, s) for ns in stamps if (s := sample(ns)) is not None]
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
    for ns, s in full:
        q, v = s["state"]
        mu_r, mud_r = refs[ns]
        d = s["diag"]
        out["t"].append(ns * 1e-9)
        out["q"].append(q)
        out["v"].append(v)
        out["tau"].append(s["tau"])
        out["contact_force"].append(s["force"])
        out["ee_position"].append(s["ee"])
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
