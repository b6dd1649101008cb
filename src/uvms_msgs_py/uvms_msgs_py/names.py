"""Names of the UVMS interface contract: topics, services, frames, actuators, coordinates.

Pure Python (no ROS imports). :data:`TOPICS` and :data:`SERVICES` are the contract
table that ``docs/interfaces.md`` documents; a test keeps the two in step.

Conventions
-----------
Inside the math (model, planner, allocator, simulator) the project uses Fossen's marine
convention: world frame :data:`WORLD_NED_FRAME` (North-East-Down) and body frame
:data:`BASE_FRD_FRAME` (Forward-Right-Down). Generalized coordinates are
``q = [x, y, z, roll, pitch, yaw, joint_1..joint_n]`` (body origin in ``world_ned`` in m,
ZYX Euler angles of ``base_link_frd`` w.r.t. ``world_ned`` in rad, joint angles in rad);
quasi-velocities are ``w = [u, v, w, p, q, r, joint_1_rate..joint_n_rate]`` (body frame).
ROS geometry messages follow REP-103/105: :data:`WORLD_FRAME` (ENU) and
:data:`BASE_FRAME` (FLU); :mod:`uvms_msgs_py.frames` converts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import re
from typing import Any

# --- frames ---------------------------------------------------------------------------
WORLD_FRAME = 'world'  # REP-105 world frame, ENU (East-North-Up)
BASE_FRAME = 'base_link'  # REP-103 body frame, FLU (Forward-Left-Up)
WORLD_NED_FRAME = 'world_ned'  # model world frame, NED (North-East-Down)
BASE_FRD_FRAME = 'base_link_frd'  # model body frame, FRD (Forward-Right-Down)
END_EFFECTOR_FRAME = 'end_effector'  # end-effector frame, axes as defined by the model

# --- generalized coordinates and actuators --------------------------------------------
VEHICLE_COORDINATE_NAMES: tuple[str, ...] = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')
VEHICLE_VELOCITY_NAMES: tuple[str, ...] = ('u', 'v', 'w', 'p', 'q', 'r')
NUM_THRUSTERS = 8  # paper: 4 horizontal (1-4), 4 vertical (5-8)
PAPER_NUM_JOINTS = 3  # paper: 3 revolute links in the vehicle's vertical plane


def joint_names(n_joints: int) -> tuple[str, ...]:
    """Return ``('joint_1', ..., 'joint_n')``."""
    _check_count('n_joints', n_joints)
    return tuple(f'joint_{i}' for i in range(1, n_joints + 1))


def thruster_names(n_thrusters: int = NUM_THRUSTERS) -> tuple[str, ...]:
    """Return ``('thruster_1', ..., 'thruster_m')``."""
    _check_count('n_thrusters', n_thrusters)
    return tuple(f'thruster_{i}' for i in range(1, n_thrusters + 1))


def coordinate_names(n_joints: int) -> tuple[str, ...]:
    """Return the generalized-coordinate names ``x, y, z, roll, pitch, yaw, joint_1..``."""
    return VEHICLE_COORDINATE_NAMES + joint_names(n_joints)


def velocity_names(n_joints: int) -> tuple[str, ...]:
    """Return the quasi-velocity names ``u, v, w, p, q, r, joint_1_rate..``."""
    return VEHICLE_VELOCITY_NAMES + tuple(f'{j}_rate' for j in joint_names(n_joints))


def actuator_names(n_joints: int, n_thrusters: int = NUM_THRUSTERS) -> tuple[str, ...]:
    """Return the actuator names: thrusters first, then one actuator per joint."""
    return thruster_names(n_thrusters) + joint_names(n_joints)


def _check_count(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f'{name} must be a non-negative int, got {value!r}')


def flatten_parameters(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested mappings into dotted parameter names, as ROS 2 reads a params file.

    ``{'noise': {'seed': 1}}`` becomes ``{'noise.seed': 1}``; the one rule every node's
    config class and the scenario harness share.
    """
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten_parameters(value, name + '.'))
        else:
            out[name] = value
    return out


