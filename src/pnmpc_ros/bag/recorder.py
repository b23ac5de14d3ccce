"""``pnmpc record BAG_DIR``: record a running suite (or any ROS 2 graph) to a rosbag2 MCAP bag.

Like ``ros2 bag record -s mcap``: it subscribes on the serialized level (bytes in, bytes
out, nothing decoded), to every topic it discovers or to the ones named, with the QoS the
publishers offer (reliable only if every publisher is; transient local likewise). The log
time is the receive time, the publish time is the sender's source timestamp. Callbacks
only queue; a writer thread adds to the bag, cuts a chunk when it is full or a second old,
and flushes it to disk with ``metadata.yaml``, so a SIGKILL costs at most that chunk.

A write that fails (a full disk) stops the recorder at once: the error, naming the bag and the
OS error, goes to stderr, the exit status is 1, and the bag keeps what reached the disk (it
reads up to its last whole chunk; ``pnmpc bag reindex`` gives it its summary).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple, cast

# rclpy may be imported here: importing pnmpc_ros has set up its environment.
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.subscription import Subscription

from ..argtypes import (
    add_dds_options,
    apply_dds_options,
    non_negative_float,
    positive_float,
)
from ..lifeline import die_with_parent
from ..sched import set_fifo_priority
from ..wiring import topology as topo
from .errors import BagError
from .qos import qos_from_endpoints, qos_to_dict
from .types import message_class
from .writer import COMPRESSIONS, BagWriter

#: Infrastructure topics left out of "everything" (name them to record them).
EXCLUDED_BY_DEFAULT = ("/rosout", "/parameter_events")
DISCOVERY_PERIOD_S = 0.1
#: The reader queue: deep enough that a loaded writer thread never makes DDS drop a sample.
READER_DEPTH = 1000
#: At most this many messages taken in one callback, so that one busy topic cannot hold the others.
DRAIN_MAX = 100


class NewTopic(NamedTuple):
    """A channel to register, queued with the messages so that only the writer thread touches the bag."""

    name: str
    type_name: str
    offered_qos: list[dict[str, Any]]


class Recorder(Node):
    """Subscribes (serialized) to the topics and hands every message to a :class:`BagWriter`."""

    def __init__(
        self,
        writer: BagWriter,
        topics: Sequence[str] | None = None,
        *,
        flush_period_s: float = 1.0,
        name: str = topo.RECORDER,
    ) -> None:
        super().__init__(name)
        self.writer = writer
        self.wanted = list(topics) if topics else None
        self.flush_period_s = flush_period_s
        self.queue: deque[tuple[str, bytes, int, int, int] | NewTopic] = deque()
        self.subscribed: dict[str, str] = {}  # topic -> type
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self.failed = threading.Event()  # the writer thread has stopped on an error
        self._thread = threading.Thread(target=self._write_loop, name="bag-writer", daemon=True)
        self._thread.start()
        self._discover()
        self.create_timer(DISCOVERY_PERIOD_S, self._discover)

    # ---- discovery: subscribe to what appears --------------------------------------------

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscribed:
                continue
            if self.wanted is None:
                if topic in EXCLUDED_BY_DEFAULT:
                    continue
            elif topic not in self.wanted:
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue  # only subscribers so far: nothing to record, and no QoS offered yet
            type_name = types[0]
            if len(types) > 1:
                self.get_logger().warning(f"{topic}: published with several types {types}; recording {type_name}")
            try:
                msg_type = message_class(type_name)
            except BagError as exc:
                self.get_logger().error(f"{topic}: not recorded: {exc}")
                self.subscribed[topic] = type_name
                continue
            offered = [qos_to_dict(p.qos_profile) for p in pubs if p.topic_type == type_name]
            qos = qos_from_endpoints([p.qos_profile for p in pubs], depth=READER_DEPTH)
            self.queue.append(NewTopic(topic, type_name, offered))
            # rclpy calls a two-argument callback with the message info too, but its annotation
            # of create_subscription knows only the one-argument form.
            subs: list[Subscription] = []
            callback = cast("Callable[[bytes], None]", self._on_message(topic, msg_type, subs))
            subs.append(self.create_subscription(msg_type, topic, callback, qos, raw=True))
            self.subscribed[topic] = type_name

    def _on_message(
        self, topic: str, msg_type: type, subs: list[Subscription]
    ) -> Callable[[bytes, dict[str, Any]], None]:
        """The callback of one topic. It also takes every message already queued behind the one
        the executor handed it: the executor's round per message (its wait set rebuilt over every
        subscription) costs more than the take."""
        append = self.queue.append

        def record(data: bytes, info: dict[str, Any]) -> None:
            sequence = info.get("publication_sequence_number") or 0
            append((topic, data, info["received_timestamp"], info["source_timestamp"], sequence))

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            record(data, info)
            handle = subs[0].handle
            for _ in range(DRAIN_MAX):
                with handle:
                    taken = handle.take_message(msg_type, True)
                if taken is None:
                    return
                record(*taken)

        return on_message

    @property
    def missing(self) -> list[str]:
        """Topics named on the command line and not yet subscribed (no publisher seen)."""
        return [t for t in (self.wanted or []) if t not in self.subscribed]

    # ---- the writer thread ---------------------------------------------------------------

    def _write_loop(self) -> None:
        writer, queue = self.writer, self.queue
        last_flush = time.monotonic()
        try:
            while True:
                stopping = self._stop.is_set()
                while queue:
                    item = queue.popleft()
                    if isinstance(item, NewTopic):
                        writer.add_topic(*item)
                    else:
                        writer.add_message(*item)
                if time.monotonic() - last_flush >= self.flush_period_s:
                    writer.flush()
                    last_flush = time.monotonic()
                if stopping:
                    return
                time.sleep(0.005)
        except BaseException as exc:  # a full disk, say: the main loop sees failed, stop() reports it
            self._error = exc
            self.failed.set()

    def stop(self) -> dict[str, int]:
        """Write what is queued, then the summary; the counts per topic. After a failed write, the
        file is let go without its summary and the error raised."""
        self._stop.set()
        self._thread.join()
        if self._error is not None:
            self.writer.abort()
            if isinstance(self._error, BagError):
                raise self._error
            raise BagError(f"bag {self.writer.path}: writing failed: {self._error}") from self._error
        try:
            self.writer.close()
        except BagError:
            self.writer.abort()
            raise
        return self.writer.counts


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pnmpc record", description=(__doc__ or "").splitlines()[0])
    ap.add_argument("bag", metavar="BAG_DIR", help="bag folder to create (must not exist)")
    ap.add_argument(
        "--topics",
        nargs="+",
        default=None,
        metavar="TOPIC",
        help="record only these (default: every topic but /rosout and /parameter_events)",
    )
    ap.add_argument(
        "--duration", type=non_negative_float, default=0.0, help="stop after this many wall seconds (0: Ctrl-C)"
    )
    ap.add_argument("--compression", choices=sorted(COMPRESSIONS), default="zstd", help="chunk compression")
    ap.add_argument("--chunk-size", type=int, default=1 << 20, help="bytes per chunk (default 1 MiB)")
    ap.add_argument(
        "--flush-period",
        type=positive_float,
        default=1.0,
        help="cut and flush a chunk at least this often, in s (default 1): a SIGKILL loses at most this",
    )
    ap.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        metavar="N",
        help="SCHED_FIFO priority 1-99 for the recorder's threads (default 0: the normal scheduler); "
        "next to realtime nodes it is otherwise left the time they do not use",
    )
    add_dds_options(ap)
    ap.add_argument("--quiet", action="store_true")
    return ap


def _check_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.chunk_size < 1024:
        ap.error(f"--chunk-size: must be >= 1024 bytes, got {args.chunk_size}")
    if not 0 <= args.realtime_priority <= 99:
        ap.error(f"--realtime-priority: must be 0-99, got {args.realtime_priority}")
    for t in args.topics or []:
        if not t.startswith("/"):
            ap.error(f"--topics: {t!r} is not an absolute topic name (it must start with /)")


def main(argv: Sequence[str] | None = None) -> int:
    # Ctrl-C and SIGTERM close the bag (its summary written); started by a start script, the
    # recorder gets SIGTERM when the script dies, so its bag is finished even then.
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    die_with_parent("pnmpc record")
    ap = build_parser()
    args = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    _check_args(ap, args)
    apply_dds_options(args)
    try:
        writer = BagWriter(Path(args.bag), compression=args.compression, chunk_size=args.chunk_size)
    except BagError as exc:
        print(f"pnmpc record: error: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=[sys.argv[0]], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    rec = Recorder(writer, args.topics, flush_period_s=args.flush_period)
    if args.realtime_priority:
        refused = set_fifo_priority(args.realtime_priority)
        if refused:
            print(
                f"pnmpc record: warning: --realtime-priority {args.realtime_priority}: SCHED_FIFO refused "
                f"({refused}); recording on the normal scheduler",
                file=sys.stderr,
            )
    # Not the events executor: it never delivered to the subscriptions made after add_node
    # (this one subscribes as topics appear).
    executor = SingleThreadedExecutor()
    executor.add_node(rec)
    announced = False
    if args.topics and rec.missing:
        print(f"pnmpc record: up, waiting for publishers of {', '.join(rec.missing)}", flush=True)
    t0 = time.monotonic()
    status = 0
    try:
        while not stop.is_set() and not rec.failed.is_set():
            executor.spin_once(timeout_sec=0.05)
            # Said once: every named topic subscribed, or (recording everything) the first ones,
            # given half a second of discovery. Scripts and tests wait for this line.
            ready = not rec.missing if args.topics else bool(rec.subscribed) and time.monotonic() - t0 > 0.5
            if ready and not announced:
                print(f"pnmpc record: recording {len(rec.subscribed)} topics to {args.bag}", flush=True)
                announced = True
            if args.duration and time.monotonic() - t0 >= args.duration:
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            counts = rec.stop()
        except BagError as exc:
            print(f"pnmpc record: error: {exc}; recording stopped", file=sys.stderr, flush=True)
            counts, status = {}, 1
        if rec.missing:
            print(f"pnmpc record: never saw a publisher of {', '.join(rec.missing)}", file=sys.stderr)
        rec.destroy_node()
        rclpy.try_shutdown()
    if counts and not args.quiet:
        width = max(len(t) for t in counts)
        for topic, n in sorted(counts.items()):
            print(f"  {topic:<{width}}  {n:8d}")
    if status == 0:
        print(f"pnmpc record: {sum(counts.values())} messages on {len(counts)} topics in {args.bag}", flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
