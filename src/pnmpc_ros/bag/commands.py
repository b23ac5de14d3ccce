"""``pnmpc bag info BAG_DIR`` and ``pnmpc plot BAG_DIR --out DIR``: a bag's contents, and the
figures of ``pnmpc simulate`` made from a recorded run, from the bag alone."""

from __future__ import annotations

import argparse
import datetime as dt
import json
from pathlib import Path

from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel

from ..wiring import topology as topo
from .errors import BagError
from .reader import BagReader, BagSummary


def _human_bytes(n: int) -> str:
    if n < 1024:
        return f"{n} B"
    size = n / 1024
    for unit in ("KiB", "MiB"):
        if size < 1024:
            return f"{size:.1f} {unit}"
        size /= 1024
    return f"{size:.1f} GiB"


def info_text(summary: BagSummary, path: Path) -> str:
    start = dt.datetime.fromtimestamp(summary.start_ns * 1e-9, tz=dt.UTC)
    end = dt.datetime.fromtimestamp(summary.end_ns * 1e-9, tz=dt.UTC)
    complete = (
        "yes" if summary.complete else "NO: the recorder did not finish (no summary); read up to the last whole record"
    )
    size = _human_bytes(summary.size_bytes)
    lines = [
        f"Bag:          {path}",
        f"File:         {summary.file.name} ({size}, {summary.chunks} chunks, {summary.compression})",
        f"Complete:     {complete}",
        f"Duration:     {summary.duration_s:.3f} s",
        f"Start:        {start.isoformat(timespec='milliseconds')} ({summary.start_ns} ns)",
        f"End:          {end.isoformat(timespec='milliseconds')} ({summary.end_ns} ns)",
        f"Messages:     {summary.message_count}",
        f"Topics:       {len(summary.topics)}",
    ]
    if summary.topics:
        wn = max(5, *(len(t) for t in summary.topics))
        wt = max(4, *(len(t.type) for t in summary.topics.values()))
        lines.append("")
        lines.append(f"  {'topic':<{wn}}  {'type':<{wt}}  {'count':>8}  {'rate (Hz)':>9}")
        for name in sorted(summary.topics):
            t = summary.topics[name]
            rate = (t.count - 1) / summary.duration_s if summary.duration_s > 0 and t.count > 1 else float("nan")
            lines.append(f"  {name:<{wn}}  {t.type:<{wt}}  {t.count:8d}  {rate:9.1f}")
    return "\n".join(lines)


def cmd_info(args: argparse.Namespace) -> int:
    reader = BagReader(Path(args.bag))
    if args.json:
        s = reader.summary
        print(
            json.dumps(
                {
                    "bag": str(args.bag),
                    "complete": s.complete,
                    "duration_s": s.duration_s,
                    "start_ns": s.start_ns,
                    "end_ns": s.end_ns,
                    "messages": s.message_count,
                    "chunks": s.chunks,
                    "compression": s.compression,
                    "size_bytes": s.size_bytes,
                    "topics": {n: {"type": t.type, "count": t.count} for n, t in s.topics.items()},
                },
                indent=2,
            )
        )
    else:
        print(info_text(reader.summary, Path(args.bag)))
    return 0


def decode_run(reader: BagReader, arm: str) -> dict[str, list]:
    """The bag's run topics, decoded (with the classes of this install) by run-array key."""
    from rclpy.serialization import deserialize_message

    from ..wiring.run_arrays import run_topics
    from .types import message_class

    wanted = run_topics(arm)
    missing = [t.name for t in wanted.values() if t.name not in reader.summary.topics]
    if missing:
        raise BagError(f"bag {reader.path}: not a recorded run of the suite: no {', '.join(missing)}")
    key_of = {t.name: k for k, t in wanted.items()}
    classes = {t.name: message_class(t.type) for t in wanted.values()}
    out: dict[str, list] = {k: [] for k in wanted}
    for msg in reader.messages([t.name for t in wanted.values()]):
        out[key_of[msg.topic]].append(deserialize_message(msg.data, classes[msg.topic]))
    return out


def cmd_plot(args: argparse.Namespace) -> int:
    from plant_sim.scenario.metrics import scenario_metrics
    from plant_sim.scenario.outputs import write_run

    from ..argtypes import prepare_out
    from ..wiring.run_arrays import run_arrays

    reader = BagReader(Path(args.bag))  # before the output folder: a bad bag leaves nothing behind
    model = RobotModel.from_yaml(args.config)
    if args.arm not in model.layout.arm_names:
        raise BagError(f"--arm {args.arm}: the robot has arms {', '.join(model.layout.arm_names)}")
    urdf = robot_description(reader)
    if urdf is not None and urdf != model.urdf:
        raise BagError(
            f"bag {args.bag}: its /robot_description is not the robot of {args.config} "
            "(pass the robot YAML the run was made with, --config)"
        )
    msgs = decode_run(reader, args.arm)
    arrays, incomplete = run_arrays(model, msgs, args.arm)
    if len(arrays["t"]) < 2:
        raise BagError(f"bag {args.bag}: fewer than two complete samples (every run topic at the same stamp)")
    controller = args.controller or "pnmpc"
    out = prepare_out(Path(args.out), args.overwrite)
    metrics = scenario_metrics(arrays, controller=controller)
    metrics.update(
        tracked_arm=args.arm,
        source=f"pnmpc plot {args.bag}",
        incomplete_samples=incomplete,
        bag_complete=reader.summary.complete,
    )
    m = write_run(out, model, arrays, metrics, f"{controller} over DDS, from bag {Path(args.bag).name}")
    print(
        f"wrote {out}: robot.urdf, trajectory.npz, metrics.json and figures ({m['samples']} samples"
        f"{f', {incomplete} incomplete left out' if incomplete else ''})"
    )
    if m.get("rms_position_error_m") is not None:
        print(f"RMS error {1e3 * m['rms_position_error_m']:.4f} mm over t >= 2 s, settling {m['settling_time_s']} s")
    return 0


def robot_description(reader: BagReader) -> str | None:
    name = topo.ROBOT_DESCRIPTION.name
    if name not in reader.summary.topics:
        return None
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    for msg in reader.messages([name]):
        text: str = deserialize_message(msg.data, String).data
        return text
    return None


def add_parsers(sub: argparse._SubParsersAction) -> None:
    cfg = default_config_dir()
    bag = sub.add_parser("bag", help="inspect a bag (pnmpc bag info BAG_DIR)")
    bag_sub = bag.add_subparsers(dest="bag_command", required=True, metavar="BAG_COMMAND")
    info = bag_sub.add_parser("info", help="duration, topics, types, counts, rates")
    info.add_argument("bag", metavar="BAG_DIR")
    info.add_argument("--json", action="store_true", help="machine-readable")
    info.set_defaults(func=cmd_info)
    plot = sub.add_parser("plot", help="the figures of `pnmpc simulate`, from a recorded run's bag")
    plot.add_argument("bag", metavar="BAG_DIR")
    plot.add_argument("--out", required=True, help="output folder (created; must be empty unless --overwrite)")
    plot.add_argument("--overwrite", action="store_true")
    plot.add_argument("--config", default=str(cfg / "robot.yaml"), help="robot description YAML of the run")
    plot.add_argument("--arm", default="left", help="the tracking arm (default left)")
    plot.add_argument("--controller", default=None, help="the controller's name for titles and metrics")
    plot.set_defaults(func=cmd_plot)