# --- topics ---------------------------------------------------------------------------
CLOCK_TOPIC = '/clock'
DIAGNOSTICS_TOPIC = '/diagnostics'
STATE_ODOMETRY_TOPIC = '/uvms/state/odometry'
STATE_JOINTS_TOPIC = '/uvms/state/joints'
STATE_END_EFFECTOR_TOPIC = '/uvms/state/end_effector'
GROUND_TRUTH_ODOMETRY_TOPIC = '/uvms/ground_truth/odometry'
GROUND_TRUTH_JOINTS_TOPIC = '/uvms/ground_truth/joints'
GROUND_TRUTH_END_EFFECTOR_TOPIC = '/uvms/ground_truth/end_effector'
REFERENCE_TRAJECTORY_TOPIC = '/uvms/reference/joint_trajectory'
REFERENCE_TASK_PATH_TOPIC = '/uvms/reference/task_path'
REFERENCE_EXACT_TASK_PATH_TOPIC = '/uvms/reference/exact_task_path'
REFERENCE_SETPOINT_TOPIC = '/uvms/reference/setpoint'
ACTUATORS_COMMAND_TOPIC = '/uvms/actuators/command'
ACTUATORS_APPLIED_TOPIC = '/uvms/actuators/applied'
ACTUATORS_DEMAND_TOPIC = '/uvms/actuators/demand'
WRENCH_TOPIC = '/uvms/wrench'
ACTUATORS_AVAILABILITY_TOPIC = '/uvms/actuators/availability'
VISUALIZATION_MARKERS_TOPIC = '/uvms/visualization/markers'

# --- services -------------------------------------------------------------------------
SIM_FAULT_INJECT_PATTERN = '/uvms/sim/faults/{actuator}/inject'
ALLOCATOR_FAULT_REPORT_PATTERN = '/uvms/allocator/faults/{actuator}/report'
# Node-private services (``~/<name>``), written out with the default node names.
SIM_RESET_SERVICE = '/sim_node/reset'  # std_srvs/Trigger: restore the initial state
SIM_RESUME_SERVICE = '/sim_node/resume'  # std_srvs/Trigger: leave a lockstep pause
PLANNER_REPLAN_SERVICE = '/planner_node/replan'  # std_srvs/Trigger: plan from the state now

_NAME_TOKEN = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


def sim_fault_inject_service(actuator: str) -> str:
    """Return the simulator's fault-injection service name of one actuator."""
    return SIM_FAULT_INJECT_PATTERN.format(actuator=_check_actuator(actuator))


def allocator_fault_report_service(actuator: str) -> str:
    """Return the allocator's fault-report service name of one actuator."""
    return ALLOCATOR_FAULT_REPORT_PATTERN.format(actuator=_check_actuator(actuator))


def _check_actuator(actuator: str) -> str:
    if not isinstance(actuator, str) or not _NAME_TOKEN.match(actuator):
        raise ValueError(f'actuator name must be a ROS name token, got {actuator!r}')
    return actuator


# --- node names -----------------------------------------------------------------------
PLANNER_NODE = 'planner_node'
ALLOCATOR_NODE = 'allocator_node'
SIM_NODE = 'sim_node'
RECORDER_NODE = 'recorder_node'

# (package, executable) of every node executable, as `ros2 run` resolves them.
NODE_EXECUTABLES: tuple[tuple[str, str], ...] = (
    ('uvms_planner', 'planner_node'),
    ('uvms_allocator', 'allocator_node'),
    ('uvms_sim', 'sim_node'),
    ('uvms_bringup', 'recorder_node'),
)
# Every executable the workspace installs (nodes and the `uvms` CLI).
EXECUTABLES: tuple[tuple[str, str], ...] = (*NODE_EXECUTABLES, ('uvms_bringup', 'uvms'))


