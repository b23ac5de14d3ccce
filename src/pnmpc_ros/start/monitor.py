"""The start script's view of the running suite: graph, sim time, controller health, which
nodes are alive (their status, 4 Hz each), and (with ``--out``) a recording of the run, from
which it writes the same outputs and figures as ``pnmpc simulate``.

Nothing a message holds can end the monitor: a message it cannot use (an empty status list, a
number that does not parse, a stamp that is negative or implausibly far ahead) is ignored and
counted (:attr:`Monitor.malformed`), and the recording keeps what was published, usable or not
(:func:`~pnmpc_ros.wiring.run_arrays.run_arrays` skips what it cannot use).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from plant_sim.scenario.metrics import scenario_metrics
from pnmpc_core.model import RobotModel

from ..bag.completeness import NodeReport, node_report
from ..bag.types import message_class
from ..errors import SuiteError
from ..wiring import messages as m
from ..wiring import topology as topo
from ..wiring.authority import CommandAuthority
from ..wiring.run_arrays import missing_samples, run_arrays, run_topics

#: A node is hung (or, on another host, lost) when its status has been silent this long beyond
#: its period: 2 s of silence in all. (The issue asked for 1 s; at the default 500 Hz, beyond this
#: machine's two cores, a healthy controller's status was seen 1.5 s late, and the suite stopped.)
HUNG_AFTER_S = 1.75
#: A node on another host that has left the graph for this long is lost (unless its start
#: script said it stops it).
LEFT_GRAPH_S = 0.5
#: A gap this long between two rounds of the monitor's own spin loop means the monitor was not
#: running (starved, or stopped itself): the gap is left out of every silence it spans.
WATCHER_STALL_S = 0.2
#: After a start script elsewhere says it stops a node, the node's statuses are not taken for this
#: long: one may still come while it stops (its script gives it up to 5 s, and it reports every
#: 1 s). One after that is a new run of it.
STOPPED_HOLD_S = 7.0
#: A stamp (/clock, /diagnostics) further ahead of the newest one than this is not believed.
MAX_STAMP_JUMP_NS = 1000 * 1_000_000_000
START_STATUS_NAME = "pnmpc_start"
STOPPING = "stopping"
#: How long the announcement may wait for the other start scripts to have it.
ANNOUNCE_WAIT_S = 0.5


def plausible_stamp(ns: int, newest_ns: int) -> bool:
    """A sim-time stamp to believe: not negative, not more than 1000 s ahead of the newest."""
    return 0 <= ns <= newest_ns + MAX_STAMP_JUMP_NS


#: A silent node started here whose main thread spent at least this share of the silence waiting
#: in the run queue for a CPU is starved (a warning), not hung (a fault).
STARVED_SHARE = 0.5

#: A node's main thread's scheduler figures (ns on a CPU, ns runnable but waiting for one), or
#: None when they cannot be read: :func:`read_schedstat`, or whatever a test gives.
SchedStat = Callable[[str], "tuple[int, int] | None"]


def read_schedstat(pid: int) -> tuple[int, int] | None:
    """``/proc/PID/schedstat`` of a process's main thread, the one that spins a node's executor
    and so publishes its status: (ns on a CPU, ns waiting in the run queue); None if unreadable
    (the process is gone; not Linux). The main thread alone: summed over a node's 20-odd threads
    the waits of a healthy node outgrow the silence itself, and those of the instants before a
    SIGSTOP then passed for starvation."""
    try:
        with open(f"/proc/{pid}/schedstat", encoding="ascii") as f:
            run, wait, *_ = f.read().split()
        return int(run), int(wait)
    except (OSError, ValueError):
        return None


@dataclass(frozen=True)
class Report:
    """Something the liveness watch has to say about a node: ``kind`` is ``hung`` (started here,
    silent), ``starved`` (started here, silent while waiting for a CPU: a warning), ``lost``
    (started elsewhere, silent or gone from the graph), ``back`` (answering again), ``stopped``
    (its start script elsewhere said it stops it) or ``watching`` (a node started elsewhere, seen
    for the first time)."""

    node: str
    kind: str
    text: str

    @property
    def fault(self) -> bool:
        return self.kind in ("hung", "lost")


class Liveness:
    """Which suite nodes are alive: plain Python, fed by the monitor (statuses, as they arrive,
    and the graph) and asked by the start script's loop (:meth:`check`).

    Every suite node (``topo.NODES``) is watched from its first status on. A node started here
    (``local``) whose status is silent for its period plus :data:`HUNG_AFTER_S` is hung: its
    process exists (a dead one is the start script's to see) but does not answer, e.g. stopped
    with SIGSTOP, whose DDS participant is frozen too, so that the graph may show it for many
    seconds more. A node started elsewhere is lost when its status is as silent, or when it has
    left the graph, unless its start script announced that it stops it (:meth:`stopped`).
    Silences are measured while the watcher itself runs (:meth:`beat`): a stall of the start
    script (a status may have waited in its queue meanwhile) does not count.

    With ``sched`` (:data:`SchedStat`), a silent node started here whose main thread spent
    :data:`STARVED_SHARE` of the silence runnable but waiting for a CPU is reported ``starved``,
    once, and not hung: on an overloaded machine (a realtime loop beyond the cores, a flood of
    messages) the node is alive but not scheduled, and stopping the suite for it would be wrong.
    A stopped (SIGSTOP) or deadlocked process is not runnable, and one spinning in a loop is on a
    CPU: both are hung."""

    def __init__(
        self,
        local: Iterable[str],
        period_s: float = topo.NODE_STATUS_PERIOD_S,
        hung_after_s: float = HUNG_AFTER_S,
        sched: SchedStat | None = None,
    ) -> None:
        self.local = set(local)
        self.limit_s = period_s + hung_after_s
        self._sched = sched
        self._sched_at: dict[str, tuple[int, int]] = {}  # node -> its schedstat when its newest status came
        self._starved: set[str] = set()  # reported starved, not answering yet
        self._lock = threading.Lock()
        # node -> when its newest status arrived, and the watcher's total stall then
        self._status: dict[str, tuple[float, float]] = {}
        self._in_graph: set[str] = set()  # nodes started elsewhere, in the graph now
        self._left_at: dict[str, tuple[float, float]] = {}  # ... and when they were last seen there
        self._stopped: dict[str, float] = {}  # announced as stopped by their start script, and when
        self._watching: set[str] = set()  # started elsewhere, announced as watched
        self._faulty: set[str] = set()  # reported hung or lost, not back yet
        self._beat: float | None = None
        self._stalled = 0.0  # seconds the watcher's spin loop did not run, in total

    def beat(self, t: float) -> None:
        """The watcher's spin loop ran at ``t``."""
        with self._lock:
            if self._beat is not None and t - self._beat > WATCHER_STALL_S:
                self._stalled += t - self._beat
            self._beat = t

    def _stalled_until(self, t: float) -> float:
        """How long the watcher has not been running, in total, up to ``t`` (the stall it may be in now too)."""
        ongoing = t - self._beat if self._beat is not None else 0.0
        return self._stalled + (ongoing if ongoing > WATCHER_STALL_S else 0.0)

    def _quiet(self, since: tuple[float, float], t: float) -> float:
        """Seconds from ``since`` (a time and the total stall then) to ``t``, the watcher's stalls left out."""
        return t - since[0] - (self._stalled_until(t) - since[1])

    def status(self, node: str, t: float) -> None:
        """A status from ``node`` arrived at ``t``."""
        if node not in topo.NODES:
            return
        with self._lock:
            if node in self._stopped:
                if t - self._stopped[node] < STOPPED_HOLD_S:
                    return  # the last words of the stopped run
                del self._stopped[node]  # started again: watched from here, in the graph once it shows
                self._left_at.pop(node, None)
            self._status[node] = (t, self._stalled_until(t))
        if self._sched is not None and node in self.local:
            figures = self._sched(node)
            if figures is not None:
                self._sched_at[node] = figures

    def stopped(self, nodes: Iterable[str], t: float) -> None:
        """The start script of ``nodes`` said at ``t`` that it stops them (those started elsewhere count)."""
        with self._lock:
            for n in set(nodes) & set(topo.NODES) - self.local:
                self._stopped[n] = t
                self._status.pop(n, None)
                self._left_at.pop(n, None)

    def graph(self, names: Iterable[str], t: float) -> None:
        """The node names in the ROS graph at ``t``."""
        present = set(names) & set(topo.NODES) - self.local
        with self._lock:
            for n in present - set(self._stopped):
                self._left_at[n] = (t, self._stalled_until(t))
            self._in_graph = present

    def has_status(self, node: str) -> bool:
        with self._lock:
            return node in self._status

    def check(self, t: float) -> list[Report]:
        """What changed since the last call: nodes found hung or lost, back, stopped elsewhere, seen."""
        out: list[Report] = []
        with self._lock:
            for n in topo.NODES:
                local = n in self.local
                if n in self._stopped:
                    if n in self._watching:
                        self._watching.discard(n)
                        self._faulty.discard(n)
                        out.append(Report(n, "stopped", f"{n} stopped by its start script elsewhere"))
                    continue
                last, left = self._status.get(n), self._left_at.get(n)
                if last is None and (local or left is None):
                    continue  # not seen yet
                if not local and n not in self._watching:
                    self._watching.add(n)
                    out.append(Report(n, "watching", f"watching {n} (started elsewhere)"))
                why = ""
                if last is not None and self._quiet(last, t) > self.limit_s:
                    why = f"no status for {t - last[0]:.1f} s"
                elif not local and left is not None and n not in self._in_graph and self._quiet(left, t) > LEFT_GRAPH_S:
                    why = "left the graph"
                if why and local and last is not None and n not in self._faulty:
                    waited = self._waited(n)
                    if waited is not None and waited >= STARVED_SHARE * self._quiet(last, t):
                        if n not in self._starved:
                            self._starved.add(n)
                            out.append(
                                Report(
                                    n, "starved", f"node starved: {n} ({why}, {waited:.1f} s of it waiting for a CPU)"
                                )
                            )
                        continue
                if why and n not in self._faulty:
                    self._faulty.add(n)
                    self._starved.discard(n)
                    if local:
                        out.append(Report(n, "hung", f"node hung: {n} ({why})"))
                    else:
                        out.append(Report(n, "lost", f"node lost: {n} ({why}; started elsewhere)"))
                elif not why and n in self._faulty | self._starved:
                    self._faulty.discard(n)
                    self._starved.discard(n)
                    out.append(Report(n, "back", f"node back: {n}"))
        return out

    def _waited(self, node: str) -> float | None:
        """Seconds the node's main thread has waited for a CPU since its newest status (None: unknown)."""
        if self._sched is None or node not in self._sched_at:
            return None
        now = self._sched(node)
        if now is None:
            return None
        return (now[1] - self._sched_at[node][1]) * 1e-9


def _recording_qos(topic: topo.Topic, mode: str) -> QoSProfile:
    """The topic's QoS, with a deep reader history: this script may be starved by the realtime
    nodes for a while, and a best-effort sample it has no room for is gone."""
    qos = topic.qos_for(mode)
    return QoSProfile(
        history=qos.history, depth=max(qos.depth, 1000), reliability=qos.reliability, durability=qos.durability
    )


def _decode(raw: bytes, msg_type: type) -> object | None:
    """A serialized message, or None for bytes that do not decode."""
    try:
        return deserialize_message(raw, msg_type)
    except Exception:  # whatever the decoder raises on bytes it cannot take: never the monitor's end
        return None


class Monitor(Node):
    def __init__(
        self,
        expected: set[str],
        model: RobotModel | None = None,
        arm: str = "left",
        mode: str = "lockstep",
        sched: SchedStat | None = None,
    ) -> None:
        """Watch the nodes ``expected`` (started here; ``sched`` reads their scheduler figures) and
        every other suite node it sees; with a ``model``, also record the run to write it (--out)."""
        super().__init__(topo.START_MONITOR)
        self.expected = expected
        self.liveness = Liveness(expected, sched=sched)
        self._clock_ns = 0
        self._answered_ns = 0
        self.diag: dict[str, str] = {}
        self.fallbacks = 0
        self.samples = 0
        #: Messages ignored because they could not be used (on /clock, /diagnostics, /pnmpc/node_status).
        self.malformed = 0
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
        #: Each node's newest report: (when it was made, ns since the epoch; messages published per topic).
        self.reports: dict[str, NodeReport] = {}
        self.create_subscription(
            DiagnosticArray, topo.NODE_STATUS.name, self._on_status, topo.NODE_STATUS.qos_for(mode), raw=True
        )
        self.create_subscription(
            DiagnosticArray, topo.START_STATUS.name, self._on_start_status, topo.START_STATUS.qos, raw=True
        )
        #: The plant's state as its diagnostics say: "" (commanded), "SAFE" or "stalled".
        self.plant_state = ""
        self.create_subscription(
            DiagnosticArray, topo.PLANT_DIAGNOSTICS.name, self._on_plant_diag, topo.PLANT_DIAGNOSTICS.qos, raw=True
        )
        self._p_start = self.create_publisher(DiagnosticArray, topo.START_STATUS.name, topo.START_STATUS.qos)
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
    def sim_time(self) -> float:
        """The newest plausible /clock (s)."""
        return self._clock_ns * 1e-9

    @property
    def answered_time(self) -> float:
        """The newest sample the controller has answered (s)."""
        self._read_diag()
        return self._answered_ns * 1e-9

    def _believable(self, ns: int) -> bool:
        """A sim-time stamp to believe (:func:`plausible_stamp` against the newest believed one).
        With the plant on another host the first one is believed as it comes: this script may
        have joined a run long under way."""
        newest = max(self._clock_ns, self._answered_ns)
        if newest == 0 and ns >= 0 and topo.PLANT not in self.expected:
            return True
        return plausible_stamp(ns, newest)

    def _on_clock(self, msg: Clock) -> None:
        ns = m.from_stamp(msg.clock)
        if self._believable(ns):
            self._clock_ns = max(self._clock_ns, ns)
        else:
            self.malformed += 1

    def _on_diag(self, raw: bytes) -> None:
        self._last_diag = raw
        self.samples += 1

    def _on_status(self, raw: bytes) -> None:
        t = time.monotonic()
        msg = _decode(raw, DiagnosticArray)
        if not isinstance(msg, DiagnosticArray) or not msg.status:
            self.malformed += 1
            return
        for st in msg.status:
            self.liveness.status(st.name, t)
            report = node_report(st)
            if report is not None:  # its publication counts, for the check of the recording
                self.reports[st.name] = report

    def _on_plant_diag(self, raw: bytes) -> None:
        """The plant's SAFE and stall flags (1 Hz, and at once on every change of SAFE)."""
        msg = _decode(raw, DiagnosticArray)
        if not isinstance(msg, DiagnosticArray) or not msg.status:
            self.malformed += 1
            return
        ours = [st for st in msg.status if st.name == topo.PLANT]
        if not ours:
            return  # another publisher's: not ours to judge
        values = {kv.key: kv.value for kv in ours[-1].values}
        if values.get("safe") == "True":
            self.plant_state = "SAFE"
        elif values.get("stalled") == "True":
            self.plant_state = "stalled"
        else:
            self.plant_state = ""

    def _on_start_status(self, raw: bytes) -> None:
        msg = _decode(raw, DiagnosticArray)
        if not isinstance(msg, DiagnosticArray) or not msg.status:
            self.malformed += 1
            return
        for st in msg.status:
            if st.name == START_STATUS_NAME and st.message == STOPPING:
                names = next((kv.value for kv in st.values if kv.key == "nodes"), "").split()
                self.liveness.stopped(names, time.monotonic())

    def _read_diag(self) -> None:
        """Decode the newest controller diagnostics into the answered time, diag and fallbacks;
        a message that cannot be used is counted and left out."""
        raw = self._last_diag  # set by the spinning thread
        if raw is None or raw is self._decoded:
            return
        self._decoded = raw
        msg = _decode(raw, DiagnosticArray)
        if not isinstance(msg, DiagnosticArray) or not msg.status:
            self.malformed += 1
            return
        ours = [st for st in msg.status if st.name == topo.CONTROLLER]
        if not ours:
            return  # another publisher's diagnostics: not ours to judge
        values = {kv.key: kv.value for kv in ours[-1].values}
        ns = m.from_stamp(msg.header.stamp)
        try:
            fallbacks = int(values.get("fallbacks", self.fallbacks))
        except ValueError:
            self.malformed += 1
            return
        if not self._believable(ns):
            self.malformed += 1
            return
        self._answered_ns = max(self._answered_ns, ns)
        self.diag = values
        self.fallbacks = fallbacks
        self.variant = values.get("variant", self.variant)

    def announce_stopping(self, nodes: Iterable[str]) -> None:
        """Say (:data:`topo.START_STATUS`) that this start script stops ``nodes``: the start scripts on
        other hosts then know that they were stopped, not lost. Waits up to
        :data:`ANNOUNCE_WAIT_S` for them to have it."""
        names = " ".join(sorted(nodes))
        msg = m.diagnostics_msg(
            self._answered_ns, START_STATUS_NAME, 0, STOPPING, [("nodes", names), ("host", socket.gethostname())]
        )
        msg.status[0].hardware_id = f"pnmpc start, pid {os.getpid()}"
        self._p_start.publish(msg)
        self._p_start.wait_for_all_acked(Duration(seconds=ANNOUNCE_WAIT_S))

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
        """The nodes started here that are not in the graph yet, or have sent no status yet."""
        names = set(self.get_node_names())
        return {n for n in self.expected if n not in names or not self.liveness.has_status(n)}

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

        bad = f"  malformed {self.malformed}" if self.malformed else ""
        plant = f"plant {self.plant_state}  " if self.plant_state else ""
        return (
            f"{plant}t = {self.sim_time:7.3f} s  error {num('position_error_m', 1e3, '.4f')} mm  "
            f"solve {num('solve_time_ms')} ms  step {num('step_time_ms')} ms  "
            f"fallbacks {self.fallbacks} of {self.samples}{bad}"
        )

    # ---- the recording ---------------------------------------------------------------------

    def arrays(self) -> tuple[dict[str, np.ndarray], int]:
        """The recorded samples as ``pnmpc simulate``'s arrays, and how many samples were
        incomplete (a message missing, or none of a sample's messages on a topic usable)."""
        assert self.model is not None
        decoded = {
            key: [msg for b in list(blobs) if (msg := _decode(b, self.types[key])) is not None]
            for key, blobs in self.raw.items()
        }
        # The start script's key (main put it in the environment): the commands the plant applied.
        return run_arrays(self.model, decoded, self.arm, CommandAuthority.from_env())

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
        metrics.update(
            tracked_arm=self.arm,
            source="pnmpc start (recorded over DDS)",
            incomplete_samples=incomplete,
            missing_samples=missing_samples(arrays["t"]),
        )
        return write_run(out, self.model, arrays, metrics, f"{controller} over DDS (pnmpc start)")
