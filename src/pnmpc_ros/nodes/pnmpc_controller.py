"""The PNMPC controller node: state, model output and reference in; the actuator command out.

The paper's controller CSCI. Each sample it forms the bias d = y - y_m from the process model's
prediction, takes the reference window that covers its horizon, and runs the core's
:class:`PnmpcController` step (the passivity-constrained QP around the terminal law F_s).
Weights and gains change while running and take effect at the next sample.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory

from pnmpc_core.controller import (
    ControllerSettings,
    ControlOutput,
    GainSettings,
    PnmpcController,
    WeightSettings,
    even_blocking,
)
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, initial_task_pose, mass_matrix
from pnmpc_core.process_model import bias, output
from pnmpc_core.reference import Reference, make_reference
from pnmpc_core.safety import safe_damping_torque

from ..wiring import messages as m
from ..wiring import topology as topo
from .base import PublisherFactory, StampedStore, StateLogic, SuiteNode
from .parameters import CONTROLLER_GAINS, CONTROLLER_WEIGHTS, ParameterError, weights_and_gains

#: Parsed reference windows kept (a window is parsed once, when first used).
WINDOWS_KEPT = 4
#: Realtime: a model output up to this many samples older than the newest answered one is still
#: taken, as a bias sample (within the states kept, base.HISTORY).
LATE_BIAS_SAMPLES = 32


class SampledReference:
    """The reference as received: the points of one reference message, one per sample from its stamp.

    A window stamped before the current sample (realtime, when the newest has not arrived)
    is read from the right offset, not from its first point.
    """

    def __init__(self, start_ns: int, Ts_ns: int, mu: np.ndarray, mud: np.ndarray, mudd: np.ndarray) -> None:
        self.start_ns, self.Ts_ns = start_ns, Ts_ns
        self.arrays = (mu, mud, mudd)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(t)
        i0 = round((m.stamp_ns(float(t[0])) - self.start_ns) / self.Ts_ns)
        i1 = i0 + len(t)
        mu, mud, mudd = self.arrays
        if i0 < 0 or i1 > len(mu):
            raise PnmpcError(
                f"reference has {len(mu)} points from t = {self.start_ns * 1e-9} s; "
                f"the horizon needs points {i0} to {i1 - 1}"
            )
        return mu[i0:i1], mud[i0:i1], mudd[i0:i1]

    def covers(self, ns: int, points: int) -> bool:
        i0 = (ns - self.start_ns) // self.Ts_ns
        return i0 >= 0 and i0 + points <= len(self.arrays[0])


def controller_settings(
    base: ControllerSettings, params: dict[str, Any], mode: str
) -> tuple[ControllerSettings, WeightSettings, GainSettings]:
    """The settings the node runs: the controller config with its parameters' overrides.

    Lockstep runs in simulation time, so the solver deadline (wall clock) is off there: it would
    make the run non-deterministic.
    """
    horizon = params["horizon"]
    blocking = base.blocking if horizon == base.horizon else even_blocking(horizon)
    weights, gains = weights_and_gains(params.__getitem__)
    deadline = base.deadline_s if mode == "realtime" else 0.0
    settings = dataclasses.replace(
        base,
        variant=params["variant"],
        horizon=horizon,
        blocking=blocking,
        weights=weights,
        gains=gains,
        deadline_s=deadline,
    )
    return settings, weights, gains


SPLIT_GAINS = (
    "gains: in split mode (servo) F_s is evaluated by plant_simulator's servo with controller_config's gains; "
    "change them there and restart"
)


def check_split_mode(mode: str, gains: GainSettings, config_gains: GainSettings) -> None:
    """Split mode runs in realtime, with the gains the servo has too (controller_config's)."""
    if mode != "realtime":
        raise ParameterError("parameter servo: split mode runs in realtime mode only (mode:=realtime)")
    if gains != config_gains:
        raise ParameterError(f"parameter gains.*: {SPLIT_GAINS}")


class ControllerLogic(StateLogic):
    """The PNMPC on the suite's samples.

    In lockstep a sample is answered once its state, its model output y_m and a reference
    window covering its horizon are all in, in order. In realtime the newest state is answered at
    once: without its y_m the bias estimate takes the newest bias sample there is instead, d of
    an earlier sample whose y_m came after that sample was answered (``bias_late``), or, with
    none newer than the last one taken, is held (``bias_held``). Without a covering window the
    sample is skipped (``reference_short``) and the plant holds its command.

    Why late model outputs count: at 1 kHz in split mode the process model's y_m(k) comes after
    the controller took state k in nine samples of ten, and a bias held for most of a second
    while the contact force changed lost the track (docs/performance.md, "2026-12-24, evening:
    the lost track was the bias").
    """

    def __init__(
        self, model: RobotModel, settings: ControllerSettings, mode: str, pub: PublisherFactory, *, servo: bool = False
    ) -> None:
        super().__init__(model.layout, mode, m.stamp_ns(settings.sample_time_s))
        self.servo = servo  # split mode: a plan per answered sample instead of a command
        self.settings = settings
        self.config_reference = make_reference(settings.reference, self.layout, initial_task_pose(model))
        self.controller = PnmpcController(model, settings, self.config_reference)
        self.ym_store, self.ref_store = StampedStore(), StampedStore()
        self._windows: OrderedDict[int, SampledReference] = OrderedDict()  # parsed once, by start stamp
        self.fallbacks = 0
        self.bias_held = 0  # realtime: samples whose y_m was not in, nor a newer late one: the bias estimate was held
        self.bias_late = 0  # realtime: samples whose bias sample was an earlier sample's late y_m
        self._task_ws = model.create_workspace()  # y of an earlier sample, for its late y_m
        self.reference_short = 0  # realtime: samples skipped because no reference window covered them
        self.safe_commands = 0  # samples answered with the safe command (the controller failed)
        self._safe_ws = model.create_workspace()
        self.last_safe_reason = ""
        self.p_cmd = pub(topo.PLAN if servo else topo.COMMAND)
        self.p_diag = pub(topo.DIAGNOSTICS)
        self.plans = 0
        self._new_weights: WeightSettings | None = None
        self._new_gains: GainSettings | None = None
        self._pos = self.layout.ee_position_slice(self.layout.arm_index(settings.reference.arm))

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        lay = self.layout
        take_ym = self.stored(
            topo.MODEL_OUTPUT,
            self.ym_store,
            partial(m.parse_task_vector, lay),
            decode=partial(m.decode_task_vector, lay),
            late_ns=LATE_BIAS_SAMPLES * self.Ts_ns if self.mode == "realtime" else 0,
        )
        ym = (topo.MODEL_OUTPUT, take_ym)
        if self.servo:  # split mode: mu_r from controller_config, as the servo takes it (no window to wait for)
            return [*super().handlers(), ym]
        return [
            *super().handlers(),
            ym,
            (topo.REFERENCE_TOPIC, self.guarded(topo.REFERENCE_TOPIC, self._take_reference)),
        ]

    def _take_reference(self, msg: JointTrajectory) -> None:
        """A window is checked whole (coordinates, sizes, finite, one point per sample) on arrival;
        it may start before the newest handled sample as long as it still covers it."""
        arrays = m.parse_reference(self.layout, msg, self.Ts_ns)
        ns = m.from_stamp(msg.header.stamp)
        if self.admit(topo.REFERENCE_TOPIC, self.ref_store, msg, ns, span_ns=(len(arrays[0]) - 1) * self.Ts_ns):
            self.ref_store.put(msg, arrays, ns)
            self.step()

    def reference_for(self, ns: int) -> Reference | None:
        """The newest window that holds this sample's whole horizon, or None (in split mode,
        controller_config's reference itself, which the servo evaluates at every tick: the two
        must agree).

        The newest window stamped at or before the sample is the only candidate: every window
        has the same length, so an older one ends earlier. Newest means by stamp, not by
        arrival (a replay may deliver windows out of order).
        """
        if self.servo:
            return self.config_reference
        start = max((s for s in self.ref_store.stamps_newest_first() if s <= ns), default=None)
        if start is None:
            return None
        if start not in self._windows:
            self._windows[start] = SampledReference(start, self.Ts_ns, *self.ref_store.parsed(start))
            while len(self._windows) > WINDOWS_KEPT:
                self._windows.popitem(last=False)
        window = self._windows[start]
        return window if window.covers(ns, self.settings.horizon + 1) else None

    def request(self, weights: WeightSettings, gains: GainSettings) -> None:
        """New weights and gains (already validated), applied at the next sample."""
        self._new_weights, self._new_gains = weights, gains

    def step(self) -> None:
        if self.mode == "lockstep":  # exact: this sample's model output and reference
            state = self.next_state(self.ym_store)
            if state is None:
                return
            ns, q, v = state
            reference = self.reference_for(ns)
            if reference is None:
                return  # its window is on the way
            ym_msg = self.ym_store.get(ns)
        else:  # realtime: answer the newest state at once, with what is in
            state = self.next_state()
            if state is None:
                return
            ns, q, v = state
            reference = self.reference_for(ns)
            if reference is None:
                self.reference_short += 1  # no window covers this sample: the plant holds its command
                return
            ym_msg = self.ym_store.get(ns)
            if ym_msg is None and not self._fold_late_bias(ns):
                self.bias_held += 1
        if self._new_weights is not None:
            self.controller.set_weights(self._new_weights)
            self._new_weights = None
        if self._new_gains is not None:
            self.controller.set_gains(self._new_gains)
            self._new_gains = None
        y_m = None if ym_msg is None else self.ym_store.parsed(ns)
        self.controller.reference = reference
        out: ControlOutput | None = None
        try:
            out = self.controller.step(ns * 1e-9, q, v, y_m=y_m)
            unsafe = "" if self._admissible(out.tau) else "its torque is not finite or not within the limits"
        except Exception as exc:  # whatever failed, the plant gets a command it can apply
            unsafe = f"the controller failed: {type(exc).__name__}: {exc}"
        if out is None or unsafe:
            self._send_safe(ns, q, v, unsafe)
            return
        # The command (split mode: the plan) first, on its own: the plant is waiting for it, nobody
        # is for the diagnostics.
        if self.servo:
            assert out.plan is not None
            cmd = self.authority.plan_cdr(self.layout, out.plan)
            self.plans += 1
        else:
            cmd = self.authority.command_cdr(self.layout, ns, out.tau)
        self.p_cmd.publish(cmd)
        dg = out.diagnostics
        self.fallbacks += bool(dg.fallback)
        vals = [
            ("V", dg.V),
            ("supply_rate", dg.supply_rate),
            ("passivity_margin", dg.passivity_margin),
            ("passivity_scale", dg.passivity_scale),
            ("constraint_imposed", dg.constraint_imposed),
            ("status", dg.status),
            ("iterations", dg.iterations),
            ("solve_time_ms", 1e3 * dg.solve_time_s),
            ("step_time_ms", 1e3 * dg.step_time_s),
            ("fallback", dg.fallback),
            ("fallback_reason", dg.fallback_reason),
            ("position_error_m", float(np.linalg.norm(out.e[self._pos]))),
            ("fallbacks", self.fallbacks),
            ("bias_held", self.bias_held),
            ("bias_late", self.bias_late),
            ("reference_short", self.reference_short),
            ("variant", self.settings.variant),
            ("safe_commands", self.safe_commands),
            *([("plans", self.plans)] if self.servo else []),
            ("rejected", self.rejections.total),
            *self.rejections.values(),
        ]
        diag = m.diagnostics_cdr(ns, topo.CONTROLLER, 1 if dg.fallback else 0, dg.status, vals)
        self.p_diag.publish(diag)
        self._outputs = [(self.p_cmd, cmd), (self.p_diag, diag)]
        self.done_ns = ns

    def _fold_late_bias(self, ns: int) -> bool:
        """Fold d = y - y_m of the newest earlier sample whose y_m and state are both in and
        that is newer than the last bias sample folded; False if there is none."""
        last = self.controller.bias_time_s
        last_ns = -1 if last is None else round(last * 1e9)
        ready = [
            k
            for k in self.ym_store.stamps_newest_first()  # by arrival, not by stamp: hence max() below
            if last_ns < k < ns
            and self.ym_store.parsed(k) is not None  # sample 0's is empty: nothing predicted it
            and self.js.get(k) is not None
            and self.odom.get(k) is not None
        ]
        if not ready:
            return False
        k = max(ready)
        model = self.controller.model
        y = output(model, self._task_ws, *self.state(k))
        self.controller.update_bias(bias(model, y, self.ym_store.parsed(k)), k * 1e-9)
        self.bias_late += 1
        return True

    def _admissible(self, tau: np.ndarray) -> bool:
        lim = self.controller.model.torque_limits
        return bool(tau.shape == lim.shape and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= lim))

    def _send_safe(self, ns: int, q: np.ndarray, v: np.ndarray, reason: str) -> None:
        """The safe command (rate damping within the limits) for a sample the controller could
        not answer, flagged in /diagnostics at level ERROR."""
        if self.servo:  # no command to send: the servo's plan goes stale and it applies F_s alone
            text = f"sample {ns * 1e-9:.4f} s: {reason}; no plan sent"  # rclpy's logger takes no arguments
            self.rejections.log.error(text)
            vals0: list[tuple[str, object]] = [("fallback", True), ("fallback_reason", reason), ("plans", self.plans)]
            diag0 = m.diagnostics_cdr(ns, topo.CONTROLLER, 2, "no plan", vals0)
            self.p_diag.publish(diag0)
            self._outputs = [(self.p_diag, diag0)]
            self.done_ns = ns
            return
        model = self.controller.model
        try:
            M = mass_matrix(model, self._safe_ws, q)
        except Exception:  # q itself is the trouble: no damping, but no push either
            M = np.full((model.layout.n_v, model.layout.n_v), np.nan)
        tau = safe_damping_torque(M, v, model.torque_limits)
        cmd = self.authority.command_cdr(self.layout, ns, tau)
        self.p_cmd.publish(cmd)
        self.safe_commands += 1
        self.last_safe_reason = reason
        message = f"sample {ns * 1e-9:.4f} s: {reason}; sent the safe command"
        self.rejections.log.error(message)
        vals: list[tuple[str, object]] = [
            ("fallback", True),
            ("fallback_reason", reason),
            ("safe_command", True),
            ("safe_commands", self.safe_commands),
            ("fallbacks", self.fallbacks),
            ("variant", self.settings.variant),
        ]
        diag = m.diagnostics_cdr(ns, topo.CONTROLLER, 2, "safe command", vals)
        self.p_diag.publish(diag)
        self._outputs = [(self.p_cmd, cmd), (self.p_diag, diag)]
        self.done_ns = ns


