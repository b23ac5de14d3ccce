"""Fault campaign on the files and the options (issue 10, "Files and parameters").

Every bad config file (robot, plant, controller), params file and command-line value ends in one
line that names the file and the key (or the option), with no traceback and within a bound on
time: damaged YAML (duplicate keys, an alias bomb, binary or latin-1 bytes, deep nesting, numbers
that overflow, several documents), files that are not files (a named pipe, a folder, a device),
too large or empty files, and numbers outside their stated bounds. The loaders run in this
process under a SIGALRM bound (a hang fails the test); the command line runs as a subprocess
under a timeout.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from conftest import CONFIG
from plant_sim.plant import load_plant_settings
from pnmpc_core.controller import HORIZON_MAX, ControllerSettings, load_controller_settings
from pnmpc_core.description import load_robot_description
from pnmpc_core.errors import PnmpcError
from pnmpc_core.settings import MAX_FILE_BYTES, load_yaml
from pnmpc_ros.nodes.parameters import ParameterError, check_params_file, schema
from pnmpc_ros.wiring import topology as topo

pytestmark = pytest.mark.faults

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
BOUND_S = 10.0  # a loader that has not answered by then is hung (they answer in milliseconds)
CLI_BOUND_S = 120.0  # a refused command: its imports and its first check

LOADERS: dict[str, Callable[[Path], Any]] = {
    "robot": load_robot_description,
    "plant": load_plant_settings,
    "controller": load_controller_settings,
}
OPTION = {"robot": "--config", "plant": "--plant-config", "controller": "--controller-config"}


class Hung(Exception):
    pass


@contextlib.contextmanager
def time_bound(seconds: float) -> Iterator[None]:
    """Fail (Hung) if the block has not finished after ``seconds``: a bound, not a measurement."""

    def expire(_signum: int, _frame: object) -> None:
        raise Hung(f"still running after {seconds:g} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture
def folder_for_files(tmp_path: Path) -> Iterator[Path]:
    """tmp_path, with the files of more than 1 MiB removed at the end (a 50 MiB one is a case)."""
    yield tmp_path
    for f in tmp_path.rglob("*"):
        if f.is_file() and f.stat().st_size > MAX_FILE_BYTES:
            f.unlink()


def base_text(kind: str) -> str:
    return (CONFIG / f"{kind}.yaml").read_text()


def _bomb(levels: int = 9) -> str:
    """The billion laughs: 9 lists of 9 aliases of the list before, 9^9 strings once expanded."""
    lines = ['  l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels)]
    return "bomb:\n" + "\n".join(lines) + "\n"


def _flow_bomb(levels: int = 9) -> str:
    """The same bomb as one flow list, to be the value of a setting (whose error message would
    print it: 9^9 strings)."""
    items = ['&l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    items += [f"&l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels)]
    return f"[{', '.join(items)}]"


# ---- the faults: each writes the damaged file and says the key the error must name -------------

#: Per file: one leaf setting's line as the shipped file has it, and its dotted key (the faults that
#: damage a value damage this one); and a top-level key (the duplicated one).
LEAF = {
    "robot": ("    mass_kg: 40.0\n", "spacecraft.body.mass_kg"),
    "plant": ("  seed: 0\n", "noise.seed"),
    "controller": ("  omega: 20.0\n", "gains.omega"),
}
TOP = {"robot": "payload", "plant": "timestep_s", "controller": "variant"}


def _replace_leaf(kind: str, new_value: str) -> str:
    line, _key = LEAF[kind]
    text = base_text(kind)
    assert text.count(line) == 1, (kind, line)
    name = line.split(":")[0]
    return text.replace(line, f"{name}: {new_value}\n")


def _dup_nested(kind: str) -> str:
    line, _key = LEAF[kind]
    return base_text(kind).replace(line, line + line)


Fault = Callable[[str, Path], tuple[Path, str | None]]


def _write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def duplicate_top_key(kind: str, d: Path) -> tuple[Path, str | None]:
    text = base_text(kind)
    first = next(line for line in text.splitlines() if line.startswith(f"{TOP[kind]}:"))
    return _write(d / f"{kind}.yaml", text + first + "\n"), TOP[kind]


def duplicate_nested_key(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", _dup_nested(kind)), LEAF[kind][1]


def alias_bomb(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", base_text(kind) + _bomb()), "bomb."


def alias_bomb_as_a_setting(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", _replace_leaf(kind, _flow_bomb())), LEAF[kind][1]


def recursive_alias(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", base_text(kind) + "loop: &loop [1, *loop]\n"), "loop[1]"


def file_of_50_mb(kind: str, d: Path) -> tuple[Path, str | None]:
    """Valid YAML: the shipped file and 50 MiB of comments (the ``big`` fixture removes it)."""
    path = _write(d / f"{kind}.yaml", base_text(kind))
    chunk = ("#" * 1023 + "\n").encode() * 1024
    with path.open("ab") as f:
        for _ in range(50):
            f.write(chunk)
    return path, None


def just_over_1_mib(kind: str, d: Path) -> tuple[Path, str | None]:
    pad = "#" * 99 + "\n"
    return _write(d / f"{kind}.yaml", base_text(kind) + pad * (MAX_FILE_BYTES // len(pad) + 1)), None


def named_pipe(kind: str, d: Path) -> tuple[Path, str | None]:
    path = d / f"{kind}.yaml"
    os.mkfifo(path)  # nobody writes to it: a reader that opens it blocks for ever
    return path, None


def folder(kind: str, d: Path) -> tuple[Path, str | None]:
    path = d / f"{kind}.yaml"
    path.mkdir()
    return path, None


def binary_bytes(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8), None


def latin1_bytes(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", (base_text(kind) + "# r\u00e9glages de M\u00fcller\n").encode("latin-1")), None


def nul_character(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", base_text(kind) + "# \x00\n"), None


def exponent_overflow(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", _replace_leaf(kind, "1e400")), LEAF[kind][1]


def integer_of_400_digits(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", _replace_leaf(kind, "1" + "0" * 400)), LEAF[kind][1]


def integer_of_5000_digits(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", _replace_leaf(kind, "9" * 5000)), LEAF[kind][1]


def nan_value(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", _replace_leaf(kind, ".nan")), LEAF[kind][1]


def flow_nesting_1e5_deep(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", base_text(kind) + "deep: " + "[" * 100_000 + "]" * 100_000 + "\n"), "deep"


def block_nesting_1e5_deep(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", base_text(kind) + "deep:\n" + "- " * 100_000 + "x\n"), "deep"


def empty_file(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", ""), None


def only_comments(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", "# settings to come\n\n"), None


def second_document(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", base_text(kind) + "---\n" + base_text(kind)), None


def invalid_date(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", _replace_leaf(kind, "2001-02-30")), LEAF[kind][1]


def not_a_mapping(kind: str, d: Path) -> tuple[Path, str | None]:
    return _write(d / f"{kind}.yaml", "- 1\n- 2\n"), "top level"


FAULTS: dict[str, Fault] = {
    f.__name__: f
    for f in (
        duplicate_top_key,
        duplicate_nested_key,
        alias_bomb,
        alias_bomb_as_a_setting,
        recursive_alias,
        file_of_50_mb,
        just_over_1_mib,
        named_pipe,
        folder,
        binary_bytes,
        latin1_bytes,
        nul_character,
        exponent_overflow,
        integer_of_400_digits,
        integer_of_5000_digits,
        nan_value,
        flow_nesting_1e5_deep,
        block_nesting_1e5_deep,
        empty_file,
        only_comments,
        second_document,
        invalid_date,
        not_a_mapping,
    )
}

#: Out of range: (file, dotted key, the value that replaces the shipped one).
OUT_OF_RANGE: list[tuple[str, str, Any]] = [
    ("controller", "horizon", 1_000_000),
    ("controller", "horizon", 201),
    ("controller", "gains.omega", 1e300),
    ("controller", "gains.omega", 0.0),
    ("controller", "sample_time_s", 1e-9),
    ("controller", "deadline_s", 1e6),
    ("controller", "weights.input", 0.0),
    ("controller", "passivity.cuts", 100_000),
    ("controller", "solver.max_iter", 10**12),
    ("controller", "reference.step_time_s", -1.0),
    ("controller", "reference.eq23.a", 1e9),
    ("plant", "noise.seed", -1),
    ("plant", "noise.seed", 2**64),
    ("plant", "timestep_s", 1e-9),
    ("plant", "contact.friction", 1e6),
    ("plant", "noise.joint_position_rad", 1e6),
    ("plant", "perturbation.payload_mass", 1e9),
    ("robot", "spacecraft.body.mass_kg", 1e30),
    ("robot", "spacecraft.force_limit_n", 1e12),
    ("robot", "spacecraft.initial_position_m[0]", 1e9),
    ("robot", "arms[0].joints[0].torque_limit_nm", 1e12),
    ("robot", "arms[0].joints[0].position_limit_rad", 1e6),
    ("robot", "arms[1].mount.xyz_m[1]", -1e9),
    ("robot", "payload.body.box_m[0]", 1e5),
]


def _set(data: Any, key: str, value: Any) -> None:
    parts = key.replace("[", ".[").split(".")
    for i, part in enumerate(parts):
        index: Any = int(part[1:-1]) if part.startswith("[") else part
        if i == len(parts) - 1:
            data[index] = value
        else:
            data = data[index]


def _expect_refusal(load: Callable[[Path], Any], path: Path, key: str | None) -> str:
    """The loader's one-line error: it names the file first, then the key (when there is one)."""
    with time_bound(BOUND_S), pytest.raises(PnmpcError) as info:
        load(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(f"{path}: "), message
    if key is not None:
        assert f": {key}" in message, message
    return message


# ---- the config files, loaded in this process ---------------------------------------------------


@pytest.mark.parametrize("kind", list(LOADERS))
@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_damaged_config_file_is_refused_in_one_line_naming_the_file_and_key(
    folder_for_files: Path, kind: str, fault: str
) -> None:
    path, key = FAULTS[fault](kind, folder_for_files)
    message = _expect_refusal(LOADERS[kind], path, key)
    if fault.startswith("duplicate"):
        assert "duplicate key" in message
        assert "line" in message
    if fault in ("empty_file", "only_comments"):
        assert "empty file: it must hold a mapping of" in message


@pytest.mark.parametrize(("kind", "key", "value"), OUT_OF_RANGE, ids=[f"{k}-{n}-{v!r}" for k, n, v in OUT_OF_RANGE])
def test_a_number_outside_its_bounds_is_refused_naming_the_bound(
    tmp_path: Path, kind: str, key: str, value: Any
) -> None:
    data = yaml.safe_load(base_text(kind))
    if kind == "robot":  # the two arms share their joints through an alias: give arm 0 its own
        data["arms"][0]["joints"] = yaml.safe_load(yaml.safe_dump(data["arms"][0]["joints"]))
    _set(data, key, value)
    if key == "horizon":  # with blocks that fit it: the horizon alone is out of bounds
        data["blocking"] = [value]
    path = tmp_path / f"{kind}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    message = _expect_refusal(LOADERS[kind], path, key)
    assert "must be" in message
    assert any(word in message for word in ("at most", "within", "in [", "in (", ">= 0", "positive")), message


@pytest.mark.parametrize("kind", list(LOADERS))
def test_the_shipped_configs_load_and_their_aliases_are_bounded_not_refused(kind: str) -> None:
    with time_bound(BOUND_S):
        LOADERS[kind](CONFIG / f"{kind}.yaml")  # robot.yaml shares the arms' joints through an alias


def test_an_explicit_empty_mapping_still_takes_every_default(tmp_path: Path) -> None:
    path = tmp_path / "controller.yaml"
    path.write_text("{}\n")
    assert load_controller_settings(path) == ControllerSettings()


def test_a_yaml_1_2_exponent_is_a_number_not_a_string(tmp_path: Path) -> None:
    path = tmp_path / "controller.yaml"
    path.write_text("sample_time_s: 1e-3\nhorizon: 10\n")
    assert load_controller_settings(path).sample_time_s == 0.001


def test_a_named_pipe_is_refused_without_being_opened(tmp_path: Path) -> None:
    fifo = tmp_path / "controller.yaml"
    os.mkfifo(fifo)
    _expect_refusal(load_yaml, fifo, None)
    # Had the loader opened it for reading and kept it, a non-blocking writer could open it now.
    with pytest.raises(OSError, match="No such device or address"):
        os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)


