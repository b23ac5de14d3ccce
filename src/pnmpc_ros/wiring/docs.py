"""The wiring, rendered: the topology as docs/topics.md and the parameter schemas as
docs/parameters.md (``python -m pnmpc_ros.wiring.docs topics|parameters > docs/....md``); tests
check that both files match what they render."""

from __future__ import annotations

import sys

from ..nodes.parameters import Param
from . import topology as topo


def render_topics() -> str:
    lines = [
        "# Nodes and topics",
        "",
        "Generated from `src/pnmpc_ros/wiring/topology.py` (`python -m pnmpc_ros.wiring.docs topics >",
        "docs/topics.md`); a test checks that this file matches it. Every type is a standard one of ROS 2",
        "common_interfaces.",
        "",
        "## Nodes",
        "",
        "| node | role (the paper's CSCI) |",
        "|---|---|",
        f"| `{topo.PLANT}` | the robot and spacecraft plant (MuJoCo): actuators in, sensors and `/clock` out |",
        (
            f"| `{topo.PROCESS}` | the process model of Fig. 2B: nominal dynamics driven by the same commands, "
            "bias d = y - y_m |"
        ),
        f"| `{topo.KINEMATICS}` | forward kinematics, Jacobian and Jacobian rate; the URDF and the markers |",
        f"| `{topo.CONTROLLER}` | the PNMPC (or PNMPC1, NMPC, the passivity law) |",
        f"| `{topo.REFERENCE}` | the eq 23 reference, in windows sent ahead |",
        "",
        "## Topics",
        "",
        "| topic | type | publisher | subscribers | rate | QoS | content |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in topo.all_topics():
        subs = ", ".join(f"`{s}`" for s in t.subscribers) or "(users, recorder)"
        lines.append(
            f"| `{t.name}` | `{t.type}` | `{t.publisher}` | {subs} | {t.rate} | {t.qos_name} | {t.description} |"
        )
    lines += [
        "",
        "The start scripts' own topic (not in every run: only when a start script stops its nodes):",
        "",
        "| topic | type | publisher | subscribers | rate | QoS | content |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in topo.START_SCRIPT_TOPICS:
        subs = ", ".join(f"`{s}`" for s in t.subscribers)
        lines.append(
            f"| `{t.name}` | `{t.type}` | `{t.publisher}` | {subs} | {t.rate} | {t.qos_name} | {t.description} |"
        )
    lines += [
        "",
        "## Split mode (`pnmpc start --mode realtime --servo`)",
        "",
        "The MPC/MRT split of OCS2. The controller solves at its own rate, as fast as it can (each",
        "time on the newest sample), and publishes its plan instead of a command. The servo",
        "(`pnmpc_core.servo`) runs inside `plant_simulator`, at every tick: F_s(x) + du_plan(t) at the",
        "measured state, clipped to the actuator limits and projected onto the passivity constraint",
        "(eq 15), so that no DDS hop lies between a sample and its actuation and the constraint holds at",
        "the loop rate. A plan older than its horizon gives F_s alone, counted. The process model takes",
        "the servo's torque from `/servo/command`. The servo needs mu_r at every tick, so it evaluates",
        "controller_config's reference itself, and the controller takes the same one rather than the",
        "windows of `/reference/trajectory` (which still go out, for everyone else): the two agree, and",
        "a window late on a loaded machine cannot leave the controller without a plan. These topics",
        "replace `/pnmpc/command`:",
        "",
        "| topic | type | publisher | subscribers | rate | QoS | content |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in topo.SPLIT_TOPICS:
        subs = ", ".join(f"`{s}`" for s in t.subscribers) or "(users, recorder)"
        lines.append(
            f"| `{t.name}` | `{t.type}` | `{t.publisher}` | {subs} | {t.rate} | {t.qos_name} | {t.description} |"
        )
    lines += [
        "",
        "## The loop",
        "",
        "```",
        "  plant_simulator --/joint_states, /base/odom----------------------------------------+",
        "   ^  |  |                                                                            v",
        "   |  |  +--/joint_states, /base/odom--> process_model --/process_model/output--> pnmpc_controller",
        "   |  |                                      ^  (y_m(k+1), a sample ahead)   ^        |",
        "   |  +--/clock (every 10th sample)--> reference_generator --/reference/trajectory  |",
        "   |  +--/joint_states, /base/odom--> kinematics --> /task/*, /robot_markers        |",
        "   +--------------------------------------------- /pnmpc/command <-------------------+",
        "```",
        "",
        "Samples are matched by header stamp (simulation time in nanoseconds). In `lockstep` mode the",
        "plant advances one sample only when the command stamped with its current sample has arrived,",
        "and re-sends the sample every 0.2 s if nobody answers (a late joiner); the other nodes re-send",
        "their outputs for a repeated sample instead of recomputing them. In `realtime` mode the plant",
        "ticks at the sample rate on the wall clock and counts late commands.",
        "",
        "`/pnmpc/command` goes to the plant and to the process model. The loop's critical path is two",
        "hops: the state to the controller, the command back. The",
        "process model predicts y_m(k+1) as soon as the command of sample k is in (it needs only the",
        "state and the command of sample k), and the controller forms d(k+1) = y(k+1) - y_m(k+1) from",
        "its own evaluation of the task state; `/process_model/bias` carries the same d for everyone",
        "else. The reference goes out in windows, a block ahead. In realtime mode the plant also",
        "integrates a sample as soon as its command is in and publishes the result at the tick, and the",
        "plant, controller, process model and reference generator can run under SCHED_FIFO",
        "(`realtime_priority`), so that kinematics and tools take the time that is left. In split mode",
        "the controller, process model and reference generator take `split_realtime_priority` instead",
        "(0 in `config/suite.yaml`: the normal scheduler; -1 keeps `realtime_priority`), and the plant,",
        "whose servo is the only hard deadline there, runs alone under SCHED_FIFO.",
        "",
        "## Where the wiring departs from the first sketch",
        "",
        "- The controller subscribes the measured state (`/joint_states`, `/base/odom`), not",
        "  `/task/state`: it needs q and nu for Lambda, Gamma and the torque map, not only mu and mudot.",
        "- It takes the model output `/process_model/output` (y_m, sent a sample ahead) and forms",
        "  d = y - y_m itself, instead of waiting for `/process_model/bias` after each measurement: the",
        "  loop's critical path is then two hops instead of three. `/process_model/bias` still carries",
        "  the same d (`test_model_output_gives_the_same_step_as_the_bias_formed_from_it`).",
        "- `/clock` goes out every 10th sample (`clock_every`), as Gazebo's `/clock` is throttled too:",
        "  every message wakes every node that uses sim time, and a delivery costs its reader about",
        "  0.2 ms of CPU on the 2-core machine of docs/performance.md. The reference goes out in",
        "  windows every 10th sample, driven by `/clock`.",
        "- Gains (`gains.omega`, `gains.zeta`, `gains.null_space_damping`) and weights are changeable",
        "  while running; the structure (variant, horizon, sample time, topology) is read-only.",
        "",
        "## tf",
        "",
        "`tf2_msgs` is not among the PyPI wheels, so the suite publishes no `/tf`. With a full ROS 2 Jazzy",
        "install, `robot_state_publisher` fed with `/robot_description` and `/joint_states`, plus a",
        "transform from `world` to `base_link` taken from `/base/odom`, gives rviz2 the whole tree;",
        "`/robot_markers` (frame `world`) shows the paper's prisms without it.",
    ]
    return "\n".join(lines) + "\n"


def _default_text(p: Param) -> str:
    if p.default_doc:
        return p.default_doc
    return f"`{p.default!r}`" if p.default != "" else "(empty)"


def render_parameters() -> str:
    from ..nodes.parameters import COMMON, SCHEMAS

    lines = [
        "# Node parameters",
        "",
        "Generated from `src/pnmpc_ros/nodes/parameters.py` (`python -m pnmpc_ros.wiring.docs parameters >",
        "docs/parameters.md`); a test checks that this file matches it. Every node declares exactly these",
        "parameters from that schema, and refuses to start on a value that breaks a rule, naming the",
        "parameter. `config/suite.yaml` sets them for `pnmpc start`; `ros2 param get /NODE NAME` reads them.",
        "Read-only parameters are fixed at start-up; the others change while running",
        "(`ros2 param set /pnmpc_controller gains.omega 25.0`), are checked as a whole, and take effect at",
        "the next sample. Float parameters must be finite.",
        "",
    ]

    def table(params: tuple[Param, ...]) -> list[str]:
        out = ["| parameter | type | default | read-only | rule | description |", "|---|---|---|---|---|---|"]
        for p in params:
            rule = p.check.rule if p.check is not None else ""
            out.append(
                f"| `{p.name}` | {p.type.__name__} | {_default_text(p)} | {'yes' if p.read_only else 'no'} "
                f"| {rule} | {p.description} |"
            )
        return out

    lines += ["## Every node", "", *table(COMMON), ""]
    for node, params in SCHEMAS.items():
        if params:
            lines += [f"## `{node}`", "", *table(params), ""]
        else:
            lines += [f"## `{node}`", "", "Only the parameters every node has.", ""]
    return "\n".join(lines).rstrip("\n") + "\n"


RENDERERS = {"topics": render_topics, "parameters": render_parameters}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0] not in RENDERERS:
        print(f"usage: python -m pnmpc_ros.wiring.docs {{{','.join(RENDERERS)}}}", file=sys.stderr)
        return 2
    sys.stdout.write(RENDERERS[argv[0]]())
    return 0


if __name__ == "__main__":
    sys.exit(main())
