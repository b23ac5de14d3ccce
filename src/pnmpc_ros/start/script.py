"""Start the suite: every node its own process, one params file, a live status line.

``pnmpc start`` and ``scripts/start.py`` are this module. It first looks at the ROS graph for a
moment and refuses (exit 2) if nodes with the names it is to start already run on the domain.
It waits until every node it started is visible in the ROS graph and has sent its status, prints
sim time, tracking error, solve time and fallbacks, and stops everything cleanly at the end of
``--duration`` or on Ctrl-C or SIGTERM (exit 0). It watches every suite node it sees: a node of
its own that dies ("node died") or whose status falls silent ("node hung", the process still
there: stopped, deadlocked) and a node started elsewhere that falls silent or leaves the graph
("node lost") are faults: by default it says which, stops the rest and exits 1 within a second
or two (``--on-fault stay`` keeps the rest running). A node that refuses to start ends the
run with its one error line and exit 2. The nodes end with the script, even if it is killed
outright.
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

import yaml

from pnmpc_core.controller import VARIANTS
from pnmpc_core.description import default_config_dir

from .. import ensure_ros_environment
from ..argtypes import add_dds_options, apply_dds_options, non_negative_float
from ..errors import SuiteError
from ..lifeline import ERROR_FD_VAR, STOP_SIGNALS, child_env
from ..sched import cpu_list_text, parse_cpu_list, set_cpu_affinity, set_fifo_priority
from ..wiring import topology as topo
from ..wiring.topology import NODES, PLANT

if TYPE_CHECKING:  # rclpy and the robot model load only when the suite starts
    from pnmpc_core.model import RobotModel

    from .monitor import Monitor

WAIT_FOR_GRAPH_S = 60.0
STOP_GRACE_S = 5.0
DEATH_GRACE_S = 0.5
#: How long the script looks at the graph for nodes with its nodes' names before it starts any.
#: Fast DDS finds a running participant at its next announcement, every 3 s: measured on this
#: machine, a suite already running appeared 0.05-3.0 s after the script's participant was made.
DISCOVERY_S = 3.5
#: Once one is seen, how much longer it looks for the others, to name them all.
DISCOVERY_MORE_S = 0.5
ON_FAULT = ("stop", "stay")
#: rclpy's teardown in this script (the spinner's last round, the executor, the monitor, the
#: context) takes well under a second. Twice a CI run hung there for 300 s after the nodes had
#: stopped: past this the script dumps every thread's stack on stderr and exits 1, not never.
TEARDOWN_S = 20.0
#: How long the script's main thread may go without a round of its watch (or, stopping, without
#: finishing the stop) before it is taken for hung: a call into rclpy that never returns, as once
#: in CI a script took no Ctrl-C for 30 s with nothing on stderr. Well above any wait of its own
#: (the stop: STOP_GRACE_S, then RECORDER_GRACE_S for the recorder).
STALL_S = 20.0


def build_parser() -> argparse.ArgumentParser:
    cfg = default_config_dir()
    ap = argparse.ArgumentParser(prog="pnmpc start", description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--duration", type=non_negative_float, default=10.0, help="simulated seconds; 0 runs until Ctrl-C")
    ap.add_argument("--controller", choices=VARIANTS, default=None, help="override the params file's variant")
    ap.add_argument(
        "--servo",
        action="store_true",
        help="split mode (realtime only): the controller publishes plans at its own rate and the plant's servo "
        "applies them at every tick (docs/topics.md)",
    )
    ap.add_argument(
        "--plant-cpu",
        type=plant_cpu,
        default="auto",
        metavar="auto|none|N",
        help="realtime mode: the CPU that plant_simulator has to itself; the other nodes, the recorder and this "
        "script run on the rest. auto (default): in split mode (--servo) the last CPU this script may use, when it "
        "may use two or more, and none in full-rate mode; none: every process on every CPU (docs/performance.md, "
        "'A core of its own for the servo')",
    )
    ap.set_defaults(pinning=None)  # set by main: (the plant's CPUs, the rest's), or None
    add_dds_options(ap)
    ap.add_argument(
        "--nodes",
        nargs="+",
        choices=NODES,
        default=list(NODES),
        help="start only these nodes (the others run on other hosts)",
    )
    ap.add_argument("--params-file", default=str(cfg / "suite.yaml"), help="ROS 2 params file")
    ap.add_argument("--quiet", action="store_true", help="no status line")
    ap.add_argument(
        "--out",
        default=None,
        help="record the run and write trajectory.npz, metrics.json and the figures of `pnmpc simulate` to this "
        "folder (must be empty)",
    )
    ap.add_argument("--overwrite", action="store_true", help="allow a non-empty --out")
    ap.add_argument(
        "--on-fault",
        choices=ON_FAULT,
        default="stop",
        help="what to do when a node dies, hangs (its status silent for 1 s beyond its 1 s period, the process "
        "still there) or, started elsewhere, is lost: stop every node and exit 1 (default), or stay up, report "
        "it and exit 1 at the end (the plant's watchdog holds the plant safe when the controller is silent)",
    )
    ap.add_argument(
        "--force",
        action="store_true",
        help="start even if nodes with the names of those to start already run on the ROS domain "
        f"(by default the script looks for them for {DISCOVERY_S:g} s and refuses, exit 2)",
    )
    ap.add_argument(
        "--record",
        default=None,
        metavar="BAG_DIR",
        help="record every topic of the started nodes to this rosbag2 MCAP bag (must not exist)",
    )
    return ap


def plant_cpu(text: str) -> str | int:
    """An argparse type: auto, none or a CPU number of this machine (checked as the nodes' ``cpus``)."""
    if text in ("auto", "none"):
        return text
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"must be auto, none or a CPU number, got {text!r}")
    try:
        parse_cpu_list(text)
    except SuiteError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return int(text)


