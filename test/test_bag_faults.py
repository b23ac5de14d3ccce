"""Bags under faults (issue 10): damaged bytes, cut-off and killed recordings, undecodable
messages, hostile metadata.yaml, a full disk, and out-of-range replay options.

The policy under test (README, "Bags"): ``bag info``, ``plot`` and ``replay`` read every chunk
that checks out and skip a damaged one with a warning that names it (index and file offset) and
the messages it held, skip a message that does not decode, finish, and exit 1; a bag they cannot
read at all is a one-line error and exit 2. ``bag reindex`` makes a killed recorder's bag whole
for rosbags, keeping every message that reached the disk.

Each test prints what it saw (one line per case), for docs/reliability.md: ``pytest -rP``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message
from mcap.stream_reader import StreamReader, breakup_chunk

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy)
from conftest import HELPERS, Proc, Procs, bag_counts, domain, ros_env, wait_until
from pnmpc_ros.bag import BagError, BagReader, BagWriter
from pnmpc_ros.wiring import topology as topo

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
#: Processes at once in the flip campaign (the machine has 2 cores; plot is the slow one).
PARALLEL = 4


def _pnmpc(procs: Procs, domain_id: int, *args: str | Path) -> Proc:
    return procs.start([PNMPC, *args], env=ros_env(domain_id))


def _mcap_file(bag: Path) -> Path:
    (path,) = bag.glob("*.mcap")
    return path


def _rosbags_messages(bag: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) of every message, as rosbags reads the bag (it needs the summary)."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def _stream_recovered(path: Path) -> list[tuple[str, int, bytes]]:
    """What the mcap library's stream reader gets out of a file without its end: every message
    up to the first record it cannot read (a killed recorder's cut-off tail)."""
    topics: dict[int, str] = {}
    out: list[tuple[str, int, bytes]] = []
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False, validate_crcs=True).records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    out.append((topics[rec.channel_id], rec.log_time, rec.data))
        except Exception as exc:  # the end of what reached the disk, in whatever form mcap says it
            print(f"mcap stream reader stopped: {type(exc).__name__}: {exc}")
    return out


def _bag_writer_copy(src: Path, dst: Path, replace: dict[tuple[str, int], bytes] | None = None) -> Path:
    """``src`` written again by BagWriter, the ``k``-th message of a topic's data replaced where
    ``replace[(topic, k)]`` says."""
    reader = BagReader(src)
    w = BagWriter(dst)
    for name, info in reader.summary.topics.items():
        w.add_topic(name, info.type, info.offered_qos)
    seen: dict[str, int] = {}
    for m in reader.messages():
        k = seen[m.topic] = seen.get(m.topic, -1) + 1
        data = (replace or {}).get((m.topic, k), m.data)
        w.add_message(m.topic, data, m.log_time_ns, m.publish_time_ns, m.sequence)
    w.close()
    return dst


def _assert_no_traceback(*ps: Proc) -> None:
    for p in ps:
        assert "Traceback" not in p.stderr, (p.name, p.stderr)


