"""How much of what the suite's nodes published a recorded bag holds.

Every suite node reports how many messages it has published on each of its topics in its
``/pnmpc/node_status`` (``published /topic``, as of ``sent_at_ns``, the wall clock). A topic's
messages in the bag published (their source timestamp, the same clock) up to its node's report
are compared with the count in that report: what the bag
lacks of it was lost on the way (a recorder left too little CPU, a reader queue overflowed).
The reports are the start script's newest (its monitor hears them to the end of the run), or,
without them, the newest the bag holds. ``scripts/bench_recorder.py`` measures the recorder so;
``pnmpc start --record`` says it of every run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..wiring import topology as topo
from .reader import BagReader
from .types import Decoder

PUBLISHED = "published "
#: Not compared: the plant reports /plant/diagnostics from its start-up, before the recorder
#: subscribes (the plant waits for the recorder before its first sample, not before that).
NOT_COMPARED = (topo.PLANT_DIAGNOSTICS.name,)
#: A node's report: when it was made (ns since the epoch) and the messages it had published per topic.
NodeReport = tuple[int, dict[str, int]]


@dataclass(frozen=True)
class TopicCompleteness:
    """One node's topic: what it reported publishing and what of that the bag holds."""

    topic: str
    node: str
    published: int  # as of the node's report
    recorded: int  # messages on the topic in the bag published up to that report

    @property
    def lost(self) -> int:
        return max(self.published - self.recorded, 0)


def node_report(status: Any) -> NodeReport | None:
    """A suite node's DiagnosticStatus on /pnmpc/node_status as a :data:`NodeReport`, or None (another
    publisher's, or one without its time)."""
    if status.name not in topo.NODES:
        return None
    values = {kv.key: kv.value for kv in status.values}
    sent = values.get(topo.NODE_STATUS_SENT_AT, "")
    if not sent.isdigit():
        return None
    counts = {k.removeprefix(PUBLISHED): int(v) for k, v in values.items() if k.startswith(PUBLISHED) and v.isdigit()}
    return int(sent), counts


def _shared_topics(reports: dict[str, NodeReport]) -> set[str]:
    """Topics that more than one node reports publishing (/diagnostics in split mode): the bag
    does not say which writer a message came from, so they are not compared."""
    seen: dict[str, int] = {}
    for _, counts in reports.values():
        for topic in counts:
            seen[topic] = seen.get(topic, 0) + 1
    return {topic for topic, n in seen.items() if n > 1}


def completeness(bag: str | Path, reports: dict[str, NodeReport] | None = None) -> list[TopicCompleteness]:
    """Per node and topic, published against recorded, from ``reports`` (node -> :data:`NodeReport`)
    or else from the newest node status of each node in the bag. Empty when there is none."""
    from diagnostic_msgs.msg import DiagnosticArray

    decode = Decoder("start")
    publish_times: dict[str, list[int]] = {}
    in_bag: dict[str, NodeReport] = {}
    for msg in BagReader(bag).messages():
        publish_times.setdefault(msg.topic, []).append(msg.publish_time_ns)
        if reports is None and msg.topic == topo.NODE_STATUS.name:
            status = decode(msg, DiagnosticArray)
            for st in status.status if status is not None else []:
                report = node_report(st)
                if report is not None and report[0] >= in_bag.get(st.name, (-1, {}))[0]:
                    in_bag[st.name] = report
    reports = in_bag if reports is None else reports
    shared = _shared_topics(reports)
    rows = []
    for node, (t_report, counts) in sorted(reports.items()):
        for topic, n in sorted(counts.items()):
            if topic in NOT_COMPARED or topic in shared:
                continue
            got = sum(1 for t in publish_times.get(topic, []) if t <= t_report)
            rows.append(TopicCompleteness(topic, node, n, got))
    return rows


def summary_line(rows: list[TopicCompleteness]) -> tuple[str, bool]:
    """(the line to print, whether anything was lost)."""
    published = sum(r.published for r in rows)
    lost = sum(r.lost for r in rows)
    if not rows:
        return "no node status to check the bag against", False
    if not lost:
        return f"the bag holds all {published:,} messages the nodes reported publishing on {len(rows)} topics", False
    worst = sorted((r for r in rows if r.lost), key=lambda r: -r.lost)[:3]
    named = ", ".join(f"{r.topic} {r.recorded:,} of {r.published:,}" for r in worst)
    return f"the bag lacks {lost:,} of the {published:,} messages the nodes reported publishing ({named})", True
