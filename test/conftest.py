"""Shared fixtures: the default robot and small variants, built from YAML in tmp_path; and the
processes the DDS tests start (``procs``), their ROS domains, and the guard that keeps every test
not marked ``dds`` off DDS."""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import re
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import hypothesis
import numpy as np
import pinocchio as pin
import pytest
import yaml

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy is imported anywhere)
from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel

CONFIG = default_config_dir()

# hypothesis keeps no example database: a test never writes into the tree, and a run is
# reproducible from its seed (printed on failure) rather than from a local cache.
hypothesis.settings.register_profile("pnmpc", database=None, deadline=None, print_blob=True)
hypothesis.settings.load_profile("pnmpc")
HELPERS = Path(__file__).resolve().parent / "helpers"


# ---- ROS domains: a block of its own for each test session on this machine -------------------

DOMAIN_BLOCK = 20  # domain(0) .. domain(19)
_DOMAIN_BLOCKS = 6  # 100-219 (ROS domains end at 232)
_domain_base: list[int] = []  # [first domain of the block, the lock's descriptor, held until we exit]


def domain(k: int) -> int:
    """This session's ROS domain ``k`` (0-19). Each pytest process takes a block of 20 domains that
    no other one on the machine holds (a lock file in the temp folder, released when it exits),
    so that concurrent runs never see each other's nodes."""
    if not 0 <= k < DOMAIN_BLOCK:
        raise ValueError(f"domain({k}): 0..{DOMAIN_BLOCK - 1}")
    if not _domain_base:
        folder = Path(tempfile.gettempdir()) / "pnmpc-test-domains"
        folder.mkdir(exist_ok=True)
        base = 100 + DOMAIN_BLOCK * (os.getpid() % _DOMAIN_BLOCKS)  # when every block is taken
        for i in range(_DOMAIN_BLOCKS):
            fd = os.open(folder / f"block-{i}.lock", os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            base = 100 + DOMAIN_BLOCK * i
            _domain_base.append(fd)
            break
        _domain_base.insert(0, base)
    return _domain_base[0] + k


def ros_env(domain_id: int) -> dict[str, str]:
    """The environment for a DDS test process: its own domain, discovery on this machine only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


# ---- processes: each one ended at teardown, whatever the test did -----------------------------

TAG_VAR = "PNMPC_TEST_PROCS"  # in the environment of every process a Procs starts, and so of theirs
_tags = itertools.count()


class Proc:
    """A started process. Its stdout and stderr are read as they come, by two threads, so that a
    full pipe never blocks it and a line can be waited for with a timeout."""

    def __init__(self, popen: subprocess.Popen[str]) -> None:
        self.popen = popen
        self.name = " ".join(Path(str(a)).name if i == 0 else str(a) for i, a in enumerate(popen.args[:3]))
        self._cond = threading.Condition()
        self._lines: dict[str, list[str]] = {"out": [], "err": []}
        self._eof = {"out": False, "err": False}
        self._cursor = 0  # stdout lines before this one were looked at by wait_line
        self._threads = [
            threading.Thread(target=self._pump, args=(pipe, key), daemon=True)
            for key, pipe in (("out", popen.stdout), ("err", popen.stderr))
        ]
        for t in self._threads:
            t.start()

    def _pump(self, pipe: IO[str] | None, key: str) -> None:
        try:
            for line in iter(pipe.readline, "") if pipe is not None else ():
                with self._cond:
                    self._lines[key].append(line)
                    self._cond.notify_all()
        except (OSError, ValueError):
            pass
        finally:
            with self._cond:
                self._eof[key] = True
                self._cond.notify_all()

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        return self.popen.returncode

    @property
    def stdout(self) -> str:
        with self._cond:
            return "".join(self._lines["out"])

    @property
    def stderr(self) -> str:
        with self._cond:
            return "".join(self._lines["err"])

    def poll(self) -> int | None:
        return self.popen.poll()

    def send_signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)

    def _drain(self, timeout: float) -> None:
        """Wait for both pipes to reach their end (a child of the process may hold them open)."""
        for t in self._threads:
            t.join(timeout)

    def wait(self, timeout: float) -> int:
        """Wait for the process to exit and its output to be read; fail, with its stderr, if it
        has not exited after ``timeout`` s."""
        try:
            code = self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            msg = f"{self.name}: still running after {timeout:g} s; stderr so far:\n{self.stderr}"
            raise AssertionError(msg) from None
        self._drain(10.0)
        return code

    def interrupt(self, timeout: float = 30.0) -> int:
        """Ctrl-C, then wait for the exit."""
        self.send_signal(signal.SIGINT)
        return self.wait(timeout)

    def wait_line(self, text: str, timeout: float) -> str:
        """The first stdout line holding ``text`` after the line the last call returned; fail,
        with the process's stderr, if it exits or ``timeout`` s pass without printing one."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                lines = self._lines["out"]
                for i in range(self._cursor, len(lines)):
                    if text in lines[i]:
                        self._cursor = i + 1
                        return lines[i]
                self._cursor = len(lines)
                if self._eof["out"]:
                    why = "exited without printing it"
                    break
                left = deadline - time.monotonic()
                if left <= 0:
                    why = f"did not print it within {timeout:g} s"
                    break
                self._cond.wait(left)
        if self.poll() is not None:
            self._drain(2.0)
        raise AssertionError(
            f"{self.name}: waited for a line with {text!r}: {why} (exit status {self.poll()}); "
            f"stdout:\n{self.stdout}\nstderr:\n{self.stderr}"
        )

    def close(self) -> None:
        self._drain(1.0)
        for t, pipe in zip(self._threads, (self.popen.stdout, self.popen.stderr), strict=True):
            if pipe is not None and not t.is_alive():  # a pipe still being read is left to its thread
                pipe.close()


class Procs:
    """The processes of one test (or one module fixture). ``start`` registers them; at the end
    (``stop_all``, run by the fixture's teardown or the ``with`` block, even after a failure)
    each one still running gets SIGINT, then, ``grace_s`` later, SIGKILL; and any process they
    started that is still there (the start script's nodes run in sessions of their own) is
    killed too: they carry this object's tag in their environment."""

    def __init__(self, grace_s: float = 20.0) -> None:
        self.grace_s = grace_s
        self.tag = f"{os.getpid()}.{next(_tags)}"
        self.started: list[Proc] = []

    def start(
        self,
        cmd: Sequence[str | os.PathLike[str]],
        *,
        env: dict[str, str] | None = None,
        cwd: str | os.PathLike[str] | None = None,
    ) -> Proc:
        """Start ``cmd`` with stdout and stderr read by the returned :class:`Proc`, stdin empty."""
        env = dict(os.environ if env is None else env)
        env[TAG_VAR] = self.tag
        popen = subprocess.Popen(
            [str(c) for c in cmd],
            env=env,
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        proc = Proc(popen)
        self.started.append(proc)
        return proc

    def run(
        self,
        cmd: Sequence[str | os.PathLike[str]],
        *,
        timeout: float,
        env: dict[str, str] | None = None,
        cwd: str | os.PathLike[str] | None = None,
    ) -> Proc:
        """Start ``cmd`` and wait for it to exit (failing after ``timeout`` s); the finished Proc."""
        proc = self.start(cmd, env=env, cwd=cwd)
        proc.wait(timeout)
        return proc

    def tagged(self) -> list[tuple[int, str]]:
        """(pid, command line) of every live process with this object's tag in its environment."""
        found = []
        mark = f"{TAG_VAR}={self.tag}".encode()
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == os.getpid():
                continue
            try:
                if mark in (entry / "environ").read_bytes().split(b"\0"):  # empty for a zombie
                    cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                    found.append((int(entry.name), cmdline.strip()))
            except OSError:
                continue
        return found

    def stop_all(self) -> None:
        alive = [p for p in self.started if p.poll() is None]
        for p in alive:
            with contextlib.suppress(ProcessLookupError):
                p.popen.send_signal(signal.SIGINT)
        deadline = time.monotonic() + self.grace_s
        for p in alive:
            try:
                p.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.popen.kill()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.popen.wait(timeout=10)
        for pid, _cmd in self.tagged():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        for p in self.started:
            p.close()

    def __enter__(self) -> Procs:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()


@pytest.fixture
def procs() -> Iterator[Procs]:
    """Start a test's processes here: they are all ended at teardown, even when the test fails."""
    with Procs() as p:
        yield p


def wait_until(condition: Callable[[], bool], timeout: float, poll_s: float = 0.05) -> bool:
    """Poll ``condition`` until it holds (True) or ``timeout`` s pass (False)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)
    return True


def bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic as a bag's metadata.yaml counts them: what the recorder has flushed
    (it rewrites the file, atomically, after every chunk). Empty before the file exists."""
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return {}
    return {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


# ---- the guard: a test not marked dds starts no DDS participant ------------------------------

#: Command lines that start a DDS participant: the suite (pnmpc start, scripts/start.py), the bag
#: recorder and player, a node, the test helpers, and Python code that initialises rclpy.
_DDS_COMMAND = re.compile(
    r"(?:^|[\s/])pnmpc\s+(?:start|record|replay)\b"
    r"|\bpnmpc_ros\.(?:node|start|bag\.recorder|bag\.player)\b|scripts/start\.py\b"
    r"|" + re.escape(str(HELPERS)) + r"/\w+\.py"
    r"|\brclpy\.init\b"
)


def dds_command(args: Any) -> bool:
    """Whether a Popen ``args`` (a string or a sequence) runs something that starts DDS."""
    parts = [args] if isinstance(args, str | bytes | os.PathLike) else list(args)
    line = " ".join(os.fsdecode(a) if isinstance(a, str | bytes | os.PathLike) else str(a) for a in parts)
    return bool(_DDS_COMMAND.search(line))


class _DdsGuard:
    """While active: subprocess.Popen (and so subprocess.run) refuses DDS commands, and an rclpy
    context refuses to initialise, each failing the test with what to do."""

    def __init__(self, nodeid: str) -> None:
        self.nodeid = nodeid

    def _refuse(self, what: str) -> None:
        pytest.fail(
            f"{self.nodeid} is not marked dds but {what}: mark it @pytest.mark.dds "
            "(pytest -m 'not dds' must start no DDS participant)",
            pytrace=True,
        )

    def __enter__(self) -> _DdsGuard:
        from rclpy.context import Context

        guard = self
        self._popen, self._init = subprocess.Popen, Context.init

        class GuardedPopen(self._popen):
            def __new__(cls, args: object, *_a: object, **_kw: object) -> GuardedPopen:
                if dds_command(args):  # refused before the object exists (no half-made Popen)
                    guard._refuse(f"starts a DDS process: {args!r}")
                return super().__new__(cls)

        def refused_init(*_a: object, **_kw: object) -> None:
            guard._refuse("initialises rclpy (a DDS participant)")

        subprocess.Popen = GuardedPopen
        Context.init = refused_init
        self._context = Context
        return self

    def __exit__(self, *exc: object) -> None:
        subprocess.Popen = self._popen
        self._context.init = self._init


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item) -> object:
    """Around a test not marked dds, setup (module fixtures included) and teardown too: the guard."""
    if item.get_closest_marker("dds") is not None:
        return (yield)
    with _DdsGuard(item.nodeid):
        return (yield)


# ---- the robot ------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def robot_yaml() -> dict:
    return yaml.safe_load((CONFIG / "robot.yaml").read_text())


@pytest.fixture(scope="session")
def model() -> RobotModel:
    return RobotModel.from_yaml(CONFIG / "robot.yaml")


def as_message(topic: Any, msg: Any) -> Any:
    """What a node published on ``topic``, as its subscribers get it: the hot path publishes
    serialised bytes (pnmpc_ros.wiring.cdr), which rclpy decodes here."""
    if not isinstance(msg, bytes):
        return msg
    from rclpy.serialization import deserialize_message

    from pnmpc_ros.bag.types import message_class

    return deserialize_message(msg, message_class(topic.type))


def write_yaml(path: Path, data: object) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


#: The controller's rate in the realtime tests that need the loop on time (the fault reactions,
#: --out): 100 Hz. On this 2-core machine (2026-12-15) the suite took 6.8-7.6 ms of CPU per 4 ms
#: sample at 250 Hz (86-95 % of both cores; docs/performance.md), and the start script under it
#: (SCHED_FIFO 30) went unscheduled for seconds; at 100 Hz it takes ~70 %.
REALTIME_TEST_TS_S = 0.01


def suite_params(tmp_path: Path, sample_time_s: float | None = None, **parameters: object) -> Path:
    """config/suite.yaml, written to tmp_path, with ``parameters`` set for every node and, given
    ``sample_time_s``, the controller (so every node: they take the rate from its config) at that rate."""
    params = yaml.safe_load((CONFIG / "suite.yaml").read_text())
    if sample_time_s is not None:
        ctl = yaml.safe_load((CONFIG / "controller.yaml").read_text())
        ctl["sample_time_s"] = sample_time_s
        parameters = {"controller_config": str(write_yaml(tmp_path / "controller.yaml", ctl)), **parameters}
    params["/**"]["ros__parameters"].update(parameters)
    return write_yaml(tmp_path / "suite.yaml", params)


def random_state(model: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random (q, v) away from the Euler singularity, arms anywhere."""
    q = pin.neutral(model.pin_model)
    q[0:3] = rng.normal(0.0, 0.5, 3)
    while True:
        quat = pin.Quaternion(*rng.normal(size=4)).normalized()
        if abs(quat.toRotationMatrix()[0, 1]) < 0.95:  # |sin a2| < 0.95
            break
    q[3:7] = quat.coeffs()
    q[7:] = rng.uniform(-np.pi, np.pi, model.layout.n_q - 7)
    v = rng.normal(0.0, 1.0, model.layout.n_v)
    return q, v


def variant(robot_yaml: dict, n_arms: int) -> dict:
    """The default robot with one or three arms (the third a shorter 5-DoF arm)."""
    data = yaml.safe_load(yaml.safe_dump(robot_yaml))
    left, right = data["arms"]
    if n_arms == 1:
        data["arms"] = [left]
        data["payload"]["attached_to"] = "base_link"
        data["payload"]["placement"] = {"xyz_m": [0.45, 0.0, 0.7]}
    elif n_arms == 3:
        third = yaml.safe_load(yaml.safe_dump(left))
        third["name"] = "aft"
        third["mount"] = {"xyz_m": [-0.2, 0.0, 0.15], "rpy_rad": [0.0, 0.0, 3.14159]}
        third["joints"] = third["joints"][:5]
        third["initial_q_rad"] = [0.1, 0.2, 0.3, -0.4, 0.5]
        data["arms"] = [left, right, third]
    else:
        raise ValueError(n_arms)
    return data


def zero_input_drift(model: RobotModel, plant: Any, duration_s: float = 10.0, seed: int = 7) -> tuple[Any, list[float]]:
    """``plant`` under zero input from the model's initial pose and a random velocity: the run,
    and the worst relative drift of kinetic energy, linear and angular momentum (world)."""
    from plant_sim.runner import random_initial_velocity, run, zero_controller
    from pnmpc_core.model import kinetic_energy, momentum_world

    ws = model.create_workspace()
    q0, _ = model.initial_state()
    v0 = random_initial_velocity(model.layout.n_v, seed=seed)
    plant.reset(q0, v0)
    traj = run(plant, zero_controller(model.layout.n_v), duration_s=duration_s, control_period_s=0.01)
    E0 = kinetic_energy(model, ws, q0, v0)
    L0, H0 = momentum_world(model, ws, q0, v0)
    worst = [0.0, 0.0, 0.0]
    for q, v in zip(traj.q, traj.v, strict=True):
        L, H = momentum_world(model, ws, q, v)
        worst[0] = max(worst[0], abs(kinetic_energy(model, ws, q, v) - E0) / E0)
        worst[1] = max(worst[1], np.linalg.norm(L - L0) / np.linalg.norm(L0))
        worst[2] = max(worst[2], np.linalg.norm(H - H0) / np.linalg.norm(H0))
    return traj, worst
