"""The start script's view of the running suite: graph, sim time, controller health, and
(with ``--out``) a recording of the run, from which it writes the same outputs and figures as
``pnmpc simulate``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pnmpc_core.model import RobotModel, task_kinematics

from . import messages as m
from . import topology as topo
from .offline import scenario_metrics

DIAG_FLOATS = ("V", "supply_rate", "passivity_margin", "passivity_scale")


class Monitor(Node):
    def __init__(self, expected: set[str], record: RobotModel | None = None, arm: str = "left",
                 mode: str = "lockstep") -> None:  # fmt: skip
        super().__init__("pnmpc_start_monitor")
        self.expected = expected
        self.sim_time = 0.0
        self.diag: dict[str, str] = {}
        self.fallbacks = 0
        self.samples = 0
        self.model = record
        self.arm = arm
        self.raw: dict[str, list[bytes]] = {}
        self.types: dict[str, type] = {}
        self.recorded: set[str] = set()
        self.create_subscription(JointState, topo.JOINT_STATES.name, self._on_state, topo.JOINT_STATES.qos_for(mode))
        self.create_subscription(DiagnosticArray, topo.DIAGNOSTICS.name, self._on_diag, topo.DIAGNOSTICS.qos_for(mode))
        if record is not None:
            # Serialized subscriptions: a callback only appends bytes, decoded after the run.
            def keep(key: str):  # noqa: ANN202
                store = self.raw.setdefault(key, [])
                return store.append

            for topic, msg_type, key in ((topo.JOINT_STATES, JointState, "js"), (topo.BASE_ODOM, Odometry, "odom"),
                                         (topo.ee_pose_topic(arm), PoseStamped, "ee"),
                                         (topo.CONTACT, WrenchStamped, "contact"), (topo.COMMAND, JointState, "cmd"),
                                         (topo.REFERENCE_TOPIC, JointTrajectory, "ref"),
                                         (topo.DIAGNOSTICS, DiagnosticArray, "diag")):  # fmt: skip
                self.types[key] = msg_type
                self.recorded.add(topic.name)
                self.create_subscription(msg_type, topic.name, keep(key), topic.qos_for(mode), raw=True)

    def _on_state(self, msg: JointState) -> None:
        self.sim_time = max(self.sim_time, m.from_stamp(msg.header.stamp) * 1e-9)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.diag = {kv.key: kv.value for kv in st.values}
            self.samples += 1
            self.fallbacks += self.diag.get("fallback") == "True"

    def matched(self, nodes: set[str]) -> bool:
        """Are the monitor's subscriptions matched to every topic that ``nodes`` publish?"""
        if not nodes <= set(self.get_node_names()):
            return False
        topics = [t for t in topo.all_topics() if t.publisher in nodes and
                  (t.name in (topo.DIAGNOSTICS.name,) or (self.model is not None and t.name in self.recorded))]
        return all(self.count_publishers(t.name) >= 1 for t in topics)

    def missing(self) -> set[str]:
        return self.expected - set(self.get_node_names())

    def all_up(self) -> bool:
        return not self.missing()

    def status_line(self) -> str:
        d = self.diag

        def num(key: str, scale: float = 1.0, fmt: str = ".3f") -> str:
            try:
                return format(float(d[key]) * scale, fmt)
            except (KeyError, ValueError):
                return "-"

        return (f"t = {self.sim_time:7.3f} s  error {num('position_error_m', 1e3, '.4f')} mm  "
                f"solve {num('solve_time_ms')} ms  step {num('step_time_ms')} ms  "
                f"fallbacks {self.fallbacks} of {self.samples}")  # fmt: skip

    # ---- the recording ---------------------------------------------------------------------

    def arrays(self) -> tuple[dict[str, np.ndarray], int]:
        """The recorded samples as ``pnmpc simulate``'s arrays, and how many samples were incomplete."""
        assert self.model is not None
        lay = self.model.layout
        from rclpy.serialization import deserialize_message

        rec: dict[str, dict[int, Any]] = {}
        for key, blobs in self.raw.items():
            msgs = (deserialize_message(b, self.types[key]) for b in list(blobs))
            rec[key] = {m.from_stamp(msg.header.stamp): msg for msg in msgs}
        rec["diag"] = {k: {kv.key: kv.value for kv in msg.status[0].values} for k, msg in rec["diag"].items()}
        stamps = sorted(rec["js"])
        need = ("odom", "ee", "contact", "ref", "cmd", "diag")
        full = [ns for ns in stamps if all(ns in rec[k] for k in need)]
        pos = lay.ee_position_slice(lay.arm_index(self.arm))
        out: dict[str, list[Any]] = {k: [] for k in ("t", "q", "v", "tau", "contact_force", "ee_position",
                                                     "ee_reference", "ee_velocity_reference", "fallback",
                                                     "solve_time_s", "step_time_s", "constraint_imposed",
                                                     *DIAG_FLOATS)}  # fmt: skip
        for ns in full:
            q, v = m.state_from_msgs(lay, rec["js"][ns], rec["odom"][ns])
            mu, mud, _ = m.parse_reference(lay, rec["ref"][ns])
            p = rec["ee"][ns].pose.position
            f = rec["contact"][ns].wrench.force
            d = rec["diag"][ns]
            out["t"].append(ns * 1e-9)
            out["q"].append(q)
            out["v"].append(v)
            out["tau"].append(m.parse_command(lay, rec["cmd"][ns]))
            out["contact_force"].append([f.x, f.y, f.z])
            out["ee_position"].append([p.x, p.y, p.z])
            out["ee_reference"].append(mu[0, pos])
            out["ee_velocity_reference"].append(mud[0, pos])
            out["fallback"].append(d.get("fallback") == "True")
            out["constraint_imposed"].append(d.get("constraint_imposed") == "True")
            out["solve_time_s"].append(float(d.get("solve_time_ms", "nan")) * 1e-3)
            out["step_time_s"].append(float(d.get("step_time_ms", "nan")) * 1e-3)
            for k in DIAG_FLOATS:
                out[k].append(float(d.get(k, "nan")))
        arrays = {k: np.asarray(v) for k, v in out.items()}
        ws = self.model.create_workspace()
        ee_vel = np.zeros((len(full), 3))
        for i, (q, v) in enumerate(zip(arrays["q"], arrays["v"])):
            task_kinematics(self.model, ws, q, v)
            ee_vel[i] = ws.mudot[pos]
        arrays["ee_velocity"] = ee_vel
        return arrays, len(stamps) - len(full)

    def write(self, out: Path, controller: str) -> dict:
        from .outputs import write_run

        arrays, incomplete = self.arrays()
        if len(arrays["t"]) < 2:
            raise RuntimeError("nothing complete was recorded")
        metrics = scenario_metrics(arrays, controller=controller)
        metrics.update(tracked_arm=self.arm, source="pnmpc start (recorded over DDS)", incomplete_samples=incomplete)
        return write_run(out, self.model, arrays, metrics, f"{controller} over DDS (pnmpc start)")
