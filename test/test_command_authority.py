"""Command authority (pnmpc_ros/wiring/authority.py): the controller signs its commands with the
run's key; the plant and the process model take only those. Plain Python; the intruder over DDS
is in test_start_faults.py."""

from __future__ import annotations

import numpy as np
import pytest

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy loads its types)
from pnmpc_ros.errors import SuiteError
from pnmpc_ros.start.script import command_key
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.authority import KEY_VAR, CommandAuthority, new_key

pytestmark = pytest.mark.faults


@pytest.fixture
def command(model) -> object:
    return m.command_msg(model.layout, 2_000_000, np.linspace(-1.0, 1.0, model.layout.n_v))


def test_a_signed_command_verifies_and_keeps_its_frame(command) -> None:
    auth = CommandAuthority(bytes.fromhex(new_key()))
    auth.sign(command)
    assert command.header.frame_id.startswith(topo.BASE_FRAME + "#mac=")
    assert auth.verify(command) == ""
    auth.sign(command)  # signing again replaces the code
    assert command.header.frame_id.count("#mac=") == 1
    assert auth.verify(command) == ""


@pytest.mark.parametrize("change", ["effort", "stamp", "name", "key", "unsigned", "short code"])
def test_a_command_altered_unsigned_or_signed_with_another_key_is_refused(command, change: str) -> None:
    auth = CommandAuthority(bytes.fromhex(new_key()))
    auth.sign(command)
    if change == "effort":
        effort = list(command.effort)
        effort[3] = np.nextafter(effort[3], 2.0)  # one ulp
        command.effort = effort
    elif change == "stamp":
        command.header.stamp.nanosec += 1
    elif change == "name":
        command.name = [*command.name[1:], command.name[0]]
    elif change == "key":
        auth = CommandAuthority(bytes.fromhex(new_key()))
    elif change == "unsigned":
        command.header.frame_id = topo.BASE_FRAME
    else:
        command.header.frame_id = command.header.frame_id[:-1]
    why = auth.verify(command)
    assert why == ("not signed" if change == "unsigned" else "signed with another key, or altered")


@pytest.mark.parametrize("change", ["none", "du", "bias", "time", "point", "topic"])
def test_a_plan_verifies_only_as_signed_for_its_topic(model, change: str) -> None:
    """Split mode's plans are signed like commands: every value and time of every point, and the
    topic (a code made for /pnmpc/command or /servo/command is no good on /pnmpc/plan)."""
    from pnmpc_core.plan import Plan

    n = model.layout.n_task
    plan = Plan(t=0.01, sample_time_s=0.002, blocking=(1, 3, 6), du=np.full((3, n), 0.01), a_b=np.zeros(n))
    auth = CommandAuthority(bytes.fromhex(new_key()))
    msg = auth.sign(m.plan_msg(model.layout, plan), topo.PLAN.name)
    topic = topo.PLAN.name
    if change == "du":
        msg.points[2].effort = [np.nextafter(msg.points[2].effort[0], 1.0), *msg.points[2].effort[1:]]
    elif change == "bias":
        msg.points[0].accelerations = [*msg.points[0].accelerations[:-1], 1e-9]
    elif change == "time":
        msg.points[1].time_from_start.nanosec += 2_000_000
    elif change == "point":
        msg.points = msg.points[:-1]
    elif change == "topic":
        topic = topo.SERVO_COMMAND.name
    assert msg.header.frame_id.startswith(topo.WORLD_FRAME + "#mac=")
    assert auth.verify(msg, topic) == ("" if change == "none" else "signed with another key, or altered")


def test_without_a_key_nothing_is_signed_and_everything_passes(command) -> None:
    auth = CommandAuthority.from_env({})
    assert not auth.enabled
    auth.sign(command)
    assert command.header.frame_id == topo.BASE_FRAME
    assert auth.verify(command) == ""


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("zz" * 32, "not a hexadecimal key"),
        ("ab" * 8 + "a", "not a hexadecimal key"),
        ("ab" * 8 + "c", "not a hexadecimal key"),
        ("ab" * 15, "a key of 15 bytes; at least 16"),
    ],
)
def test_a_bad_key_is_refused_naming_the_variable(value: str, message: str) -> None:
    with pytest.raises(SuiteError, match=f"{KEY_VAR}: {message}"):
        CommandAuthority.from_env({KEY_VAR: value})


def test_the_start_script_makes_a_key_only_when_it_runs_every_node_that_signs_or_checks() -> None:
    key, warning = command_key(list(topo.NODES), {})
    assert len(bytes.fromhex(key)) == 32
    assert warning == ""
    assert command_key(list(topo.NODES), {})[0] != key  # a new one per run
    given = new_key()
    assert command_key([topo.PLANT], {KEY_VAR: given}) == (given, "")
    key, warning = command_key([topo.PLANT, topo.PROCESS, topo.KINEMATICS], {})
    assert key == ""
    assert "commands are not authenticated" in warning
    assert KEY_VAR in warning
    assert command_key([topo.KINEMATICS, topo.REFERENCE], {}) == ("", "")
    with pytest.raises(SuiteError, match=KEY_VAR):
        command_key(list(topo.NODES), {KEY_VAR: "not hex"})
