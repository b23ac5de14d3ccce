"""Every node's ROS parameters, declared once: name, type, default, read-only or not, check and
description (as ros2_controllers declares them with generate_parameter_library).

The nodes declare and validate from these tables, ``docs/parameters.md`` is them rendered
(``python -m pnmpc_ros.wiring.docs parameters``), and a test checks that the two agree. No rclpy
here: the tables are plain data, read by the rclpy adapter in ``base``, and by
:func:`check_params_file`, which checks a whole params file against them before any node starts.
Ranges that a config file also sets (the horizon, the weights and gains) are the config's bounds.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pnmpc_core import controller as ctl
from pnmpc_core.controller import (
    VARIANTS,
    ControllerSettings,
    GainSettings,
    WeightSettings,
    load_controller_settings,
)
from pnmpc_core.description import default_config_dir, load_robot_description
from pnmpc_core.errors import PnmpcError
from pnmpc_core.servo import MAX_PLAN_AGE_MAX_S
from pnmpc_core.settings import DAY_S, SettingsValueError, bound_text, load_yaml, short_key, show

from ..errors import SuiteError
from ..sched import parse_cpu_list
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
    #: The part of the rule that ``value`` breaks, for the error message (before ``explain``).
    explain_value: Callable[[Any, Context], str | None] | None = None

    def message(self, ctx: Context, value: Any = None) -> str:
        if self.explain_value is not None:
            text = self.explain_value(value, ctx)
            if text is not None:
                return text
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
            raise ParameterError(f"parameter {self.name}: must be of type {self.type.__name__}, got {show(value)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(f"parameter {self.name}: must be finite, got {show(value)}")
        if self.check is not None and not self.check.ok(value, ctx):
            raise ParameterError(f"parameter {self.name}: must be {self.check.message(ctx, value)}, got {show(value)}")
        return value


_NODE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def names(value: str) -> list[str]:
    """The node names of a comma-separated parameter ("" is none)."""
    return [n.strip() for n in value.split(",")] if value.strip() else []


def _int_range(lo: int, hi: int | None = None) -> Check:
    rule = f"an integer >= {lo}" if hi is None else f"an integer {lo}-{hi}"
    return Check(rule, lambda v, _c: v >= lo and (hi is None or v <= hi))


def _one_of(*choices: str) -> Check:
    return Check(f"one of {list(choices)}", lambda v, _c: v in choices)


def _bounded(kind: type[int] | type[float], lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> Check:
    """lo <= value <= hi (lo < value with ``lo_open``); the message names the bound broken
    ("an integer >= 1", "positive", "a number <= 1e6")."""
    noun = "an integer" if kind is int else "a number"
    u = f" {unit}" if unit else ""
    if kind is int:
        rule = f"{noun} {bound_text(lo)}-{bound_text(hi)}{u}"
    else:
        rule = f"{noun} in {'(' if lo_open else '['}{bound_text(lo)}, {bound_text(hi)}]{u}"

    def above_lo(v: float) -> bool:
        return v > lo if lo_open else v >= lo

    def broken(v: Any, _c: Context) -> str:
        if above_lo(v):
            return f"{noun} <= {bound_text(hi)}{u}"
        if kind is int:
            return f"{noun} >= {bound_text(lo)}{u}"
        return "positive" if lo == 0 and lo_open else f"{'>' if lo_open else '>='} {bound_text(lo)}{u}"

    return Check(rule, lambda v, _c: above_lo(v) and v <= hi, explain_value=broken)


def _cpus_ok(value: str, _ctx: Context) -> bool:
    return _cpus_broken(value, _ctx) is None


def _cpus_broken(value: str, _ctx: Context) -> str | None:
    try:
        parse_cpu_list(value)
    except SuiteError as exc:
        return f"a CPU list of this machine, or empty: {exc}"
    return None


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
        "split_realtime_priority",
        int,
        -1,
        "split mode (servo): the node's SCHED_FIFO priority in place of realtime_priority (-1: realtime_priority; "
        "0: the normal scheduler, as config/suite.yaml gives the planner's nodes, off the servo's critical path)",
        check=_int_range(-1, 99),
    ),
    Param(
        "cpus",
        str,
        "",
        "realtime mode: the CPUs the node's threads run on, as Linux lists them (1, 0-2,5; empty: the CPUs it "
        "was started with). pnmpc start in split mode gives plant_simulator a CPU of its own and the other "
        "nodes the rest (its --plant-cpu)",
        check=Check("a CPU list of this machine (like 1 or 0-3), or empty", _cpus_ok, explain_value=_cpus_broken),
    ),
    Param(
        "servo",
        bool,
        False,
        "split mode (realtime only; pnmpc start --servo): the controller publishes plans at its own rate and "
        "plant_simulator's servo applies F_s(x) + du_plan(t) at every tick (docs/topics.md)",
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
    Param(
        "duration_s",
        float,
        0.0,
        "stop stepping at this simulation time (0: never; at most a day)",
        check=_bounded(float, 0.0, DAY_S, unit="s"),
    ),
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
        check=_int_range(0, 1000),
    ),
    Param(
        "wait_for_readers",
        str,
        "",
        "publish the first sample only once each of these nodes (comma-separated names) subscribes to "
        "/joint_states: a count alone is met by any other subscriber",
        check=Check("comma-separated ROS node names", lambda v, _c: all(_NODE_NAME.fullmatch(n) for n in names(v))),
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
        check=_int_range(1, 10_000),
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
        "realtime: after this many ticks in a row without a new valid command (a late one counts), the plant "
        "enters SAFE (rate damping within the limits, which cannot add energy)",
        check=_int_range(1, 10_000),
    ),
    Param(
        "command_resume_samples",
        int,
        3,
        "realtime: the plant leaves SAFE after this many ticks in a row with a new valid command",
        check=_int_range(1, 10_000),
    ),
    Param(
        "servo_variant",
        str,
        lambda ctx: _settings(ctx).variant,
        "split mode: the controller variant the servo serves (pnmpc and pnmpc1 impose eq 15 at every tick)",
        check=_one_of(*VARIANTS),
        default_doc="controller_config's variant",
    ),
    Param(
        "servo_max_plan_age_s",
        float,
        0.0,
        "split mode: a plan older than this gives F_s alone (0: the plan's own horizon, Np Ts)",
        check=_bounded(float, 0.0, MAX_PLAN_AGE_MAX_S, unit="s"),
    ),
    Param(
        "servo_diagnostics_every",
        int,
        50,
        "split mode: the servo's status goes out on /diagnostics every this many samples",
        check=_int_range(1, 100_000),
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


_WEIGHT = _bounded(float, 0.0, ctl.WEIGHT_MAX)


CONTROLLER_WEIGHTS: tuple[Param, ...] = (
    _weight("weights.position", "cost weight on the position error, in the storage function's metric", _WEIGHT),
    _weight("weights.velocity", "cost weight on the velocity error, in the storage function's metric", _WEIGHT),
    _weight(
        "weights.input",
        "cost weight on du, in the metric of Lambda0^-1 (W > 0 keeps the QP strictly convex)",
        _bounded(float, 0.0, ctl.WEIGHT_MAX, lo_open=True),
    ),
)
CONTROLLER_GAINS: tuple[Param, ...] = (
    _weight(
        "gains.omega",
        "omega of F_s, rad/s (the passivity settings must still admit F_s)",
        _bounded(float, 0.0, ctl.OMEGA_MAX_RAD_S, lo_open=True),
    ),
    _weight("gains.zeta", "damping ratio zeta of F_s", _bounded(float, 0.0, ctl.ZETA_MAX, lo_open=True)),
    _weight(
        "gains.null_space_damping",
        "null-space damping k_N, 1/s",
        _bounded(float, 0.0, ctl.NULL_SPACE_DAMPING_MAX, lo_open=True),
    ),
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
        check=_bounded(int, 1, ctl.HORIZON_MAX),
        default_doc="controller_config's horizon",
    ),
    *CONTROLLER_WEIGHTS,
    *CONTROLLER_GAINS,
)


WINDOW_EVERY_MAX = 1000
LOOKAHEAD_MAX = 10_000


def _lookahead_ok(v: int, ctx: Context) -> bool:
    return bool(ctx["window_every"] + _settings(ctx).horizon + 1 <= v <= LOOKAHEAD_MAX)


REFERENCE: tuple[Param, ...] = (
    Param(
        "window_every",
        int,
        10,
        "samples between two reference windows",
        check=_bounded(int, 1, WINDOW_EVERY_MAX),
    ),
    Param(
        "lookahead",
        int,
        lambda ctx: 2 * ctx["window_every"] + _settings(ctx).horizon + 1,
        "points per window: a block and a horizon, and a spare block in case the next window is late",
        check=Check(
            f"an integer >= window_every + horizon + 1, at most {LOOKAHEAD_MAX}",
            _lookahead_ok,
            lambda ctx: (
                f"an integer >= window_every + horizon + 1 = {ctx['window_every'] + _settings(ctx).horizon + 1}"
            ),
            explain_value=lambda v, _c: f"an integer <= {LOOKAHEAD_MAX}" if v > LOOKAHEAD_MAX else None,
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


# ---- a whole params file, checked before any node starts -------------------------------------

#: The params file's section for every node (rcl's wildcard).
WILDCARD = "/**"
#: Parameters that ROS itself declares on every node, with their types.
ROS_PARAMETERS: dict[str, type] = {"use_sim_time": bool}


def _params_of(path: Path, label: str, body: Any) -> dict[str, Any]:
    """A section's ``ros__parameters``, nested keys joined with dots (as rcl reads them)."""
    if not isinstance(body, dict) or list(body) != ["ros__parameters"]:
        keys = list(body) if isinstance(body, dict) else type(body).__name__
        raise ParameterError(f"{path}: {label}: expected one key, ros__parameters, got {show(keys, 80)}")
    out: dict[str, Any] = {}

    def flat(d: Any, prefix: str) -> None:
        if not isinstance(d, dict):
            raise ParameterError(f"{path}: {label}: {prefix or 'ros__parameters'}: expected a mapping of parameters")
        for k, v in d.items():
            name = f"{prefix}{k}"
            if isinstance(v, dict):
                flat(v, name + ".")
            else:
                out[name] = v

    flat(body["ros__parameters"], "")
    return out


