"""rosbag2 MCAP bags: recorded from the running suite over real DDS, read back with the mcap
library and with rosbags (a second, independent implementation), replayed and re-recorded,
and replayed into a fresh controller. Every DDS test has a ROS_DOMAIN_ID of its own."""

from __future__ import annotations

import json
import shutil
import signal
import sys
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy)
from conftest import HELPERS, Proc, Procs, bag_counts, domain, ros_env, wait_until
from pnmpc_core.description import default_config_dir
from pnmpc_ros.bag import BagError, BagReader, BagWriter
from pnmpc_ros.wiring import topology as topo

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
#: The inputs of the controller, as a lockstep run recorded them.
CONTROLLER_INPUTS = (topo.JOINT_STATES.name, topo.BASE_ODOM.name, topo.MODEL_OUTPUT.name, topo.REFERENCE_TOPIC.name)


def _pnmpc(procs: Procs, domain_id: int, *args: str | Path) -> Proc:
    return procs.start([PNMPC, *args], env=ros_env(domain_id))


def _rosbags_decode(bag: Path) -> dict[str, list]:
    """Every message, decoded by rosbags with types built from the bag's own schemas only."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    out: dict[str, list] = defaultdict(list)
    with Reader(bag) as reader:
        store = get_typestore(Stores.EMPTY)
        for c in reader.connections:
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for c, _t, raw in reader.messages():
            out[c.topic].append(store.deserialize_cdr(raw, c.msgtype))
    return out


def _mcap_messages(bag: Path) -> list[tuple[str, str, int, int, bytes]]:
    """(topic, type, log time, publish time, bytes) in file order, read with the mcap library."""
    (path,) = bag.glob("*.mcap")
    with open(path, "rb") as f:
        return [
            (ch.topic, sch.name, m.log_time, m.publish_time, m.data)
            for sch, ch, m in make_reader(f).iter_messages(log_time_order=False)
        ]


def _commands(bag: Path) -> dict[int, np.ndarray]:
    """The efforts of each /pnmpc/command stamp (the first message of a stamp), read with BagReader:
    a bag still being written reads too, up to its last flushed chunk (none yet: empty)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    cmds: dict[int, np.ndarray] = {}
    try:
        for m in BagReader(bag).messages([topo.COMMAND.name]):
            msg = deserialize_message(m.data, JointState)
            cmds.setdefault(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, np.array(msg.effort))
    except BagError:
        return {}
    return cmds


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    """0.6 s of the paper scenario across the nodes, lockstep, recorded to a bag (and to --out)."""
    tmp = tmp_path_factory.mktemp("bags")
    bag, out = tmp / "run", tmp / "out"
    d = domain(11)
    with Procs() as procs:
        p = _pnmpc(
            procs,
            d,
            "start",
            "--duration",
            "0.6",
            "--domain-id",
            str(d),
            "--localhost-only",
            "--quiet",
            "--record",
            bag,
            "--out",
            out,
        )
        assert p.wait(timeout=180) == 0, p.stderr
        yield {"bag": bag, "out": out, "stdout": p.stdout, "tmp": tmp}


