"""The plant simulator node: the MuJoCo truth plant behind the actuator command and the sensors.

It stands for the robot and spacecraft hardware of the paper's Fig. 2: actuators in
(``/pnmpc/command``), sensors and ``/clock`` out. In lockstep it advances one sample when the
command answering its current sample has arrived; in realtime it ticks on the wall clock and
holds the last valid command when the next one is late.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState

from plant_sim.errors import PlantError
from plant_sim.plant import Measurement, Plant, load_plant_settings
from plant_sim.scenario.metrics import TrackingMeter
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import TaskLayout, initial_task_pose, mass_matrix
from pnmpc_core.plan import Plan
from pnmpc_core.reference import Reference, make_reference
from pnmpc_core.safety import safe_damping_torque
from pnmpc_core.servo import Servo, ServoDiagnostics, ServoSettings

from ..wiring import cdr
from ..wiring import messages as m
from ..wiring import topology as topo
from ..wiring.authority import Unauthorised
from ..wiring.graph import subscribed_by
from .base import (
    HISTORY,
    RESEND_S,
    TICK_S,
    Logger,
    Publisher,
    PublisherFactory,
    Rejections,
    SampleLogic,
    SuiteNode,
    takes_cdr,
)
from .parameters import names

#: Realtime, before sample 0: how often the plant asks whether its readers are there.
READY_CHECK_S = 0.01


@dataclass(frozen=True)
class PlantLoopSettings:
    """The plant node's parameters that its logic uses (docs/parameters.md)."""

    duration_s: float = 0.0  # 0: never stop
    on_bad_command: str = "hold"  # or "safe": zero torque after a rejected command
    clock_every: int = 10
    command_timeout_samples: int = 3  # realtime: this many ticks without a valid command: SAFE
    command_resume_samples: int = 3  # and this many on-time valid commands in a row leave it
    stall_report_s: float = 2.0  # lockstep: report a stall when a sample waits this long


#: The plant's housekeeping period (s, wall clock): its node's timer, and split mode's ticks.
HOUSEKEEPING_S = 1.0
#: Plan ages and servo step times kept for the medians and p99s of the servo's status: over the
#: whole window at the run's end, over the recent ticks before (a percentile of the whole window
#: while running would cost its tick milliseconds).
SERVO_WINDOW = 100_000
SERVO_STATUS_RECENT = 500


class Tracker:
    """The truth's tracking figures as the run goes: the tracked end effector against the reference
    the controller follows (the same config), per published sample."""

    def __init__(self, reference: Reference, arm_index: int, position: slice) -> None:
        self.reference = reference
        self.arm_index = arm_index
        self.position = position
        self.meter = TrackingMeter()

    def add(self, t: float, ee_positions: np.ndarray) -> None:
        mu_r, _, _ = self.reference.sample(np.array([t]))
        self.meter.add(t, float(np.linalg.norm(ee_positions[self.arm_index] - mu_r[0, self.position])))

    def values(self) -> list[tuple[str, object]]:
        rms, ts = self.meter.rms_m, self.meter.settling_time_s
        return [
            ("tracking_rms_m", -1.0 if rms is None else rms),  # -1: no sample at t >= 2 s yet
            ("settling_time_s", -1.0 if ts is None else ts),  # -1: not settled (yet)
        ]


class _Ring:
    """The last ``size`` values of a float series, preallocated (no per-tick allocation)."""

    def __init__(self, size: int) -> None:
        self.buf = np.empty(size)
        self.n = 0  # values added so far

    def add(self, x: float) -> None:
        self.buf[self.n % len(self.buf)] = x
        self.n += 1

    def last(self, k: int = 0) -> np.ndarray:
        """The last k values (0: all kept), in no particular order."""
        have = min(self.n, len(self.buf))
        k = have if k <= 0 else min(k, have)
        if have < len(self.buf):
            return self.buf[have - k : have]
        end = self.n % len(self.buf)
        idx = (np.arange(end - k, end)) % len(self.buf)
        return self.buf[idx]


