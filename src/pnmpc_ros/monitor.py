"""The start script's view of the running suite: graph, sim time, controller health, and
(with ``--out``) a recording of the run, from which it writes the same outputs and figures as
``pnmpc simulate``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from pnmpc_core.model import RobotModel

from . import messages as m
from . import topology as topo
from .errors import SuiteError
from .offline import scenario_metrics
from .ros_types import message_class
from .run_arrays import run_arrays, run_topics


class Monitor(Node):
    def __init__(self, expected: set[str], record: RobotModel | None = None, arm: str = "left",
                 mode: str = "lockstep") -> None:  # fmt: skip
        super().__init__("pnmpc_start_monitor")
        self.expected = expected
        self.sim_time = 0.0
        self.answered_time = 0.0  # the newest sample the controller has answered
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

            for key, topic in run_topics(arm).items():
                msg_type = message_class(topic.type)
                self.types[key] = msg_type
                self.recorded.add(topic.name)
                self.create_subscription(msg_type, topic.name, keep(key), topic.qos_for(mode), raw=True)

    def _on_state(self, msg: JointState) -> None:
        self.sim_time = max(self.sim_time, m.from_stamp(msg.header.stamp) * 1e-9)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.answered_time = max(self.answered_time, m.from_stamp(msg.header.stamp) * 1e-9)
        for st in msg.status:
            self.diag = {kv.key: kv.value for kv in st.values}
            self.samples += 1
            self.fallbacks += self.diag.get("fallback") == "True"

    def matched(self, nodes: set[str]) -> bool:
        """Are the monitor's subscriptions matched to every topic that ``nodes`` publish, and,
        when recording, to the recorded topics of the nodes on other hosts too?"""
        return not self.unmatched(nodes)

    def unmatched(self, nodes: set[str]) -> list[str]:
        if not nodes <= set(self.get_node_names()):
            return sorted(nodes - set(self.get_node_names()))
        remote = {t.publisher for t in topo.all_topics()} - self.expected
        topics = [t for t in topo.all_topics() if (t.publisher in nodes and t.name == topo.DIAGNOSTICS.name) or
                  (self.model is not None and t.name in self.recorded and (t.publisher in nodes | remote))]  # fmt: skip
        return [t.name for t in topics if self.count_publishers(t.name) < 1]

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
        from rclpy.serialization import deserialize_message

        decoded = {key: [deserialize_message(b, self.types[key]) for b in list(blobs)] for key, blobs in self.raw.items()}
        return run_arrays(self.model, decoded, self.arm)

    def write(self, out: Path, controller: str) -> dict:
        from .outputs import write_run

        arrays, incomplete = self.arrays()
        if len(arrays["t"]) < 2:
            raise SuiteError(f"--out {out}: fewer than two samples arrived complete (every run topic at the same "
                             "stamp); nothing written")  # fmt: skip
        metrics = scenario_metrics(arrays, controller=controller)
        metrics.update(tracked_arm=self.arm, source="pnmpc start (recorded over DDS)", incomplete_samples=incomplete)
        return write_run(out, self.model, arrays, metrics, f"{controller} over DDS (pnmpc start)")
