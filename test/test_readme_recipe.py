"""The README's replay recipe, run as written: the block of commands after ``<!-- replay-recipe -->``
records a lockstep run, starts a controller alone and a recorder of its answers in the
background, and replays the run's inputs into the controller; its answers must be the recorded
commands, to 1e-9.

The block must be plain commands, one a line (a trailing ``\\`` continues a line), those ending
in ``&`` run in the background: ``pnmpc`` and ``python`` (or ``.venv/bin/...``), and ``mkdir``.
It names no ROS domain: the test runs it in an empty folder with a domain of its own (the
environment's ROS_DOMAIN_ID, with discovery on this machine only), as a reader runs it after
``export ROS_DOMAIN_ID=... ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, from the repository's root
(the folder has ``config/`` linked to the repository's). After its last command the background
processes get Ctrl-C (the recorder then writes its bag)."""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import CONFIG, Proc, Procs, domain, ros_env, wait_until
from test_bags import PNMPC, _commands

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARK = "<!-- replay-recipe -->"
SHELL_SYNTAX = re.compile(r"[;|&<>$`()]")  # beyond a trailing &, a plain command has none of these


def recipe(text: str) -> str:
    """The ```sh block right after the marker line."""
    _, mark, rest = text.partition(MARK)
    m = re.match(r"[ \t]*\n```sh\n(.*?)^```", rest, re.DOTALL | re.MULTILINE)
    assert mark, f"README.md: no line {MARK}"
    assert m, f"README.md: no ```sh block right after the line {MARK}"
    return m.group(1)


def _problem(argv: list[str]) -> str | None:
    """Why ``argv`` is not a command the recipe may hold, or None."""
    shell = [tok for tok in argv if SHELL_SYNTAX.search(tok)] + ([argv[0]] if "=" in argv[0] else [])
    if shell:
        return f"shell syntax or variables {shell}: plain commands only, a trailing & at most"
    if "--domain-id" in argv:
        return "names a domain (--domain-id): the environment's ROS_DOMAIN_ID must choose it"
    if argv[0] == "sleep":
        return "a fixed wait: the replay waits for the subscribers itself (--wait), the test for the answers"
    if argv[0] in ("kill", "wait"):
        return f"{argv[0]}: the background processes get Ctrl-C after the last command, from the reader or the test"
    try:
        resolve(argv)
    except ValueError as exc:
        return str(exc)
    return None


def parse(block: str) -> list[tuple[list[str], bool]]:
    """(argv, in the background) per command; one failure naming every line that is not a plain
    command of pnmpc, python or mkdir."""
    commands, problems = [], []
    for raw in block.replace("\\\n", " ").splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        background = line.endswith("&")
        argv = shlex.split(line.removesuffix("&"), comments=True)
        problem = _problem(argv)
        if problem:
            problems.append(f"  {line}\n    -> {problem}")
        commands.append((argv, background))
    assert not problems, "README.md replay recipe: not runnable as the test runs it (see its docstring):\n" + (
        "\n".join(problems)
    )
    return commands


def resolve(argv: list[str]) -> list[str]:
    """``pnmpc`` and ``python`` (bare, or under .venv/bin/) as this environment's; ``mkdir`` as is."""
    head = Path(argv[0])
    if head.parent in (Path(), Path(".venv/bin")):
        if head.name == "pnmpc":
            return [PNMPC, *argv[1:]]
        if re.fullmatch(r"python(3(\.\d+)?)?", head.name):
            return [sys.executable, *argv[1:]]
        if head.name == "mkdir" and head.parent == Path():
            return argv
    raise ValueError(f"runs {argv[0]}: only pnmpc, python (bare or .venv/bin/) and mkdir")


def _after(argv: list[str], sub: str) -> str:
    """The first positional argument after the subcommand ``sub`` (``record BAG``, ``replay BAG``)."""
    i = argv.index(sub)
    return next(a for a in argv[i + 1 :] if not a.startswith("-"))


def roles(commands: list[tuple[list[str], bool]]) -> tuple[str, str]:
    """(the recorded run's bag, the answers' bag) as the recipe names them, checked to fit together."""

    def pnmpc(sub: str) -> list[list[str]]:
        return [a for a, _bg in commands if Path(a[0]).name == "pnmpc" and len(a) > 1 and a[1] == sub]

    (start,) = pnmpc("start")
    assert "--record" in start, "README recipe: its pnmpc start records no bag (--record)"
    run = start[start.index("--record") + 1]
    (record,) = pnmpc("record")
    (replay,) = pnmpc("replay")
    assert _after(replay, "replay") == run, "README recipe: it replays another bag than the one it recorded"
    nodes = [a for a, bg in commands if bg and "pnmpc_ros.node" in a]
    assert len(nodes) == 1, "README recipe: no controller started alone, in the background"
    assert "pnmpc_controller" in nodes[0], "README recipe: the node it starts is not the controller"
    assert [bg for a, bg in commands if a is record] == [True], "README recipe: its recorder is not in the background"
    return run, _after(record, "record")


def run_recipe(block: str, procs: Procs, cwd: Path, domain_id: int) -> None:
    """Run the recipe's commands in ``cwd``, stop its background processes, compare the answers."""
    commands = parse(block)
    run, answers = roles(commands)
    (cwd / "config").symlink_to(CONFIG)  # from the repository's root, as the README says
    env = ros_env(domain_id)
    background: list[Proc] = []
    for argv, in_background in commands:
        if in_background:
            background.append(procs.start(resolve(argv), env=env, cwd=cwd))
        else:
            r = procs.run(resolve(argv), env=env, cwd=cwd, timeout=300)
            assert r.returncode == 0, (shlex.join(argv), r.stderr)
    for p in background:
        assert p.poll() is None, (p.name, p.returncode, p.stderr)  # up for the whole recipe
    recorded = _commands(cwd / run)
    # The controller answers each sample as its inputs arrive: once the recorder has flushed an
    # answer for every recorded stamp, Ctrl-C loses nothing.
    wait_until(lambda: _commands(cwd / answers).keys() >= recorded.keys(), timeout=60)
    for p in reversed(background):
        assert p.interrupt() == 0, (p.name, p.stderr)
    replayed = _commands(cwd / answers)
    assert len(recorded) >= 290
    assert sorted(replayed) == sorted(recorded)
    worst = max(float(np.max(np.abs(replayed[k] - recorded[k]))) for k in recorded)
    assert worst <= 1e-9, worst


@pytest.mark.dds
def test_readme_replay_recipe_reproduces_the_recorded_commands(procs: Procs, tmp_path: Path) -> None:
    run_recipe(recipe(README.read_text()), procs, tmp_path, domain(17))
