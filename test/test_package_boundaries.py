"""Package boundaries: the core is pure math, and the ROS wheels work without a setup file."""

from __future__ import annotations

import ast
import os
import sys
from pathlib import Path

import pytest

from conftest import Procs, domain

SRC = Path(__file__).resolve().parents[1] / "src"
ROS_MODULES = ("rclpy", "rosidl", "rcl_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs", "builtin_interfaces")


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_pnmpc_core_source_imports_nothing_from_ros() -> None:
    for path in (SRC / "pnmpc_core").rglob("*.py"):
        bad = _imports(path) & set(ROS_MODULES)
        assert not bad, f"{path} imports {bad}"


def test_importing_the_core_and_plant_loads_no_ros_module(procs: Procs) -> None:
    code = (
        "import sys, pkgutil, importlib, pnmpc_core, plant_sim\n"
        "for pkg in (pnmpc_core, plant_sim):\n"
        "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "        importlib.import_module(m.name)\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {ROS_MODULES!r}]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    r = procs.run([sys.executable, "-c", code], timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.dds
def test_ros_wheels_work_without_sourcing_a_setup_file(procs: Procs, tmp_path) -> None:
    """In an environment with no ROS variables, importing pnmpc_ros makes the ament index usable."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT", "ROS_", "RMW_", "COLCON"))}
    env["ROS_DOMAIN_ID"] = str(domain(18))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    code = (
        "import pnmpc_ros, os\n"
        "from ament_index_python.packages import get_package_share_directory\n"
        "print(get_package_share_directory('sensor_msgs'))\n"
        "import rclpy\n"
        "from rclpy.utilities import get_rmw_implementation_identifier\n"
        "from sensor_msgs.msg import JointState\n"
        "rclpy.init(); n = rclpy.create_node('env_probe'); n.create_publisher(JointState, 'probe', 1)\n"
        "print(get_rmw_implementation_identifier()); n.destroy_node(); rclpy.shutdown()\n"
    )
    r = procs.run([sys.executable, "-c", code], env=env, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split()
    assert lines[0].endswith("share/sensor_msgs")
    assert lines[-1] == "rmw_fastrtps_cpp"


def test_topics_doc_matches_the_topology() -> None:
    from pnmpc_ros.wiring.docs import render_topics as render

    doc = Path(__file__).resolve().parents[1] / "docs" / "topics.md"
    assert doc.read_text() == render(), "regenerate: python -m pnmpc_ros.wiring.docs topics > docs/topics.md"


@pytest.mark.dds
def test_every_process_of_ours_gets_the_suites_fast_dds_profile_unless_it_names_one_of_its_own(
    procs: Procs, tmp_path
) -> None:
    """The profile shortens Fast DDS's discovery announcements to 0.5 s (scripts/bench_discovery.py):
    Fast DDS loads it without a complaint, and a user's own profile file is left to them."""
    import xml.etree.ElementTree as ET

    from pnmpc_ros.ros_env import FASTDDS_PROFILE, PROFILE_VARIABLES

    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    period = ET.parse(FASTDDS_PROFILE).find(".//f:participant//f:leaseAnnouncement", ns)
    assert period is not None
    assert (period.findtext("f:sec", namespaces=ns), period.findtext("f:nanosec", namespaces=ns)) == ("0", "500000000")
    own = tmp_path / "mine.xml"
    own.write_text(FASTDDS_PROFILE.read_text().replace("pnmpc_participant", "users_own"))
    env = {k: v for k, v in os.environ.items() if k not in PROFILE_VARIABLES}
    env.update(ROS_DOMAIN_ID=str(domain(18)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    code = (
        "import os, pnmpc_ros, rclpy\n"
        f"print(os.environ[{PROFILE_VARIABLES[0]!r}])\n"
        "rclpy.init(); n = rclpy.create_node('profile_probe'); n.destroy_node(); rclpy.shutdown()\n"
    )
    for extra, expected in (({}, FASTDDS_PROFILE), ({PROFILE_VARIABLES[0]: str(own)}, own)):
        r = procs.run([sys.executable, "-c", code], env={**env, **extra}, cwd=tmp_path, timeout=120)
        assert r.returncode == 0, r.stderr
        assert Path(r.stdout.split()[0]) == expected
        assert "XMLPARSER" not in r.stderr, r.stderr


#: Two processes of ours, each publishing and reading one topic until each has heard the other and
#: knows the other has heard it; each prints the Fast DDS shared-memory ports it has mapped (its own
#: listening ports, and the ports of those it sends to).
_PORT_PROBE = """
import faulthandler, sys, time
# A probe once ran past the test's 120 s in CI with nothing on stderr (not reproduced): a hang
# anywhere now ends it with every thread's stack on stderr, and each stage says it was reached.
faulthandler.dump_traceback_later(100, exit=True)
import pnmpc_ros, rclpy
from std_msgs.msg import String
me = sys.argv[1]
rclpy.init(); n = rclpy.create_node('port_probe_' + me)
print('started', file=sys.stderr, flush=True)
heard = {}  # who -> whether it has heard both of us
n.create_subscription(String, 'port_probe', lambda m: heard.__setitem__(*m.data.split()), 10)
p = n.create_publisher(String, 'port_probe', 10)
say = lambda: p.publish(String(data=me + (' 1' if len(heard) == 2 else ' 0')))
def run(until, done=lambda: False):
    # Paced: spin_once returns at once while a message waits, so an unpaced loop floods its
    # own reader's history (depth 10) with its own messages and pushes the other's out.
    next_say = 0.0
    while time.monotonic() < until and not done():
        if time.monotonic() >= next_say:
            say(); next_say = time.monotonic() + 0.05
        rclpy.spin_once(n, timeout_sec=0.01)
# Two phases, so that neither leaves before the other has heard it: run until both have
# heard both, then say so a while longer for the other's sake.
run(time.monotonic() + 60, lambda: len(heard) == 2 and all(v == '1' for v in heard.values()))
run(time.monotonic() + 1.0)
ports = sorted({l.split()[-1] for l in open('/proc/self/maps') if '/fastrtps_port' in l})
print(' '.join(sorted(heard)), '|', ' '.join(ports), flush=True)
print('heard', ' '.join(sorted(heard)) or 'nobody', '; tearing down', file=sys.stderr, flush=True)
n.destroy_node(); rclpy.shutdown()
print('done', file=sys.stderr, flush=True)
"""


@pytest.mark.dds
def test_user_data_between_processes_of_ours_goes_over_udp_so_no_shared_memory_port_is_opened(
    procs: Procs, tmp_path
) -> None:
    """Opening a shared-memory port, Fast DDS can sleep 333 ms in its port check holding the
    participant's send lock, which froze the plant's publishes (docs/performance.md, "User data
    over UDP"). With the suite's profile two of our processes hear each other with no such port
    mapped; with the same profile less its UDP locator list (Fast DDS's default transports, the
    control) they map several."""
    from pnmpc_ros.ros_env import FASTDDS_PROFILE, PROFILE_VARIABLES

    text = FASTDDS_PROFILE.read_text()
    start, end = text.index("<defaultUnicastLocatorList>"), text.index("</defaultUnicastLocatorList>")
    control = tmp_path / "shared_memory.xml"
    control.write_text(text[:start] + text[end + len("</defaultUnicastLocatorList>") :])
    env = {k: v for k, v in os.environ.items() if k not in PROFILE_VARIABLES}
    env.update(ROS_DOMAIN_ID=str(domain(18)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    mapped = {}
    for name, extra in (("suite", {}), ("control", {PROFILE_VARIABLES[0]: str(control)})):
        pair = [
            procs.start([sys.executable, "-c", _PORT_PROBE, who], env={**env, **extra}, cwd=tmp_path) for who in "ab"
        ]
        outs = []
        for p in pair:
            p.wait(120)
            assert p.returncode == 0, (name, p.stdout, p.stderr)
            assert "XMLPARSER" not in p.stderr, p.stderr
            heard, ports = p.stdout.strip().split("|")
            assert heard.split() == ["a", "b"], f"{name}: {p.stdout}"
            outs.append(ports.split())
        mapped[name] = outs
    assert mapped["suite"] == [[], []], mapped["suite"]
    assert all(len(ports) >= 2 for ports in mapped["control"]), mapped["control"]
