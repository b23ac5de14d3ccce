"""The PNMPC controller node: state, model output and reference in; the actuator command out."""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pnmpc_core.controller import (
    VARIANTS,
    GainSettings,
    PnmpcController,
    WeightSettings,
    even_blocking,
)
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import initial_task_pose
from pnmpc_core.reference import make_reference
from pnmpc_core.settings import SettingsValueError

from ..wiring import messages as m
from ..wiring import topology as topo
from .base import StampedStore, SuiteNode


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
            raise PnmpcError(f"reference has {len(mu)} points from t = {self.start_ns * 1e-9} s; "
                             f"the horizon needs points {i0} to {i1 - 1}")  # fmt: skip
        return mu[i0:i1], mud[i0:i1], mudd[i0:i1]

    def covers(self, ns: int, points: int) -> bool:
        i0 = (ns - self.start_ns) // self.Ts_ns
        return 0 <= i0 and i0 + points <= len(self.arrays[0])


class ControllerNode(SuiteNode):
    """The PNMPC: state, bias and reference in; actuator command and diagnostics out."""

    WEIGHTS = ("weights.position", "weights.velocity", "weights.input")
    GAINS = ("gains.omega", "gains.zeta", "gains.null_space_damping")

    def __init__(self) -> None:
        super().__init__(topo.CONTROLLER)
        s = self.ctl_settings
        self.declare_parameter("variant", s.variant, ParameterDescriptor(
            description="pnmpc | pnmpc1 | nmpc | passivity", read_only=True))  # fmt: skip
        self.declare_parameter("horizon", s.horizon, ParameterDescriptor(
            description="prediction horizon Np, in samples", read_only=True))  # fmt: skip
        for name in self.WEIGHTS:
            self.declare_parameter(name, float(getattr(s.weights, name.split(".")[1])),
                                   ParameterDescriptor(description=f"cost weight ({name}), takes effect next sample"))  # fmt: skip
        for name, text in zip(self.GAINS, ("omega of F_s (rad/s)", "damping ratio zeta of F_s",
                                           "null-space damping k_N (1/s)")):  # fmt: skip
            self.declare_parameter(name, float(getattr(s.gains, name.split(".")[1])),
                                   ParameterDescriptor(description=f"{text}, takes effect next sample"))  # fmt: skip
        variant = self.get_parameter("variant").value
        horizon = int(self.get_parameter("horizon").value)
        if variant not in VARIANTS:
            raise PnmpcError(f"parameter variant: must be one of {list(VARIANTS)}, got {variant!r}")
        if horizon < 1:
            raise PnmpcError(f"parameter horizon: must be >= 1, got {horizon}")
        blocking = s.blocking if horizon == s.horizon else even_blocking(horizon)
        try:
            weights, gains = self._weights_and_gains(lambda name: self.get_parameter(name).value)
        except PnmpcError as exc:
            raise PnmpcError(f"parameter {exc}") from None
        # Lockstep runs in simulation time: a wall-clock deadline would make it non-deterministic.
        deadline = s.deadline_s if self.mode == "realtime" else 0.0
        self.settings = dataclasses.replace(s, variant=variant, horizon=horizon, blocking=blocking, weights=weights,
                                            gains=gains, deadline_s=deadline)  # fmt: skip
        self.controller = PnmpcController(self.model, self.settings, make_reference(
            self.settings.reference, self.layout, initial_task_pose(self.model)))  # fmt: skip
        self.add_on_set_parameters_callback(self._on_parameters)
        self.subscribe_state()
        self.ym_store, self.ref_store = StampedStore(), StampedStore()
        self.sub(topo.MODEL_OUTPUT, JointState, self.ym_store)
        self.sub(topo.REFERENCE_TOPIC, JointTrajectory, self.ref_store)
        self._windows: OrderedDict[int, SampledReference] = OrderedDict()  # parsed once, by start stamp
        self.fallbacks = 0
        self.bias_held = 0  # realtime: samples whose y_m was not in, so the bias estimate was held
        self.reference_short = 0  # realtime: samples skipped because no reference window covered them
        self.p_cmd = self.pub(topo.COMMAND, JointState)
        self.p_diag = self.pub(topo.DIAGNOSTICS, DiagnosticArray)
        self._new_weights: WeightSettings | None = None
        self._new_gains: GainSettings | None = None
        self.start_stepping()

    def _reference_for(self, ns: int) -> SampledReference | None:
        """The newest window that holds this sample's whole horizon."""
        for start in self.ref_store.stamps_newest_first():
            if start > ns:
                continue
            if start not in self._windows:
                self._windows[start] = SampledReference(start, self.Ts_ns,
                                                        *m.parse_reference(self.layout, self.ref_store.get(start)))  # fmt: skip
                while len(self._windows) > 4:
                    self._windows.popitem(last=False)
            window = self._windows[start]
            return window if window.covers(ns, self.settings.horizon + 1) else None
        return None

    def _weights_and_gains(self, value: Callable[[str], Any]) -> tuple[WeightSettings, GainSettings]:
        """The settings from the parameters' values; PnmpcError naming the one that is wrong."""

        def build(cls: type, names: tuple[str, ...]) -> Any:
            values = {}
            for name in names:
                v = value(name)
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise PnmpcError(f"{name}: must be a number, got {v!r}")
                values[name.split(".")[1]] = float(v)
            try:
                return cls(**values)
            except SettingsValueError as exc:
                raise PnmpcError(f"{names[0].split('.')[0]}.{exc.key}: {exc.message}") from None

        return build(WeightSettings, self.WEIGHTS), build(GainSettings, self.GAINS)

    def _on_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate weights and gains as a whole; the step applies them at the next sample."""
        new = {p.name: p.value for p in params}
        if not any(n in new for n in self.WEIGHTS + self.GAINS):
            return SetParametersResult(successful=True)
        try:
            w, g = self._weights_and_gains(lambda name: new[name] if name in new else self.get_parameter(name).value)
        except PnmpcError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        try:
            self.controller.gain_matrices(g)  # the passivity settings must still admit F_s
        except PnmpcError as exc:
            return SetParametersResult(successful=False, reason=f"gains: {exc}")
        self._new_weights, self._new_gains = w, g
        return SetParametersResult(successful=True)

    def _step(self) -> None:
        if self.mode == "lockstep":  # exact: this sample's model output and reference
            state = self.next_state(self.ym_store)
            if state is None:
                return
            ns, q, v = state
            reference = self._reference_for(ns)
            if reference is None:
                return  # its window is on the way
            ym_msg = self.ym_store.get(ns)
        else:  # realtime: answer the newest state at once, with what is in
            state = self.next_state()
            if state is None:
                return
            ns, q, v = state
            reference = self._reference_for(ns)
            if reference is None:
                self.reference_short += 1  # no window covers this sample: the plant holds its command
                return
            ym_msg = self.ym_store.get(ns)
            if ym_msg is None:
                self.bias_held += 1
        if self._new_weights is not None:
            self.controller.set_weights(self._new_weights)
            self._new_weights = None
        if self._new_gains is not None:
            self.controller.set_gains(self._new_gains)
            self._new_gains = None
        y_m = None if ym_msg is None else m.parse_task_vector(self.layout, ym_msg)
        self.controller.reference = reference
        out = self.controller.step(ns * 1e-9, q, v, y_m=y_m)
        # The command first, on its own: the plant is waiting for it, nobody is for the diagnostics.
        cmd = m.command_msg(self.layout, ns, out.tau)
        self.p_cmd.publish(cmd)
        dg = out.diagnostics
        self.fallbacks += bool(dg.fallback)
        pos = self.layout.ee_position_slice(self.layout.arm_index(self.settings.reference.arm))
        vals = [("V", dg.V), ("supply_rate", dg.supply_rate), ("passivity_margin", dg.passivity_margin),
                ("passivity_scale", dg.passivity_scale), ("constraint_imposed", dg.constraint_imposed),
                ("status", dg.status), ("iterations", dg.iterations), ("solve_time_ms", 1e3 * dg.solve_time_s),
                ("step_time_ms", 1e3 * dg.step_time_s), ("fallback", dg.fallback),
                ("fallback_reason", dg.fallback_reason), ("position_error_m", float(np.linalg.norm(out.e[pos]))),
                ("fallbacks", self.fallbacks), ("bias_held", self.bias_held),
                ("reference_short", self.reference_short)]  # fmt: skip
        diag = m.diagnostics_msg(ns, "pnmpc_controller", 1 if dg.fallback else 0, dg.status, vals)
        self.p_diag.publish(diag)
        self._outputs = [(self.p_cmd, cmd), (self.p_diag, diag)]
        self.done_ns = ns