class ServoLoop:
    """Split mode's servo inside the plant: the newest plan taken, the input at every tick, and
    the figures its status reports."""

    def __init__(self, servo: Servo, layout: TaskLayout, Ts_ns: int, now: Callable[[], float]) -> None:
        self.servo = servo
        self.ws = servo.create_workspace()
        self.layout = layout
        self.Ts_ns = Ts_ns
        self.now = now
        self.plan: Plan | None = None
        self.taken_at: float | None = None  # the first tick the plan was applied at (s): its blocks count from there
        self.plans = 0  # plans taken
        self.first_plan_at: float | None = None
        self.last_plan_at = 0.0
        self.ages_ms = _Ring(SERVO_WINDOW)
        self.step_ms = _Ring(SERVO_WINDOW)
        self.last_reason = ""
        self.last_margin = 0.0
        self.last = ServoDiagnostics()

    def offer(self, plan: Plan, current_ns: int) -> str:
        """Take a plan if it is newer than the one held; the reason it is not taken, or ''."""
        ns = m.stamp_ns(plan.t)
        if ns > current_ns:
            return "future"
        if self.plan is not None and ns <= m.stamp_ns(self.plan.t):
            return "stale"
        self.plan = plan
        self.taken_at = None  # set by the first tick that applies it
        self.plans += 1
        t = self.now()
        if self.first_plan_at is None:
            self.first_plan_at = t
        self.last_plan_at = t
        return ""

    def tick(self, ns: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        if self.plan is not None and self.taken_at is None:
            self.taken_at = ns * 1e-9
        out = self.servo.step(self.ws, ns * 1e-9, q, v, self.plan, taken_at=self.taken_at)
        self.step_ms.add(1e3 * (time.perf_counter() - t0))
        d = out.diagnostics
        if not math.isnan(d.plan_age_s):
            self.ages_ms.add(1e3 * d.plan_age_s)
        if d.stale:
            self.last_reason = d.stale_reason
        self.last_margin = d.passivity_margin
        self.last = d
        return out.tau

    def plan_rate_hz(self) -> float:
        if self.first_plan_at is None or self.plans < 2 or self.last_plan_at <= self.first_plan_at:
            return 0.0
        return (self.plans - 1) / (self.last_plan_at - self.first_plan_at)

    def values(self, recent: int = 0) -> list[tuple[str, object]]:
        """The status; medians and p99s over the last ``recent`` ticks (0: the whole window)."""
        ages = self.ages_ms.last(recent)
        steps = self.step_ms.last(recent)
        ages = ages if len(ages) else np.full(1, np.nan)
        steps = steps if len(steps) else np.zeros(1)
        ws = self.ws
        return [
            ("plan_age_ms", float(ages[-1])),
            ("plan_age_median_ms", float(np.median(ages))),
            ("plan_age_p99_ms", float(np.percentile(ages, 99))),
            ("plan_age_max_ms", float(ages.max())),
            ("plans", self.plans),
            ("plan_rate_hz", self.plan_rate_hz()),
            ("servo_ticks", ws.ticks),
            ("servo_projections", ws.projections),
            ("servo_fallbacks", ws.stale_ticks),  # ticks on F_s alone: no plan within its horizon
            ("servo_infeasible", ws.infeasible_ticks),
            ("passivity_violations", ws.violations),  # applied inputs outside eq 15 (beyond 1e-9)
            ("servo_saturated", ws.saturated_ticks),
            ("last_fallback_reason", self.last_reason),
            *((f"servo_fallbacks {r}", c) for r, c in sorted(ws.counts_by_reason.items())),
            ("passivity_margin", self.last_margin),
            ("constraint_imposed", self.servo.imposes_passivity),
            ("servo_step_median_ms", float(np.median(steps))),
            ("servo_step_p99_ms", float(np.percentile(steps, 99))),
        ]


class PlantLogic(SampleLogic):
    """The truth plant's loop: takes commands, steps the plant, publishes the sensors and /clock.

    ``ready`` says whether the readers the start script asked for are there (the first sample
    goes out only then); ``now`` is the monotonic wall clock, in seconds.
    """

    def __init__(
        self,
        layout: TaskLayout,
        plant: Plant,
        Ts: float,
        mode: str,
        settings: PlantLoopSettings,
        pub: PublisherFactory,
        *,
        ready: Callable[[], bool] = lambda: True,
        now: Callable[[], float] = time.monotonic,
        log: Logger | None = None,
        inertia: Callable[[np.ndarray], np.ndarray] | None = None,
        servo: Servo | None = None,
        servo_diagnostics_every: int = 50,
        tracker: Tracker | None = None,
    ) -> None:
        super().__init__(layout, mode, m.stamp_ns(Ts))
        self.plant = plant
        self.Ts = Ts
        self.settings = settings
        self.ready = ready
        self.now = now
        self.log = log if log is not None else logging.getLogger(topo.PLANT)
        self.rejections = Rejections(self.log, now)
        ratio = Ts / plant.timestep
        self.n_sub = round(ratio)
        if abs(ratio - self.n_sub) > 1e-9 or self.n_sub < 1:
            raise PnmpcError(f"sample time {Ts} s is not a whole multiple of the plant step {plant.timestep} s")
        self.p_js = pub(topo.JOINT_STATES)
        self.p_odom = pub(topo.BASE_ODOM)
        self.p_ee = [pub(topo.ee_pose_topic(a)) for a in layout.arm_names]
        self.p_contact = pub(topo.CONTACT)
        self.p_clock = pub(topo.CLOCK_TOPIC)
        self.p_diag = pub(topo.PLANT_DIAGNOSTICS)
        self._pending: deque[JointState] = deque(maxlen=HISTORY)  # every arrival is validated and counted
        self._arrivals: deque[tuple[int, float]] = deque(maxlen=HISTORY)
        self._sent_wall: OrderedDict[int, float] = OrderedDict()  # sample stamp -> wall time it went out
        self.latencies_ms: deque[float] = deque(maxlen=100_000)
        self.k = 0  # sample index
        # overruns: ticks skipped; overrun_events: the late ticks that skipped them (one stall of
        # 50 ms is one event of 50 overruns at 1 kHz, a loop too slow for its rate many events of 1)
        self.counts = {
            "received": 0,
            "rejected": 0,
            "late": 0,
            "steps": 0,
            "overruns": 0,
            "overrun_events": 0,
            "safe_entries": 0,
        }
        self.longest_overrun_ms = 0.0  # how late the latest tick came, beyond its own period
        self.longest_overrun_at_s = -1.0  # at which sample (sim time)
        self.last_reject = ""
        self.tau = np.zeros(layout.n_v)  # the last valid command
        self.used_ns = -1  # the stamp of the last valid command taken
        # Realtime watchdog: SAFE after command_timeout_samples ticks in a row without a new valid
        # command (late ones count: they are held); the safe law (rate damping) cannot add energy.
        # Left after command_resume_samples ticks in a row with one.
        self.safe = False
        self.inertia = inertia  # M(q) for the safe law; without it SAFE applies zero torque
        self._missing = 0
        self._commanded = 0
        self._fresh = False  # a valid command was taken since the last tick
        self.stalled = False  # lockstep: a sample has waited stall_report_s for its command
        self._sample_since = 0.0
        self._sample_cache: tuple[int, list[tuple[Publisher, Any]]] | None = None
        self._measured: tuple[int, Measurement] | None = None  # the sensors as the sample sent them
        self._sent_at = -1.0
        self.done = False
        self._ahead = False  # realtime: the next sample is integrated, waiting for its tick
        self._ahead_msgs: list[tuple[Publisher, Any]] = []  # and its messages, built
        self._next_tick = 0.0  # realtime: monotonic time of the next tick, once started
        self.tracker = tracker
        self._housekept_at = -math.inf
        # Split mode: the servo makes the command at every tick from the newest plan.
        self.servo: ServoLoop | None = None
        if servo is not None:
            if mode != "realtime":
                raise PnmpcError("servo: split mode runs in realtime mode only (--mode realtime --servo)")
            self.servo = ServoLoop(servo, layout, self.Ts_ns, now)
            self.servo_every = servo_diagnostics_every
            self.p_servo_cmd = pub(topo.SERVO_COMMAND)
            self.p_servo_diag = pub(topo.SERVO_DIAGNOSTICS)

    @property
    def ns(self) -> int:
        """The current sample's stamp."""
        return self.k * self.Ts_ns

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        if self.servo is not None:
            return [(topo.PLAN, self.guarded(topo.PLAN, self.on_plan))]
        return [(topo.COMMAND, takes_cdr(self.on_command))]

    def on_plan(self, msg: Any) -> None:
        """Split mode: a plan is checked whole on arrival and taken if it is the newest."""
        assert self.servo is not None
        refused = self.unauthorised(msg, topo.PLAN)
        if refused is not None:
            raise Unauthorised(*refused)
        plan = m.parse_plan(self.layout, msg, self.Ts_ns)
        reason = self.servo.offer(plan, self.ns)
        if reason:
            self.rejections.refuse(topo.PLAN.name, reason, f"a plan for {plan.t:.4f} s at {self.ns * 1e-9:.4f} s")

    def on_command(self, msg: JointState | bytes) -> None:
        """Every arrival (a command, or its bytes) is kept to be validated and counted; then the
        loop moves if it can. Nothing a message holds, and no error of the plant's, ends the node."""
        try:
            self._pending.append(msg)
            if isinstance(msg, bytes):
                if len(msg) >= cdr.STAMP_REGION[1]:  # too short to hold a stamp: refused when taken
                    self._arrivals.append((cdr.read_stamp(msg), self.now()))
            else:
                self._arrivals.append((m.from_stamp(msg.header.stamp), self.now()))
            if self.mode == "lockstep":
                self.step()
            else:
                self._integrate_ahead()
        except Exception as exc:  # the boundary: counted, logged, never raised into rclpy
            self.rejections.refuse(topo.COMMAND.name, "internal error", f"{type(exc).__name__}: {exc}")

    def _sample_msgs(self) -> list[tuple[Publisher, Any]]:
        """The sensors of the current sample, as (publisher, message); the state topics first."""
        ns = self.ns
        meas = self.plant.measure()
        self._measured = (ns, meas)
        q, v = meas.q(), meas.v()
        if self.tracker is not None and (self.tracker.meter.samples == 0 or ns * 1e-9 > self.tracker.meter.t_last):
            self.tracker.add(ns * 1e-9, meas.ee_position)
        # Serialised here (pnmpc_ros.wiring.cdr): a third of the cost of rclpy building and
        # serialising each message, on the loop's critical path.
        msgs: list[tuple[Publisher, Any]] = [
            (self.p_js, m.joint_state_cdr(self.layout, ns, q[7:], v[6:], self.plant.applied_tau[6:])),
            (self.p_odom, m.odom_cdr(ns, q[:7], v[:6])),
        ]
        if self.k % self.settings.clock_every == 0 or self._sent_at < 0 or self.done:
            msgs.append((self.p_clock, m.clock_cdr(ns)))
        for i, p in enumerate(self.p_ee):
            msgs.append((p, m.pose_cdr(ns, topo.WORLD_FRAME, meas.ee_position[i], meas.ee_quaternion[i])))
        msgs.append((self.p_contact, m.wrench_cdr(ns, meas.contact_force)))
        return msgs

    def _publish_sample(self, sampled_at: float | None = None, msgs: list[tuple[Publisher, Any]] | None = None) -> None:
        """Send the current sample (``msgs``, if built ahead); ``sampled_at`` is the wall time the
        sample stands for (realtime: its tick), and latency is counted from it.

        Everything is built before anything is sent, so /joint_states and /base/odom go out
        back to back: a reader still busy with the first finds the second waiting, instead of
        going to sleep between them (a wake-up is what costs here).
        """
        if msgs is None:  # a re-sent sample goes out exactly as it first did
            if self._sample_cache is not None and self._sample_cache[0] == self.ns:
                msgs = self._sample_cache[1]
            else:
                msgs = self._sample_msgs()
        self._sample_cache = (self.ns, msgs)
        now = self.now()
        if self.done_ns != self.ns or self._sent_at < 0:
            self._sample_since = now
        self._sent_wall.setdefault(self.ns, now if sampled_at is None else sampled_at)
        while len(self._sent_wall) > HISTORY:
            self._sent_wall.popitem(last=False)
        for publisher, msg in msgs:
            publisher.publish(msg)
        self._sent_at = now
        self.done_ns = self.ns

    def _take_command(self) -> int | None:
        """Validate every pending command; the stamp of the last valid one, or None."""
        while self._arrivals:  # latency: from a sample's publication to its command's arrival
            ns, at = self._arrivals.popleft()
            sent_at = self._sent_wall.pop(ns, None)
            if sent_at is not None:
                self.latencies_ms.append(1e3 * (at - sent_at))
        stamp = None
        while self._pending:
            msg = self._pending.popleft()
            self.counts["received"] += 1
            try:
                cmd = m.sent_command(self.layout, msg)
            except m.MessageError as exc:  # bytes that are no JointState: malformed, as below
                self._refuse("malformed", str(exc))
                if self.settings.on_bad_command == "safe":
                    self.tau = np.zeros_like(self.tau)
                continue
            ns = cmd.ns
            refused = self.unauthorised(cmd)
            if refused is not None:
                self._refuse(*refused)
                continue
            try:
                tau = m.parse_sent_command(self.layout, cmd)
            except m.MessageError as exc:
                self._refuse("malformed", str(exc))
                if self.settings.on_bad_command == "safe":
                    self.tau = np.zeros_like(self.tau)
                continue
            if ns > self.ns:
                self._refuse("future", f"a command for {ns * 1e-9:.4f} s, the plant is at {self.ns * 1e-9:.4f} s")
                continue
            if ns < self.used_ns:
                self._refuse("stale", f"a command for {ns * 1e-9:.4f} s after one for {self.used_ns * 1e-9:.4f} s")
                continue
            if ns == self.used_ns and not np.array_equal(tau, self.tau):
                self._refuse("duplicate", f"a second, different command for {ns * 1e-9:.4f} s")
                continue
            self.tau, self.used_ns = tau, ns
            self._fresh = True
            stamp = ns
        return stamp

    def _refuse(self, reason: str, detail: str) -> None:
        self.counts["rejected"] += 1
        self.last_reject = detail
        self.rejections.refuse(topo.COMMAND.name, reason, detail)

    def _advance(self) -> bool:
        """Integrate one sample under the held command (in SAFE, the safe law); False if the
        plant diverged."""
        if self.safe:
            meas = self.plant.measure()
            if self.inertia is None:
                self.plant.set_command(np.zeros_like(self.tau))
            else:
                q, v = meas.q(), meas.v()
                self.plant.set_command(safe_damping_torque(self.inertia(q), v, self.plant.tau_limits))
        else:
            self.plant.set_command(self.tau)
        try:
            self.plant.step(self.n_sub)
        except PlantError as exc:
            self.done = True
            self.counts["diverged"] = 1
            message = f"{exc}; the plant stops"  # formatted here: rclpy's logger takes no arguments
            self.log.error(message)
            self.housekeeping()
            return False
        self.k += 1
        self.counts["steps"] += 1
        if self.settings.duration_s and self.ns >= m.stamp_ns(self.settings.duration_s):
            self.done = True
            message = f"reached t = {self.settings.duration_s} s after {self.k} samples"
            self.log.info(message)
            if self.servo is None:  # the run's figures at its end (split mode: after the servo's status)
                self.housekeeping()  # a run shorter than HOUSEKEEPING_S of wall time had none
        return True

    def _started(self) -> bool:
        """Publish the first sample once the readers asked for are there."""
        if self._sent_at < 0:
            if self.ready():
                self._send_sample_0(self.now())
            return False
        return True

    def _send_sample_0(self, at: float) -> None:
        """Sample 0, with a warm-up before it in realtime: one /clock at t = 0 to every reader there,
        and the tick grid from when sample 0 is out. Whatever the first sends to a reader cost
        then (a first shared-memory port opened waits up to 333 ms in Fast DDS's port check,
        eProsima/Fast-DDS#6535) costs no tick. The suite's Fast DDS profile sends user data over
        UDP, which opens no such port; this still guards a user's own profile that keeps shared
        memory (docs/performance.md, "User data over UDP")."""
        if self.mode == "realtime":
            self.p_clock.publish(m.clock_cdr(0))
        self._publish_sample(at)
        if self.mode == "realtime":
            self._next_tick = self.now() + self.Ts

    def _resend_final(self) -> None:
        """Keep showing the final sample, so that a late joiner (the start script's monitor)
        still learns that the run reached its end."""
        if not self.counts.get("diverged") and not self._ahead and self.now() - self._sent_at > RESEND_S:
            self._publish_sample()

    def step(self) -> None:
        """Lockstep: advance when the command answering the current sample has arrived."""
        if self.mode != "lockstep":
            return
        if self.done:
            self._resend_final()
            return
        if not self._started():
            return
        if self._take_command() == self.ns:
            if self.stalled:
                self.stalled = False
                message = f"the command for t = {self.ns * 1e-9:.4f} s arrived; the loop runs again"
                self.log.info(message)
            if self._advance():
                self._publish_sample()
            return
        now = self.now()
        if not self.stalled and now - self._sample_since > self.settings.stall_report_s:
            self.stalled = True
            message = (
                f"stalled: no valid command for t = {self.ns * 1e-9:.4f} s for "
                f"{self.settings.stall_report_s:g} s (lockstep waits for it)"
            )
            self.log.warning(message)
            self.housekeeping()
        if now - self._sent_at > RESEND_S:
            self._publish_sample()  # nobody answered: a subscriber may have joined late

    def _integrate_ahead(self) -> None:
        """Realtime: the command answering the current sample is in, so integrate to the next one now.

        The state at tick k + 1 depends only on the state at k and the command held over the
        sample, so it can be computed as soon as that command arrives; it is published at the
        tick itself, as a sensor would sample it. The plant's own computation then stays off
        the loop's critical path.
        """
        if self.done or self._ahead or self._sent_at < 0 or self.safe:
            return  # in SAFE the tick takes the commands, to count them toward leaving it
        if self._take_command() == self.ns:
            self._ahead = self._advance()
            if self._ahead:
                self._ahead_msgs = self._sample_msgs()  # the tick then only sends

    def spin_timeout(self) -> float:
        """Realtime: the spin loop waits no longer than to the next tick.

        The ticks come from the loop's own wait, not from an executor timer: a timer is handled
        on a thread of its own and costs a second thread wake-up per tick.
        """
        if self.mode != "realtime":
            return TICK_S
        return min(TICK_S, max(0.0, self._next_tick - self.now()))

    def poll(self) -> None:
        """Realtime: run the tick that is due, if one is; missed ticks are skipped and counted."""
        if self.mode != "realtime":
            return
        now = self.now()
        if now < self._next_tick:
            return
        if self._sent_at < 0:
            # Until sample 0 is out, a tick only asks whether the readers are there: graph queries,
            # which can take longer than a 1 ms tick. Asked at the tick rate, the spin loop would
            # never sleep, and under SCHED_FIFO on a CPU of its own it would starve its own DDS
            # threads (same priority, no time slicing), which discover those readers. There is no
            # loop to fall behind yet, so nothing is counted missed either.
            self._next_tick = now + READY_CHECK_S
            self._tick(now)
            return
        missed = int((now - self._next_tick) // self.Ts)  # whole ticks gone by: the plant fell behind
        if missed:
            self.counts["overruns"] += missed
            self.counts["overrun_events"] += 1
            late_ms = 1e3 * (now - self._next_tick)
            if late_ms > self.longest_overrun_ms:
                self.longest_overrun_ms, self.longest_overrun_at_s = late_ms, self.ns * 1e-9
        self._next_tick += (missed + 1) * self.Ts  # on the grid; missed ticks are skipped, not caught up
        self._tick(now)

    def _tick(self, tick: float) -> None:
        """Realtime: at every tick of the wall clock, publish the next sample, whatever arrived."""
        if self.servo is not None:
            self._servo_tick(tick)
            return
        if not self._started():
            return
        if self._ahead:  # this sample's command came in time, and was integrated at once
            self._ahead = False
            self._fresh = False
            self._watch(commanded=True)
            self._publish_sample(tick, self._ahead_msgs)
            return
        if self.done:
            self._resend_final()
            return
        if self._take_command() != self.ns:
            self.counts["late"] += 1  # the command for this sample is not in: hold the last one
        # The watchdog looks for a lost controller, not a late one: a valid command for an earlier
        # sample (taken now, or on arrival) is held, and counts (a loop beyond its cores answers
        # late, yet answers).
        self._watch(self._fresh)
        self._fresh = False
        if self._advance():
            self._publish_sample(tick)

    def _servo_tick(self, tick: float) -> None:
        """Split mode: publish the sample integrated at the last tick, then (no DDS between) the
        servo's input at its state, and integrate the next sample under it."""
        assert self.servo is not None
        if self._sent_at < 0:
            if not self.ready():
                return
            self._send_sample_0(tick)
        elif self._ahead:
            self._ahead = False
            self._publish_sample(tick, self._ahead_msgs)
        else:
            self._resend_final()
            return
        if self.done:
            return
        # The servo reads the sensors the sample went out with: one reading per tick.
        meas = self._measured[1] if self._measured and self._measured[0] == self.ns else self.plant.measure()
        self.tau = self.servo.tick(self.ns, meas.q(), meas.v())
        # Signed: the process model takes the servo's commands only (an intruder's would skew its bias).
        self.p_servo_cmd.publish(self.authority.command_cdr(self.layout, self.ns, self.tau, topo.SERVO_COMMAND.name))
        if self.k % self.servo_every == 0:
            self.publish_servo_status()
        now = self.now()
        if now - self._housekept_at >= HOUSEKEEPING_S:  # a loop this busy may starve the node's timer
            self.housekeeping()
        if self._advance():
            self._ahead = True
            self._ahead_msgs = self._sample_msgs()
        if self.finished():  # the run's figures, at its end
            self.publish_servo_status()
            self.housekeeping()

    def finished(self) -> bool:
        """The run has reached its end (or the plant diverged)."""
        return self.done

    def publish_servo_status(self) -> None:
        """/diagnostics, status plant_simulator/servo: plan age, projections, fallbacks."""
        assert self.servo is not None
        d = self.servo.last
        level = 1 if d.stale else 0
        message = f"F_s alone: {d.stale_reason}" if d.stale else "plan applied"
        recent = 0 if self.finished() else SERVO_STATUS_RECENT
        vals = [("t", self.ns * 1e-9), *self.servo.values(recent), ("overruns", self.counts["overruns"])]
        self.p_servo_diag.publish(m.diagnostics_cdr(self.ns, f"{topo.PLANT}/servo", level, message, vals))

    def _watch(self, commanded: bool) -> None:
        """The realtime watchdog: into SAFE after command_timeout_samples ticks in a row without
        a new valid command, out after command_resume_samples ticks in a row with one; each
        change goes out on /plant/diagnostics at once."""
        if commanded:
            self._missing, self._commanded = 0, self._commanded + 1
        else:
            self._missing, self._commanded = self._missing + 1, 0
        if not self.safe and self._missing >= self.settings.command_timeout_samples:
            self.safe = True
            self.counts["safe_entries"] += 1
            message = f"SAFE: no valid command for {self._missing} samples; rate damping until commands resume"
            self.log.error(message)
            self.housekeeping()
        elif self.safe and self._commanded >= self.settings.command_resume_samples:
            self.safe = False
            message = f"commands resumed ({self._commanded} ticks in a row): leaving SAFE"
            self.log.info(message)
            self.housekeeping()

    def housekeeping(self) -> None:
        """/plant/diagnostics: commands received, rejected (and why), late; steps; latency."""
        self._housekept_at = self.now()
        level = 2 if self.safe else 1 if (self.counts["rejected"] or self.stalled) else 0
        lat = np.asarray(self.latencies_ms) if self.latencies_ms else np.zeros(1)
        vals = [
            *self.counts.items(),
            ("longest_overrun_ms", self.longest_overrun_ms),
            ("longest_overrun_at_s", self.longest_overrun_at_s),
            ("last_rejection", self.last_reject),
            ("t", self.ns * 1e-9),
            ("latency_median_ms", float(np.median(lat))),
            ("latency_p99_ms", float(np.percentile(lat, 99))),
            ("latency_p999_ms", float(np.percentile(lat, 99.9))),
            ("latency_max_ms", float(lat.max())),
            ("latency_samples", len(self.latencies_ms)),
            ("mode", self.mode),
            ("safe", self.safe),
            ("stalled", self.stalled),
            *(self.tracker.values() if self.tracker is not None else []),
            *(self.servo.values(0 if self.finished() else SERVO_STATUS_RECENT) if self.servo is not None else []),
            *self.rejections.values(),
        ]
        message = "SAFE" if self.safe else "stalled" if self.stalled else "commands"
        self.p_diag.publish(m.diagnostics_cdr(self.ns, topo.PLANT, level, message, vals))


class PlantSimulator(SuiteNode):
    """The rclpy adapter of :class:`PlantLogic`: the plant from the configs, the start-up wait
    from the graph, the ticks from the spin loop and the housekeeping every second."""

    def __init__(self) -> None:
        super().__init__(topo.PLANT)
        p = self.params
        settings = load_plant_settings(Path(p["plant_config"]))
        plant = Plant(self.model.description, settings, joint_order=self.layout.joint_names)
        q0, v0 = self.model.initial_state()
        plant.reset(q0, v0)
        loop = PlantLoopSettings(
            p["duration_s"],
            p["on_bad_command"],
            p["clock_every"],
            p["command_timeout_samples"],
            p["command_resume_samples"],
            p["stall_report_s"],
        )
        ws = self.model.create_workspace()
        cs = self.ctl_settings
        reference = make_reference(cs.reference, self.layout, initial_task_pose(self.model))
        arm = self.layout.arm_index(cs.reference.arm)
        tracker = Tracker(reference, arm, self.layout.ee_position_slice(arm))
        servo = None
        if p["servo"]:
            servo = Servo(
                self.model,
                dataclasses.replace(cs, variant=p["servo_variant"]),
                reference,
                ServoSettings(max_plan_age_s=p["servo_max_plan_age_s"]),
            )
        self.plant_logic = PlantLogic(
            self.layout,
            plant,
            self.Ts,
            self.mode,
            loop,
            self.pub,
            ready=self._readers_there,
            log=self.get_logger(),
            inertia=lambda q: mass_matrix(self.model, ws, q),
            servo=servo,
            servo_diagnostics_every=p["servo_diagnostics_every"],
            tracker=tracker,
        )
        self.wire(self.plant_logic)
        if self.mode == "lockstep":
            self.start_stepping()
        self.create_timer(HOUSEKEEPING_S, self.plant_logic.housekeeping, clock=self.wall)

    def _readers_there(self) -> bool:
        """Every reader the start script asked for is subscribed: nobody misses the first sample."""
        p = self.params
        return (
            self._counted[topo.JOINT_STATES.name].get_subscription_count() >= p["wait_for_subscribers"]
            and all(subscribed_by(self, n, [topo.JOINT_STATES.name]) for n in names(p["wait_for_readers"]))
            and (not p["wait_for_node"] or subscribed_by(self, p["wait_for_node"], self._counted))
            and (not p["wait_for_clock_node"] or subscribed_by(self, p["wait_for_clock_node"], [topo.CLOCK_TOPIC.name]))
        )

    def spin_timeout(self) -> float:
        return self.plant_logic.spin_timeout()

    def poll(self) -> None:
        self.plant_logic.poll()
