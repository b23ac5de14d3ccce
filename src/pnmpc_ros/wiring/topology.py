"""The one place that names every node, topic, message type, rate and QoS of the suite.

Like an F Prime topology file or a cFS message-ID table: nodes never spell a topic name or a
QoS themselves, they look it up here. ``docs/topics.md`` is this table, rendered.
Only standard types of ROS 2 common_interfaces are used, so a stock Jazzy install can
``ros2 topic echo`` every topic.
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _keep_last(depth: int, reliability: ReliabilityPolicy, durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability)


#: Reliable, keep the last 100: the lockstep loop must not lose a sample, and neither must a node
#: fed from a bag (a replay can run a burst ahead of a busy reader) or a slow Python tool.
RELIABLE = _keep_last(100, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
#: Realtime mode's sample topics: a stale sample is worth nothing, so none is queued.
LATEST = _keep_last(1, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
#: Latched: a late joiner still gets the robot's description.
LATCHED = _keep_last(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock as rclpy's time source expects it.
CLOCK = _keep_last(1, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
#: The nodes' heartbeats, in both modes: a reliable reader holds back every message after a lost
#: one until the writer's next heartbeat repairs the gap (up to seconds), and a heartbeat that
#: late is a false alarm ("node hung" of a working node, under a flood of messages in lockstep
#: too: test_dds_faults). Lost, the next comes a period later.
HEARTBEAT = _keep_last(10, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class Topic:
    name: str
    type: str  # package/msg/Type
    publisher: str  # node name
    rate: str  # human-readable
    qos: QoSProfile
    description: str
    subscribers: tuple[str, ...] = ()  # suite nodes only; users and the recorder may add more
    realtime_qos: QoSProfile | None = None  # in realtime mode instead of ``qos``

    def qos_for(self, mode: str) -> QoSProfile:
        """Reliable sample topics become keep-latest best effort in realtime mode."""
        if mode == "realtime" and self.realtime_qos is not None:
            return self.realtime_qos
        return LATEST if (mode == "realtime" and self.qos is RELIABLE and self.rate == SAMPLE) else self.qos

    @property
    def qos_name(self) -> str:
        names = {
            id(RELIABLE): "reliable, keep last 100",
            id(LATCHED): "reliable, transient local, keep last 1",
            id(CLOCK): "best effort, keep last 1",
            id(LATEST): "best effort, keep last 1",
            id(HEARTBEAT): "best effort, keep last 10",
        }
        name = names[id(self.qos)]
        if self.qos_for("realtime") is not self.qos:
            name += f" (realtime mode: {names[id(self.qos_for('realtime'))]})"
        return name


PLANT = "plant_simulator"
PROCESS = "process_model"
KINEMATICS = "kinematics"
CONTROLLER = "pnmpc_controller"
REFERENCE = "reference_generator"
NODES: tuple[str, ...] = (PLANT, PROCESS, KINEMATICS, CONTROLLER, REFERENCE)
RECORDER = "pnmpc_recorder"  # not a suite node: `pnmpc record`, started by `pnmpc start --record`
START_MONITOR = "pnmpc_start_monitor"  # not a suite node: the start script's own, which records --out

SAMPLE = "every control sample (500 Hz)"

COMMAND = Topic(
    "/pnmpc/command",
    "sensor_msgs/msg/JointState",
    CONTROLLER,
    SAMPLE,
    RELIABLE,
    "actuator command: effort of base_force_x..base_torque_z (base frame) and of every joint; signed by the "
    "controller (`header.frame_id` `base_link#mac=` and an HMAC-SHA256 code), and taken only so signed",
    subscribers=(PLANT, PROCESS),
)
JOINT_STATES = Topic(
    "/joint_states",
    "sensor_msgs/msg/JointState",
    PLANT,
    SAMPLE,
    RELIABLE,
    "joint encoders: angle, rate, applied torque",
    subscribers=(PROCESS, KINEMATICS, CONTROLLER),
)
BASE_ODOM = Topic(
    "/base/odom",
    "nav_msgs/msg/Odometry",
    PLANT,
    SAMPLE,
    RELIABLE,
    "star tracker and gyros: base pose (world) and twist (base frame)",
    subscribers=(PROCESS, KINEMATICS, CONTROLLER),
)
CONTACT = Topic(
    "/contact/wrench",
    "geometry_msgs/msg/WrenchStamped",
    PLANT,
    SAMPLE,
    RELIABLE,
    "force of the payload on the sliding end effector (world)",
)
CLOCK_TOPIC = Topic(
    "/clock",
    "rosgraph_msgs/msg/Clock",
    PLANT,
    "every 10th sample (50 Hz), the first and the last",
    CLOCK,
    "simulation time (plant_simulator's clock_every sets the decimation)",
    subscribers=(REFERENCE,),
)  # and every node, through use_sim_time
MODEL_OUTPUT = Topic(
    "/process_model/output",
    "sensor_msgs/msg/JointState",
    PROCESS,
    SAMPLE,
    RELIABLE,
    "y_m = [mu; mudot] of the nominal model, per task coordinate (position = mu, velocity = mudot), "
    "stamped with the sample it predicts and sent a sample ahead; empty at the first sample",
    subscribers=(CONTROLLER,),
)
BIAS = Topic(
    "/process_model/bias",
    "sensor_msgs/msg/JointState",
    PROCESS,
    SAMPLE,
    RELIABLE,
    "d = y - y_m (eq 12), per task coordinate; empty at the first sample (the controller forms the same d "
    "from /process_model/output)",
)
TASK_STATE = Topic(
    "/task/state",
    "sensor_msgs/msg/JointState",
    KINEMATICS,
    SAMPLE,
    RELIABLE,
    "mu (position) and mudot (velocity) per task coordinate",
)
JACOBIAN = Topic(
    "/task/jacobian",
    "std_msgs/msg/Float64MultiArray",
    KINEMATICS,
    SAMPLE,
    RELIABLE,
    "J (rows task coordinates, columns nu), row-major, layout filled in",
)
JDOT_V = Topic("/task/jdot_v", "std_msgs/msg/Float64MultiArray", KINEMATICS, SAMPLE, RELIABLE, "Jdot nu")
REFERENCE_TOPIC = Topic(
    "/reference/trajectory",
    "trajectory_msgs/msg/JointTrajectory",
    REFERENCE,
    "every 10th sample, a block ahead",
    RELIABLE,
    "mu_r, mudot_r, mudd_r from the stamp on, one point per sample: a block and a horizon, "
    "and a spare block (reference_generator's window_every and lookahead)",
    subscribers=(CONTROLLER,),
)
DIAGNOSTICS = Topic(
    "/diagnostics",
    "diagnostic_msgs/msg/DiagnosticArray",
    CONTROLLER,
    SAMPLE,
    RELIABLE,
    "V, supply rate, passivity margin, solver status, iterations, solve time, fallback",
)
PLANT_DIAGNOSTICS = Topic(
    "/plant/diagnostics",
    "diagnostic_msgs/msg/DiagnosticArray",
    PLANT,
    "1 Hz (wall)",
    RELIABLE,
    "commands received, rejected (and why), late; steps taken",
)
#: Published by every suite node (``publisher`` names no single one).
EVERY_NODE = "every node"
#: Every node's status is its heartbeat too: the start script reports a node hung when its
#: status has been silent for 2 s (eight periods).
NODE_STATUS_PERIOD_S = 0.25
NODE_STATUS = Topic(
    "/pnmpc/node_status",
    "diagnostic_msgs/msg/DiagnosticArray",
    EVERY_NODE,
    "4 Hz (wall), per node",
    HEARTBEAT,
    "per node: how many messages it has published on each of its topics (as of `sent_at_ns`, the wall clock), "
    "and refused on each (per reason)",
)
#: The node status key of the wall time (ns since the epoch, the clock DDS stamps messages with)
#: that its publication counts are as of: a bag's messages compare against it.
NODE_STATUS_SENT_AT = "sent_at_ns"
ROBOT_DESCRIPTION = Topic(
    "/robot_description",
    "std_msgs/msg/String",
    KINEMATICS,
    "once, latched",
    LATCHED,
    "the URDF (the same text Pinocchio and MuJoCo load)",
)
MARKERS = Topic(
    "/robot_markers",
    "visualization_msgs/msg/MarkerArray",
    KINEMATICS,
    "25 Hz (sim)",
    RELIABLE,
    "the paper's prisms, posed, for rviz2 and Foxglove",
)


#: Not a suite node: the start script (``pnmpc start``), through its monitor.
START_SCRIPT = "pnmpc start"
#: Where a start script says that it stops its nodes, so that the start scripts on other hosts
#: (``--nodes``) know them stopped, not lost. Not on /pnmpc/node_status, whose every message is a
#: node's publication counts (the bag tests check them message by message). Published only when a
#: start script stops, so not among :func:`all_topics`, the topics every run has.
START_STATUS = Topic(
    "/pnmpc/start_status",
    "diagnostic_msgs/msg/DiagnosticArray",
    START_SCRIPT,
    "once, when a start script stops its nodes",
    RELIABLE,
    "a start script stops these nodes: status `pnmpc_start`, message `stopping`, value `nodes` their names",
    subscribers=(START_SCRIPT,),
)
#: The topics of the start scripts themselves.
START_SCRIPT_TOPICS: tuple[Topic, ...] = (START_STATUS,)


def ee_pose_topic(arm: str) -> Topic:
    return Topic(
        f"/{arm}/ee_pose", "geometry_msgs/msg/PoseStamped", PLANT, SAMPLE, RELIABLE, f"pose of {arm}_ee (world)"
    )


STATIC_TOPICS: tuple[Topic, ...] = (
    COMMAND,
    JOINT_STATES,
    BASE_ODOM,
    CONTACT,
    CLOCK_TOPIC,
    MODEL_OUTPUT,
    BIAS,
    TASK_STATE,
    JACOBIAN,
    JDOT_V,
    REFERENCE_TOPIC,
    DIAGNOSTICS,
    PLANT_DIAGNOSTICS,
    NODE_STATUS,
    ROBOT_DESCRIPTION,
    MARKERS,
)


# ---- split mode (pnmpc start --mode realtime --servo) -------------------------------------------
# The controller publishes plans at its own rate instead of a command per sample; the servo in
# plant_simulator applies F_s(x) + du_plan(t) at every tick (pnmpc_core.servo), so no DDS hop is
# on the way from a sample to its actuation.

PLAN_RATE = "split mode: as fast as the controller solves (the newest sample each time)"
PLAN = Topic(
    "/pnmpc/plan",
    "trajectory_msgs/msg/JointTrajectory",
    CONTROLLER,
    PLAN_RATE,
    LATEST,
    "PNMPC plan, stamped with the sample it was solved at: per task coordinate, one point per input block at "
    "the block's first node (time_from_start), effort = du of the block, accelerations = the bias a_b of F_s; "
    "a last point, empty, at the horizon's end; signed by the controller (`header.frame_id` `world#mac=`), and "
    "taken only so signed",
    subscribers=(PLANT,),
)
SERVO_COMMAND = Topic(
    "/servo/command",
    "sensor_msgs/msg/JointState",
    PLANT,
    SAMPLE,
    RELIABLE,
    "split mode: the torque the servo applied at the sample (as /pnmpc/command), for the process model; signed "
    "by the plant, and taken only so signed",
    subscribers=(PROCESS,),
)
SERVO_DIAGNOSTICS_RATE = "split mode: every servo_diagnostics_every samples (10 Hz at 500 Hz)"
SERVO_DIAGNOSTICS = Topic(
    "/diagnostics",
    "diagnostic_msgs/msg/DiagnosticArray",
    PLANT,
    SERVO_DIAGNOSTICS_RATE,
    RELIABLE,
    "split mode, status `plant_simulator/servo`: plan age (last, median, p99), plans taken and their rate, "
    "the servo's projections onto eq 15, fallbacks to F_s (stale plan) and their reasons, its step time",
    # As the controller's /diagnostics in realtime: with a reliable writer beside a best-effort one,
    # a reliable reader (a stock tool's default) heard only one of them, and a best-effort one lost
    # the servo's statuses behind a gap the reliable writer had yet to repair.
    realtime_qos=LATEST,
)
#: The topics that split mode adds; /pnmpc/command is not published in it.
SPLIT_TOPICS: tuple[Topic, ...] = (PLAN, SERVO_COMMAND, SERVO_DIAGNOSTICS)


def all_topics(arm_names: tuple[str, ...] = ("left", "right"), *, split: bool = False) -> tuple[Topic, ...]:
    """Every topic of a run: full-rate mode's, or split mode's (``split``: the plan, the servo's
    command and diagnostics instead of /pnmpc/command)."""
    static = STATIC_TOPICS if not split else tuple(t for t in STATIC_TOPICS if t is not COMMAND) + SPLIT_TOPICS
    return static + tuple(ee_pose_topic(a) for a in arm_names)


WORLD_FRAME = "world"
BASE_FRAME = "base_link"
BASE_COMMAND_NAMES: tuple[str, ...] = (
    "base_force_x",
    "base_force_y",
    "base_force_z",
    "base_torque_x",
    "base_torque_y",
    "base_torque_z",
)