def pinning(choice: str | int, allowed: set[int], *, split: bool) -> tuple[frozenset[int], frozenset[int]] | None:
    """The plant's CPU and the rest's, from a ``--plant-cpu`` value and the CPUs this process may
    use, or None. ``auto`` sets a CPU apart in split mode only (``split``), on two CPUs or more.
    SuiteError for a CPU this process may not use.

    Measured on two cores (docs/performance.md, "A core of its own for the servo"): the servo
    alone on one missed 1.1-5x fewer ticks at 1 kHz, and the planner, its nodes on the other, made fewer
    plans. Full rate goes through those nodes at every sample, and lost its track that way."""
    if choice == "none" or (choice == "auto" and (not split or len(allowed) < 2)):
        return None
    cpu = max(allowed) if choice == "auto" else int(choice)
    if cpu not in allowed or len(allowed) < 2:
        raise SuiteError(
            f"--plant-cpu {cpu}: this process may use CPUs {cpu_list_text(allowed)}; the plant's must be one of "
            "them, with another left for the rest"
        )
    return frozenset({cpu}), frozenset(allowed - {cpu})


RECORDER = "recorder"  # its key among the processes
RECORDER_GRACE_S = 10.0  # writing the rest of the queue and the summary


#: SCHED_FIFO priority of the recorder in realtime mode (config/suite.yaml gives the nodes 50-80).
RECORDER_REALTIME_PRIORITY = 40
#: ... and of this script itself (its monitor and the Ctrl-C it must act on): below every node
#: and the recorder, above every process on the normal scheduler. A realtime loop beyond the
#: cores leaves the normal scheduler next to nothing; the script was seen not to act on a Ctrl-C
#: for a minute then.
SCRIPT_REALTIME_PRIORITY = 30


def recorder_command(args: argparse.Namespace) -> list[str]:
    """``pnmpc record`` as ``--record`` starts it. In full-rate realtime it runs under SCHED_FIFO
    below the loop's nodes and above kinematics and tools. In split mode the planner's nodes run on
    the normal scheduler (``split_realtime_priority`` 0), so a recorder under SCHED_FIFO would be
    above them: it took their CPU, one plan in a 10 s run (docs/performance.md, Recording). There it
    runs on the normal scheduler beside them."""
    cmd = [
        sys.executable,
        "-m",
        "pnmpc_ros.bag.recorder",
        args.record,
        "--topics",
        *recorded_topics(args.nodes, args.arm_names, split=args.servo),
    ]
    if args.mode == "realtime" and not args.servo:
        cmd += ["--realtime-priority", str(RECORDER_REALTIME_PRIORITY)]
    return cmd


def recorded_topics(
    nodes: Sequence[str], arm_names: tuple[str, ...] = ("left", "right"), *, split: bool = False
) -> list[str]:
    """What ``--record`` records: every topic the started nodes publish (one end-effector pose per
    arm); in split mode (``split``) the plan and the servo's topics instead of /pnmpc/command."""
    topics = topo.all_topics(arm_names, split=split)
    return [t.name for t in topics if t.publisher in nodes or t.publisher == topo.EVERY_NODE]


