"""A synthetic run bag written straight from contract messages (no simulator needed)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message

from uvms_bringup.bag import BagWriter
from uvms_msgs_py import convert, names

RATE_HZ = 50.0
DURATION_S = 10.0
FAULT_S = 6.0
ACTUATORS = names.actuator_names(3)
COORDS = names.coordinate_names(3)
LIMITS = np.array([400.0] * 4 + [200.0] * 4 + [200.0, 100.0, 50.0])


def bag_type(msg) -> str:
    """``pkg/msg/Name`` of an rclpy message."""
    return f'{type(msg).__module__.split(".")[0]}/msg/{type(msg).__name__}'


def desired(t):
    """Requested path: a circle of 1 m radius in the horizontal plane, period 10 s (NED)."""
    w = 2 * np.pi / 10.0
    return np.stack([2.0 + np.cos(w * t), np.sin(w * t), 0.5 + 0 * t], axis=-1)


def error_profile(t):
    """Position error added to the desired path: 2 mm before the fault, a bump after."""
    base = np.stack([0.002 + 0 * t, 0 * t, 0 * t], axis=-1)
    bump = np.where(t >= FAULT_S, 0.08 * np.exp(-(t - FAULT_S) / 0.5), 0.0)
    return base + np.stack([0 * t, bump, 0.5 * bump], axis=-1)


def write_synthetic_bag(path: Path, *, repeats: bool = True, drop: int | None = None,
                        extra: tuple = (), exact: bool = False) -> dict:
    """Write the bag; return the ground arrays used (for independent checks).

    ``extra``: ``(after_index, topic, message, stamp_ns)`` written right after sample
    ``after_index`` (bad input as a recorder stores it). ``exact``: also write the
    requested path as the scenario's exact task path (what a campaign cell scores against).
    """
    k = np.arange(int(DURATION_S * RATE_HZ) + 1)
    t = k / RATE_HZ
    ee = desired(t) + error_profile(t)
    eta = np.zeros((t.size, 6))
    eta[:, 0] = 0.1 * t + 0.05 * np.sin(t)
    eta[:, 1] = 0.02 * t ** 2
    eta[:, 5] = 0.3 * np.sin(0.5 * t)
    nu = np.zeros((t.size, 6))
    nu[:, 0] = 0.1 + 0.05 * np.cos(t)
    nu[:, 1] = 0.04 * t
    nu[:, 5] = 0.15 * np.cos(0.5 * t)
    joints = np.stack([1.0 + 0.1 * np.sin(t), -1.6 + 0.2 * np.cos(t), -0.4 + 0 * t], axis=1)
    jrates = np.stack([0.1 * np.cos(t), -0.2 * np.sin(t), 0 * t], axis=1)
    phase = np.arange(len(ACTUATORS))
    applied = 0.6 * LIMITS * np.sin(t[:, None] + phase[None, :])
    applied[t >= FAULT_S, 0] = 0.0
    applied[t >= FAULT_S, 4] = 0.0
    command = applied.copy()
    command[(t > 2.0) & (t < 3.0), 1] = 400.0  # thruster_2 at its limit for ~1 s
    events = [{'at': FAULT_S, 'inject_fault': 'thruster_1'},
              {'at': FAULT_S, 'inject_fault': 'thruster_5'},
              {'at': FAULT_S + 0.5, 'report_fault': 'thruster_1'}]
    meta = {'scenario': 'synthetic', 'method': 'udmp_partial', 'seed': 7,
            'git_revision': 'abc123', 'events': json.dumps(events), 'wall_time_s': '2.5'}
    path_t = np.linspace(0.0, DURATION_S, 201)
    R = np.repeat(np.eye(3)[None], path_t.size, axis=0)
    counts = {}
    with BagWriter(path, meta) as bag:
        stamp0 = convert.time_to_msg(0.0)
        q_plan = np.zeros((path_t.size, 9))
        q_plan[:, 0] = 0.1 * path_t
        bag.write(names.REFERENCE_TRAJECTORY_TOPIC, convert.trajectory_to_msg(
            COORDS, path_t, q_plan, q_plan * 0, q_plan * 0, stamp0))
        bag.write(names.REFERENCE_TASK_PATH_TOPIC, convert.path_to_msg(
            path_t, desired(path_t), R, stamp0))
        if exact:
            bag.write(names.REFERENCE_EXACT_TASK_PATH_TOPIC, convert.path_to_msg(
                path_t, desired(path_t), R, stamp0))
        for i, ti in enumerate(t):
            if drop is not None and i == drop:
                continue
            st = convert.time_to_msg(ti)
            n_copies = 2 if (repeats and i % 97 == 5) else 1
            for _ in range(n_copies):
                bag.write(names.CLOCK_TOPIC, convert.clock_to_msg(ti))
                bag.write(names.GROUND_TRUTH_ODOMETRY_TOPIC,
                          convert.odometry_to_msg(eta[i], nu[i], st))
                bag.write(names.GROUND_TRUTH_JOINTS_TOPIC,
                          convert.joint_state_to_msg(names.joint_names(3), joints[i],
                                                     jrates[i], st))
                bag.write(names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
                          convert.ee_pose_to_msg(ee[i], np.eye(3), st))
                bag.write(names.ACTUATORS_APPLIED_TOPIC,
                          convert.actuators_to_msg(ACTUATORS, applied[i], st))
                bag.write(names.ACTUATORS_COMMAND_TOPIC,
                          convert.actuators_to_msg(ACTUATORS, command[i], st))
            for _, topic, msg, stamp_ns in (e for e in extra if e[0] == i):
                bag.write_raw(topic, bag_type(msg), stamp_ns, serialize_message(msg))
            if i % 100 == 0:
                from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

                n_pub = i + 1 + sum(1 for j in range(i + 1) if repeats and j % 97 == 5)
                sim = DiagnosticStatus(name='/sim_node', values=[
                    KeyValue(key=f'published.{names.GROUND_TRUTH_END_EFFECTOR_TOPIC}',
                             value=str(n_pub))])
                planner = DiagnosticStatus(name='/planner_node', values=[
                    KeyValue(key='realizability.dropped_rms_m', value='0.012'),
                    KeyValue(key='feasibility.peak_ratio', value='3.5'),
                    KeyValue(key='role', value='plans')])
                arr = DiagnosticArray(status=[sim, planner])
                arr.header.stamp = st
                bag.write(names.DIAGNOSTICS_TOPIC, arr)
        counts = dict(bag.counts)
    return {'t': t, 'ee': ee, 'eta': eta, 'nu': nu, 'joints': joints, 'jrates': jrates,
            'applied': applied, 'command': command, 'path_t': path_t,
            'path_p': desired(path_t), 'counts': counts}
