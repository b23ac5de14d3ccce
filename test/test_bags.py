"""rosbag2 MCAP bags: recorded from the running suite over real DDS, read back with the mcap
library and with rosbags (a second, independent implementation), replayed and re-recorded,
and replayed into a fresh controller. Every test has a ROS_DOMAIN_ID of its own."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ros_env, wait_line
from mcap.reader import make_reader

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy)
from pnmpc_ros.bag import BagError, BagReader, BagWriter
from pnmpc_ros.wiring import topology as topo

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
HELPERS = Path(__file__).parent / "helpers"
DOMAIN = 160 + os.getpid() % 30  # and up to DOMAIN + 4: ROS domains end at 232


_env = ros_env


def _pnmpc(domain: int, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([PNMPC, *args], env=_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, stdin=subprocess.DEVNULL)  # fmt: skip


_wait_line = wait_line


def _interrupt(proc: subprocess.Popen[str], timeout: float = 30) -> tuple[int, str, str]:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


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
        return [(ch.topic, sch.name, m.log_time, m.publish_time, m.data)
                for sch, ch, m in make_reader(f).iter_messages(log_time_order=False)]  # fmt: skip


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """0.6 s of the paper scenario across the nodes, lockstep, recorded to a bag (and to --out)."""
    tmp = tmp_path_factory.mktemp("bags")
    bag, out = tmp / "run", tmp / "out"
    p = _pnmpc(DOMAIN, "start", "--duration", "0.6", "--domain-id", str(DOMAIN), "--localhost-only", "--quiet",
               "--record", str(bag), "--out", str(out))  # fmt: skip
    stdout, stderr = p.communicate(timeout=180)
    assert p.returncode == 0, stderr
    return {"bag": bag, "out": out, "stdout": stdout, "tmp": tmp}


def test_recorded_bag_is_what_ros2_bag_record_writes(recorded_run) -> None:
    bag = recorded_run["bag"]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == [f"{bag.name}_0.mcap"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    for name in (topo.JOINT_STATES.name, topo.COMMAND.name, topo.REFERENCE_TOPIC.name, topo.ROBOT_DESCRIPTION.name):
        meta = topics[name]["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        qos = meta["offered_qos_profiles"]
        assert isinstance(qos, list) and qos[0]["reliability"] == "reliable"
    assert topics[topo.ROBOT_DESCRIPTION.name]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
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
            assert schema.encoding == "ros2msg" and schema.name == topics[ch.topic]["topic_metadata"]["type"]
        js = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/JointState")
        assert "\nMSG: std_msgs/Header\n" in js.data.decode() and "\nMSG: builtin_interfaces/Time\n" in js.data.decode()
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == {name: t["message_count"] for name, t in topics.items()}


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
    reports = [(pub, msg) for (topic, _ty, _l, pub, _d), msg in
               zip(raw, _decoded_in_file_order(bag, raw)) if topic == topo.NODE_STATUS.name]  # fmt: skip
    last: dict[str, tuple[int, dict[str, int]]] = {}
    for pub, msg in reports:
        st = msg.status[0]
        last[st.name] = (pub, {kv.key.removeprefix("published "): int(kv.value) for kv in st.values})
    assert set(last) == set(topo.NODES)
    checked = 0
    for node, (t_report, counts) in last.items():
        for topic, n in counts.items():
            if topic == topo.PLANT_DIAGNOSTICS.name:
                continue  # the plant reports from start-up, before the recorder has subscribed
            in_bag = sum(1 for t in publish_times[topic] if t < t_report)
            assert in_bag == n, (node, topic, n, in_bag)
            checked += n
    assert checked > 1000


def _decoded_in_file_order(bag: Path, raw: list) -> list:
    from rclpy.serialization import deserialize_message

    from pnmpc_ros.bag.types import message_class

    return [deserialize_message(d, message_class(ty)) if t == topo.NODE_STATUS.name else None
            for t, ty, _l, _p, d in raw]  # fmt: skip


def test_bag_info_lists_every_topic_with_its_count(recorded_run) -> None:
    r = subprocess.run([PNMPC, "bag", "info", str(recorded_run["bag"]), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    counts = defaultdict(int)
    for topic, *_ in _mcap_messages(recorded_run["bag"]):
        counts[topic] += 1
    assert info["complete"] is True
    assert {n: t["count"] for n, t in info["topics"].items()} == counts
    assert 0.5 < info["duration_s"] < 60
    text = subprocess.run([PNMPC, "bag", "info", str(recorded_run["bag"])], capture_output=True, text=True).stdout
    assert "sensor_msgs/msg/JointState" in text and "Complete:     yes" in text


def test_plot_from_the_bag_gives_the_same_run_as_the_start_script(recorded_run, tmp_path) -> None:
    out = tmp_path / "plot"
    r = subprocess.run([PNMPC, "plot", str(recorded_run["bag"]), "--out", str(out)], capture_output=True, text=True)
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


def test_replaying_and_re_recording_gives_the_same_bytes(recorded_run, tmp_path) -> None:
    domain = DOMAIN + 1
    src = recorded_run["bag"]
    topics = sorted(BagReader(src).summary.topics)
    again = tmp_path / "again"
    rec = _pnmpc(domain, "record", str(again), "--topics", *topics)
    player = None
    try:
        # The recorder subscribes once it sees a publisher; the player waits for the graph to
        # be quiet and every subscriber in it matched before it plays.
        _wait_line(rec, "waiting for publishers", 60)
        player = _pnmpc(domain, "replay", str(src), "--rate", "2")
        _wait_line(rec, "recording", 60)
        out, err = player.communicate(timeout=120)
        assert player.returncode == 0, err
        assert "published" in out
        time.sleep(0.5)
        code, _, err = _interrupt(rec)
        assert code == 0, err
    finally:
        for p in (rec, player):
            if p is not None and p.poll() is None:
                p.kill()
    first = defaultdict(list)
    for topic, ty, _l, _p, data in _mcap_messages(src):
        first[(topic, ty)].append(data)
    second = defaultdict(list)
    for topic, ty, _l, _p, data in _mcap_messages(again):
        second[(topic, ty)].append(data)
    assert set(first) == set(second)
    for key in first:
        assert len(first[key]) == len(second[key]), key
        assert first[key] == second[key], key


def test_replaying_sensors_into_a_fresh_controller_reproduces_its_commands(recorded_run, tmp_path) -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from pnmpc_core.description import default_config_dir

    domain = DOMAIN + 2
    ctl = subprocess.Popen([sys.executable, "-m", "pnmpc_ros.node", topo.CONTROLLER, "--ros-args", "--params-file",
                            str(default_config_dir() / "suite.yaml"), "-p", f"{topo.CONTROLLER}:mode:=lockstep"],
                           env=_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    answers = tmp_path / "answers"
    rec = _pnmpc(domain, "record", str(answers), "--topics", topo.COMMAND.name)
    try:
        _wait_line(rec, "recording", 60)
        inputs = [topo.JOINT_STATES.name, topo.BASE_ODOM.name, topo.MODEL_OUTPUT.name, topo.REFERENCE_TOPIC.name]
        player = _pnmpc(domain, "replay", str(recorded_run["bag"]), "--topics", *inputs)
        out, err = player.communicate(timeout=120)
        assert player.returncode == 0, err
        time.sleep(1.0)
        code, _, err = _interrupt(rec)
        assert code == 0, err
    finally:
        for p in (ctl, rec):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()

    def commands(bag: Path) -> dict[int, np.ndarray]:
        cmds: dict[int, np.ndarray] = {}
        for topic, _ty, _l, _p, data in _mcap_messages(bag):
            if topic == topo.COMMAND.name:
                msg = deserialize_message(data, JointState)
                cmds.setdefault(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, np.array(msg.effort))
        return cmds

    recorded, replayed = commands(recorded_run["bag"]), commands(answers)
    assert len(recorded) >= 290
    assert sorted(replayed) == sorted(recorded)
    worst = max(float(np.max(np.abs(replayed[k] - recorded[k]))) for k in recorded)
    assert worst <= 1e-9, worst


def test_a_recorder_killed_with_sigkill_leaves_a_bag_that_reads(tmp_path) -> None:
    domain = DOMAIN + 3
    bag = tmp_path / "killed"
    pub = subprocess.Popen([sys.executable, str(HELPERS / "counter_pub.py"), "500", "30"], env=_env(domain),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    rec = _pnmpc(domain, "record", str(bag), "--topics", "/counter", "--flush-period", "0.25")
    try:
        _wait_line(rec, "recording", 60)
        time.sleep(3.0)
        rec.send_signal(signal.SIGKILL)
        t_kill = time.time_ns()
        rec.wait(timeout=10)
    finally:
        pub.kill()
        if rec.poll() is None:
            rec.kill()
    reader = BagReader(bag)
    s = reader.summary
    assert not s.complete
    msgs = list(reader.messages())
    index = [int(_joint_position(m.data)) for m in msgs]
    assert len(index) >= 500  # 3 s at 500 Hz, less what the last (unflushed) chunk held
    assert index == list(range(index[0], index[0] + len(index)))  # nothing missing in between
    # At most the chunk being filled is lost: the flush period is 0.25 s.
    assert (t_kill - msgs[-1].log_time_ns) * 1e-9 < 0.25 + 0.5
    # metadata.yaml was kept current: it counts what the file holds, up to the last flush.
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert 0 < meta["message_count"] <= len(msgs)
    r = subprocess.run([PNMPC, "bag", "info", str(bag)], capture_output=True, text=True)
    assert r.returncode == 0 and "did not finish" in r.stdout, r.stderr


def _joint_position(data: bytes) -> float:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    return deserialize_message(data, JointState).position[0]


# ---- bad input: a clear error, nothing lost ---------------------------------------------------


def _small_bag(path: Path) -> Path:
    w = BagWriter(path)
    w.add_topic("/chatter", "std_msgs/msg/String")
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    for k in range(50):
        w.add_message("/chatter", serialize_message(String(data=f"hello {k}")), 10**9 + k * 10**7, 10**9 + k * 10**7)
    w.close()
    return path


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PNMPC, *args], capture_output=True, text=True, env=_env(DOMAIN + 4), timeout=60)


def test_record_refuses_to_overwrite_a_bag_or_to_write_where_it_cannot(tmp_path) -> None:
    existing = _small_bag(tmp_path / "bag")
    before = {p.name: p.read_bytes() for p in existing.iterdir()}
    r = _run("record", str(existing))
    assert r.returncode == 2 and "already exists" in r.stderr
    assert {p.name: p.read_bytes() for p in existing.iterdir()} == before
    r = _run("record", str(tmp_path / "missing" / "bag"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    afile = tmp_path / "afile"
    afile.write_text("")
    r = _run("record", str(afile / "bag"))
    assert r.returncode == 2 and "not a folder" in r.stderr, r.stderr
    r = _run("record", "/proc/pnmpc-test-bag")  # nobody, root included, can make a folder there
    assert r.returncode == 2 and "cannot create" in r.stderr, r.stderr
    r = _run("start", "--record", str(existing))
    assert r.returncode == 2 and "already exists" in r.stderr


def test_replay_and_info_reject_broken_bags_with_a_clear_error(tmp_path) -> None:
    good = _small_bag(tmp_path / "good")
    (mcap_file,) = good.glob("*.mcap")
    data = mcap_file.read_bytes()
    cases = {}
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
    for name, path in cases.items():
        for cmd in (("bag", "info", str(path)), ("replay", str(path), "--wait", "0")):
            r = _run(*cmd)
            assert r.returncode == 2, (name, cmd, r.stdout, r.stderr)
            assert "Traceback" not in r.stderr, (name, cmd, r.stderr)
            assert str(path) in r.stderr, (name, cmd, r.stderr)
    # A file cut short (a crash, a partial copy) is read up to its last whole record.
    cut = shutil.copytree(good, tmp_path / "cut")
    (cut / mcap_file.name).write_bytes(data[: len(data) // 2])
    r = _run("bag", "info", str(cut))
    assert r.returncode == 0 and "did not finish" in r.stdout, r.stderr
    # Bad options name themselves.
    for args, text in ((("--rate", "0"), "--rate"), (("--topics", "/nope"), "/nope"), (("--start", "99"), "--start"),
                       (("--rate", "fast"), "--rate")):  # fmt: skip
        r = _run("replay", str(good), *args)
        assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
    r = _run("plot", str(good), "--out", str(tmp_path / "plot"))
    assert r.returncode == 2 and "not a recorded run" in r.stderr, r.stderr
    assert not (tmp_path / "plot").exists()


def test_the_bag_writer_refuses_an_unknown_compression(tmp_path) -> None:
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path / "b", compression="gzip")
    assert not (tmp_path / "b").exists()


def test_replay_from_a_start_time_with_its_own_clock(tmp_path) -> None:
    """``--start 0.25`` skips the first quarter second of the bag; ``--clock 100`` publishes the
    bag's time on /clock, from there on, rising. The subscriber runs before the player starts,
    and gets every message."""
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    domain = DOMAIN + 4
    good = _small_bag(tmp_path / "good")  # 50 messages, 10 ms apart, from t = 1 s
    out = tmp_path / "got.json"
    probe = subprocess.Popen([sys.executable, str(HELPERS / "sub_probe.py"), str(out),
                              "/chatter=std_msgs/msg/String=reliable", "/clock=rosgraph_msgs/msg/Clock=best_effort"],
                             env=_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        _wait_line(probe, "subscribed", 60)
        r = subprocess.run([PNMPC, "replay", str(good), "--start", "0.25", "--clock", "100"], env=_env(domain),
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert r.returncode == 0, r.stderr
        time.sleep(0.3)
        code, _, err = _interrupt(probe)
        assert code == 0, err
    finally:
        if probe.poll() is None:
            probe.kill()
    got = json.loads(out.read_text())
    chatter = [deserialize_message(bytes.fromhex(h), String).data for h in got["/chatter"]]
    assert chatter == [f"hello {k}" for k in range(25, 50)]
    ns = [(c.sec * 10**9 + c.nanosec) for c in (deserialize_message(bytes.fromhex(h), Clock).clock for h in got["/clock"])]
    assert len(ns) >= 10 and ns == sorted(ns)
    assert 10**9 + 250 * 10**6 <= ns[0] and ns[-1] <= 10**9 + 600 * 10**6
