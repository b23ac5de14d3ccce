"""``pnmpc replay BAG_DIR``: publish a bag's messages again, with their recorded timing.

Like ``ros2 bag play``: the serialized bytes go out unchanged, on publishers with the QoS
recorded for each topic, at the recorded pace scaled by ``--rate``. Before the first message
it waits (up to ``--wait``) until every subscriber already in the graph has matched, so a
subscriber started before the player gets everything; at the end it waits for reliable
messages to be acknowledged before it leaves.

Nothing that does not decode goes out: each message is deserialized with its type first, and
one that fails is skipped, counted and named on stderr. A damaged chunk is skipped with a
warning that names it (the reader checks every chunk's CRC). Either makes the exit status 1.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

# rclpy may be imported here: importing pnmpc_ros has set up its environment.
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from ..argtypes import (
    add_dds_options,
    apply_dds_options,
    non_negative_float,
    number,
)
from ..wiring import topology as topo
from .errors import BagError
from .qos import qos_from_dict
from .reader import BagReader, warn_damage
from .types import Decoder, message_class

#: Discovery does not report a publisher's depth, so a bag cannot hold it: the player queues
#: this many, enough that a reliable subscriber on loopback never loses one.
PUBLISHER_DEPTH = 1000
SETTLE_S = 1.0  # the graph must be quiet this long before the matching counts are trusted
#: --rate and --clock bounds: beyond them a replay would take ages or spin on its clock.
RATE_MIN, RATE_MAX = 1e-3, 1e3
CLOCK_MAX_HZ = 1000.0


def _bounded(lo: float, hi: float, strict_lo: bool, what: str) -> Callable[[str], float]:
    check = number(float, lo, strict=strict_lo, message=what)

    def parse(text: str) -> float:
        x = float(check(text))
        if x > hi:
            raise argparse.ArgumentTypeError(f"{what}, got {text!r}")
        return x

    return parse


rate_factor = _bounded(RATE_MIN, RATE_MAX, False, f"must be a number from {RATE_MIN:g} to {RATE_MAX:g}")
clock_hz = _bounded(0.0, CLOCK_MAX_HZ, True, f"must be a number above 0 and at most {CLOCK_MAX_HZ:g} Hz")


class Player(Node):
    def __init__(self, reader: BagReader, topics: Sequence[str] | None = None, name: str = "pnmpc_player") -> None:
        super().__init__(name)
        self.reader = reader
        self.topics = reader.require_topics(topics)
        self.publishers_by_topic: dict[str, Publisher] = {}
        for t in self.topics:
            info = reader.summary.topics[t]
            where = f"bag {reader.path}: topic {t}"
            qos = qos_from_dict(info.offered_qos[0], where) if info.offered_qos else QoSProfile(depth=10)
            qos.depth = max(qos.depth, PUBLISHER_DEPTH)
            self.publishers_by_topic[t] = self.create_publisher(message_class(info.type), t, qos)
        self.classes = {t: message_class(reader.summary.topics[t].type) for t in self.topics}
        self.clock_pub: Publisher | None = None
        self.published = dict.fromkeys(self.topics, 0)
        self.decode = Decoder("replay")

    def enable_clock(self) -> None:
        self.clock_pub = self.create_publisher(Clock, topo.CLOCK_TOPIC.name, topo.CLOCK)

    def unmatched(self) -> dict[str, tuple[int, int]]:
        """Topics whose graph subscribers are not all matched yet: topic -> (matched, in graph)."""
        out = {}
        for t, p in self.publishers_by_topic.items():
            matched, seen = p.get_subscription_count(), self.count_subscribers(t)
            if matched < seen:
                out[t] = (matched, seen)
        return out

    def wait_for_subscribers(self, timeout_s: float) -> dict[str, tuple[int, int]]:
        """Wait until some subscriber is seen, the graph is quiet and every subscriber in it has
        matched; what is still unmatched after ``timeout_s`` (a QoS mismatch, say) is returned.
        With no subscriber at all, that is the whole ``timeout_s``."""
        t_end = time.monotonic() + timeout_s
        last, since = None, time.monotonic()
        while True:
            state = {
                t: (p.get_subscription_count(), self.count_subscribers(t)) for t, p in self.publishers_by_topic.items()
            }
            if state != last:
                last, since = state, time.monotonic()
            quiet = time.monotonic() - since >= SETTLE_S
            # Discovery gives no "done": until some subscriber has been seen at all, one may still
            # be on its way (a loaded machine took 1.4 s), so the player waits the whole timeout.
            anyone = any(seen for _matched, seen in state.values())
            if quiet and anyone and not self.unmatched():
                return {}
            if time.monotonic() >= t_end:
                return self.unmatched()
            time.sleep(0.02)

    def play(
        self,
        *,
        rate: float = 1.0,
        start_s: float = 0.0,
        loop: bool = False,
        clock_hz: float = 0.0,
        stop: threading.Event | None = None,
        on_progress: Callable[[float, int], None] | None = None,
    ) -> int:
        """Publish until the end (or ``stop``); the number of messages published."""
        stop = stop or threading.Event()
        summary = self.reader.summary
        first_ns = summary.start_ns + round(start_s * 1e9)
        total = 0
        clock_period = 1.0 / clock_hz if clock_hz > 0 else math.inf
        while not stop.is_set():
            t0 = time.monotonic()
            next_clock = t0
            for msg in self.reader.messages(self.topics, start_ns=first_ns, on_damage=self.decode.warn):
                if self.decode(msg, self.classes[msg.topic]) is None:
                    continue  # never published: a subscriber would get what it cannot read
                due = t0 + (msg.log_time_ns - first_ns) * 1e-9 / rate
                while True:
                    now = time.monotonic()
                    if self.clock_pub is not None and now >= next_clock:
                        bag_ns = first_ns + int((now - t0) * rate * 1e9)
                        self.clock_pub.publish(Clock(clock=Duration(nanoseconds=bag_ns).to_msg()))
                        next_clock += clock_period
                    if now >= due or stop.is_set():
                        break
                    time.sleep(min(due - now, next_clock - now if self.clock_pub else 1.0, 0.05))
                if stop.is_set():
                    break
                self.publishers_by_topic[msg.topic].publish(msg.data)
                self.published[msg.topic] += 1
                total += 1
                if on_progress is not None:
                    on_progress((msg.log_time_ns - first_ns) * 1e-9, total)
            if not loop:
                break
        return total

    def wait_for_acks(self, timeout_s: float) -> bool:
        ok = True
        for p in self.publishers_by_topic.values():
            ok &= p.wait_for_all_acked(Duration(seconds=timeout_s))
        return ok


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pnmpc replay", description=(__doc__ or "").splitlines()[0])
    ap.add_argument("bag", metavar="BAG_DIR")
    ap.add_argument(
        "--rate",
        type=rate_factor,
        default=1.0,
        help=f"playback speed factor, {RATE_MIN:g} to {RATE_MAX:g} (default 1)",
    )
    ap.add_argument("--start", type=non_negative_float, default=0.0, help="skip this many seconds of the bag")
    ap.add_argument("--loop", action="store_true", help="play again from the start, until Ctrl-C")
    ap.add_argument("--topics", nargs="+", default=None, metavar="TOPIC", help="play only these topics")
    ap.add_argument(
        "--clock",
        type=clock_hz,
        nargs="?",
        const=40.0,
        default=None,
        metavar="HZ",
        help=f"publish /clock with the bag's time at HZ, at most {CLOCK_MAX_HZ:g} (default 40 when given)",
    )
    ap.add_argument(
        "--wait",
        type=non_negative_float,
        default=5.0,
        help="seconds to wait for running subscribers to match (default 5; the whole time when none appears)",
    )
    add_dds_options(ap)
    ap.add_argument("--quiet", action="store_true")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        reader = BagReader(Path(args.bag))
        topics = reader.require_topics(args.topics)
        if not reader.summary.complete:
            print(
                f"pnmpc replay: warning: bag {args.bag} has no sound summary (its recorder did not finish"
                f"{', or its end is damaged' if reader.summary.damaged else ''}); "
                f"playing the {reader.summary.message_count} messages up to where it stops",
                file=sys.stderr,
            )
        if args.start > reader.summary.duration_s:
            raise BagError(f"--start {args.start:g}: the bag lasts only {reader.summary.duration_s:.3f} s")
    except BagError as exc:
        print(f"pnmpc replay: error: {exc}", file=sys.stderr)
        return 2
    warn_damage("replay", reader.summary)
    if args.clock is not None and topo.CLOCK_TOPIC.name in topics:
        print("pnmpc replay: --clock given: the recorded /clock is not played", file=sys.stderr)
        topics.remove(topo.CLOCK_TOPIC.name)
    apply_dds_options(args)
    rclpy.init(args=[sys.argv[0]], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    status = 0
    try:
        try:
            player = Player(reader, topics)
        except BagError as exc:
            print(f"pnmpc replay: error: {exc}", file=sys.stderr)
            return 2
        if args.clock is not None:
            player.enable_clock()
        left = player.wait_for_subscribers(args.wait)
        for t, (matched, seen) in left.items():
            print(
                f"pnmpc replay: {t}: {seen - matched} of {seen} subscribers did not match in {args.wait:g} s "
                "(incompatible QoS?); playing anyway",
                file=sys.stderr,
            )
        duration = reader.summary.duration_s - args.start
        last = [0.0]

        def progress(t: float, n: int) -> None:
            now = time.monotonic()
            if not args.quiet and now - last[0] >= 1.0:
                last[0] = now
                print(f"pnmpc replay: {t:7.2f} / {duration:.2f} s, {n} messages", flush=True)

        try:
            total = player.play(
                rate=args.rate,
                start_s=args.start,
                loop=args.loop,
                clock_hz=args.clock or 0.0,
                stop=stop,
                on_progress=progress,
            )
        except BagError as exc:
            print(f"pnmpc replay: error: {exc}", file=sys.stderr)
            total, status = 0, 2
        if not stop.is_set() and not player.wait_for_acks(5.0):
            print("pnmpc replay: some reliable messages were not acknowledged within 5 s", file=sys.stderr)
        if status == 0:
            print(f"pnmpc replay: published {total} messages on {len(topics)} topics", flush=True)
            if player.decode.skipped:
                print(f"pnmpc replay: warning: {player.decode.summary()}; not published", file=sys.stderr)
            if player.decode.skipped or reader.summary.damaged:
                status = 1
        player.destroy_node()
    finally:
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
