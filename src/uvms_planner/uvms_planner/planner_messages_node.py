"""The planner's messages: a plan as ``planner_node`` publishes it (ROS types, no node).

A ROS-side helper of the node (``*_node.py``: may import ROS, as ``sim_streams_node``).

Module-level, so that the in-process twin (``uvms_bringup``) publishes exactly the
node's messages; ``planner_node`` re-exports these names.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Path as PathMsg
import numpy as np
from numpy.typing import NDArray
from trajectory_msgs.msg import JointTrajectory

from uvms_model import UvmsModel
from uvms_msgs_py import convert, diagnostics, names, paths
from uvms_planner import replan
from uvms_planner.planner import Plan

ROLE = (
    f'plans the whole-body reference: {names.REFERENCE_TRAJECTORY_TOPIC}, '
    f'{names.REFERENCE_TASK_PATH_TOPIC}, {names.REFERENCE_EXACT_TASK_PATH_TOPIC} (latched)'
)
_XYZ = ('x', 'y', 'z')


def load_model(value: str) -> UvmsModel:
    """Load the planner's model file (:func:`uvms_msgs_py.paths.model_file`)."""
    return UvmsModel.from_yaml(paths.model_file(value))


def _path(plan: Plan, model: UvmsModel, times: NDArray[np.float64], q: NDArray[np.float64],
          target: NDArray[np.float64], stamp: Time) -> PathMsg:
    """Return the task path: FK of the plan, x/y/z from ``target`` where constrained."""
    pos, rot = model.end_effector_poses(q)
    for j, c in enumerate(plan.task_coordinates):
        if c in _XYZ:
            pos[:, _XYZ.index(c)] = target[:, j]
    return convert.path_to_msg(times, pos, rot, stamp)


def plan_messages(plan: Plan, model: UvmsModel) -> tuple[JointTrajectory, PathMsg]:
    """Return the plan's ``JointTrajectory`` and task ``Path`` (what the node publishes)."""
    times, q, qd, qdd = plan.trajectory_points()
    stamp = convert.time_to_msg(plan.start_time)
    trajectory = convert.trajectory_to_msg(list(plan.coordinate_names), times, q, qd, qdd,
                                           stamp)
    return trajectory, _path(plan, model, times, q, plan.task_sample(times), stamp)


def exact_path_message(plan: Plan, model: UvmsModel) -> PathMsg:
    """Return the exact task path ``Plan.raw_task_path`` as a ``Path`` (same times, stamp).

    The scenario's literal path ``f(s(t)) + offset`` (the square itself, not its series
    or the CMP blends) at the plan's path phase, lead-in/out included; coordinates the
    path does not constrain, and the orientation, from FK of the plan.
    """
    times, q, _, _ = plan.trajectory_points()
    exact = np.stack([np.interp(times, plan.times, plan.raw_task_path[:, i])
                      for i in range(plan.raw_task_path.shape[1])], axis=-1)
    return _path(plan, model, times, q, exact, convert.time_to_msg(plan.start_time))


def decision_diagnostics(decision: replan.Decision, stamp: Time) -> DiagnosticArray:
    """Return the planner's ``/diagnostics`` status of a fault response (twin: in its bag)."""
    level = diagnostics.OK if decision.action == 'keep' else diagnostics.WARN
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    values = [KeyValue(key='role', value=ROLE)] + [
        KeyValue(key=k, value=str(v)) for k, v in decision.summary().items()]
    msg.status = [DiagnosticStatus(level=level, name=f'/{names.PLANNER_NODE}',
                                   message=f'fault response: {decision.reason}',
                                   hardware_id=diagnostics.HARDWARE_ID, values=values)]
    return msg