@pytest.mark.dds
def test_recorded_bag_is_what_ros2_bag_record_writes(recorded_run) -> None:
    bag = recorded_run["bag"]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == [f"{bag.name}_0.mcap"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    for name in (topo.JOINT_STATES.name, topo.COMMAND.name, topo.REFERENCE_TOPIC.name, topo.ROBOT_DESCRIPTION.name):
        meta = topics[name]["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        qos = meta["offered_qos_profiles"]
        assert isinstance(qos, list)
        assert qos[0]["reliability"] == "reliable"
    latched = topics[topo.ROBOT_DESCRIPTION.name]["topic_metadata"]["offered_qos_profiles"][0]
    assert latched["durability"] == "transient_local"
    assert info["message_count"] == sum(t["message_count"] for t in topics.values())
    with open(bag / info["relative_file_paths"][0], "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.chunk_count >= 2
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "ros2msg"
            assert schema.name == topics[ch.topic]["topic_metadata"]["type"]
        js = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/JointState")
        assert "\nMSG: std_msgs/Header\n" in js.data.decode()
        assert "\nMSG: builtin_interfaces/Time\n" in js.data.decode()
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == {name: t["message_count"] for name, t in topics.items()}


@pytest.mark.dds
def test_every_message_decodes_with_rosbags_and_counts_match_what_the_nodes_published(recorded_run) -> None:
    bag = recorded_run["bag"]
    decoded = _rosbags_decode(bag)
    raw = _mcap_messages(bag)
    assert sum(len(v) for v in decoded.values()) == len(raw)
    assert {t for t, *_ in raw} >= {t.name for t in topo.all_topics()}
    # Each node reports, at 1 Hz, how many messages it has published per topic. Its last report
    # must equal the number of that topic's messages in the bag published before the report.
    publish_times: dict[str, list[int]] = defaultdict(list)
    for topic, _type, _log, pub, _data in raw:
        publish_times[topic].append(pub)
    reports = [
        (pub, msg)
        for (topic, _ty, _l, pub, _d), msg in zip(raw, _decoded_in_file_order(raw), strict=True)
        if topic == topo.NODE_STATUS.name
    ]
    last: dict[str, tuple[int, dict[str, int]]] = {}
    for pub, msg in reports:
        st = msg.status[0]
        counts = {
            kv.key.removeprefix("published "): int(kv.value) for kv in st.values if kv.key.startswith("published ")
        }
        last[st.name] = (pub, counts)
    # Every node of the suite reports (the start script may report too: its counts are not checked).
    assert set(topo.NODES) <= set(last), sorted(last)
    checked = 0
    for node in topo.NODES:
        t_report, counts = last[node]
        for topic, n in counts.items():
            if topic == topo.PLANT_DIAGNOSTICS.name:
                continue  # the plant reports from start-up, before the recorder has subscribed
            in_bag = sum(1 for t in publish_times[topic] if t < t_report)
            assert in_bag == n, (node, topic, n, in_bag)
            checked += n
    assert checked > 1000
    # What `pnmpc start --record` says of a bag (pnmpc_ros.bag.completeness, from the bag's own
    # reports) agrees with this count by mcap and rosbags: nothing lost.
    from pnmpc_ros.bag.completeness import completeness, summary_line

    rows = completeness(bag)
    assert {(r.node, r.topic) for r in rows} == {
        (node, topic) for node in topo.NODES for topic in last[node][1] if topic != topo.PLANT_DIAGNOSTICS.name
    }
    assert all(r.lost == 0 for r in rows), [r for r in rows if r.lost]
    line, lost = summary_line(rows)
    assert not lost
    assert line.startswith("the bag holds all "), line


def _decoded_in_file_order(raw: list) -> list:
    from rclpy.serialization import deserialize_message

    from pnmpc_ros.bag.types import message_class

    return [
        deserialize_message(d, message_class(ty)) if t == topo.NODE_STATUS.name else None for t, ty, _l, _p, d in raw
    ]


@pytest.mark.dds
def test_bag_info_lists_every_topic_with_its_count_and_duration(recorded_run, procs: Procs) -> None:
    r = procs.run([PNMPC, "bag", "info", recorded_run["bag"], "--json"], timeout=60)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    counts: dict[str, int] = defaultdict(int)
    log_times = []
    for topic, _ty, log_time, *_ in _mcap_messages(recorded_run["bag"]):
        counts[topic] += 1
        log_times.append(log_time)
    assert info["complete"] is True
    assert {n: t["count"] for n, t in info["topics"].items()} == counts
    # from the first message received to the last
    assert (info["start_ns"], info["end_ns"]) == (min(log_times), max(log_times))
    assert info["duration_s"] == pytest.approx((max(log_times) - min(log_times)) * 1e-9, abs=1e-9)
    assert info["duration_s"] > 0
    text = procs.run([PNMPC, "bag", "info", recorded_run["bag"]], timeout=60).stdout
    assert "sensor_msgs/msg/JointState" in text
    assert "Complete:     yes" in text


@pytest.mark.dds
def test_plot_from_the_bag_gives_the_same_run_as_the_start_script(recorded_run, procs: Procs, tmp_path) -> None:
    out = tmp_path / "plot"
    r = procs.run([PNMPC, "plot", recorded_run["bag"], "--out", out], timeout=120)
    assert r.returncode == 0, r.stderr
    for name in ("tracking.png", "passivity.png", "metrics.json", "trajectory.npz"):
        assert (out / name).is_file(), name
    a = np.load(out / "trajectory.npz")
    b = np.load(recorded_run["out"] / "trajectory.npz")
    assert len(a["t"]) >= 290
    # The start script's monitor may miss a few samples that the recorder has (and not the reverse).
    common, ia, ib = np.intersect1d(a["t"], b["t"], return_indices=True)
    assert len(common) >= 0.9 * len(b["t"])
    np.testing.assert_array_equal(a["ee_position"][ia], b["ee_position"][ib])
    np.testing.assert_array_equal(a["tau"][ia], b["tau"][ib])


@pytest.mark.dds
def test_replaying_and_re_recording_gives_the_same_bytes(recorded_run, procs: Procs, tmp_path) -> None:
    d = domain(12)
    src = recorded_run["bag"]
    in_src = {t: info.count for t, info in BagReader(src).summary.topics.items()}
    again = tmp_path / "again"
    rec = _pnmpc(procs, d, "record", again, "--topics", *sorted(in_src))
    # The recorder subscribes once it sees a publisher; the player waits for the graph to
    # be quiet and every subscriber in it matched before it plays.
    rec.wait_line("waiting for publishers", 60)
    player = _pnmpc(procs, d, "replay", src, "--rate", "2")
    rec.wait_line("recording", 60)
    assert player.wait(timeout=120) == 0, player.stderr
    assert "published" in player.stdout
    # The player has left, its reliable messages acknowledged: once the recorder has flushed as
    # many as the source holds (its metadata.yaml counts them), Ctrl-C loses nothing.
    wait_until(lambda: bag_counts(again) == in_src, timeout=60)
    assert rec.interrupt() == 0, rec.stderr
    # The player plays in log-time order (ties in file order). The source's file order is the
    # recorder's callback order, which on a topic with several publishers (/pnmpc/node_status)
    # can put two messages received microseconds apart the other way round; each topic of the
    # re-recording has one publisher, the player, so its file order is the order played.
    first = defaultdict(list)
    played = sorted(enumerate(_mcap_messages(src)), key=lambda item: (item[1][2], item[0]))
    for _i, (topic, ty, _l, _p, data) in played:
        first[(topic, ty)].append(data)
    second = defaultdict(list)
    for topic, ty, _l, _p, data in _mcap_messages(again):
        second[(topic, ty)].append(data)
    assert set(first) == set(second)
    for key in first:
        assert len(first[key]) == len(second[key]), key
        assert first[key] == second[key], key


@pytest.mark.dds
def test_replaying_sensors_into_a_fresh_controller_reproduces_its_commands(
    recorded_run, procs: Procs, tmp_path
) -> None:
    d = domain(13)
    procs.start(
        [
            sys.executable,
            "-m",
            "pnmpc_ros.node",
            topo.CONTROLLER,
            "--ros-args",
            "--params-file",
            default_config_dir() / "suite.yaml",
            "-p",
            f"{topo.CONTROLLER}:mode:=lockstep",
        ],
        env=ros_env(d),
    )
    answers = tmp_path / "answers"
    rec = _pnmpc(procs, d, "record", answers, "--topics", topo.COMMAND.name)
    rec.wait_line("recording", 60)
    player = procs.run(
        [PNMPC, "replay", recorded_run["bag"], "--topics", *CONTROLLER_INPUTS], env=ros_env(d), timeout=120
    )
    assert player.returncode == 0, player.stderr
    recorded = _commands(recorded_run["bag"])
    # The controller answers each sample as its inputs arrive: once the recorder has flushed an
    # answer for every recorded stamp, Ctrl-C loses nothing.
    wait_until(lambda: _commands(answers).keys() >= recorded.keys(), timeout=60)
    assert rec.interrupt() == 0, rec.stderr
    replayed = _commands(answers)
    assert len(recorded) >= 290
    assert sorted(replayed) == sorted(recorded)
    worst = max(float(np.max(np.abs(replayed[k] - recorded[k]))) for k in recorded)
    assert worst <= 1e-9, worst


@pytest.mark.dds
def test_a_recorder_killed_with_sigkill_leaves_a_bag_that_reads_up_to_its_last_flush(procs: Procs, tmp_path) -> None:
    d = domain(14)
    bag = tmp_path / "killed"
    # position[0] of the k-th message is k, at 500 Hz, for longer than the test lasts
    procs.start([sys.executable, HELPERS / "counter_pub.py", "500", "600"], env=ros_env(d))
    rec = _pnmpc(procs, d, "record", bag, "--topics", "/counter", "--flush-period", "0.25")
    rec.wait_line("recording", 60)
    # Killed mid-stream, some chunks in: once metadata.yaml (rewritten at each flush) counts 1000.
    assert wait_until(lambda: bag_counts(bag).get("/counter", 0) >= 1000, timeout=120), bag_counts(bag)
    flushed = bag_counts(bag)["/counter"]
    rec.send_signal(signal.SIGKILL)
    rec.wait(timeout=10)
    reader = BagReader(bag)
    s = reader.summary
    assert not s.complete
    msgs = list(reader.messages())
    index = [int(_joint_position(m.data)) for m in msgs]
    assert len(index) >= 500
    assert index == list(range(index[0], index[0] + len(index)))  # nothing missing in between
    # At most the chunk being filled is lost: everything flushed before the kill is in the file.
    assert len(msgs) >= flushed
    # metadata.yaml was kept current: it counts what the file holds, up to the last flush, and
    # its times are those of the messages it counts.
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    n = meta["message_count"]
    assert flushed <= n <= len(msgs)
    assert [t["message_count"] for t in meta["topics_with_message_count"]] == [n]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == msgs[0].log_time_ns
    end = meta["starting_time"]["nanoseconds_since_epoch"] + meta["duration"]["nanoseconds"]
    assert end == max(m.log_time_ns for m in msgs[:n])
    r = procs.run([PNMPC, "bag", "info", bag], timeout=60)
    assert r.returncode == 0, r.stderr
    assert "did not finish" in r.stdout, r.stdout


def _joint_position(data: bytes) -> float:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    return deserialize_message(data, JointState).position[0]


# ---- bad input: a clear error, nothing lost ---------------------------------------------------


def _small_bag(path: Path) -> Path:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    w = BagWriter(path)
    w.add_topic("/chatter", "std_msgs/msg/String")
    for k in range(50):
        w.add_message("/chatter", serialize_message(String(data=f"hello {k}")), 10**9 + k * 10**7, 10**9 + k * 10**7)
    w.close()
    return path


def _run_all(procs: Procs, *commands: tuple[str | Path, ...]) -> list[Proc]:
    """``pnmpc`` with each argument list, all at once (each one spends a second importing), finished."""
    env = ros_env(domain(15))
    started = [procs.start([PNMPC, *args], env=env) for args in commands]
    for p in started:
        p.wait(timeout=120)
    return started


@pytest.mark.dds
def test_the_recorder_takes_a_topics_backlog_in_one_callback_not_one_executor_round_per_message(
    procs: Procs, tmp_path
) -> None:
    """Behind its publishers (a recorder on the normal scheduler beside a busy planner), the
    recorder takes what is queued on a topic in the callback of its first message: 250 messages in
    a few executor rounds, in order. One per round, its executor's rounds cost more than the
    messages, and the bag of a split-mode run held a quarter of them."""
    import json

    p = procs.run(
        [sys.executable, HELPERS / "recorder_backlog.py", tmp_path / "bag", "250", "100"],
        env=ros_env(domain(14)),
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    assert got["count"] == 250
    assert got["rounds"] <= 10  # 100 a callback, and the discovery timer's rounds
    assert got["positions"] == [float(i) for i in range(250)]


@pytest.mark.dds
def test_record_refuses_to_overwrite_a_bag_or_to_write_where_it_cannot(procs: Procs, tmp_path) -> None:
    existing = _small_bag(tmp_path / "bag")
    before = {p.name: p.read_bytes() for p in existing.iterdir()}
    afile = tmp_path / "afile"
    afile.write_text("")
    over, missing, in_file, in_proc, start = _run_all(
        procs,
        ("record", existing),
        ("record", tmp_path / "missing" / "bag"),
        ("record", afile / "bag"),
        ("record", "/proc/pnmpc-test-bag"),  # nobody, root included, can make a folder there
        ("start", "--record", existing),
    )
    assert over.returncode == 2
    assert "already exists" in over.stderr
    assert {p.name: p.read_bytes() for p in existing.iterdir()} == before
    assert missing.returncode == 2
    assert "does not exist" in missing.stderr
    assert in_file.returncode == 2, in_file.stderr
    assert "not a folder" in in_file.stderr, in_file.stderr
    assert in_proc.returncode == 2, in_proc.stderr
    assert "cannot create" in in_proc.stderr, in_proc.stderr
    assert start.returncode == 2
    assert "already exists" in start.stderr


def _broken_bags(tmp_path: Path) -> dict[str, Path]:
    """A good bag ("good") and bags broken in every way a reader must name: missing, no metadata,
    a corrupt or non-MCAP file, an unknown version, sqlite storage, an MCAP file of another profile."""
    good = _small_bag(tmp_path / "good")
    (mcap_file,) = good.glob("*.mcap")
    cases = {"good": good}
    cases["missing"] = tmp_path / "nothing"
    notbag = tmp_path / "notbag"
    notbag.mkdir()
    (notbag / "readme.txt").write_text("hi")
    cases["no metadata"] = notbag
    corrupt = shutil.copytree(good, tmp_path / "corrupt")
    (corrupt / mcap_file.name).write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 20)
    cases["corrupt"] = corrupt
    garbage = shutil.copytree(good, tmp_path / "garbage")
    (garbage / mcap_file.name).write_bytes(b"this is not an mcap file at all")
    cases["not mcap"] = garbage
    version = shutil.copytree(good, tmp_path / "version")
    meta = yaml.safe_load((version / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["version"] = 99
    (version / "metadata.yaml").write_text(yaml.safe_dump(meta))
    cases["version"] = version
    sqlite = shutil.copytree(good, tmp_path / "sqlite")
    meta["rosbag2_bagfile_information"].update(version=9, storage_identifier="sqlite3")
    (sqlite / "metadata.yaml").write_text(yaml.safe_dump(meta))
    cases["sqlite"] = sqlite
    other = tmp_path / "other"
    other.mkdir()
    from mcap.writer import Writer

    with open(other / "other_0.mcap", "wb") as f:  # a valid MCAP file, but not in the ros2 profile
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    shutil.copy(good / "metadata.yaml", other / "metadata.yaml")
    meta["rosbag2_bagfile_information"].update(storage_identifier="mcap", relative_file_paths=["other_0.mcap"])
    (other / "metadata.yaml").write_text(yaml.safe_dump(meta))
    cases["not ros2 profile"] = other
    return cases


def _assert_clear_error(r: Proc, path: Path, what: object) -> None:
    assert r.returncode == 2, (what, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, (what, r.stderr)
    assert str(path) in r.stderr, (what, r.stderr)


def test_bag_info_and_plot_reject_broken_bags_with_a_clear_error(procs: Procs, tmp_path) -> None:
    cases = _broken_bags(tmp_path)
    good = cases.pop("good")
    # A file cut short (a crash, a partial copy) is read up to its last whole record.
    (mcap_file,) = good.glob("*.mcap")
    cut = shutil.copytree(good, tmp_path / "cut")
    data = mcap_file.read_bytes()
    (cut / mcap_file.name).write_bytes(data[: len(data) // 2])
    *broken, cut_info, plot = _run_all(
        procs,
        *(("bag", "info", path) for path in cases.values()),
        ("bag", "info", cut),
        ("plot", good, "--out", tmp_path / "plot"),
    )
    for (name, path), r in zip(cases.items(), broken, strict=True):
        _assert_clear_error(r, path, name)
    assert cut_info.returncode == 0, cut_info.stderr
    assert "did not finish" in cut_info.stdout, cut_info.stdout
    assert plot.returncode == 2, plot.stderr
    assert "not a recorded run" in plot.stderr, plot.stderr
    assert not (tmp_path / "plot").exists()


@pytest.mark.dds
def test_replay_rejects_broken_bags_and_bad_options_with_a_clear_error(procs: Procs, tmp_path) -> None:
    cases = _broken_bags(tmp_path)
    good = cases.pop("good")
    # Bad options name themselves.
    options = (
        (("--rate", "0"), "--rate"),
        (("--topics", "/nope"), "/nope"),
        (("--start", "99"), "--start"),
        (("--rate", "fast"), "--rate"),
    )
    *broken, rate0, nope, late, fast = _run_all(
        procs,
        *(("replay", path, "--wait", "0") for path in cases.values()),
        *(("replay", good, *args) for args, _text in options),
    )
    for (name, path), r in zip(cases.items(), broken, strict=True):
        _assert_clear_error(r, path, name)
    for (args, text), r in zip(options, (rate0, nope, late, fast), strict=True):
        assert r.returncode == 2, (args, r.stderr)
        assert text in r.stderr, (args, r.stderr)
        assert "Traceback" not in r.stderr, (args, r.stderr)


def test_the_bag_writer_refuses_an_unknown_compression(tmp_path) -> None:
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path / "b", compression="gzip")
    assert not (tmp_path / "b").exists()


@pytest.mark.dds
def test_replay_from_a_start_time_with_its_own_clock(procs: Procs, tmp_path) -> None:
    """``--start 0.25`` skips the first quarter second of the bag; ``--clock 100`` publishes the
    bag's time on /clock, from there on, rising. The subscriber runs before the player starts,
    and gets every message."""
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    d = domain(16)
    good = _small_bag(tmp_path / "good")  # 50 messages, 10 ms apart, from t = 1 s
    out = tmp_path / "got.json"
    probe = procs.start(
        [
            sys.executable,
            HELPERS / "sub_probe.py",
            out,
            "/chatter=std_msgs/msg/String=reliable",
            "/clock=rosgraph_msgs/msg/Clock=best_effort",
        ],
        env=ros_env(d),
    )
    probe.wait_line("subscribed", 60)
    r = procs.run([PNMPC, "replay", good, "--start", "0.25", "--clock", "100"], env=ros_env(d), timeout=60)
    assert r.returncode == 0, r.stderr
    # The player left once the probe had acknowledged every /chatter message; at Ctrl-C the
    # probe takes what it has not taken yet, then writes.
    assert probe.interrupt() == 0, probe.stderr
    got = json.loads(out.read_text())
    chatter = [deserialize_message(bytes.fromhex(h), String).data for h in got["/chatter"]]
    assert chatter == [f"hello {k}" for k in range(25, 50)]
    clocks = (deserialize_message(bytes.fromhex(h), Clock).clock for h in got["/clock"])
    ns = [c.sec * 10**9 + c.nanosec for c in clocks]
    assert len(ns) >= 10
    assert ns == sorted(ns)
    assert ns[0] >= 10**9 + 250 * 10**6
    assert ns[-1] <= 10**9 + 600 * 10**6


def _status_msg(node: str, sent_ns: int, counts: dict[str, int]) -> bytes:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    values = [KeyValue(key=topo.NODE_STATUS_SENT_AT, value=str(sent_ns))]
    values += [KeyValue(key=f"published {t}", value=str(n)) for t, n in counts.items()]
    return serialize_message(DiagnosticArray(status=[DiagnosticStatus(name=node, values=values)]))


def test_the_recording_check_counts_what_a_bag_lacks_of_what_the_nodes_reported(tmp_path) -> None:
    """pnmpc_ros.bag.completeness on a bag written here: 10 joint states published, 7 recorded;
    a topic two nodes report (which writer a message came from is not in the bag) and
    /plant/diagnostics (reported from before the recorder) are left out."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from pnmpc_ros.bag.completeness import completeness, summary_line

    w = BagWriter(tmp_path / "bag")
    for t in (topo.JOINT_STATES, topo.DIAGNOSTICS, topo.PLANT_DIAGNOSTICS, topo.NODE_STATUS):
        w.add_topic(t.name, t.type)
    js = serialize_message(JointState(name=["j"], position=[0.0]))
    t0 = 10**18
    for k in (0, 1, 2, 4, 5, 7, 8, 11):  # 3, 6, 9 lost; 11 comes after the report
        w.add_message(topo.JOINT_STATES.name, js, t0 + k, t0 + k)
    plant = {topo.JOINT_STATES.name: 10, topo.DIAGNOSTICS.name: 4, topo.PLANT_DIAGNOSTICS.name: 9}
    w.add_message(topo.NODE_STATUS.name, _status_msg(topo.PLANT, t0 + 2, {topo.JOINT_STATES.name: 3}), t0 + 3, t0 + 3)
    w.add_message(topo.NODE_STATUS.name, _status_msg(topo.PLANT, t0 + 9, plant), t0 + 12, t0 + 12)
    ctl = {topo.DIAGNOSTICS.name: 5}
    w.add_message(topo.NODE_STATUS.name, _status_msg(topo.CONTROLLER, t0 + 9, ctl), t0 + 13, t0 + 13)
    w.close()
    rows = completeness(tmp_path / "bag")
    assert [(r.node, r.topic, r.published, r.recorded, r.lost) for r in rows] == [
        (topo.PLANT, topo.JOINT_STATES.name, 10, 7, 3)
    ]
    line, lost = summary_line(rows)
    assert lost
    expected = f"the bag lacks 3 of the 10 messages the nodes reported publishing ({topo.JOINT_STATES.name} 7 of 10)"
    assert line == expected
    # The start script's own newer reports take the place of the bag's.
    rows = completeness(tmp_path / "bag", {topo.PLANT: (t0 + 11, {topo.JOINT_STATES.name: 12})})
    assert [(r.published, r.recorded) for r in rows] == [(12, 8)]
    assert summary_line([]) == ("no node status to check the bag against", False)
