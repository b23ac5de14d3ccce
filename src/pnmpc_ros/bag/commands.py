"""``pnmpc bag info BAG_DIR``, ``pnmpc bag reindex BAG_DIR`` and ``pnmpc plot BAG_DIR --out DIR``:
a bag's contents (every chunk checked), a crashed recorder's bag made whole, and the figures of
``pnmpc simulate`` made from a recorded run, from the bag alone.

Damage policy (the same in ``replay``): a damaged chunk is skipped with a warning on stderr that
names it (index and file offset) and the messages it took with it, a message that does not
decode is skipped and counted, the command does the rest of its work, and exits 1; a bag that
cannot be read at all is a one-line error and exit 2.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path

from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel

from ..wiring import topology as topo
from .errors import BagError
from .reader import BagReader, BagSummary, warn_damage
from .types import Decoder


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
    if summary.complete:
        complete = "yes"
    else:
        complete = "NO: the recorder did not finish (no summary); read up to the last whole record"
        if summary.tail_bytes:
            complete += f" ({summary.tail_bytes} bytes of a cut-off tail left out)"
        complete += "; `pnmpc bag reindex` completes it"
    size = _human_bytes(summary.size_bytes)
    chunks = f"{summary.chunks} chunks" + (f" + {summary.chunks_damaged} damaged" if summary.chunks_damaged else "")
    checked = "every chunk's CRC, and the data section's and summary's where present: sound"
    if summary.damaged:
        checked = f"DAMAGED: {len(summary.damage)} part(s), listed below; the counts are of what reads"
    elif summary.unverified_chunks:
        checked = f"{summary.unverified_chunks} chunks carry no CRC (not written by this suite): not verified"
    lines = [
        f"Bag:          {path}",
        f"File:         {summary.file.name} ({size}, {chunks}, {summary.compression})",
        f"Complete:     {complete}",
        f"Checked:      {checked}",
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
    if summary.damage:
        lines += ["", "Damage:", *(f"  {d}" for d in summary.damage)]
    if summary.lost:
        n = sum(summary.lost.values())
        why = "in damaged chunks" if summary.damaged else "in the cut-off tail"
        lines.append("")
        lines.append(f"Lost:         {n} messages that {summary.expected_from} counts are not in the file ({why})")
        lines += [f"  {name}  {k}" for name, k in sorted(summary.lost.items())]
    return "\n".join(lines)


def cmd_info(args: argparse.Namespace) -> int:
    reader = BagReader(Path(args.bag))
    s = reader.summary
    warn_damage("bag info", s)
    if args.json:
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
                    "chunks_damaged": s.chunks_damaged,
                    "compression": s.compression,
                    "size_bytes": s.size_bytes,
                    "tail_bytes": s.tail_bytes,
                    "damage": s.damage,
                    "lost": s.lost,
                    "topics": {n: {"type": t.type, "count": t.count} for n, t in s.topics.items()},
                },
                indent=2,
            )
        )
    else:
        print(info_text(s, Path(args.bag)))
    return 1 if s.damaged else 0


def cmd_reindex(args: argparse.Namespace) -> int:
    from .reindex import reindex

    def warn(line: str) -> None:
        print(f"pnmpc bag reindex: warning: {line}", file=sys.stderr)

    report = reindex(Path(args.bag), force=args.force, on_damage=warn)
    for line in report.damage:
        warn(f"{report.file}: {line}")
    n = sum(report.counts.values())
    was = "complete before (--force)" if report.was_complete else "no summary before"
    print(
        f"pnmpc bag reindex: {args.bag}: {n} messages on {len(report.counts)} topics in {report.chunks} chunks "
        f"({was}; {report.chunks_damaged} damaged chunks skipped; {report.tail_bytes} bytes of a cut-off tail "
        f"dropped); {report.file.name} now has its summary ({report.old_size} -> {report.new_size} bytes)"
    )
    if not args.quiet:
        width = max((len(name) for name in report.counts), default=0)
        for name, count in sorted(report.counts.items()):
            print(f"  {name:<{width}}  {count:8d}")
    return 1 if report.damage else 0


def decode_run(reader: BagReader, arm: str, decode: Decoder) -> dict[str, list]:
    """The bag's run topics, decoded (with the classes of this install) by run-array key; a
    message that does not decode is left out (``decode`` counts it)."""
    from ..wiring.run_arrays import run_topics
    from .types import message_class

    wanted = run_topics(arm)
    missing = [t.name for t in wanted.values() if t.name not in reader.summary.topics]
    if missing:
        raise BagError(f"bag {reader.path}: not a recorded run of the suite: no {', '.join(missing)}")
    key_of = {t.name: k for k, t in wanted.items()}
    classes = {t.name: message_class(t.type) for t in wanted.values()}
    out: dict[str, list] = {k: [] for k in wanted}
    for msg in reader.messages([t.name for t in wanted.values()], on_damage=decode.warn):
        decoded = decode(msg, classes[msg.topic])
        if decoded is not None:
            out[key_of[msg.topic]].append(decoded)
    return out


def cmd_plot(args: argparse.Namespace) -> int:
    from plant_sim.scenario.metrics import describe_settling, scenario_metrics
    from plant_sim.scenario.outputs import write_run

    from ..argtypes import prepare_out
    from ..wiring.run_arrays import missing_samples, run_arrays

    reader = BagReader(Path(args.bag))  # before the output folder: a bad bag leaves nothing behind
    model = RobotModel.from_yaml(args.config)
    if args.arm is None:
        args.arm = model.layout.arm_names[0]
    if args.arm not in model.layout.arm_names:
        raise BagError(f"--arm {args.arm}: the robot has arms {', '.join(model.layout.arm_names)}")
    warn_damage("plot", reader.summary)
    decode = Decoder("plot")
    urdf = robot_description(reader, decode)
    if urdf is not None and urdf != model.urdf:
        raise BagError(
            f"bag {args.bag}: its /robot_description is not the robot of {args.config} "
            "(pass the robot YAML the run was made with, --config)"
        )
    msgs = decode_run(reader, args.arm, decode)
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
        missing_samples=missing_samples(arrays["t"]),
        bag_complete=reader.summary.complete,
    )
    m = write_run(out, model, arrays, metrics, f"{controller} over DDS, from bag {Path(args.bag).name}")
    missing = m["missing_samples"]
    print(
        f"wrote {out}: robot.urdf, trajectory.npz, metrics.json and figures ({m['samples']} samples"
        f"{f', {incomplete} incomplete left out' if incomplete else ''}"
        f"{f', {missing} missing' if missing else ''})"
    )
    if m.get("rms_position_error_m") is not None:
        rms = 1e3 * m["rms_position_error_m"]
        print(f"RMS error {rms:.4f} mm over t >= 2 s, {describe_settling(m['settling_time_s'])}")
    if decode.skipped:
        print(f"pnmpc plot: warning: {decode.summary()}; the figures are made without them", file=sys.stderr)
    return 1 if reader.summary.damaged or decode.skipped else 0


def robot_description(reader: BagReader, decode: Decoder) -> str | None:
    """The recorded URDF (the first /robot_description that decodes), or None."""
    name = topo.ROBOT_DESCRIPTION.name
    if name not in reader.summary.topics:
        return None
    from std_msgs.msg import String

    for msg in reader.messages([name], on_damage=decode.warn):
        decoded = decode(msg, String)
        if decoded is not None:
            text: str = decoded.data
            return text
    return None


def add_parsers(sub: argparse._SubParsersAction) -> None:
    cfg = default_config_dir()
    bag = sub.add_parser("bag", help="inspect a bag, or make a crashed one whole (pnmpc bag info|reindex BAG_DIR)")
    bag_sub = bag.add_subparsers(dest="bag_command", required=True, metavar="BAG_COMMAND")
    info = bag_sub.add_parser(
        "info", help="duration, topics, types, counts, rates; every chunk's CRC checked (exit 1 if damaged)"
    )
    info.add_argument("bag", metavar="BAG_DIR")
    info.add_argument("--json", action="store_true", help="machine-readable")
    info.set_defaults(func=cmd_info)
    reindex = bag_sub.add_parser(
        "reindex",
        help="give a bag whose recorder died (no summary, a cut-off tail) its summary back, as ros2 bag reindex",
    )
    reindex.add_argument("bag", metavar="BAG_DIR")
    reindex.add_argument(
        "--force", action="store_true", help="rewrite a complete bag too (without its damaged chunks, if any)"
    )
    reindex.add_argument("--quiet", action="store_true", help="no per-topic counts")
    reindex.set_defaults(func=cmd_reindex)
    plot = sub.add_parser("plot", help="the figures of `pnmpc simulate`, from a recorded run's bag")
    plot.add_argument("bag", metavar="BAG_DIR")
    plot.add_argument("--out", required=True, help="output folder (created; must be empty unless --overwrite)")
    plot.add_argument("--overwrite", action="store_true")
    plot.add_argument("--config", default=str(cfg / "robot.yaml"), help="robot description YAML of the run")
    plot.add_argument("--arm", default=None, help="the tracking arm (default the robot's first: left on the paper's)")
    plot.add_argument("--controller", default=None, help="the controller's name for titles and metrics")
    plot.set_defaults(func=cmd_plot)
