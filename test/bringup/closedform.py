"""Synthetic run bags built so that every report metric has a closed-form answer.

``write_run(path, ...)`` writes a bag at ``RATE_HZ`` for ``DURATION_S`` from plain arrays:
ground truth (pose, twist, joints, end effector), applied efforts, and optionally the
allocator's demand, the exact task path, the planner's own task path, setpoints, the
timeline and diagnostics. The tests compute the expected numbers by hand from the
construction, never with the code under test.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

from uvms_bringup.bag import BagWriter
from uvms_msgs_py import convert, names

RATE_HZ = 50.0
DURATION_S = 10.0
N_JOINTS = 3
ACTUATORS = names.actuator_names(N_JOINTS)
COORDS = names.coordinate_names(N_JOINTS)
EXACT_TOPIC = '/uvms/reference/exact_task_path'
DEMAND_TOPIC = '/uvms/actuators/demand'


def times() -> np.ndarray:
    """Sample times (s): ``k / RATE_HZ``, ``k = 0 .. DURATION_S * RATE_HZ``."""
    return np.arange(int(DURATION_S * RATE_HZ) + 1) / RATE_HZ


@dataclass
class RunArrays:
    """What a synthetic run is made of (``N`` samples; ``None``: topic not written)."""

    t: np.ndarray
    eta: np.ndarray  # (N, 6)
    nu: np.ndarray  # (N, 6)
    joints: np.ndarray  # (N, 3)
    jrates: np.ndarray  # (N, 3)
    ee: np.ndarray  # (N, 3) NED
    applied: np.ndarray  # (N, 11)
    command: np.ndarray | None = None
    demand: np.ndarray | None = None
    exact: tuple[np.ndarray, np.ndarray] | None = None  # (sim times, positions)
    task: tuple[np.ndarray, np.ndarray] | None = None
    setpoint_q: np.ndarray | None = None  # (N, 9)
    plan: tuple[np.ndarray, np.ndarray] | None = None  # (times from 0, q (M, 9))
    events: list[dict[str, Any]] = field(default_factory=list)
    method: str = 'udmp_partial'
    scenario: str = 'closed_form'
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)  # node: key-values


def at_rest(n_t: int | None = None) -> RunArrays:
    """A vehicle at rest at the origin, arm still, no effort."""
    t = times()
    n = t.size if n_t is None else n_t
    z = np.zeros
    return RunArrays(t, z((n, 6)), z((n, 6)), z((n, 3)), z((n, 3)), z((n, 3)),
                     z((n, len(ACTUATORS))))


def _path_msg(sim_t: np.ndarray, pos: np.ndarray) -> Any:
    # Poses stamped at their sim times; the header at the first (as the planner does).
    R = np.repeat(np.eye(3)[None], sim_t.size, axis=0)
    return convert.path_to_msg(sim_t - sim_t[0], pos, R, convert.time_to_msg(sim_t[0]))


def write_run(path: Path, run: RunArrays) -> dict[str, int]:
    """Write ``run`` as a bag at ``path``; return the per-topic counts."""
    meta = {'scenario': run.scenario, 'method': run.method, 'seed': 1,
            'git_revision': 'test', 'events': json.dumps(run.events)}
    with BagWriter(path, meta) as bag:
        st0 = convert.time_to_msg(float(run.t[0]))
        if run.plan is not None:
            pt, pq = run.plan
            bag.write(names.REFERENCE_TRAJECTORY_TOPIC, convert.trajectory_to_msg(
                COORDS, pt, pq, 0 * pq, 0 * pq, st0))
        if run.task is not None:
            bag.write(names.REFERENCE_TASK_PATH_TOPIC, _path_msg(*run.task),
                      stamp_ns=int(round(run.task[0][0] * 1e9)))
        if run.exact is not None:
            bag.write(EXACT_TOPIC, _path_msg(*run.exact),
                      stamp_ns=int(round(run.exact[0][0] * 1e9)))
        jn = names.joint_names(N_JOINTS)
        for i, ti in enumerate(run.t):
            st = convert.time_to_msg(float(ti))
            bag.write(names.CLOCK_TOPIC, convert.clock_to_msg(float(ti)))
            bag.write(names.GROUND_TRUTH_ODOMETRY_TOPIC,
                      convert.odometry_to_msg(run.eta[i], run.nu[i], st))
            bag.write(names.GROUND_TRUTH_JOINTS_TOPIC,
                      convert.joint_state_to_msg(jn, run.joints[i], run.jrates[i], st))
            bag.write(names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
                      convert.ee_pose_to_msg(run.ee[i], np.eye(3), st))
            bag.write(names.ACTUATORS_APPLIED_TOPIC,
                      convert.actuators_to_msg(ACTUATORS, run.applied[i], st))
            command = run.applied if run.command is None else run.command
            bag.write(names.ACTUATORS_COMMAND_TOPIC,
                      convert.actuators_to_msg(ACTUATORS, command[i], st))
            if run.demand is not None:
                bag.write(DEMAND_TOPIC, convert.actuators_to_msg(ACTUATORS, run.demand[i], st))
            if run.setpoint_q is not None:
                z = np.zeros(len(COORDS))
                bag.write(names.REFERENCE_SETPOINT_TOPIC,
                          convert.setpoint_to_msg(COORDS, run.setpoint_q[i], z, z, st))
        if run.diagnostics:
            arr = DiagnosticArray(status=[
                DiagnosticStatus(name=node, values=[KeyValue(key=k, value=str(v))
                                                    for k, v in values.items()])
                for node, values in run.diagnostics.items()])
            arr.header.stamp = convert.time_to_msg(float(run.t[-1]))
            bag.write(names.DIAGNOSTICS_TOPIC, arr)
        return dict(bag.counts)
