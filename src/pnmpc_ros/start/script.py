"""Start the suite: every node its own process, one params file, a live status line.

``pnmpc start`` and ``scripts/start.py`` are this module. It waits until every node it
started is visible in the ROS graph, prints sim time, tracking error, solve time and
fallbacks, and stops everything cleanly at the end of ``--duration`` or on Ctrl-C (exit 0).
If a node dies, it says which, stops the rest and exits 1 within a second.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import yaml

from pnmpc_core.controller import VARIANTS
from pnmpc_core.description import default_config_dir

from .. import ensure_ros_environment
from ..argtypes import add_dds_options, apply_dds_options, non_negative_float
from ..errors import SuiteError
from ..wiring import topology as topo
from ..wiring.topology import NODES, PLANT

WAIT_FOR_GRAPH_S = 60.0
STOP_GRACE_S = 5.0
DEATH_GRACE_S = 0.5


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
        "--record",
        default=None,
        metavar="BAG_DIR",
        help="record every topic of the started nodes to this rosbag2 MCAP bag (must not exist)",
    )
    return ap


RECORDER = "recorder"  # its key among the processes
RECORDER_GRACE_S = 10.0  # writing the rest of the queue and the summary


#: SCHED_FIFO priority of the recorder in realtime mode (config/suite.yaml gives the nodes 50-80).
RECORDER_REALTIME_PRIORITY = 40


def recorded_topics(nodes: Sequence[str]) -> list[str]:
    """What ``--record`` records: every topic the started nodes publish."""
    return [t.name for t in topo.all_topics() if t.publisher in nodes or t.publisher == topo.EVERY_NODE]


def _node_command(name: str, args: argparse.Namespace) -> list[str]:
    cmd = [
        sys.executable,
        "-m",
        "pnmpc_ros.node",
        name,
        "--ros-args",
        "--params-file",
        args.params_file,
        "-p",
        f"{name}:mode:={args.mode}",
    ]
    # Node-qualified: a node's own section in the params file outranks a plain -p.
    if name == PLANT:
        cmd += ["-p", f"{PLANT}:duration_s:={float(args.duration)}"]
        # Start the loop once every suite node that reads the samples, this script's monitor when
        # it records (--out) and the recorder are matched: nobody misses the first samples.
        readers = len(topo.JOINT_STATES.subscribers) if set(args.nodes) != {PLANT} else 0
        cmd += ["-p", f"{PLANT}:wait_for_subscribers:={readers + bool(args.out) + bool(args.record)}"]
        if args.record:
            cmd += ["-p", f"{PLANT}:wait_for_node:={topo.RECORDER}"]
        if topo.REFERENCE in args.nodes:  # its windows follow /clock: it must not miss the first one
            cmd += ["-p", f"{PLANT}:wait_for_clock_node:={topo.REFERENCE}"]
    if name == topo.CONTROLLER and args.controller:
        cmd += ["-p", f"{topo.CONTROLLER}:variant:={args.controller}"]
    if args.servo:
        cmd += ["-p", f"{name}:servo:=true"]
        if name == PLANT and args.controller:  # the servo imposes eq 15 for the variants that do
            cmd += ["-p", f"{PLANT}:servo_variant:={args.controller}"]
    return cmd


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


class Suite:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.env = dict(os.environ)  # with the DDS options applied
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, names: Sequence[str]) -> None:
        for name in names:
            self.procs[name] = subprocess.Popen(
                _node_command(name, self.args), env=self.env, stdin=subprocess.DEVNULL, start_new_session=True
            )

    def start_recorder(self) -> None:
        cmd = [
            sys.executable,
            "-m",
            "pnmpc_ros.bag.recorder",
            self.args.record,
            "--topics",
            *recorded_topics(self.args.nodes),
        ]
        if self.args.mode == "realtime":  # below the loop's nodes, above kinematics and tools
            cmd += ["--realtime-priority", str(RECORDER_REALTIME_PRIORITY)]
        self.procs[RECORDER] = subprocess.Popen(cmd, env=self.env, stdin=subprocess.DEVNULL, start_new_session=True)

    def dead(self) -> list[tuple[str, int]]:
        return [(n, p.returncode) for n, p in self.procs.items() if p.poll() is not None]

    def stop(self, grace_s: float = STOP_GRACE_S) -> None:
        """Ctrl-C every node, then kill what is still running after ``grace_s``. The recorder
        goes last, so that it has every message the nodes sent."""
        self._stop({n: p for n, p in self.procs.items() if n != RECORDER}, grace_s)
        if RECORDER in self.procs:
            if grace_s > DEATH_GRACE_S:  # a clean stop: the last messages in flight, then the summary
                time.sleep(0.3)
                grace_s = max(grace_s, RECORDER_GRACE_S)
            self._stop({RECORDER: self.procs[RECORDER]}, grace_s)

    @staticmethod
    def _stop(procs: dict[str, subprocess.Popen[bytes]], grace_s: float) -> None:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + grace_s
        for p in procs.values():
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    params_file = Path(args.params_file)
    if not params_file.is_file():
        print(f"pnmpc start: error: --params-file {args.params_file}: no such file", file=sys.stderr)
        return 2
    if args.servo and (args.mode != "realtime" or args.out):
        print("pnmpc start: error: --servo: split mode runs with --mode realtime, without --out", file=sys.stderr)
        return 2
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
    if args.record:
        from ..bag import BagError, check_new_bag_dir

        try:
            check_new_bag_dir(Path(args.record))
        except BagError as exc:
            print(f"pnmpc start: error: --record: {exc}", file=sys.stderr)
            return 2
    apply_dds_options(args)
    suite = Suite(args)
    ensure_ros_environment()
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from ..wiring.graph import subscribed_by
    from .monitor import Monitor

    # SIGTERM (a service manager, `timeout`, `kill`) stops the suite as Ctrl-C does; rclpy's own
    # handlers would shut the context down under the monitor's thread and leave the nodes running.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGHUP, _interrupt)
    # The monitor exists before the nodes do, so that the plant's first samples find it matched.
    monitor = Monitor(set(args.nodes), run_model, arm, mode=args.mode)
    # The plant starts last: when it publishes its first sample, every other local node (and, when
    # recording, each of the monitor's subscriptions to their topics) is already matched.
    others = [n for n in args.nodes if n != PLANT]
    if args.record:
        suite.start_recorder()
    suite.start(others)
    executor = SingleThreadedExecutor()
    executor.add_node(monitor)
    stop_spinning = threading.Event()

    def spin() -> None:
        # Short waits and a flag, not executor.spin(): the thread must be out of rclpy before
        # the context goes away, or the C++ side aborts the process at exit.
        while not stop_spinning.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    code = 0
    try:
        t0 = time.monotonic()
        if PLANT in args.nodes:

            def ready() -> bool:
                return monitor.matched(set(others)) and (
                    not args.record or subscribed_by(monitor, topo.RECORDER, recorded_topics(others))
                )

            said = False
            while not ready() and not suite.dead():
                time.sleep(0.05)
                if not said and time.monotonic() - t0 > 5.0:  # on another host, maybe not started yet
                    print(f"pnmpc start: waiting for {', '.join(monitor.unmatched(set(others)))}", file=sys.stderr)
                    said = True
                if time.monotonic() - t0 > WAIT_FOR_GRAPH_S:
                    break
            suite.start([PLANT])
        while not monitor.all_up():
            time.sleep(0.05)
            if suite.dead():
                break
            if time.monotonic() - t0 > WAIT_FOR_GRAPH_S:
                print(
                    f"pnmpc start: nodes not visible after {WAIT_FOR_GRAPH_S:.0f} s: {sorted(monitor.missing())}",
                    file=sys.stderr,
                )
                code = 1
                break
        else:
            print(
                f"pnmpc start: {len(args.nodes)} nodes up ({', '.join(args.nodes)}), mode {args.mode}, "
                f"domain {suite.env.get('ROS_DOMAIN_ID', '0')}",
                flush=True,
            )
        last_line = 0.0
        tty = sys.stdout.isatty() and not args.quiet
        while code == 0:
            time.sleep(0.05)
            dead = suite.dead()
            if dead:
                names = ", ".join(f"{n} (exit {rc})" for n, rc in dead)
                print(f"\npnmpc start: node died: {names}; stopping the rest", file=sys.stderr, flush=True)
                code = 1
                break
            now = time.monotonic()
            if not args.quiet and now - last_line >= (0.2 if tty else 1.0):
                end = "\r" if tty else "\n"
                print(monitor.status_line(), end=end, flush=True)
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
                break
    except KeyboardInterrupt:
        pass
    finally:
        # After a death the rest get half a second: the whole reaction must fit in one.
        suite.stop(DEATH_GRACE_S if code == 1 else STOP_GRACE_S)
        if not args.quiet:
            print("\n" + monitor.status_line(), flush=True)
        if out is not None and code == 0:
            try:
                metrics = monitor.write(out, monitor.variant or variant or "pnmpc")
                print(
                    f"wrote {out}: trajectory.npz, metrics.json and figures ({metrics['samples']} samples, "
                    f"{metrics['incomplete_samples']} incomplete)",
                    flush=True,
                )
            except SuiteError as exc:  # the rest of the shutdown still runs
                print(f"pnmpc start: error: {exc}", file=sys.stderr)
                code = 1
        stop_spinning.set()
        spinner.join()
        executor.shutdown()
        monitor.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