def _error_lines(p: Proc) -> list[str]:
    return [ln for ln in p.stderr.splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.6 s of the paper scenario, lockstep, recorded by ``pnmpc start --record``."""
    bag = tmp_path_factory.mktemp("faults") / "run"
    d = domain(15)
    with Procs() as procs:
        args = ("start", "--duration", "0.6", "--domain-id", str(d), "--localhost-only", "--quiet", "--record", bag)
        p = _pnmpc(procs, d, *args)
        assert p.wait(timeout=180) == 0, p.stderr
    return bag


def _bag(path: Path, n: int = 60, per_chunk: int = 10, compression: str = "zstd") -> Path:
    """A bag of two topics, ``n`` messages each, a chunk every ``per_chunk`` stamps; closed."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    w = BagWriter(path, compression=compression)
    w.add_topic("/chatter", "std_msgs/msg/String")
    w.add_topic("/js", "sensor_msgs/msg/JointState")
    for k in range(n):
        t = 10**9 + k * 10**7
        w.add_message("/chatter", serialize_message(String(data=f"hello {k}")), t, t)
        w.add_message("/js", serialize_message(JointState(name=["j"], position=[float(k)])), t + 1, t)
        if k % per_chunk == per_chunk - 1:
            w.flush()
    w.close()
    return path


def _run_parallel(procs: Procs, jobs: list[tuple[object, list[str | Path], dict[str, str]]]) -> dict[object, Proc]:
    """Run each (key, command, environment), at most PARALLEL at once; the finished Procs by key."""
    done: dict[object, Proc] = {}
    pending = list(jobs)
    running: list[tuple[object, Proc]] = []
    while pending or running:
        while pending and len(running) < PARALLEL:
            key, cmd, env = pending.pop(0)
            running.append((key, procs.start(cmd, env=env)))
        key, p = running.pop(0)
        p.wait(timeout=300)
        done[key] = p
    return done


# ---- the layout of a bag's file, read with the mcap library (independently of the reader) ----


@dataclass
class ChunkAt:
    index: int
    offset: int
    length: int
    data_offset: int  # where its compressed data starts
    data_length: int
    messages: int
    index_offsets: dict[int, int]  # message index record per channel


@dataclass
class Layout:
    size: int
    header_end: int
    profile_at: int
    library_at: int
    metadata_at: int  # the first metadata record, after the header
    chunks: list[ChunkAt]
    data_end: int
    summary_start: int
    footer: int
    messages: int


def _layout(path: Path) -> Layout:
    data = path.read_bytes()
    size = len(data)
    header_len = struct.unpack_from("<Q", data, 9)[0]
    header_end = 8 + 9 + header_len
    profile_len = struct.unpack_from("<I", data, 17)[0]
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        assert summary.statistics is not None
        chunks = []
        for i, ci in enumerate(sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)):
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
            data_len = len(chunk.data)
            data_offset = ci.chunk_start_offset + ci.chunk_length - data_len
            chunks.append(
                ChunkAt(i, ci.chunk_start_offset, ci.chunk_length, data_offset, data_len, n, ci.message_index_offsets)
            )
    footer = size - 8 - 29
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
    return Layout(
        size=size,
        header_end=header_end,
        profile_at=17 + 4,
        library_at=17 + 4 + profile_len + 4,
        metadata_at=header_end,
        chunks=chunks,
        data_end=summary_start - 13,
        summary_start=summary_start,
        footer=footer,
        messages=summary.statistics.message_count,
    )


# ---- a flipped byte anywhere --------------------------------------------------------------


@dataclass
class Flip:
    label: str
    offset: int
    expect: str  # "error": exit 2, one line; "chunk": the chunk skipped, its messages lost; "intact": nothing lost
    chunk: ChunkAt | None = None  # the chunk the warning must name
    mask: int = 0xFF  # what the byte is xor-ed with


