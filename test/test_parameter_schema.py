"""The parameter schema is the one place parameters are declared, and docs/parameters.md is it."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import pytest

from conftest import CONFIG
from pnmpc_core.controller import load_controller_settings
from pnmpc_ros.nodes.parameters import COMMON, SCHEMAS, ParameterError, schema
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.docs import render_parameters

ROOT = Path(__file__).resolve().parents[1]


def test_parameters_doc_matches_the_schema() -> None:
    doc = ROOT / "docs" / "parameters.md"
    assert doc.read_text() == render_parameters(), (
        "regenerate: python -m pnmpc_ros.wiring.docs parameters > docs/parameters.md"
    )


def test_every_node_has_a_schema_and_no_node_declares_a_parameter_outside_it() -> None:
    assert set(SCHEMAS) == set(topo.NODES)
    declaring = ("declare_parameter", "declare_parameters")
    calls = [
        path.name
        for path in (ROOT / "src" / "pnmpc_ros" / "nodes").glob("*.py")
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Call) and getattr(node.func, "attr", "") in declaring
    ]
    assert calls == ["base.py"], calls  # the one loop over the schema


def test_suite_params_file_sets_only_parameters_of_the_schema() -> None:
    import yaml

    doc = yaml.safe_load((CONFIG / "suite.yaml").read_text())
    ros_own = {"use_sim_time"}
    for section, body in doc.items():
        names = {p.name for p in COMMON} if section == "/**" else {p.name for p in schema(section)}

        def flat(d: dict[str, Any], prefix: str = "") -> set[str]:
            keys: set[str] = set()
            for k, v in d.items():
                keys |= flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}"}
            return keys

        unknown = flat(body["ros__parameters"]) - names - ros_own
        assert not unknown, (section, unknown)


@pytest.mark.parametrize(
    ("node", "name", "value", "message"),
    [
        (topo.CONTROLLER, "horizon", 0, "parameter horizon: must be an integer >= 1, got 0"),
        (
            topo.CONTROLLER,
            "variant",
            "lqr",
            "parameter variant: must be one of ['pnmpc', 'pnmpc1', 'nmpc', 'passivity']",
        ),
        (topo.PLANT, "duration_s", float("nan"), "parameter duration_s: must be finite"),
        (topo.PLANT, "duration_s", "10", "parameter duration_s: must be of type float, got '10'"),
        (topo.PLANT, "on_bad_command", "ignore", "parameter on_bad_command: must be one of ['hold', 'safe']"),
        (topo.REFERENCE, "lookahead", 12, "parameter lookahead: must be an integer >= window_every + horizon + 1 = 21"),
        (topo.PROCESS, "realtime_priority", 120, "parameter realtime_priority: must be an integer 0-99"),
        (topo.PLANT, "cpus", "1-0", "parameter cpus: must be a CPU list of this machine, or empty: '1-0' is not"),
        (topo.PLANT, "cpus", "4096", "parameter cpus: must be a CPU list of this machine, or empty: CPU 4096 does"),
        (topo.CONTROLLER, "cpus", "0;1", "parameter cpus: must be a CPU list of this machine, or empty: '0;1'"),
    ],
)
def test_a_bad_value_is_refused_naming_the_parameter_and_the_rule(
    node: str, name: str, value: object, message: str
) -> None:
    ctx: dict[str, Any] = {
        "controller_settings": load_controller_settings(CONFIG / "controller.yaml"),
        "window_every": 10,
    }
    (param,) = [p for p in schema(node) if p.name == name]
    with pytest.raises(ParameterError) as exc:
        param.validate(value, ctx)
    assert message in str(exc.value)


def test_an_integer_is_taken_for_a_float_parameter() -> None:
    (param,) = [p for p in schema(topo.PLANT) if p.name == "duration_s"]
    assert param.validate(5, {}) == 5.0
    assert isinstance(param.validate(5, {}), float)