def node_overrides(name: str, args: argparse.Namespace) -> dict[str, object]:
    """The parameters the script gives node ``name`` over the params file (its ``-p`` arguments)."""
    values: dict[str, object] = {"mode": args.mode}
    if name == PLANT:
        values["duration_s"] = float(args.duration)
        # Start the loop once every suite node that reads the samples, this script's monitor when
        # it records (--out) and the recorder are matched: nobody misses the first samples.
        # By name as well as by count: any other subscriber (a tool, an intruder) counts too.
        readers = [*topo.JOINT_STATES.subscribers] if set(args.nodes) != {PLANT} else []
        readers += [topo.START_MONITOR] if args.out else []
        values["wait_for_subscribers"] = len(readers) + bool(args.record)
        if readers:  # (an empty -p value is one rcl cannot parse)
            values["wait_for_readers"] = ",".join(readers)
        if args.record:
            values["wait_for_node"] = topo.RECORDER
        if topo.REFERENCE in args.nodes:  # its windows follow /clock: it must not miss the first one
            values["wait_for_clock_node"] = topo.REFERENCE
    if name == topo.CONTROLLER and args.controller:
        values["variant"] = args.controller
    if args.pinning is not None:
        plant, rest = args.pinning
        values["cpus"] = cpu_list_text(plant if name == PLANT else rest)
    if args.servo:
        values["servo"] = True
        if name == PLANT and args.controller:  # the servo imposes eq 15 for the variants that do
            values["servo_variant"] = args.controller
    return values


def _node_command(name: str, args: argparse.Namespace) -> list[str]:
    cmd = [sys.executable, "-m", "pnmpc_ros.node", name, "--ros-args", "--params-file", args.params_file]
    # Node-qualified: a node's own section in the params file outranks a plain -p.
    for key, value in node_overrides(name, args).items():
        cmd += ["-p", f"{name}:{key}:={_ros_arg_value(value)}"]
    return cmd