# --- the contract table ---------------------------------------------------------------
@dataclass(frozen=True)
class Topic:
    """One topic of the contract.

    Attributes
    ----------
    name : str
        Absolute topic name.
    type : str
        Standard interface type, ``pkg/msg/Name``.
    qos : str
        Name of the profile constant in :mod:`uvms_msgs_py.qos`.
    frame : str
        ``header.frame_id`` (and ``child_frame_id``) or a note on the frame.
    units : str
        Units of the payload.
    publisher : str
        The node that publishes it.
    description : str
        What it carries.
    """

    name: str
    type: str
    qos: str
    frame: str
    units: str
    publisher: str
    description: str


@dataclass(frozen=True)
class Service:
    """One service (family) of the contract; ``{actuator}`` stands for each actuator."""

    pattern: str
    type: str
    server: str
    description: str


_POSE_UNITS = 'm, quaternion; twist m/s, rad/s'
TOPICS: tuple[Topic, ...] = (
    Topic(CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock', 'QOS_CLOCK', '-', 's', SIM_NODE,
          'simulation time; every other node runs with use_sim_time:=true'),
    Topic(DIAGNOSTICS_TOPIC, 'diagnostic_msgs/msg/DiagnosticArray', 'QOS_DIAGNOSTICS', '-',
          '-', 'every node', 'one DiagnosticStatus per node, 1 Hz and on every change'),
    Topic(STATE_ODOMETRY_TOPIC, 'nav_msgs/msg/Odometry', 'QOS_STREAM',
          f'{WORLD_FRAME} -> {BASE_FRAME}', _POSE_UNITS, SIM_NODE,
          'measured (noisy) vehicle pose and body twist'),
    Topic(STATE_JOINTS_TOPIC, 'sensor_msgs/msg/JointState', 'QOS_STREAM', 'joint space',
          'rad, rad/s', SIM_NODE, 'measured (noisy) arm joint angles and rates'),
    Topic(STATE_END_EFFECTOR_TOPIC, 'geometry_msgs/msg/PoseStamped', 'QOS_STREAM',
          f'{WORLD_FRAME} -> {END_EFFECTOR_FRAME}', 'm, quaternion', SIM_NODE,
          'end-effector pose computed from the measured state'),
    Topic(GROUND_TRUTH_ODOMETRY_TOPIC, 'nav_msgs/msg/Odometry', 'QOS_STREAM',
          f'{WORLD_FRAME} -> {BASE_FRAME}', _POSE_UNITS, SIM_NODE,
          'exact vehicle pose and body twist (analysis only)'),
    Topic(GROUND_TRUTH_JOINTS_TOPIC, 'sensor_msgs/msg/JointState', 'QOS_STREAM',
          'joint space', 'rad, rad/s', SIM_NODE, 'exact joint angles and rates (analysis only)'),
    Topic(GROUND_TRUTH_END_EFFECTOR_TOPIC, 'geometry_msgs/msg/PoseStamped', 'QOS_STREAM',
          f'{WORLD_FRAME} -> {END_EFFECTOR_FRAME}', 'm, quaternion', SIM_NODE,
          'exact end-effector pose (analysis only)'),
    Topic(REFERENCE_TRAJECTORY_TOPIC, 'trajectory_msgs/msg/JointTrajectory', 'QOS_LATCHED',
          'generalized coordinates (model convention, NED/FRD)',
          'm, rad; m/s, rad/s; m/s^2, rad/s^2', PLANNER_NODE,
          'the whole planned q, dq/dt, d2q/dt2 over all generalized coordinates'),
    Topic(REFERENCE_TASK_PATH_TOPIC, 'nav_msgs/msg/Path', 'QOS_LATCHED',
          f'{WORLD_FRAME} -> {END_EFFECTOR_FRAME}', 'm, quaternion', PLANNER_NODE,
          'desired end-effector path'),
    Topic(REFERENCE_EXACT_TASK_PATH_TOPIC, 'nav_msgs/msg/Path', 'QOS_LATCHED',
          f'{WORLD_FRAME} -> {END_EFFECTOR_FRAME}', 'm, quaternion', PLANNER_NODE,
          "the scenario's exact task path (e.g. the square itself, not its Fourier series "
          'or corner blends) at the plan\'s path phase, stamped at plan times: the one '
          'reference every method is measured against'),
    Topic(REFERENCE_SETPOINT_TOPIC, 'trajectory_msgs/msg/JointTrajectory', 'QOS_STREAM',
          'generalized coordinates (model convention, NED/FRD)',
          'm, rad; m/s, rad/s; m/s^2, rad/s^2', ALLOCATOR_NODE,
          'what the allocator tracks now (the plan sampled at its control time): one point, '
          'time_from_start 0, stamped with the time it is for'),
    Topic(ACTUATORS_COMMAND_TOPIC, 'sensor_msgs/msg/JointState', 'QOS_STREAM',
          'per actuator (name)', 'effort: N (thrusters), N m (joints)', ALLOCATOR_NODE,
          'commanded thrusts and joint torques'),
    Topic(ACTUATORS_APPLIED_TOPIC, 'sensor_msgs/msg/JointState', 'QOS_STREAM',
          'per actuator (name)', 'effort: N (thrusters), N m (joints)', SIM_NODE,
          'thrusts and torques the plant actually produced (faults, saturation, dynamics)'),
    Topic(ACTUATORS_DEMAND_TOPIC, 'sensor_msgs/msg/JointState', 'QOS_STREAM',
          'per actuator (name)', 'effort: N (thrusters), N m (joints)', ALLOCATOR_NODE,
          'efforts the allocation asked for before clipping to the limits (saturation '
          'depth); equal to the command inside the limits'),
    Topic(ACTUATORS_AVAILABILITY_TOPIC, 'sensor_msgs/msg/JointState', 'QOS_LATCHED',
          'per actuator (name)', 'position: efficiency 0..1 (-)', ALLOCATOR_NODE,
          'what the allocator has been told (fault reports, reported efficiencies, '
          'restores): one message per change, stamped with the first state it applies to; '
          'the planner answers it (fault_response)'),
    Topic(WRENCH_TOPIC, 'geometry_msgs/msg/WrenchStamped', 'QOS_STREAM', BASE_FRAME,
          'N, N m', ALLOCATOR_NODE,
          'net body wrench of the commanded thrusts on the vehicle'),
    Topic(VISUALIZATION_MARKERS_TOPIC, 'visualization_msgs/msg/MarkerArray', 'QOS_STREAM',
          WORLD_FRAME, 'm', SIM_NODE,
          'hull, links and thrusters (coloured by load and fault) for RViz / Foxglove'),
)

SERVICES: tuple[Service, ...] = (
    Service(SIM_FAULT_INJECT_PATTERN, 'std_srvs/srv/SetBool', SIM_NODE,
            "data=true: the plant's actuator fails (produces nothing); false: it recovers"),
    Service(ALLOCATOR_FAULT_REPORT_PATTERN, 'std_srvs/srv/SetBool', ALLOCATOR_NODE,
            'data=true: a fault of the actuator is reported (the allocator acts on it); '
            'false: the fault is cleared'),
    Service(SIM_RESET_SERVICE, 'std_srvs/srv/Trigger', SIM_NODE,
            'restore the initial state of the plant (from config), time and faults kept'),
    Service(SIM_RESUME_SERVICE, 'std_srvs/srv/Trigger', SIM_NODE,
            'lockstep: continue after a configured pause time (scenario events)'),
    Service(PLANNER_REPLAN_SERVICE, 'std_srvs/srv/Trigger', PLANNER_NODE,
            'plan again from the current measured state with the current parameters'),
)
