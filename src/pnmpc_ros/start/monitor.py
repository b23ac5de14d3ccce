"""The start script's view of the running suite: graph, sim time, controller health, and
(with ``--out``) a recording of the run, from which it writes the same outputs and figures as
``pnmpc simulate``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from plant_sim.scenario.metrics import scenario_metrics
from pnmpc_core.model import RobotModel

from ..bag.types import message_class
from ..errors import SuiteError
from ..wiring import messages as m
from ..wiring import topology as topo
from ..wiring.run_arrays import run_arrays, run_topics


def _recording_qos(topic: topo.Topic, mode: str) -> QoSProfile:
    """The topic's QoS, with a deep reader history: this script may be starved by the realtime
    nodes for a while, and a best-effort sample it has no room for is gone."""
    qos = topic.qos_for(mode)
    return QoSProfile(
        history=qos.history, depth=max(qos.depth, 1000), reliability=qos.reliability, durability=qos.durability
    )


class Monitor(Node):
    def __init__(
        self, expected: set[str], model: RobotModel | None = None, arm: str = "left", mode: str = "lockstep"
    ) -> None:
        """Watch the nodes ``expected``; with a ``model``, also record the run to write it (--out)."""
        super().__init__("pnmpc_start_monitor")
        self.expected = expected
        self.sim_time = 0.0
        self._answered = 0.0
        self.diag: dict[str, str] = {}
        self.fallbacks = 0
        self.samples = 0
        self.model = model
        self.variant = ""  # the controller's, as its diagnostics say
        self.arm = arm
        self.raw: dict[str, list[bytes]] = {}
        self.types: dict[str, type] = {}
        self.recorded: set[str] = set()
        self.create_subscription(Clock, topo.CLOCK_TOPIC.name, self._on_clock, topo.CLOCK_TOPIC.qos)
        # Serialized, and decoded only when read: the status line needs the newest one, once a second.
        self._last_diag: bytes | None = None
        self._decoded: bytes | None = None
        self.create_subscription(
            DiagnosticArray, topo.DIAGNOSTICS.name, self._on_diag, topo.DIAGNOSTICS.qos_for(mode), raw=True
        )
        if model is not None:
            # Serialized subscriptions: a callback only appends bytes, decoded after the run.
            def keep(key: str) -> Callable[[bytes], None]:
                store = self.raw.setdefault(key, [])
                return store.append

            for key, topic in run_topics(arm).items():
                msg_type = message_class(topic.type)
                self.types[key] = msg_type
                self.recorded.add(topic.name)
                self.create_subscription(msg_type, topic.name, keep(key), _recording_qos(topic, mode), raw=True)

    @property
    def answered_time(self) -> float:
        """The newest sample the controller has answered (s)."""
        self._read_diag()
        return self._answered

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = max(self.sim_time, m.from_stamp(msg.clock) * 1e-9)

    def _on_diag(self, raw: bytes) -> None:
        self._last_diag = raw
        self.samples += 1

    def _read_diag(self) -> None:
        """Decode the newest controller diagnostics into the answered time, diag and fallbacks."""
        raw = self._last_diag  # set by the spinning thread
        if raw is None or raw is self._decoded:
            return
        self._decoded = raw
        msg = deserialize_message(raw, DiagnosticArray)
        self._answered = max(self._answered, m.from_stamp(msg.header.stamp) * 1e-9)
        for st in msg.status:
            self.diag = {kv.key: kv.value for kv in st.values}
            self.fallbacks = int(self.diag.get("fallbacks", self.fallbacks))
            self.variant = self.diag.get("variant", self.variant)

    def matched(self, nodes: set[str]) -> bool:
        """Are the monitor's subscriptions matched to every topic that ``nodes`` publish, and,
        when recording, to the recorded topics of the nodes on other hosts too?"""
        return not self.unmatched(nodes)

    def unmatched(self, nodes: set[str]) -> list[str]:
        if not nodes <= set(self.get_node_names()):
            return sorted(nodes - set(self.get_node_names()))
        remote = {t.publisher for t in topo.all_topics()} - self.expected
        topics = [
            t
            for t in topo.all_topics()
            if (t.publisher in nodes and t.name == topo.DIAGNOSTICS.name)
            or (self.model is not None and t.name in self.recorded and (t.publisher in nodes | remote))
        ]
        return [t.name for t in topics if self.count_publishers(t.name) < 1]

    def missing(self) -> set[str]:
        return self.expected - set(self.get_node_names())

    def all_up(self) -> bool:
        return not self.missing()

    def status_line(self) -> str:
        self._read_diag()
        d = self.diag

        def num(key: str, scale: float = 1.0, fmt: str = ".3f") -> str:
            try:
                return format(float(d[key]) * scale, fmt)
            except (KeyError, ValueError):
                return "-"

        return (
            f"t = {self.sim_time:7.3f} s  error {num('position_error_m', 1e3, '.4f')} mm  "
            f"solve {num('solve_time_ms')} ms  step {num('step_time_ms')} ms  "
            f"fallbacks {self.fallbacks} of {self.samples}"
        )

    # ---- the recording ---------------------------------------------------------------------

    def arrays(self) -> tuple[dict[str, np.ndarray], int]:
        """The recorded samples as ``pnmpc simulate``'s arrays, and how many samples were incomplete."""
        assert self.model is not None
        decoded = {
            key: [deserialize_message(b, self.types[key]) for b in list(blobs)] for key, blobs in self.raw.items()
        }
        return run_arrays(self.model, decoded, self.arm)

    def write(self, out: Path, controller: str) -> dict:
        from plant_sim.scenario.outputs import write_run

        if self.model is None:
            raise SuiteError(f"--out {out}: the monitor was not recording (no robot model)")
        arrays, incomplete = self.arrays()
        if len(arrays["t"]) < 2:
            raise SuiteError(
                f"--out {out}: fewer than two samples arrived complete (every run topic at the same "
                "stamp); nothing written"
            )
        metrics = scenario_metrics(arrays, controller=controller)
        metrics.update(tracked_arm=self.arm, source="pnmpc start (recorded over DDS)", incomplete_samples=incomplete)
        return write_run(out, self.model, arrays, metrics, f"{controller} over DDS (pnmpc start)")
