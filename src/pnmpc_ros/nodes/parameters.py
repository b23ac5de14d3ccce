"""Every node's ROS parameters, declared once: name, type, default, read-only or not, check and
description (as ros2_controllers declares them with generate_parameter_library).

The nodes declare and validate from these tables, ``docs/parameters.md`` is them rendered
(``python -m pnmpc_ros.wiring.docs parameters``), and a test checks that the two agree. No rclpy
here: the tables are plain data, read by the rclpy adapter in ``base``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pnmpc_core.controller import VARIANTS, ControllerSettings, GainSettings, WeightSettings
from pnmpc_core.description import default_config_dir
from pnmpc_core.settings import SettingsValueError

from ..errors import SuiteError
from ..wiring import topology as topo

#: The parameter values read so far (in table order) and the node's controller settings: what a
#: default or a check may depend on.
Context = Mapping[str, Any]


class ParameterError(SuiteError, ValueError):
    """A parameter value that a node refuses; the text names the parameter."""


@dataclass(frozen=True)
class Check:
    """A rule on a parameter's value, and the words that state it (in the docs and in the error)."""

    rule: str  # "an integer >= 1"; may name other parameters
    ok: Callable[[Any, Context], bool]
    #: The rule with the context's numbers filled in, for the error message (default: ``rule``).
    explain: Callable[[Context], str] | None = None

    def message(self, ctx: Context) -> str:
        return self.explain(ctx) if self.explain is not None else self.rule