def _ros_arg_value(value: object) -> str:
    """``value`` as a ``-p`` argument: rcl reads it as YAML, so a string that YAML would take for
    something else (a CPU list "1" for an integer) goes in quotes."""
    if isinstance(value, str) and not isinstance(yaml.safe_load(value or "''"), str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def params_file_values(path: Path, node: str) -> dict[str, object]:
    """The parameters that ``path`` gives ``node``, as rcl resolves a params file: the node's own
    section over the ``/**`` wildcard's, nested keys joined with dots (``weights.position``)."""
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise SuiteError(f"--params-file {path}: cannot read it: {exc}") from None
    if not isinstance(doc, dict):
        raise SuiteError(f"--params-file {path}: not a ROS 2 params file (no node sections)")

    def flat(d: object, prefix: str = "") -> dict[str, object]:
        if not isinstance(d, dict):
            return {}
        out: dict[str, object] = {}
        for k, v in d.items():
            key = f"{prefix}{k}"
            out.update(flat(v, key + ".") if isinstance(v, dict) else {key: v})
        return out

    values: dict[str, object] = {}
    for section in ("/**", node, f"/{node}"):
        body = doc.get(section)
        if isinstance(body, dict):
            values.update(flat(body.get("ros__parameters")))
    return values


def command_key(nodes: list[str], env: Mapping[str, str]) -> tuple[str, str]:
    """The key that the controller signs its commands with and the plant and the process model
    check (:mod:`pnmpc_ros.wiring.authority`), and a warning ('' if none). :data:`KEY_VAR` when set
    (validated: SuiteError); else a new one when this script runs all three; else none, since
    the other host's nodes could not know it."""
    from ..wiring.authority import KEY_VAR, CommandAuthority, new_key

    given = env.get(KEY_VAR, "").strip()
    if given:
        CommandAuthority.from_env(env)
        return given, ""
    chain = {topo.CONTROLLER, topo.PLANT, topo.PROCESS}
    here = chain & set(nodes)
    if here == chain:
        return new_key(), ""
    if here:
        return "", (
            f"commands are not authenticated: {KEY_VAR} is not set, and the nodes that sign and check them "
            f"({', '.join(sorted(chain))}) run on more than one host; set it alike on each, e.g. "
            f"export {KEY_VAR}=$(python3 -c 'import secrets; print(secrets.token_hex(32))')"
        )
    return "", ""


class Suite:
    """The processes this script started: every node (and the recorder) in a session of its own,
    told to end with the script (:mod:`pnmpc_ros.lifeline`); each node with a pipe for the one
    line that says why it refuses to start."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.env = child_env(dict(os.environ))  # with the DDS options applied
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._error_pipes: dict[str, int] = {}  # node -> read end of its refusal pipe
        self._reported: set[str] = set()  # exits already reported
        self.killed: list[str] = []  # what did not stop within its grace and was killed

    def _popen(self, name: str, cmd: list[str], *, node: bool) -> None:
        env = self.env
        fds: tuple[int, ...] = ()
        if node:
            r, w = os.pipe()
            self._error_pipes[name] = r
            env, fds = {**env, ERROR_FD_VAR: str(w)}, (w,)
        # A node starts with SIGINT and SIGTERM blocked (the mask survives exec) and unblocks
        # them once its handlers are in: a stop sent while it is still starting waits for them.
        old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS) if node else None
        try:
            self.procs[name] = subprocess.Popen(
                cmd, env=env, stdin=subprocess.DEVNULL, start_new_session=True, pass_fds=fds
            )
        finally:
            if old is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
            for fd in fds:
                os.close(fd)

    def start(self, names: Sequence[str]) -> None:
        for name in names:
            self._popen(name, _node_command(name, self.args), node=True)

    def start_recorder(self) -> None:
        self._popen(RECORDER, recorder_command(self.args), node=False)

    def newly_dead(self) -> list[tuple[str, int]]:
        """(name, exit status) of every process that has exited since the last call."""
        out = []
        for n, p in self.procs.items():
            if n not in self._reported and p.poll() is not None:
                self._reported.add(n)
                out.append((n, p.returncode))
        return out

    def refusal(self, name: str) -> str:
        """The line an exited node wrote to say why it refused to start ('' if none)."""
        fd = self._error_pipes.pop(name, None)
        if fd is None:
            return ""
        chunks = []
        try:
            while chunk := os.read(fd, 65536):  # the writer has exited: data, then the end
                chunks.append(chunk)
        except OSError:
            pass
        finally:
            os.close(fd)
        return b"".join(chunks).decode(errors="replace").strip()

    def schedstat(self, name: str) -> tuple[int, int] | None:
        """The scheduler figures of the process ``name`` (:func:`~.monitor.read_schedstat`), if it runs."""
        from .monitor import read_schedstat  # the monitor's module imports rclpy: only once running

        p = self.procs.get(name)
        return None if p is None or p.returncode is not None else read_schedstat(p.pid)

    def exit_status(self, name: str) -> int | None:
        """The exit status of the process ``name`` (None: not started, or still running)."""
        p = self.procs.get(name)
        return None if p is None else p.poll()

    def running(self) -> list[str]:
        return [n for n, p in self.procs.items() if p.poll() is None]

    def stop(self, grace_s: float = STOP_GRACE_S) -> None:
        """Ctrl-C every node, then kill what is still running after ``grace_s``. The recorder
        goes last, so that it has every message the nodes sent."""
        self._stop({n: p for n, p in self.procs.items() if n != RECORDER}, grace_s)
        if RECORDER in self.procs:
            if grace_s > DEATH_GRACE_S:  # a clean stop: the last messages in flight
                time.sleep(0.3)
            # After a fault too the bag is finished (its last chunk, the summary): the nodes are
            # stopped already, so the recorder's time delays nothing.
            self._stop({RECORDER: self.procs[RECORDER]}, max(grace_s, RECORDER_GRACE_S))
        if self.killed and grace_s > DEATH_GRACE_S:
            print(f"pnmpc start: killed {', '.join(self.killed)}: not stopped within {grace_s:g} s", file=sys.stderr)
        for fd in self._error_pipes.values():
            os.close(fd)
        self._error_pipes.clear()

    def _stop(self, procs: dict[str, subprocess.Popen[bytes]], grace_s: float) -> None:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                p.send_signal(signal.SIGCONT)  # a stopped (SIGSTOP) process takes the SIGINT now
        deadline = time.monotonic() + grace_s
        for name, p in procs.items():
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()  # hung for good: SIGKILL
                p.wait()
                self.killed.append(name)


class Stop:
    """SIGINT, SIGTERM and SIGHUP: the flag the script's loops watch. Installed explicitly, so that
    Ctrl-C works even when the script was started with SIGINT ignored (a shell's background job)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.event = threading.Event()
        self._old: dict[int, Callable[[int, FrameType | None], object] | int | None] = {}

    def __call__(self, _signum: int, _frame: FrameType | None) -> None:
        self.event.set()

    def __enter__(self) -> Stop:
        for sig in self.SIGNALS:
            self._old[sig] = signal.signal(sig, self)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)

    def sleep(self, seconds: float) -> bool:
        """Wait ``seconds``; True if a stop came meanwhile (or before)."""
        return self.event.wait(seconds)


class Watchdog:
    """Ends the script, with every thread's stack on stderr, when its main thread hangs.

    faulthandler's timer thread needs no GIL, so it fires even when the main thread holds the
    GIL inside a call into rclpy or DDS that never returns, where no Python watchdog could run.
    Its nodes then end too (pnmpc_ros.lifeline). Ctrl-Z (SIGTSTP) disarms it while the script is
    stopped, so that a job resumed with ``fg`` is not taken for a hung one.
    """

    def __init__(self, stall_s: float) -> None:
        self.stall_s = stall_s
        self._armed_at = -1.0
        self._old_tstp: Callable[[int, FrameType | None], object] | int | None = None

    def __enter__(self) -> Watchdog:
        with contextlib.suppress(ValueError):  # not the main thread: no job control here
            self._old_tstp = signal.signal(signal.SIGTSTP, self._on_tstp)
        return self

    def __exit__(self, *exc: object) -> None:
        self.cancel()
        if self._old_tstp is not None:
            signal.signal(signal.SIGTSTP, self._old_tstp)

    def beat(self) -> None:
        """The main thread made progress: the stall counts from now (re-armed at most once a
        second, as each arming starts a thread)."""
        now = time.monotonic()
        if now - self._armed_at >= 1.0:
            self.arm(self.stall_s)

    def arm(self, seconds: float) -> None:
        with contextlib.suppress(ValueError, OSError):  # a stderr with no file (a test's capture)
            faulthandler.dump_traceback_later(seconds, exit=True)
            self._armed_at = time.monotonic()

    def cancel(self) -> None:
        faulthandler.cancel_dump_traceback_later()
        self._armed_at = -1.0

    def _on_tstp(self, _signum: int, _frame: FrameType | None) -> None:
        armed = self._armed_at >= 0
        self.cancel()
        os.kill(os.getpid(), signal.SIGSTOP)  # as SIGTSTP's default would; not discarded in an orphaned group
        if armed:  # continued (SIGCONT): the stall counts from now
            self.arm(self.stall_s)


class Run:
    """The script's loop over a started suite: deaths, refusals and the liveness watch."""

    def __init__(
        self, args: argparse.Namespace, suite: Suite, monitor: Monitor, stop: Stop, watchdog: Watchdog
    ) -> None:
        self.args = args
        self.suite = suite
        self.monitor = monitor
        self.stop = stop
        self.watchdog = watchdog
        self.faults = 0
        self.tty = sys.stdout.isatty() and not args.quiet
        self.up = False  # every node started here is up: the run is under way

    def _say(self, text: str, *, error: bool) -> None:
        lead = "\n" if self.tty else ""  # after a status line that ends in \r
        print(f"{lead}pnmpc start: {text}", file=sys.stderr if error else sys.stdout, flush=True)

    def poll(self) -> int | None:
        """Look at the processes and the liveness watch once: the exit status to end the run
        with (2 a refusal to start, 1 a fault and --on-fault stop), or None to go on."""
        self.watchdog.beat()
        stay = self.args.on_fault == "stay"
        then = "staying up (--on-fault stay)" if stay else "stopping the rest"
        dead = self.suite.newly_dead()
        refused = [(n, rc) for n, rc in dead if rc == 2]
        if refused:
            name = refused[0][0]
            self._say_refusal(name, self.suite.refusal(name))
            if len(refused) > 1:
                self._say(f"also refused to start: {', '.join(n for n, _ in refused[1:])}", error=True)
            return 2
        if dead:
            self.faults += len(dead)
            self._say(f"node died: {', '.join(f'{n} (exit {rc})' for n, rc in dead)}; {then}", error=True)
            if not stay:
                return 1
        now = time.monotonic()
        live = self.monitor.liveness
        live.graph(self.monitor.get_node_names(), now)
        for report in live.check(now):
            if report.fault and report.node in self.suite.procs and self.suite.procs[report.node].poll() is not None:
                continue  # a process that has exited is a death, reported as one
            if report.kind == "starved":  # alive, not scheduled: a warning, no fault
                self._say(f"warning: {report.text}", error=True)
                continue
            self._say(f"{report.text}; {then}" if report.fault else report.text, error=report.fault)
            if report.fault:
                self.faults += 1
                if not stay:
                    return 1
        return None

    def _say_refusal(self, name: str, text: str) -> None:
        # The node's own line, as it would have printed it: the one error of the run.
        print(text or f"pnmpc start: error: {name} refused to start (exit 2)", file=sys.stderr, flush=True)

    def wait(self, done: Callable[[], bool], *, then: Callable[[], None] | None = None) -> int | None:
        """Poll until ``done()``: None when it is, an exit status if the run must end first
        (a fault, a refusal, a stop, or :data:`WAIT_FOR_GRAPH_S` passing). ``then`` runs once
        after 5 s of waiting."""
        t0 = time.monotonic()
        while not done():
            code = self.poll()
            if code is not None:
                return code
            if self.stop.sleep(0.05):
                return 0
            if then is not None and time.monotonic() - t0 > 5.0:
                then()
                then = None
            if time.monotonic() - t0 > WAIT_FOR_GRAPH_S:
                return -1
        return None


def _busy(monitor: Monitor, names: set[str], stop: Stop, watchdog: Watchdog) -> list[str]:
    """Nodes named as one of ``names`` already in the graph, looked for during :data:`DISCOVERY_S`
    (or, once one is seen, :data:`DISCOVERY_MORE_S` more)."""
    deadline = time.monotonic() + DISCOVERY_S
    busy: list[str] = []
    while time.monotonic() < deadline and not stop.sleep(0.05):
        watchdog.beat()
        found = sorted(names & set(monitor.get_node_names()))
        if found and not busy:
            deadline = min(deadline, time.monotonic() + DISCOVERY_MORE_S)
        busy = found or busy
    return busy


def main(argv: Sequence[str] | None = None) -> int:
    # A crash in rclpy's C++ side (one SIGSEGV of the script was seen in CI, after a node's death,
    # not reproduced since) then leaves the Python stacks of every thread on stderr.
    with contextlib.suppress(ValueError, OSError):  # a stderr with no file (a test's capture)
        faulthandler.enable()
    args = build_parser().parse_args(argv)
    params_file = Path(args.params_file)
    if not params_file.is_file():
        print(f"pnmpc start: error: --params-file {args.params_file}: no such file", file=sys.stderr)
        return 2
    if args.servo and (args.mode != "realtime" or args.out):
        print("pnmpc start: error: --servo: split mode runs with --mode realtime, without --out", file=sys.stderr)
        return 2
    try:
        if args.mode == "realtime" and PLANT in args.nodes:  # lockstep keeps no time; elsewhere, no plant
            args.pinning = pinning(args.plant_cpu, os.sched_getaffinity(0), split=args.servo)
    except SuiteError as exc:
        print(f"pnmpc start: error: {exc}", file=sys.stderr)
        return 2
    from ..nodes.parameters import check_params_file

    try:  # as the nodes will read it, with this script's -p overrides: before any node starts
        check_params_file(params_file, args.nodes, {n: node_overrides(n, args) for n in args.nodes})
    except SuiteError as exc:  # ParameterError, naming the file, the node and the parameter
        print(f"pnmpc start: error: {exc}", file=sys.stderr)
        return 2
    from ..wiring.authority import KEY_VAR

    try:
        key, warning = command_key(args.nodes, os.environ)
    except SuiteError as exc:
        print(f"pnmpc start: error: {exc}", file=sys.stderr)
        return 2
    os.environ[KEY_VAR] = key  # for the nodes this script starts (the Suite copies the environment)
    if warning:
        print(f"pnmpc start: warning: {warning}", file=sys.stderr)
    out = None
    run_model = None  # the robot the recorded run (--out) is read with
    arm = "left"
    variant = args.controller
    if args.out:
        from pnmpc_core.controller import load_controller_settings
        from pnmpc_core.errors import PnmpcError
        from pnmpc_core.model import RobotModel

        from ..argtypes import prepare_out

        try:
            out = prepare_out(Path(args.out), args.overwrite)
            # The configs the nodes load: the plant's robot, the controller's settings and variant.
            plant_params = params_file_values(params_file, PLANT)
            ctl_params = params_file_values(params_file, topo.CONTROLLER)
            cfg = default_config_dir()
            run_model = RobotModel.from_yaml(Path(str(plant_params.get("robot_config", cfg / "robot.yaml"))))
            ctl = load_controller_settings(Path(str(ctl_params.get("controller_config", cfg / "controller.yaml"))))
        except (SuiteError, PnmpcError) as exc:
            print(f"pnmpc start: error: {exc}", file=sys.stderr)
            return 2
        arm = ctl.reference.arm
        variant = variant or str(ctl_params.get("variant", ctl.variant))
    args.arm_names = ("left", "right")
    if args.record:
        from pnmpc_core.description import load_robot_description
        from pnmpc_core.errors import PnmpcError

        from ..bag import BagError, check_new_bag_dir

        try:
            check_new_bag_dir(Path(args.record))
        except BagError as exc:
            print(f"pnmpc start: error: --record: {exc}", file=sys.stderr)
            return 2
        try:  # the robot's arms name its end-effector topics
            robot = params_file_values(params_file, PLANT).get("robot_config", default_config_dir() / "robot.yaml")
            args.arm_names = tuple(a.name for a in load_robot_description(Path(str(robot))).arms)
        except (SuiteError, PnmpcError) as exc:
            print(f"pnmpc start: error: {exc}", file=sys.stderr)
            return 2
    apply_dds_options(args)
    ensure_ros_environment()
    with Stop() as stop, Watchdog(STALL_S) as watchdog:
        return _run(args, out, run_model, arm, variant, stop, watchdog)


def _run(
    args: argparse.Namespace,
    out: Path | None,
    run_model: RobotModel | None,
    arm: str,
    variant: str | None,
    stop: Stop,
    watchdog: Watchdog,
) -> int:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from .monitor import Monitor

    suite = Suite(args)
    if args.pinning is not None:  # before rclpy starts its threads; the recorder inherits it
        refused = set_cpu_affinity(args.pinning[1])
        if refused and not args.quiet:
            print(f"pnmpc start: CPU affinity refused ({refused}); the script runs on every CPU", flush=True)
    if args.mode == "realtime":  # before rclpy starts its threads; the nodes do not inherit it
        refused = set_fifo_priority(SCRIPT_REALTIME_PRIORITY, reset_on_fork=True)
        if refused and not args.quiet:
            print(f"pnmpc start: SCHED_FIFO refused ({refused}); the script runs on the normal scheduler", flush=True)
    # Our own SIGINT/SIGTERM/SIGHUP handling (Stop): rclpy's would shut the context down under the
    # monitor's thread and leave the nodes running.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    # The monitor exists before the nodes do, so that the plant's first samples find it matched.
    monitor = Monitor(set(args.nodes), run_model, arm, mode=args.mode, sched=suite.schedstat)
    # The events executor: ~20 us a message, against ~100-300 us for the single-threaded one, whose
    # lag behind the lockstep loop cost the recording (--out) samples (the writers keep 100).
    executor = EventsExecutor()
    executor.add_node(monitor)
    stop_spinning = threading.Event()

    def spin() -> None:
        # Short waits and a flag, not executor.spin(): the thread must be out of rclpy before
        # the context goes away, or the C++ side aborts the process at exit. Each round is a
        # heartbeat of the liveness watch: silences are not counted while this thread stalls.
        while not stop_spinning.is_set():
            executor.spin_once(timeout_sec=0.05)
            monitor.liveness.beat(time.monotonic())

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    run = Run(args, suite, monitor, stop, watchdog)
    code = 0
    clean = False
    try:
        names = set(args.nodes) | ({topo.RECORDER} if args.record else set())
        busy = [] if args.force else _busy(monitor, names, stop, watchdog)
        if busy:
            print(
                f"pnmpc start: error: {', '.join(busy)} already running on ROS domain {domain} (another suite?); "
                "stop them first, or pass --force",
                file=sys.stderr,
            )
            code = 2
        elif not stop.event.is_set():
            code = _start_and_watch(args, suite, monitor, run, stop)
            clean = code == 0  # ended as asked: its duration, Ctrl-C or SIGTERM
        if clean and run.faults:
            code = 1  # --on-fault stay: up to the end, but not a clean run
    finally:
        watchdog.arm(watchdog.stall_s)  # the stop, bounded by its own graces
        if clean:  # the start scripts on other hosts are told, before the nodes leave
            monitor.announce_stopping(suite.running())
        # After a fault the rest get half a second: the whole reaction must fit in one.
        suite.stop(STOP_GRACE_S if clean or code == 2 else DEATH_GRACE_S)
        watchdog.cancel()  # what follows reads the bag and writes --out: files, not DDS, and no bound
        rec_code = suite.exit_status(RECORDER)
        if rec_code not in (None, 0) and code == 0:  # e.g. it could not write the bag's summary
            print(f"pnmpc start: error: the recorder of {args.record} ended with exit {rec_code}", file=sys.stderr)
            code = 1
        if args.record and rec_code == 0 and run.up:
            _say_completeness(args, dict(monitor.reports))
        if not args.quiet and run.up:
            print("\n" + monitor.status_line(), flush=True)
        if out is not None and clean and run.up:
            try:
                metrics = monitor.write(out, monitor.variant or variant or "pnmpc")
                print(
                    f"wrote {out}: trajectory.npz, metrics.json and figures ({metrics['samples']} samples, "
                    f"{metrics['incomplete_samples']} incomplete, {metrics['missing_samples']} missing)",
                    flush=True,
                )
            except SuiteError as exc:  # the rest of the shutdown still runs
                print(f"pnmpc start: error: {exc}", file=sys.stderr)
                code = 1
        _teardown(stop_spinning, spinner, executor, monitor)
    return code


def _teardown(stop_spinning: threading.Event, spinner: threading.Thread, executor: object, monitor: Monitor) -> None:
    """Stop the spinner, then release the executor, the monitor and rclpy, within TEARDOWN_S:
    faulthandler's own thread, which needs no GIL, ends the process if a call into rclpy never returns."""
    import rclpy

    with contextlib.suppress(ValueError, OSError):  # a stderr with no file (a test's capture)
        faulthandler.dump_traceback_later(TEARDOWN_S, exit=True)
    stop_spinning.set()
    spinner.join()
    executor.shutdown()  # type: ignore[attr-defined]
    monitor.destroy_node()
    rclpy.try_shutdown()
    faulthandler.cancel_dump_traceback_later()


def _say_completeness(args: argparse.Namespace, reports: dict[str, tuple[int, dict[str, int]]]) -> None:
    """Say how much of what the nodes published the bag holds (pnmpc_ros.bag.completeness): a
    thin bag must not pass for a whole one."""
    from ..bag import BagError
    from ..bag.completeness import completeness, summary_line

    try:
        line, lost = summary_line(completeness(args.record, reports))
    except BagError as exc:
        print(f"pnmpc start: warning: {args.record}: could not check the recording ({exc})", file=sys.stderr)
        return
    if lost:
        why = (
            "; in realtime the recorder runs below the loop's nodes and gets the CPU they leave "
            "(docs/performance.md, Recording)"
            if args.mode == "realtime"
            else ""
        )
        print(f"pnmpc start: warning: {args.record}: {line}{why}", file=sys.stderr, flush=True)
    elif not args.quiet:
        print(f"pnmpc start: {args.record}: {line}", flush=True)


def _start_and_watch(
    args: argparse.Namespace,
    suite: Suite,
    monitor: Monitor,
    run: Run,
    stop: Stop,
) -> int:
    """Start the nodes, wait for them, then watch the run until its end: the exit status."""
    from ..wiring.graph import subscribed_by

    # The plant starts last: when it publishes its first sample, every other local node (and, when
    # recording, each of the monitor's subscriptions to their topics) is already matched.
    others = [n for n in args.nodes if n != PLANT]
    if args.record:
        suite.start_recorder()
    suite.start(others)
    if PLANT in args.nodes:

        def ready() -> bool:
            return monitor.matched(set(others)) and (
                not args.record
                or subscribed_by(monitor, topo.RECORDER, recorded_topics(others, args.arm_names, split=args.servo))
            )

        def say_waiting() -> None:  # on another host, maybe not started yet
            print(f"pnmpc start: waiting for {', '.join(monitor.unmatched(set(others)))}", file=sys.stderr)

        code = run.wait(ready, then=say_waiting)
        if code is not None and code >= 0:
            return code
        suite.start([PLANT])
    code = run.wait(monitor.all_up)
    if code == -1:
        print(
            f"pnmpc start: nodes not up (in the graph, with a status) after {WAIT_FOR_GRAPH_S:.0f} s: "
            f"{sorted(monitor.missing())}",
            file=sys.stderr,
        )
        return 1
    if code is not None:
        return code
    print(
        f"pnmpc start: {len(args.nodes)} nodes up ({', '.join(args.nodes)}), mode {args.mode}, "
        f"domain {os.environ.get('ROS_DOMAIN_ID', '0')}",
        flush=True,
    )
    run.up = True
    last_line = 0.0
    plant_state = ""
    while True:
        code = run.poll()
        if code is not None:
            return code
        if stop.sleep(0.05):
            return 0
        now = time.monotonic()
        changed = monitor.plant_state != plant_state
        if changed:  # SAFE, or out of it: said at once, --quiet or not
            was, plant_state = plant_state, monitor.plant_state
            what = f"in {plant_state}" if plant_state else f"out of {was}"
            if plant_state == "SAFE":
                what += " (no valid command: rate damping)"
            print(f"pnmpc start: {PLANT} {what}", file=sys.stderr, flush=True)
        if not args.quiet and (changed or now - last_line >= (0.2 if run.tty else 1.0)):
            print(monitor.status_line(), end="\r" if run.tty else "\n", flush=True)
            last_line = now
        if (
            args.duration
            and PLANT in args.nodes
            and monitor.sim_time >= args.duration - 1e-9
            and (
                # In lockstep the last sample is answered too, so a recording holds its command.
                args.mode != "lockstep"
                or topo.CONTROLLER not in args.nodes
                or monitor.answered_time >= args.duration - 1e-9
            )
        ):
            return 0


if __name__ == "__main__":
    sys.exit(main())
