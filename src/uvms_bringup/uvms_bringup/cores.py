"""The three cores built from the nodes' parameters, for the in-process run.

Each core is built exactly as its node builds it (same config class, same parameter
dict, same model file and model error), so the in-process loop and the graph differ only
in transport.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from uvms_msgs_py import convert, names


@dataclass
class CoreSet:
    """Planner output, allocator and plant of one run."""

    plan: Any
    allocator: Any
    plant: Any
    plant_model: Any
    controller_model: Any
    trajectory_msg: Any
    task_path_msg: Any
    actuator_names: tuple[str, ...]
    n_joints: int
    efficiency_plant: dict[str, float]
    failed: set[str]


def build(params: Mapping[str, Mapping[str, Any]]) -> CoreSet:
    """Build planner plan, allocator and plant from the nodes' ``ros__parameters``."""
    from uvms_bringup import params as params_mod

    planned = params.get('_run', {}).get('planned')  # computed by node_parameters
    if planned is None:
        planned = params_mod.build_planner(params[names.PLANNER_NODE])
    plan, traj_msg, path_msg = planned
    allocator, controller_model = params_mod.build_allocator(params[names.ALLOCATOR_NODE])
    plant, plant_model = params_mod.build_plant(params[names.SIM_NODE])
    actuators = tuple(plant_model.actuator_names)
    return CoreSet(
        plan=plan, allocator=allocator, plant=plant, plant_model=plant_model,
        controller_model=controller_model, trajectory_msg=traj_msg, task_path_msg=path_msg,
        actuator_names=actuators, n_joints=plant_model.n_joints,
        efficiency_plant=dict.fromkeys(actuators, 1.0),
        failed=set(),
    )


def apply_event(cores: CoreSet, event: Any) -> None:
    """Apply one scenario event to the cores, as the services and parameters do.

    The plant's effective efficiency is 0 while an actuator is failed (inject service) and
    its ``actuator_efficiency`` otherwise, as in sim_node; the allocator's entries are set
    one actuator at a time (its service, and the changed entries of its parameter).
    """
    kind, name = event.kind, event.actuator
    if kind in ('inject_fault', 'restore', 'efficiency'):
        if kind == 'inject_fault':
            cores.failed.add(name)
        elif kind == 'restore':
            cores.failed.discard(name)
        else:
            cores.efficiency_plant[name] = event.value
        effective = 0.0 if name in cores.failed else cores.efficiency_plant[name]
        cores.plant.set_actuator_efficiency(name, effective)
    elif kind == 'report_fault':
        cores.allocator.report_fault(name, 0.0)
    elif kind == 'clear_report':
        cores.allocator.report_fault(name, 1.0)
    elif kind == 'report_efficiency':
        cores.allocator.report_fault(name, event.value)
    else:  # pragma: no cover - the scenario validator admits only the kinds above
        raise ValueError(f'unknown event kind {kind!r}')


def record_step(write: Callable[..., None], cores: CoreSet, stamp: Any, stamp_ns: int,
                q_m: np.ndarray, w_m: np.ndarray, q_t: np.ndarray, w_t: np.ndarray,
                odom: Any, joints: Any, cmd_msg: Any, out: Any) -> None:
    """Write one control period's messages (the graph's topics) to the bag writer."""
    wr = write.write if hasattr(write, 'write') else write
    model = cores.plant_model
    joint_names = names.joint_names(cores.n_joints)
    wr(names.CLOCK_TOPIC, convert.clock_to_msg(convert.time_from_msg(stamp)), stamp_ns)
    wr(names.STATE_ODOMETRY_TOPIC, odom, stamp_ns)
    wr(names.STATE_JOINTS_TOPIC, joints, stamp_ns)
    p_m, R_m = model.end_effector_pose(q_m)
    wr(names.STATE_END_EFFECTOR_TOPIC, convert.ee_pose_to_msg(p_m, R_m, stamp), stamp_ns)
    wr(names.GROUND_TRUTH_ODOMETRY_TOPIC, convert.odometry_to_msg(q_t[:6], w_t[:6], stamp),
       stamp_ns)
    wr(names.GROUND_TRUTH_JOINTS_TOPIC,
       convert.joint_state_to_msg(joint_names, q_t[6:], w_t[6:], stamp), stamp_ns)
    p_t, R_t = model.end_effector_pose(q_t)
    wr(names.GROUND_TRUTH_END_EFFECTOR_TOPIC, convert.ee_pose_to_msg(p_t, R_t, stamp),
       stamp_ns)
    wr(names.ACTUATORS_APPLIED_TOPIC,
       convert.actuators_to_msg(cores.actuator_names, cores.plant.applied_efforts(), stamp),
       stamp_ns)
    wr(names.ACTUATORS_COMMAND_TOPIC, cmd_msg, stamp_ns)
    # the allocator node publishes the demand with the command's stamp
    wr(names.ACTUATORS_DEMAND_TOPIC,
       convert.actuators_to_msg(cores.actuator_names, out.demand, stamp), stamp_ns)
    q_d, qd_d, qdd_d = out.setpoint[0], out.setpoint[1], out.setpoint[2]
    wr(names.REFERENCE_SETPOINT_TOPIC,
       convert.setpoint_to_msg(model.coordinate_names, q_d, qd_d, qdd_d, stamp), stamp_ns)
    wr(names.WRENCH_TOPIC, convert.wrench_to_msg(out.wrench, stamp), stamp_ns)