@dataclass(frozen=True)
class Param:
    name: str
    type: type  # bool, int, float or str: the ROS parameter type
    default: Any  # a value, or a function of the context
    description: str
    read_only: bool = True
    check: Check | None = None
    #: How the docs state a default that is computed (``default`` is then a function).
    default_doc: str = ""

    def default_value(self, ctx: Context) -> Any:
        return self.default(ctx) if callable(self.default) else self.default

    def validate(self, value: Any, ctx: Context) -> Any:
        """The value if it is of this parameter's type and passes its check; ParameterError if not."""
        if self.type is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # -p duration_s:=5 is an integer to ROS
        if type(value) is not self.type:
            raise ParameterError(f"parameter {self.name}: must be of type {self.type.__name__}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(f"parameter {self.name}: must be finite, got {value!r}")
        if self.check is not None and not self.check.ok(value, ctx):
            raise ParameterError(f"parameter {self.name}: must be {self.check.message(ctx)}, got {value!r}")
        return value


def _int_range(lo: int, hi: int | None = None) -> Check:
    rule = f"an integer >= {lo}" if hi is None else f"an integer {lo}-{hi}"
    return Check(rule, lambda v, _c: v >= lo and (hi is None or v <= hi))


def _one_of(*choices: str) -> Check:
    return Check(f"one of {list(choices)}", lambda v, _c: v in choices)


def _non_negative() -> Check:
    return Check("a number >= 0", lambda v, _c: v >= 0)


def _cfg(name: str) -> str:
    return str(default_config_dir() / name)


def _settings(ctx: Context) -> ControllerSettings:
    settings: ControllerSettings = ctx["controller_settings"]
    return settings


COMMON: tuple[Param, ...] = (
    Param(
        "robot_config",
        str,
        _cfg("robot.yaml"),
        "robot description YAML (config/robot.yaml)",
        default_doc="the installed config/robot.yaml",
    ),
    Param(
        "plant_config",
        str,
        _cfg("plant.yaml"),
        "plant settings YAML (config/plant.yaml)",
        default_doc="the installed config/plant.yaml",
    ),
    Param(
        "controller_config",
        str,
        _cfg("controller.yaml"),
        "controller settings YAML (config/controller.yaml)",
        default_doc="the installed config/controller.yaml",
    ),
    Param(
        "mode",
        str,
        "lockstep",
        "lockstep (deterministic, in simulation time) or realtime (the wall clock)",
        check=_one_of("lockstep", "realtime"),
    ),
    Param(
        "realtime_priority",
        int,
        0,
        "realtime mode: SCHED_FIFO priority of the node's threads, 1-99 (0: the normal scheduler)",
        check=_int_range(0, 99),
    ),
    Param(
        "max_ahead_samples",
        int,
        50,
        "a message stamped more than this many samples after the newest sample the node has handled is "
        "refused (as one stamped before it, or a second, different one for a stamp it holds)",
        check=_int_range(1, 10_000),
    ),
)

PLANT: tuple[Param, ...] = (
    Param("duration_s", float, 0.0, "stop stepping at this simulation time (0: never)", check=_non_negative()),
    Param(
        "on_bad_command",
        str,
        "hold",
        "hold the last valid command, or safe (zero torque), when a command is rejected",
        check=_one_of("hold", "safe"),
    ),
    Param(
        "wait_for_subscribers",
        int,
        0,
        "publish the first sample only once /joint_states has this many subscriptions",
        check=_int_range(0),
    ),
    Param(
        "wait_for_node",
        str,
        "",
        "publish the first sample only once this node (a recorder) subscribes to every plant topic",
    ),
    Param(
        "clock_every",
        int,
        10,
        "publish /clock every this many samples (and at the first and the last); every message wakes every "
        "node that uses sim time",
        check=_int_range(1),
    ),
    Param(
        "wait_for_clock_node",
        str,
        "",
        "publish the first sample only once this node (the reference generator) subscribes to /clock",
    ),
    Param(
        "command_timeout_samples",
        int,
        3,
        "realtime: after this many ticks without a valid command for the sample, the plant enters SAFE "
        "(rate damping within the limits, which cannot add energy)",
        check=_int_range(1, 10_000),
    ),
    Param(
        "command_resume_samples",
        int,
        3,
        "realtime: the plant leaves SAFE after this many on-time valid commands in a row",
        check=_int_range(1, 10_000),
    ),
    Param(
        "stall_report_s",
        float,
        2.0,
        "lockstep: report a stall (warning, /plant/diagnostics) when a sample waits this long for its command",
        check=Check("a number in (0, 3600]", lambda v, _c: 0 < v <= 3600),
    ),
)


def _weight(name: str, text: str, check: Check) -> Param:
    group, key = name.split(".")
    return Param(
        name,
        float,
        lambda ctx: float(getattr(getattr(_settings(ctx), group), key)),
        f"{text}; takes effect at the next sample",
        read_only=False,
        check=check,
        default_doc=f"controller_config's {name}",
    )


_AT_LEAST_0 = Check(">= 0", lambda v, _c: v >= 0)
_POSITIVE = Check("positive", lambda v, _c: v > 0)


CONTROLLER_WEIGHTS: tuple[Param, ...] = (
    _weight("weights.position", "cost weight on the position error, in the storage function's metric", _AT_LEAST_0),
    _weight("weights.velocity", "cost weight on the velocity error, in the storage function's metric", _AT_LEAST_0),
    _weight(
        "weights.input",
        "cost weight on du, in the metric of Lambda0^-1 (W > 0 keeps the QP strictly convex)",
        _POSITIVE,
    ),
)
CONTROLLER_GAINS: tuple[Param, ...] = (
    _weight("gains.omega", "omega of F_s, rad/s (the passivity settings must still admit F_s)", _POSITIVE),
    _weight("gains.zeta", "damping ratio zeta of F_s", _POSITIVE),
    _weight("gains.null_space_damping", "null-space damping k_N, 1/s", _POSITIVE),
)

CONTROLLER: tuple[Param, ...] = (
    Param(
        "variant",
        str,
        lambda ctx: _settings(ctx).variant,
        "the controller: " + ", ".join(VARIANTS),
        check=_one_of(*VARIANTS),
        default_doc="controller_config's variant",
    ),
    Param(
        "horizon",
        int,
        lambda ctx: _settings(ctx).horizon,
        "prediction horizon Np, in samples",
        check=_int_range(1),
        default_doc="controller_config's horizon",
    ),
    *CONTROLLER_WEIGHTS,
    *CONTROLLER_GAINS,
)


def _lookahead_ok(v: int, ctx: Context) -> bool:
    return bool(v >= ctx["window_every"] + _settings(ctx).horizon + 1)


REFERENCE: tuple[Param, ...] = (
    Param("window_every", int, 10, "samples between two reference windows", check=_int_range(1)),
    Param(
        "lookahead",
        int,
        lambda ctx: 2 * ctx["window_every"] + _settings(ctx).horizon + 1,
        "points per window: a block and a horizon, and a spare block in case the next window is late",
        check=Check(
            "an integer >= window_every + horizon + 1",
            _lookahead_ok,
            lambda ctx: (
                f"an integer >= window_every + horizon + 1 = {ctx['window_every'] + _settings(ctx).horizon + 1}"
            ),
        ),
        default_doc="2 window_every + horizon + 1",
    ),
)

#: Each node's own parameters, after COMMON.
SCHEMAS: dict[str, tuple[Param, ...]] = {
    topo.PLANT: PLANT,
    topo.PROCESS: (),
    topo.KINEMATICS: (),
    topo.CONTROLLER: CONTROLLER,
    topo.REFERENCE: REFERENCE,
}


def schema(node: str) -> tuple[Param, ...]:
    return COMMON + SCHEMAS[node]


def weights_and_gains(value: Callable[[str], Any]) -> tuple[WeightSettings, GainSettings]:
    """The controller's runtime-settable settings from parameter values, checked as a whole;
    ParameterError naming the parameter that is wrong (at start-up and for ``ros2 param set``)."""

    def build(cls: type[WeightSettings] | type[GainSettings], params: tuple[Param, ...]) -> Any:
        values = {p.name.split(".")[1]: p.validate(value(p.name), {}) for p in params}
        try:
            return cls(**values)
        except SettingsValueError as exc:
            raise ParameterError(f"parameter {params[0].name.split('.')[0]}.{exc.key}: {exc.message}") from None

    return build(WeightSettings, CONTROLLER_WEIGHTS), build(GainSettings, CONTROLLER_GAINS)
