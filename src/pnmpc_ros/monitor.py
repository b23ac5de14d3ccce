"""The start script's view of the running suite: graph, sim time and controller health."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import messages as m
from . import topology as topo


class Monitor(Node):
    def __init__(self, expected: set[str]) -> None:
        super().__init__("pnmpc_start_monitor")
        self.expected = expected
        self.sim_time = 0.0
        self.diag: dict[str, str] = {}
        self.fallbacks = 0
        self.samples = 0
        self.create_subscription(JointState, topo.JOINT_STATES.name, self._on_state, topo.JOINT_STATES.qos)
        self.create_subscription(DiagnosticArray, topo.DIAGNOSTICS.name, self._on_diag, topo.DIAGNOSTICS.qos)

    def _on_state(self, msg: JointState) -> None:
        self.sim_time = max(self.sim_time, m.from_stamp(msg.header.stamp) * 1e-9)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.diag = {kv.key: kv.value for kv in st.values}
            self.samples += 1
            self.fallbacks += self.diag.get("fallback") == "True"

    def missing(self) -> set[str]:
        return self.expected - set(self.get_node_names())

    def all_up(self) -> bool:
        return not self.missing()

    def spin_once(self, timeout: float) -> None:
        import rclpy

        rclpy.spin_once(self, timeout_sec=timeout)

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