class ControllerNode(SuiteNode):
    """The rclpy adapter of :class:`ControllerLogic`, with weights and gains settable while running."""

    RUNTIME = tuple(p.name for p in CONTROLLER_WEIGHTS + CONTROLLER_GAINS)

    def __init__(self) -> None:
        super().__init__(topo.CONTROLLER)
        settings, _, _ = controller_settings(self.ctl_settings, self.params, self.mode)
        self.settings = settings
        self.servo: bool = self.params["servo"]
        if self.servo:
            check_split_mode(self.mode, settings.gains, self.ctl_settings.gains)
        self.controller_logic = ControllerLogic(self.model, settings, self.mode, self.pub, servo=self.servo)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.wire(self.controller_logic)
        self.start_stepping()

    def _on_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate weights and gains as a whole; the step applies them at the next sample."""
        new = {p.name: p.value for p in params}
        if not any(n in new for n in self.RUNTIME):
            return SetParametersResult(successful=True)
        if self.servo and any(p.name in new for p in CONTROLLER_GAINS):
            return SetParametersResult(successful=False, reason=SPLIT_GAINS)
        try:
            w, g = weights_and_gains(lambda name: new[name] if name in new else self.get_parameter(name).value)
            self.controller_logic.controller.gain_matrices(g)  # the passivity settings must still admit F_s
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except (PnmpcError, ArithmeticError) as exc:
            return SetParametersResult(successful=False, reason=f"gains: {exc}")
        self.controller_logic.request(w, g)
        return SetParametersResult(successful=True)