def test_aliases_can_be_refused_outright(tmp_path: Path) -> None:
    path = tmp_path / "a.yaml"
    path.write_text("a: &x 1\nb: *x\n")
    assert load_yaml(path) == {"a": 1, "b": 1}
    with pytest.raises(PnmpcError, match=r": a: line 1: anchor &x: anchors and aliases are not allowed"):
        load_yaml(path, aliases=False)


# ---- the params file ------------------------------------------------------------------------------


def _params(tmp_path: Path, change: Callable[[dict[str, Any]], None]) -> Path:
    doc = yaml.safe_load((CONFIG / "suite.yaml").read_text())
    change(doc)
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _param(section: str, name: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        doc.setdefault(section, {"ros__parameters": {}})["ros__parameters"][name] = value

    return change


def _broken_controller_config(tmp_path: Path) -> Callable[[dict[str, Any]], None]:
    bad = tmp_path / "controller.yaml"
    bad.write_text("horizon: 1000000\n")
    return _param(topo.CONTROLLER, "controller_config", str(bad))


PARAMS_CASES: list[tuple[str, Callable[[Path], Callable[[dict[str, Any]], None]], str, str]] = [
    # (case, the change, the section named, the parameter named)
    ("unknown_mode_for_every_node", lambda _t: _param("/**", "mode", "fast"), "/**", "parameter mode"),
    ("unknown_mode_for_one_node", lambda _t: _param(topo.PLANT, "mode", "fast"), topo.PLANT, "parameter mode"),
    ("nan_weight", lambda _t: _param(topo.CONTROLLER, "weights.input", float("nan")), topo.CONTROLLER, "weights.input"),
    ("inf_gain", lambda _t: _param(topo.CONTROLLER, "gains.omega", float("inf")), topo.CONTROLLER, "gains.omega"),
    ("huge_gain", lambda _t: _param(topo.CONTROLLER, "gains.omega", 1e300), topo.CONTROLLER, "gains.omega"),
    ("horizon_1e6", lambda _t: _param(topo.CONTROLLER, "horizon", 1_000_000), topo.CONTROLLER, "parameter horizon"),
    ("horizon_0", lambda _t: _param(topo.CONTROLLER, "horizon", 0), topo.CONTROLLER, "parameter horizon"),
    ("unknown_variant", lambda _t: _param(topo.CONTROLLER, "variant", "lqr"), topo.CONTROLLER, "parameter variant"),
    ("duration_1e300", lambda _t: _param(topo.PLANT, "duration_s", 1e300), topo.PLANT, "parameter duration_s"),
    ("negative_priority", lambda _t: _param(topo.PROCESS, "realtime_priority", -1), topo.PROCESS, "realtime_priority"),
    ("string_for_integer", lambda _t: _param(topo.REFERENCE, "window_every", "10"), topo.REFERENCE, "window_every"),
    ("lookahead_too_short", lambda _t: _param(topo.REFERENCE, "lookahead", 12), topo.REFERENCE, "lookahead"),
    ("misspelt_parameter", lambda _t: _param(topo.CONTROLLER, "horizn", 10), topo.CONTROLLER, "parameter horizn"),
    ("misspelt_node", lambda _t: _param("pnmpc_controler", "horizon", 10), "pnmpc_controler", "not a node"),
    ("broken_controller_config", _broken_controller_config, topo.CONTROLLER, "parameter controller_config"),
]


@pytest.mark.parametrize(("case", "change", "section", "names"), PARAMS_CASES, ids=[c[0] for c in PARAMS_CASES])
def test_a_bad_params_file_is_refused_naming_the_file_the_node_and_the_parameter(
    tmp_path: Path, case: str, change: Callable[[Path], Callable[[dict[str, Any]], None]], section: str, names: str
) -> None:
    path = _params(tmp_path, change(tmp_path))
    with time_bound(BOUND_S), pytest.raises(ParameterError) as info:
        check_params_file(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(f"{path}: "), message
    assert section in message, message
    assert names in message, message
    if case == "broken_controller_config":  # and the config file, and its key
        assert f"{tmp_path / 'controller.yaml'}: horizon: must be" in message, message


PARAMS_FILE_FAULTS = [
    "duplicate_nested_key",
    "alias_bomb",
    "file_of_50_mb",
    "named_pipe",
    "binary_bytes",
    "latin1_bytes",
    "block_nesting_1e5_deep",
    "empty_file",
]


def _params_file_fault(fault: str, d: Path) -> tuple[Path, str | None]:
    text = (CONFIG / "suite.yaml").read_text()
    path = d / "suite.yaml"
    if fault == "duplicate_nested_key":
        line = "    horizon: 10               # read-only\n"
        return _write(path, text.replace(line, line + line)), f"{topo.CONTROLLER}.ros__parameters.horizon"
    if fault == "alias_bomb":
        return _write(path, text + _bomb()), "bomb."
    if fault == "empty_file":
        return _write(path, ""), None
    if fault == "block_nesting_1e5_deep":
        return _write(path, text + "deep:\n" + "- " * 100_000 + "x\n"), "deep"
    written, _key = FAULTS[fault]("suite", d)
    return written, None


@pytest.mark.parametrize("fault", PARAMS_FILE_FAULTS)
def test_a_damaged_params_file_is_refused_in_one_line_naming_it(folder_for_files: Path, fault: str) -> None:
    path, key = _params_file_fault(fault, folder_for_files)
    with time_bound(BOUND_S), pytest.raises(ParameterError) as info:
        check_params_file(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert str(path) in message, message
    if key is not None:
        assert f": {key}" in message, message


def test_params_file_aliases_are_refused_as_rcl_refuses_them(tmp_path: Path) -> None:
    path = tmp_path / "suite.yaml"
    path.write_text("/**:\n  ros__parameters: &p\n    mode: lockstep\nkinematics:\n  ros__parameters: *p\n")
    with pytest.raises(ParameterError, match="anchors and aliases are not allowed"):
        check_params_file(path)


def test_the_shipped_params_file_passes_and_gives_each_node_its_values() -> None:
    values = check_params_file(CONFIG / "suite.yaml")
    assert set(values) == set(topo.NODES)
    assert values[topo.CONTROLLER]["horizon"] == 10
    assert values[topo.PLANT]["realtime_priority"] == 80  # its own section over /**
    assert values[topo.KINEMATICS]["realtime_priority"] == 0  # /** alone
    assert values[topo.REFERENCE]["lookahead"] == 31
    over = check_params_file(CONFIG / "suite.yaml", [topo.PLANT], {topo.PLANT: {"duration_s": 5.0}})
    assert over[topo.PLANT]["duration_s"] == 5.0
    with pytest.raises(ParameterError, match=r"node plant_simulator \(a -p override\): parameter duration_s"):
        check_params_file(CONFIG / "suite.yaml", [topo.PLANT], {topo.PLANT: {"duration_s": -1.0}})


def test_the_horizon_has_one_bound_in_the_config_the_parameters_and_the_options(tmp_path: Path) -> None:
    (param,) = [q for q in schema(topo.CONTROLLER) if q.name == "horizon"]
    ctx = {"controller_settings": ControllerSettings()}
    assert param.validate(HORIZON_MAX, ctx) == HORIZON_MAX
    with pytest.raises(ParameterError, match=f"parameter horizon: must be an integer <= {HORIZON_MAX}, got 201"):
        param.validate(HORIZON_MAX + 1, ctx)
    for horizon in (HORIZON_MAX, HORIZON_MAX + 1):
        path = tmp_path / "controller.yaml"
        path.write_text(f"horizon: {horizon}\nblocking: [{horizon}]\n")
        if horizon <= HORIZON_MAX:
            assert load_controller_settings(path).horizon == horizon
        else:
            _expect_refusal(load_controller_settings, path, "horizon")


# ---- the command line, run as a user runs it ------------------------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    try:
        return subprocess.run(
            [PNMPC, *args], capture_output=True, text=True, timeout=CLI_BOUND_S, stdin=subprocess.DEVNULL
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"pnmpc {' '.join(args)}: still running after {CLI_BOUND_S:g} s")


def _expect_cli_refusal(r: subprocess.CompletedProcess[str], *names: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("pnmpc simulate: error: "), r.stderr
    for name in names:
        assert name in last, last
    return last


CLI_OPTIONS = [
    (["--duration", "1e-9"], "--duration 1e-09: must be at least one sample"),
    (["--duration", "1e300"], "--duration: must be a positive finite number, at most 86400 s"),
    (["--duration", "inf"], "--duration: must be a positive finite number"),
    (["--duration", "0"], "--duration: must be a positive finite number"),
    (["--horizon", "1000000"], f"--horizon: must be >= 1 and <= {HORIZON_MAX}"),
    (["--horizon", "1" + "0" * 5000], "--horizon: not an integer"),
    (["--deadline", "5"], "--deadline: must be a finite number >= 0 and <= 1 s"),
    (["--deadline", "nan"], "--deadline: must be a finite number >= 0"),
    (["--payload-scale", "1e9"], "--payload-scale: must be a positive finite number, at most 100"),
    (["--initial-velocity-seed", "-1"], "--initial-velocity-seed: must be >= 0 and < 2^63"),
    (["--initial-velocity-seed", str(2**64)], "--initial-velocity-seed: must be >= 0 and < 2^63"),
]


@pytest.mark.parametrize(("args", "message"), CLI_OPTIONS, ids=["=".join(a)[:40] for a, _ in CLI_OPTIONS])
def test_a_bad_option_is_refused_in_one_line_naming_it(tmp_path: Path, args: list[str], message: str) -> None:
    r = _cli("simulate", "--out", str(tmp_path / "out"), *args)
    _expect_cli_refusal(r, message)


#: One run of the command line per fault class, the files taken in turn (the loaders' own cases
#: above cover every file with every fault).
CLI_FILE_CASES = [(fault, list(LOADERS)[i % len(LOADERS)]) for i, fault in enumerate(FAULTS)]


@pytest.mark.parametrize(("fault", "kind"), CLI_FILE_CASES, ids=[f"{f}-{k}" for f, k in CLI_FILE_CASES])
def test_a_damaged_config_file_given_to_the_command_line_ends_it_in_one_line(
    folder_for_files: Path, fault: str, kind: str
) -> None:
    path, key = FAULTS[fault](kind, folder_for_files)
    r = _cli("simulate", "--out", str(folder_for_files / "out"), "--duration", "0.01", OPTION[kind], str(path))
    _expect_cli_refusal(r, f"{path}: ", *([f": {key}"] if key else []))
