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

from uvms_msgs_py import cdr, convert, names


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

    Every stream of a period has a fixed layout (names, frame ids, lengths), so its
    bytes are packed by :mod:`uvms_msgs_py.cdr` (``Encoder.pack``: one ``struct`` call a
    message) from the wire values of :mod:`uvms_msgs_py.convert` (``*_wire``, the
    functions the nodes' messages are built from), without message objects. The bytes
    equal the canonical CDR of the nodes' messages (test/unit/test_cdr.py; graph =
    in-process in test/harness/test_harness_graph.py).
    """

    def __init__(self, cores: CoreSet) -> None:
        model = cores.plant_model
        types = {t.name: t.type for t in names.TOPICS}
        self._clock = cdr.clock()
        self._odom = cdr.odometry()
        # joint states carry no effort, actuator streams only the effort (NaN-filled)
        self._joints = cdr.joint_state(names.joint_names(cores.n_joints),
                                       nan_fields=('effort',))
        self._pose = cdr.pose_stamped()
        self._act = cdr.joint_state(cores.actuator_names, nan_fields=('position', 'velocity'))
        self._setpoint = cdr.setpoint(model.coordinate_names)
        self._wrench = cdr.wrench_stamped()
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
        sp = out.setpoint
        joints, act = self._joints.pack, self._act.pack
        return (
            self._clock.pack(stamp_ns, ()),
            self._odom.pack(stamp_ns, odom_m),
            joints(stamp_ns, q_m[6:].tolist() + w_m[6:].tolist()),
            self._pose.pack(stamp_ns, convert.ee_pose_wire(*pose_m)),
            self._odom.pack(stamp_ns, convert.odometry_wire(q_t[:6], w_t[:6])),
            joints(stamp_ns, q_t[6:].tolist() + w_t[6:].tolist()),
            self._pose.pack(stamp_ns, convert.ee_pose_wire(*pose_t)),
            act(stamp_ns, applied.tolist()),
            act(stamp_ns, np.asarray(out.command, dtype=np.float64).tolist()),
            # the allocator node publishes the demand with the command's stamp
            act(stamp_ns, np.asarray(out.demand, dtype=np.float64).tolist()),
            self._setpoint.pack(stamp_ns, np.concatenate(
                (sp[0], sp[1], sp[2]), dtype=np.float64).tolist()),
            self._wrench.pack(stamp_ns, convert.wrench_values(out.wrench).tolist()),
        )