def check_params_file(
    path: str | Path,
    nodes: Iterable[str] | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, dict[str, Any]]:
    """Check the ROS 2 params file ``path`` as the suite's nodes will read it, before any starts.

    The file is read with :func:`pnmpc_core.settings.load_yaml` (a regular file of at most 1 MiB,
    UTF-8, no duplicate keys, no anchors or aliases, which rcl does not read either). Its sections
    are ``/**`` (every node) and one per node of the suite (``name`` or ``/name``), each holding
    ``ros__parameters`` only. Each node in ``nodes`` (default: every node) gets what rcl would
    give it: its schema's defaults, under the ``/**`` section's values, under its own section's,
    under ``overrides[node]`` (the ``-p node:name:=value`` of the start script, which outrank the
    file). Every value is then validated by the node's schema, in the node's order, with the
    configs the node would load (robot_config, plant_config, controller_config, each checked).

    Returns each node's parameter values. Raises ParameterError naming the file, the section (the
    node, or ``/**``) and the parameter: for a section or a parameter the suite does not have,
    a value of the wrong type or out of range, or a config file that does not load.
    """
    p = Path(path)
    try:
        doc = load_yaml(p, aliases=False)
    except PnmpcError as exc:
        raise ParameterError(f"params file {exc}") from None
    known = ", ".join([WILDCARD, *SCHEMAS])
    if not isinstance(doc, dict) or not doc:
        raise ParameterError(f"{p}: not a ROS 2 params file: expected a mapping of node sections ({known})")
    sections: dict[str, tuple[str, dict[str, Any]]] = {}  # node (or /**) -> (its section's name, parameters)
    for section, body in doc.items():
        name = section if section == WILDCARD else str(section).removeprefix("/")
        if name != WILDCARD and name not in SCHEMAS:
            raise ParameterError(f"{p}: {short_key(str(section))}: not a node of the suite (sections: {known})")
        if name in sections:
            raise ParameterError(f"{p}: {section}: a second section for node {name} (after {sections[name][0]})")
        sections[name] = (str(section), _params_of(p, f"node {section}", body))

    every_node = {q.name for node in SCHEMAS for q in schema(node)}
    wildcard = sections.get(WILDCARD, (WILDCARD, {}))[1]
    for name in wildcard:
        if name not in every_node and name not in ROS_PARAMETERS:
            raise ParameterError(f"{p}: node {WILDCARD}: parameter {name}: no node of the suite has it")
    for node, (section, given) in sections.items():
        if node == WILDCARD:
            continue
        names = {q.name for q in schema(node)}
        for name in given:
            if name not in names and name not in ROS_PARAMETERS:
                raise ParameterError(
                    f"{p}: node {section}: parameter {name}: not a parameter of {node} "
                    f"(its parameters: {', '.join(q.name for q in schema(node))})"
                )
    for label, given in [(f"node {s}", g) for s, g in sections.values()]:
        for name, kind in ROS_PARAMETERS.items():
            if name in given and type(given[name]) is not kind:
                raise ParameterError(f"{p}: {label}: parameter {name}: must be of type {kind.__name__}")

    configs = _Configs()
    result: dict[str, dict[str, Any]] = {}
    for node in SCHEMAS if nodes is None else nodes:
        own_section, own = sections.get(node, (node, {}))
        result[node] = _node_values(p, node, own_section, own, wildcard, (overrides or {}).get(node, {}), configs)
    return result