def _flips(lay: Layout) -> list[Flip]:
    """Single flipped bytes over the whole file: its start, every field of a chunk record, the
    compressed data of chunks from the first to the last, message indexes, the data end, the
    summary, the footer and the end magic. (A recording has as many chunks as it lasted seconds:
    the fields go round them.)"""
    c = lay.chunks
    n = len(c)
    assert n >= 4, n

    def ch(k: int) -> ChunkAt:
        return c[k % n]

    def data(chunk: ChunkAt, frac: float) -> int:
        return chunk.data_offset + min(int(chunk.data_length * frac), chunk.data_length - 1)

    def field(k: int, name: str, at: int, expect: str = "chunk") -> Flip:
        return Flip(f"chunk {ch(k).index}: {name}", ch(k).offset + at, expect, ch(k))

    return [
        Flip("file magic", 3, "error"),
        Flip("header record: opcode", 8, "error"),
        Flip("header record: profile", lay.profile_at + 1, "error"),
        Flip("header record: library name", lay.library_at + 5, "error"),  # not UTF-8 any more
        Flip("header record: library name, one bit", lay.library_at + 5, "intact", mask=0x01),
        Flip("metadata record: its text", lay.metadata_at + 40, "intact"),
        field(0, "opcode", 0),
        field(1, "record length", 3, "intact"),  # its own fields say how long it is: read
        field(2, "start time", 9 + 2),
        field(3, "end time", 17 + 1),
        field(4, "uncompressed size", 25 + 1),
        field(5, "CRC", 33),
        field(6, "compression name", 42),
        field(7, "data length", 45 + 1),
        Flip(f"chunk {ch(0).index}: zstd frame header", ch(0).data_offset + 1, "chunk", ch(0)),
        *(
            Flip(f"chunk {ch(k).index}: compressed data, {frac:.0%}", data(ch(k), frac), "chunk", ch(k))
            for k, frac in ((1, 0.5), (n // 2, 0.75), (n - 2, 1.0), (n - 1, 0.5))
        ),
        Flip("message index after chunk 2: an entry", min(ch(2).index_offsets.values()) + 9 + 2 + 4 + 3, "intact"),
        Flip("message index after chunk 3: opcode", min(ch(3).index_offsets.values()), "intact"),
        Flip("data end: data section CRC", lay.data_end + 9 + 1, "intact"),
        Flip("summary: its start (schemas)", lay.summary_start + 20, "intact"),
        Flip("footer: summary CRC", lay.footer + 9 + 16 + 1, "intact"),
        Flip("footer: opcode", lay.footer, "intact"),
        Flip("file end magic", lay.size - 1, "intact"),
    ]


def _warning_about(p: Proc, flip: Flip) -> str:
    """The warning line that names what the flip damaged (asserting there is one)."""
    warnings = [ln for ln in p.stderr.splitlines() if ": warning: " in ln and " lost" in ln]
    assert warnings, (flip.label, p.name, p.stderr)
    if flip.chunk is not None:
        name = f"chunk {flip.chunk.index} at offset {flip.chunk.offset}:"
        named = [ln for ln in warnings if name in ln]
        assert named, (flip.label, name, p.stderr)
        return named[0]
    return warnings[0]


@pytest.mark.dds
@pytest.mark.faults
def test_a_flipped_byte_anywhere_is_named_by_info_plot_and_replay(run_bag, procs: Procs, tmp_path) -> None:
    """One flipped byte (xor 0xff, once 0x01) at each of 26 places in a recorded run's file: ``bag info``,
    ``plot`` and ``replay`` each skip the damaged chunk with a warning that names it and counts the
    messages it held (exactly: the chunk's own count), or name damage that cost nothing (outside the
    chunks, or a chunk's length that its own fields correct), or stop with a one-line error;
    never a traceback, never a silent read. All three agree on every case."""
    source = _mcap_file(run_bag)
    lay = _layout(source)
    original = source.read_bytes()
    flips = _flips(lay)
    env = ros_env(domain(16))
    jobs: list[tuple[object, list[str | Path], dict[str, str]]] = []
    for i, flip in enumerate(flips):
        bag = shutil.copytree(run_bag, tmp_path / f"flip{i}")
        damaged = bytearray(original)
        damaged[flip.offset] ^= flip.mask
        _mcap_file(bag).write_bytes(damaged)
        jobs += [
            ((i, "info"), [PNMPC, "bag", "info", bag, "--json"], env),
            ((i, "plot"), [PNMPC, "plot", bag, "--out", tmp_path / f"plot{i}"], env),
            ((i, "replay"), [PNMPC, "replay", bag, "--wait", "0", "--rate", "1000", "--quiet"], env),
        ]
    results = _run_parallel(procs, jobs)
    outcome: dict[str, int] = {}
    print()
    print(
        f"{len(flips)} flipped bytes in {source.name}: {lay.size} B, {len(lay.chunks)} chunks, {lay.messages} messages"
    )
    for i, flip in enumerate(flips):
        info, plot, replay = (results[(i, cmd)] for cmd in ("info", "plot", "replay"))
        _assert_no_traceback(info, plot, replay)
        codes = (info.returncode, plot.returncode, replay.returncode)
        if flip.expect == "error":
            assert codes == (2, 2, 2), (flip.label, [p.stderr for p in (info, plot, replay)])
            for p in (info, plot, replay):
                (line,) = _error_lines(p)
                assert "error:" in line, (flip.label, line)
                assert str(tmp_path / f"flip{i}" / source.name) in line, (flip.label, line)
            said = _error_lines(info)[0]
        else:
            assert codes == (1, 1, 1), (flip.label, [p.stderr for p in (info, plot, replay)])
            lost = flip.chunk.messages if flip.expect == "chunk" and flip.chunk is not None else 0
            said = _warning_about(info, flip)
            for p in (info, plot, replay):
                line = _warning_about(p, flip)
                assert f"{lost} messages lost" in line if lost else "no message lost" in line, (flip.label, line)
            assert json.loads(info.stdout)["messages"] == lay.messages - lost, flip.label
            assert f"published {lay.messages - lost} messages" in replay.stdout, (flip.label, replay.stdout)
            assert (tmp_path / f"plot{i}" / "metrics.json").is_file(), (flip.label, plot.stderr)
        outcome[flip.expect] = outcome.get(flip.expect, 0) + 1
        what = said.split(f"{source.name}: ", 1)[-1]
        lost_now = lay.messages - json.loads(info.stdout)["messages"] if info.returncode == 1 else "-"
        print(f"  {flip.offset:7d}  {flip.label:<38} exit {codes}, lost {lost_now}: {what[:100]}")
    print(f"outcomes: {outcome}")
    assert len(flips) >= 20


# ---- messages that do not decode ----------------------------------------------------------

#: A CDR header, then a string length far beyond the data: no message type decodes it.
GARBAGE = b"\x00\x01\x00\x00\xff\xff\xff\x7f"


@pytest.mark.dds
@pytest.mark.faults
def test_replay_and_plot_skip_messages_that_do_not_decode_and_exit_1(run_bag, procs: Procs, tmp_path) -> None:
    """The run rewritten with the 101st /joint_states and the 201st /pnmpc/command replaced by bytes
    that do not decode (every chunk sound): replay publishes every other message, never those two,
    says so and exits 1; plot makes the figures without them (two samples fewer), says so and exits 1."""
    js, cmd = topo.JOINT_STATES.name, topo.COMMAND.name
    bad = _bag_writer_copy(run_bag, tmp_path / "bad", {(js, 100): GARBAGE, (cmd, 200): GARBAGE})
    d = domain(17)
    out = tmp_path / "got.json"
    probe = procs.start(
        [
            sys.executable,
            HELPERS / "sub_probe.py",
            out,
            f"{js}=sensor_msgs/msg/JointState=reliable",
            f"{cmd}=sensor_msgs/msg/JointState=reliable",
        ],
        env=ros_env(d),
    )
    probe.wait_line("subscribed", 60)
    plot_bad = procs.start([PNMPC, "plot", bad, "--out", tmp_path / "plot-bad"])
    plot_good = procs.start([PNMPC, "plot", run_bag, "--out", tmp_path / "plot-good"])
    replay = procs.run([PNMPC, "replay", bad, "--topics", js, cmd, "--rate", "10"], env=ros_env(d), timeout=120)
    assert probe.interrupt() == 0, probe.stderr
    _assert_no_traceback(replay)
    assert replay.returncode == 1, replay.stderr
    assert "2 messages did not decode and were skipped (/joint_states 1, /pnmpc/command 1); not published" in (
        replay.stderr
    ), replay.stderr
    sent = {t: [m.data.hex() for m in BagReader(run_bag).messages([t])] for t in (js, cmd)}
    assert f"published {len(sent[js]) + len(sent[cmd]) - 2} messages on 2 topics" in replay.stdout, replay.stdout
    got = json.loads(out.read_text())
    assert got[js] == sent[js][:100] + sent[js][101:]
    assert got[cmd] == sent[cmd][:200] + sent[cmd][201:]
    assert GARBAGE.hex() not in got[js] + got[cmd]
    for p in (plot_bad, plot_good):
        p.wait(timeout=120)
    _assert_no_traceback(plot_bad, plot_good)
    assert plot_good.returncode == 0, plot_good.stderr
    assert plot_bad.returncode == 1, plot_bad.stderr
    assert "2 messages did not decode and were skipped (/joint_states 1, /pnmpc/command 1)" in plot_bad.stderr
    samples = [int(re.search(r"\((\d+) samples", p.stdout)[1]) for p in (plot_good, plot_bad)]
    assert samples[1] == samples[0] - 2, samples
    print(f"\nreplay: {replay.stderr.strip().splitlines()[-1]}")
    print(f"plot: {samples[0]} samples from the run, {samples[1]} with the two left out")


# ---- killed and cut-off recordings: bag reindex ----------------------------------------------


def _joint_position(data: bytes) -> float:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    return deserialize_message(data, JointState).position[0]


@pytest.mark.dds
@pytest.mark.faults
def test_reindex_gives_a_sigkilled_recorders_bag_to_rosbags_with_every_message_on_disk(procs: Procs, tmp_path) -> None:
    from rosbags.rosbag2 import ReaderError

    d = domain(18)
    bag = tmp_path / "killed"
    procs.start([sys.executable, HELPERS / "counter_pub.py", "500", "600"], env=ros_env(d))
    rec = _pnmpc(procs, d, "record", bag, "--topics", "/counter", "--flush-period", "0.25")
    rec.wait_line("recording", 60)
    assert wait_until(lambda: bag_counts(bag).get("/counter", 0) >= 1000, timeout=120), bag_counts(bag)
    rec.send_signal(signal.SIGKILL)
    rec.wait(timeout=10)
    with pytest.raises(ReaderError):
        _rosbags_messages(bag)
    recovered = _stream_recovered(_mcap_file(bag))
    assert len(recovered) >= 1000
    r = procs.run([PNMPC, "bag", "reindex", bag], timeout=60)
    assert r.returncode == 0, r.stderr
    said = re.search(
        r"(\d+) messages on 1 topics in (\d+) chunks \(no summary before; 0 damaged chunks skipped; "
        r"(\d+) bytes of a cut-off tail dropped\)",
        r.stdout,
    )
    assert said is not None, r.stdout
    assert int(said[1]) == len(recovered)
    got = _rosbags_messages(bag)
    assert got == sorted(recovered, key=lambda m: m[1])
    index = [int(_joint_position(data)) for _t, _l, data in got]
    assert index == list(range(index[0], index[0] + len(index)))  # nothing missing in between
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    times = [t for _topic, t, _d in got]
    assert meta["message_count"] == len(got)
    assert [t["message_count"] for t in meta["topics_with_message_count"]] == [len(got)]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert meta["duration"]["nanoseconds"] == max(times) - min(times)
    info = procs.run([PNMPC, "bag", "info", bag], timeout=60)
    assert info.returncode == 0, info.stderr
    assert "Complete:     yes" in info.stdout
    again = procs.run([PNMPC, "bag", "reindex", bag], timeout=60)
    assert again.returncode == 2
    (line,) = _error_lines(again)
    assert "is complete" in line, line
    assert "--force" in line, line
    forced = procs.run([PNMPC, "bag", "reindex", bag, "--force", "--quiet"], timeout=60)
    assert forced.returncode == 0, forced.stderr
    assert _rosbags_messages(bag) == got
    print(f"\nkilled after {len(got)} messages on disk; reindex: {r.stdout.splitlines()[0]}")


@pytest.mark.faults
def test_reindex_recovers_every_whole_chunk_of_a_file_cut_anywhere(procs: Procs, tmp_path) -> None:
    """A finished bag's file cut at 10 places, from inside its first chunk to inside its end
    magic: before, ``bag info`` reads it as a bag whose recorder did not finish (exit 0); after
    ``bag reindex``, rosbags reads exactly what the mcap stream reader recovers from the cut file,
    and the report's count of tail bytes dropped is the cut's distance from the last whole record."""
    src = _bag(tmp_path / "src", n=80, per_chunk=8)
    lay = _layout(_mcap_file(src))
    c = lay.chunks
    after = {ch.index: max(ch.index_offsets.values()) for ch in c}  # the last message index of a chunk

    def end_of_indexes(ch: ChunkAt) -> int:
        at = after[ch.index]
        data = _mcap_file(src).read_bytes()
        return at + 9 + struct.unpack_from("<Q", data, at + 1)[0]

    # (where, cut at, end of the last whole record before it)
    cuts = [
        (
            "inside chunk 0's data",
            c[0].data_offset + 10,
            lay.metadata_at + 9 + struct.unpack_from("<Q", _mcap_file(src).read_bytes(), lay.metadata_at + 1)[0],
        ),
        ("at the start of chunk 3", c[3].offset, c[3].offset),
        ("inside chunk 3's header", c[3].offset + 20, c[3].offset),
        ("inside chunk 3's data", c[3].data_offset + c[3].data_length // 2, c[3].offset),
        ("inside chunk 5's first message index", min(c[5].index_offsets.values()) + 12, c[5].offset + c[5].length),
        ("after the last chunk's message indexes", end_of_indexes(c[-1]), end_of_indexes(c[-1])),
        ("inside the data end record", lay.data_end + 5, lay.data_end),
        ("inside the summary", lay.summary_start + 30, lay.summary_start),
        ("inside the footer", lay.footer + 10, lay.summary_start),
        ("inside the end magic", lay.size - 3, lay.summary_start),
    ]
    data = _mcap_file(src).read_bytes()
    jobs: list[tuple[object, list[str | Path], dict[str, str]]] = []
    recovered = {}
    for i, (_where, cut, _whole) in enumerate(cuts):
        bag = shutil.copytree(src, tmp_path / f"cut{i}")
        _mcap_file(bag).write_bytes(data[:cut])
        recovered[i] = _stream_recovered(_mcap_file(bag))
        jobs.append(((i, "info"), [PNMPC, "bag", "info", bag], dict(os.environ)))
    results = _run_parallel(procs, jobs)
    jobs = [
        ((i, "reindex"), [PNMPC, "bag", "reindex", tmp_path / f"cut{i}"], dict(os.environ)) for i in range(len(cuts))
    ]
    results.update(_run_parallel(procs, jobs))
    print(f"\n{len(cuts)} cuts of {lay.size} bytes ({len(c)} chunks, {lay.messages} messages):")
    for i, (where, cut, whole) in enumerate(cuts):
        info, reindex = results[(i, "info")], results[(i, "reindex")]
        _assert_no_traceback(info, reindex)
        assert info.returncode == 0, (where, info.stderr)
        assert "did not finish" in info.stdout, (where, info.stdout)
        assert reindex.returncode == 0, (where, reindex.stderr)
        said = re.search(
            r"(\d+) messages on (\d+) topics in (\d+) chunks .*; (\d+) bytes of a cut-off tail dropped", reindex.stdout
        )
        assert said is not None, (where, reindex.stdout)
        assert int(said[4]) == cut - whole, (where, said[0], cut - whole)
        got = _rosbags_messages(tmp_path / f"cut{i}")
        assert got == sorted(recovered[i], key=lambda m: m[1]), where
        assert int(said[1]) == len(got), where
        print(f"  {where:<40} cut at {cut:6d}: {len(got):3d} messages recovered, {said[4]} bytes dropped")


# ---- metadata.yaml that is not a bag's --------------------------------------------------------

_LAUGHS = "\n".join(
    ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    + [f"{chr(98 + k)}: &{chr(98 + k)} [{','.join([f'*{chr(97 + k)}'] * 9)}]" for k in range(8)]
)


@pytest.mark.faults
def test_a_hostile_metadata_yaml_is_refused_at_once_naming_the_file(procs: Procs, tmp_path) -> None:
    """A billion-laughs alias bomb, a 2 MiB file and 10 000 nested lists in metadata.yaml: the reader
    refuses each with a BagError naming the file (the bomb at its first anchor, never expanded), and
    ``bag info`` and ``plot`` say so in one line (exit 2)."""
    good = _bag(tmp_path / "good")
    cases = {
        "alias bomb": (_LAUGHS, "anchors and aliases"),
        "2 MiB": ("rosbag2_bagfile_information:\n" + "# padding\n" * 210_000, "larger than 1048576 bytes"),
        "nested": ("[" * 10_000 + "]" * 10_000, "nested deeper than 32"),
        "not UTF-8": ("rosbag2_bagfile_information: \udcff\n", "not UTF-8"),
    }
    jobs: list[tuple[object, list[str | Path], dict[str, str]]] = []
    for i, (name, (text, why)) in enumerate(cases.items()):
        bag = shutil.copytree(good, tmp_path / f"meta{i}")
        (bag / "metadata.yaml").write_bytes(text.encode(errors="surrogateescape"))
        with pytest.raises(BagError, match=re.escape(str(bag / "metadata.yaml"))) as exc:
            BagReader(bag)
        assert why in str(exc.value), (name, str(exc.value))
        jobs += [
            ((name, "info"), [PNMPC, "bag", "info", bag], dict(os.environ)),
            ((name, "plot"), [PNMPC, "plot", bag, "--out", tmp_path / f"plot{i}"], dict(os.environ)),
        ]
    results = _run_parallel(procs, jobs)
    print()
    for name, (_text, why) in cases.items():
        for cmd in ("info", "plot"):
            p = results[(name, cmd)]
            _assert_no_traceback(p)
            assert p.returncode == 2, (name, cmd, p.stderr)
            (line,) = _error_lines(p)
            assert "metadata.yaml" in line, (name, cmd, line)
            assert why in line, (name, cmd, line)
        print(f"  {name:<10} {results[(name, 'info')].stderr.strip()}")


# ---- CRCs: written, and checked where the mcap library does not --------------------------------


@pytest.mark.faults
def test_the_writer_sets_every_crc_and_the_reader_checks_what_mcap_reads_unchecked(tmp_path) -> None:
    import zlib

    bag = _bag(tmp_path / "b", compression="none")
    path = _mcap_file(bag)
    chunks = 0
    with open(path, "rb") as f:
        for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records:  # data section CRC too
            if isinstance(rec, Chunk):
                assert rec.uncompressed_crc == zlib.crc32(rec.data) != 0
                chunks += 1
            elif isinstance(rec, DataEnd):
                assert rec.data_section_crc != 0
            elif isinstance(rec, Footer):
                assert rec.summary_crc != 0
    assert chunks == 6
    # A byte of a message's payload flipped (an uncompressed chunk): the mcap library's seeking
    # reader hands the changed bytes over as they are (it checks no chunk CRC unless asked).
    lay = _layout(path)
    data = bytearray(path.read_bytes())
    data[lay.chunks[2].data_offset + lay.chunks[2].data_length - 3] ^= 0x01
    path.write_bytes(data)
    with open(path, "rb") as f:
        read = [m.data for _s, _c, m in make_reader(f).iter_messages()]
    assert len(read) == lay.messages  # nothing noticed
    summary = BagReader(bag).summary
    assert summary.damage == [
        f"chunk 2 at offset {lay.chunks[2].offset}: CRC mismatch "
        + summary.damage[0].split("CRC mismatch ", 1)[1]  # (the two CRCs)
    ]
    assert "skipped; 20 messages lost (/chatter 10, /js 10)" in summary.damage[0]
    assert summary.message_count == lay.messages - 20


# ---- a full disk ------------------------------------------------------------------------------


@pytest.fixture
def small_disk(tmp_path) -> Iterator[Path]:
    """A 2 MB tmpfs (root only; skipped when mounting is refused), unmounted at teardown."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True, text=True)
    except FileNotFoundError:
        pytest.skip("no mount command: the full-disk tests need a 2 MB tmpfs")
    if r.returncode != 0:
        pytest.skip(
            f"mounting a 2 MB tmpfs was refused ({r.stderr.strip() or r.returncode}): the full-disk tests need root"
        )
    try:
        yield mnt
    finally:
        if subprocess.run(["umount", str(mnt)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(disk: Path, leave: int) -> Path:
    """A file that leaves ``leave`` bytes free on ``disk``."""
    st = os.statvfs(disk)
    filler = disk / "filler"
    filler.write_bytes(b"\xff" * (st.f_bavail * st.f_frsize - leave))
    return filler


@pytest.mark.dds
@pytest.mark.faults
def test_a_full_disk_stops_the_recorder_at_once_and_reindex_completes_its_bag(small_disk, procs: Procs) -> None:
    """Recording onto a disk with 160 kB free: the recorder stops by itself (nobody signals it) with
    one error naming the bag and the OS error, exit 1; the bag reads up to its last whole chunk, the
    messages consecutive; ``bag reindex`` on the still-full disk fails with one line and leaves the
    file as it was (no temporary file behind); with space again it completes it for rosbags."""
    d = domain(17)
    filler = _fill(small_disk, 160 * 1024)
    bag = small_disk / "full"
    procs.start([sys.executable, HELPERS / "counter_pub.py", "500", "600"], env=ros_env(d))
    rec = _pnmpc(procs, d, "record", bag, "--topics", "/counter", "--flush-period", "0.25", "--compression", "none")
    rec.wait_line("recording", 60)
    assert rec.wait(timeout=120) == 1, rec.stderr
    (error,) = [ln for ln in rec.stderr.splitlines() if "error" in ln]
    assert f"bag {bag}: writing" in error, error
    assert "No space left on device (errno 28)" in error, error
    reader = BagReader(bag)
    assert not reader.summary.complete
    assert not reader.summary.damaged
    index = [int(_joint_position(m.data)) for m in reader.messages()]
    assert len(index) >= 100
    assert index == list(range(index[0], index[0] + len(index)))
    assert len(index) >= bag_counts(bag)["/counter"]  # everything metadata.yaml counted is there
    before = _mcap_file(bag).read_bytes()
    full = procs.run([PNMPC, "bag", "reindex", bag], timeout=60)
    assert full.returncode == 2, full.stderr
    (line,) = _error_lines(full)
    assert "No space left on device" in line, line
    assert "is left as it was" in line, line
    assert _mcap_file(bag).read_bytes() == before
    assert sorted(p.name for p in bag.iterdir()) == sorted([_mcap_file(bag).name, "metadata.yaml"])
    filler.unlink()
    done = procs.run([PNMPC, "bag", "reindex", bag], timeout=60)
    assert done.returncode == 0, done.stderr
    assert [int(_joint_position(data)) for _t, _l, data in _rosbags_messages(bag)] == index
    print(f"\nrecorder: {error}\nreindex, disk full: {line}\nreindex, space again: {done.stdout.splitlines()[0]}")


@pytest.mark.dds
@pytest.mark.faults
def test_start_with_record_exits_1_when_the_recorder_hits_a_full_disk(small_disk, procs: Procs) -> None:
    """``pnmpc start --record`` onto a disk with 96 kB free: the recorder fails within the run,
    and the start script reports it as a node that died and exits 1; the bag reads."""
    d = domain(15)
    _fill(small_disk, 96 * 1024)
    bag = small_disk / "run"
    args = ("start", "--duration", "5", "--domain-id", str(d), "--localhost-only", "--quiet", "--record", bag)
    p = _pnmpc(procs, d, *args)
    assert p.wait(timeout=300) == 1, p.stderr
    _assert_no_traceback(p)
    assert "node died: recorder (exit 1)" in p.stderr, p.stderr
    (error,) = [ln for ln in p.stderr.splitlines() if "pnmpc record: error" in ln]
    assert f"bag {bag}" in error, error
    assert "No space left on device" in error, error
    summary = BagReader(bag).summary
    assert not summary.complete
    assert not summary.damaged
    died = next(ln for ln in p.stderr.splitlines() if "node died" in ln)
    print(f"\nstart: {died.strip()}\n{error}")


# ---- replay's bounds ------------------------------------------------------------------------------


@pytest.mark.dds
@pytest.mark.faults
def test_replay_refuses_a_rate_or_clock_out_of_bounds_naming_the_option(procs: Procs, tmp_path) -> None:
    """--rate within [0.001, 1000] and --clock within (0, 1000] Hz, finite: anything else is refused by
    argparse naming the option (before: --rate 1e-300 hung, --clock 1e300 gave a traceback); the
    bounds themselves play."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    one = BagWriter(tmp_path / "one")
    one.add_topic("/chatter", "std_msgs/msg/String")
    one.add_message("/chatter", serialize_message(String(data="hi")), 10**9, 10**9)
    one.close()
    refused = [
        ("--rate", "1e-300"),
        ("--rate", "1e300"),
        ("--rate", "nan"),
        ("--rate", "inf"),
        ("--rate", "-1"),
        ("--rate", "0.0009"),
        ("--rate", "1000.1"),
        ("--clock", "1e300"),
        ("--clock", "0"),
        ("--clock", "-5"),
        ("--clock", "nan"),
        ("--clock", "inf"),
        ("--clock", "1000.5"),
    ]
    accepted = [("--rate", "0.001", "--clock", "1000"), ("--rate", "1000", "--clock", "1e-3")]
    env = ros_env(domain(16))
    jobs: list[tuple[object, list[str | Path], dict[str, str]]] = [
        (args, [PNMPC, "replay", tmp_path / "one", *args, "--wait", "0"], env) for args in [*refused, *accepted]
    ]
    results = _run_parallel(procs, jobs)
    print()
    for args in refused:
        p = results[args]
        _assert_no_traceback(p)
        assert p.returncode == 2, (args, p.stderr)
        last = p.stderr.strip().splitlines()[-1]
        assert f"argument {args[0]}:" in last, (args, last)
        print(f"  {' '.join(args):<16} {last}")
    for args in accepted:
        p = results[args]
        assert p.returncode == 0, (args, p.stderr)
        assert "published 1 messages" in p.stdout, (args, p.stdout)


def test_a_damaged_chunk_data_length_that_points_at_a_later_record_skips_only_that_chunk(tmp_path) -> None:
    """The data length of chunk 0 is damaged so that it ends where chunk 2 starts: a record starts
    there, and zstd decompresses the frame and leaves the bytes after it. The record length is
    sound (a record starts where it ends too), so it is believed: chunk 0 is skipped with its
    messages counted lost, and chunk 1 is read, not jumped over in silence (CI, 2026-12-24: a run's
    short first chunk)."""
    from pnmpc_ros.bag.scan import scan

    path = _mcap_file(_bag(tmp_path / "b"))
    lay = _layout(path)
    c0, c2 = lay.chunks[0], lay.chunks[2]
    data = bytearray(path.read_bytes())
    struct.pack_into("<Q", data, c0.data_offset - 8, c2.offset - c0.data_offset)
    path.write_bytes(data)
    s = scan(path)
    lost = sum(sum(d.lost.values()) for d in s.damage if d.lost)
    assert all(d.lost is not None for d in s.damage), s.damage
    assert lost == c0.messages, s.damage
    assert sum(s.counts.values()) + lost == lay.messages
