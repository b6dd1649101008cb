"""The three cores built from the nodes' parameters, for the in-process run.

Each core is built exactly as its node builds it (same config class, same parameter
dict, same model file and model error), so the in-process loop and the graph differ only
in transport.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from uvms_msgs_py import names
from uvms_msgs_py.streams import StreamEncoders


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


class StepRecorder:
    """The bag messages of one control period (the graph's topics), as pre-built CDR.

    The bytes the nodes publish: :class:`uvms_msgs_py.streams.StreamEncoders` (one
    ``struct`` call a message, from the wire values of :mod:`uvms_msgs_py.convert`), so
    the twin's bag equals the graph's by construction (test/unit/test_streams.py; graph
    = in-process in test/harness/test_harness_graph.py).
    """

    def __init__(self, cores: CoreSet) -> None:
        types = {t.name: t.type for t in names.TOPICS}
        self._enc = StreamEncoders(cores.actuator_names, names.joint_names(cores.n_joints),
                                   cores.plant_model.coordinate_names)
        #: ``(topic, msgtype)`` of the period's messages, in :meth:`payloads` order.
        self.topics = tuple((topic, types[topic]) for topic in (
            names.CLOCK_TOPIC, names.STATE_ODOMETRY_TOPIC, names.STATE_JOINTS_TOPIC,
            names.STATE_END_EFFECTOR_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC,
            names.GROUND_TRUTH_JOINTS_TOPIC, names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
            names.ACTUATORS_APPLIED_TOPIC, names.ACTUATORS_COMMAND_TOPIC,
            names.ACTUATORS_DEMAND_TOPIC, names.REFERENCE_SETPOINT_TOPIC,
            names.WRENCH_TOPIC))

    def payloads(self, stamp_ns: int, odom_m: Sequence[float], q_m: np.ndarray,
                 w_m: np.ndarray, pose_m: tuple[np.ndarray, np.ndarray], q_t: np.ndarray,
                 w_t: np.ndarray, pose_t: tuple[np.ndarray, np.ndarray],
                 applied: np.ndarray, out: Any) -> tuple[bytes, ...]:
        """Return the CDR of the period's messages, in :attr:`topics` order.

        ``odom_m`` are the measured state's 13 odometry wire values
        (:func:`uvms_msgs_py.convert.odometry_wire`), ``pose_m``/``pose_t`` the
        end-effector poses (``world_ned`` position, rotation) of the measured and true
        states, ``applied`` the plant's applied efforts, ``out`` the allocator's output.
        """
        enc, ns, sp = self._enc, stamp_ns, out.setpoint
        return (
            enc.clock(ns),
            enc.odometry_wire(ns, odom_m),
            enc.joints(ns, q_m[6:], w_m[6:]),
            enc.ee_pose(ns, *pose_m),
            enc.odometry(ns, q_t[:6], w_t[:6]),
            enc.joints(ns, q_t[6:], w_t[6:]),
            enc.ee_pose(ns, *pose_t),
            enc.actuators(ns, applied),
            enc.actuators(ns, out.command),
            # the allocator node publishes the demand with the command's stamp
            enc.actuators(ns, out.demand),
            enc.setpoint(ns, sp[0], sp[1], sp[2]),
            enc.wrench(ns, out.wrench),
        )