class _Configs:
    """The config files the nodes would load, each read (and checked) once."""

    def __init__(self) -> None:
        self.loaded: dict[tuple[str, str], Any] = {}

    def load(self, param: str, file: str) -> Any:
        if (param, file) not in self.loaded:
            if param == "robot_config":
                self.loaded[param, file] = load_robot_description(file)
            elif param == "controller_config":
                self.loaded[param, file] = load_controller_settings(file)
            else:
                from plant_sim.plant import load_plant_settings  # MuJoCo: only when the plant is checked

                self.loaded[param, file] = load_plant_settings(file)
        return self.loaded[param, file]


def _node_values(
    p: Path,
    node: str,
    own_section: str,
    own: Mapping[str, Any],
    wildcard: Mapping[str, Any],
    overrides: Mapping[str, Any],
    configs: _Configs,
) -> dict[str, Any]:
    """One node's parameter values from the params file, validated as the node validates them."""
    given = {**wildcard, **own, **overrides}

    def where(name: str) -> str:
        if name in overrides:
            return f"{p}: node {node} (a -p override)"
        return f"{p}: node {own_section if name in own else WILDCARD + ' (every node)'}"

    ctx: dict[str, Any] = {}
    values: dict[str, Any] = {name: given[name] for name in ROS_PARAMETERS if name in given}

    def take(params: tuple[Param, ...]) -> None:
        for q in params:
            try:
                value = q.validate(given[q.name], ctx) if q.name in given else q.default_value(ctx)
            except ParameterError as exc:
                raise ParameterError(f"{where(q.name)}: {exc}") from None
            values[q.name] = ctx[q.name] = value

    take(COMMON)
    # The configs this node loads: every node the robot and the controller settings, the plant its own.
    for name in ("robot_config", "controller_config", *(["plant_config"] if node == topo.PLANT else [])):
        try:
            configs.load(name, ctx[name])
        except PnmpcError as exc:
            raise ParameterError(f"{where(name)}: parameter {name}: {exc}") from None
    ctx["controller_settings"] = configs.load("controller_config", ctx["controller_config"])
    take(SCHEMAS[node])
    if node == topo.CONTROLLER:
        try:
            weights_and_gains(lambda name: values[name])
        except ParameterError as exc:
            raise ParameterError(f"{p}: node {own_section}: {exc}") from None
    return values
