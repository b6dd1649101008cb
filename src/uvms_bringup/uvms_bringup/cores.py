"""The three cores built from the nodes' parameters, for the in-process run.

Each core is built exactly as its node builds it (same config class, same parameter
dict, same model file and model error), so the in-process loop and the graph differ only
in transport.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uvms_bringup import wire_kernels
from uvms_msgs_py import cdr, names, wire_blocks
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
    planner_model: Any = None
    response: Any = None  # uvms_planner.replan.FaultResponseConfig of planner_node
    answered_efficiency: Any = None  # the availability last published (allocator_node)
    decisions: list[Any] = field(default_factory=list)  # replan.Decision of each answer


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
    from uvms_planner import planner_node
    from uvms_planner.replan import FaultResponseConfig, split_parameters

    _core, response = split_parameters(params[names.PLANNER_NODE])
    return CoreSet(
        plan=plan, allocator=allocator, plant=plant, plant_model=plant_model,
        controller_model=controller_model, trajectory_msg=traj_msg, task_path_msg=path_msg,
        actuator_names=actuators, n_joints=plant_model.n_joints,
        efficiency_plant=dict.fromkeys(actuators, 1.0),
        failed=set(),
        planner_model=planner_node.load_model(plan.config.model_config),
        response=FaultResponseConfig.from_parameters(response),
        answered_efficiency=allocator.efficiency,
    )


def answer_availability(cores: CoreSet, t: float) -> list[tuple[str, Any]]:
    """Answer a changed availability before the state of ``t`` (twin).

    As allocator_node publishes ``/uvms/actuators/availability`` (stamped ``t``, the
    first state it applies to) and, with ``fault_response.mode: replan``, planner_node
    answers it with a continuation (:func:`uvms_planner.replan.respond`) that the
    allocator takes before it answers that state (the lockstep rule,
    docs/planner.md). Returns the messages the graph publishes, ``(topic, msg)``.
    """
    from uvms_msgs_py import convert
    from uvms_planner import planner_node, replan

    eff = cores.allocator.efficiency
    if np.array_equal(eff, cores.answered_efficiency):
        return []
    cores.answered_efficiency = eff
    stamp = convert.time_to_msg(t)
    out: list[tuple[str, Any]] = [(names.ACTUATORS_AVAILABILITY_TOPIC,
                                   convert.availability_to_msg(cores.actuator_names, eff,
                                                               stamp))]
    if cores.response is None or cores.response.mode != 'replan':
        return out
    plan, decision = replan.respond(cores.planner_model, cores.plan, eff, t, cores.response)
    cores.decisions.append(decision)
    cores.plan = plan
    traj, path = planner_node.plan_messages(plan, cores.planner_model)
    exact = planner_node.exact_path_message(plan, cores.planner_model)
    _names, times, q, qd, qdd = convert.trajectory_from_msg(traj)
    cores.allocator.set_trajectory(convert.time_from_msg(traj.header.stamp), times, q, qd,
                                   qdd, names=_names)
    out += [(names.REFERENCE_TRAJECTORY_TOPIC, traj), (names.REFERENCE_TASK_PATH_TOPIC, path),
            (names.REFERENCE_EXACT_TASK_PATH_TOPIC, exact),
            (names.DIAGNOSTICS_TOPIC, planner_node.decision_diagnostics(decision, stamp))]
    return out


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


@dataclass
class RecordedBlock:
    """A block of recorded control periods (:meth:`StepRecorder.take`).

    ``stamps_ns`` (N,) stamps (ns), ``payloads`` one (N, size) ``uint8`` array of CDR
    messages per topic of :attr:`StepRecorder.topics`, ``ee_true`` (N, 3) the true
    end-effector positions (``world_ned``, m) the twin logs.
    """

    stamps_ns: np.ndarray
    payloads: list[np.ndarray]
    ee_true: np.ndarray


class StepRecorder:
    """The bag messages of the control periods (the graph's topics), a block at a time.

    Each period :meth:`record` copies the period's numbers into one row of a
    preallocated block (a copy: no array the cores hand out is kept by reference; the
    measured odometry's wire values are an immutable tuple, kept as it is);
    :meth:`take` encodes the block's rows at once into the bytes the nodes publish:
    :class:`uvms_msgs_py.streams.StreamEncoders`' ``*_block`` methods, row ``k`` bit for
    bit the per-message encoder of period ``k`` (test/unit/test_stream_blocks.py), so the
    twin's bag equals the graph's by construction (graph = in-process in
    test/harness/test_harness_graph.py). The vehicle's true odometry (a quaternion from
    Euler angles) is compiled (:func:`uvms_bringup.wire_kernels.odometry_wire_rows`,
    ``convert.odometry_wire`` bit for bit, as the loop's measured odometry); the
    end-effector poses of both states are one model call over the block
    (``UvmsModel.end_effector_poses``), in :meth:`take`; the measured odometry is the
    loop's own wire values (the allocator's input).

    Parameters
    ----------
    cores : CoreSet
        The run's cores (actuator, joint and coordinate names, dof).
    block_periods : int
        Rows of a block (periods encoded and written together; the twin: 1 s of sim time).
    """

    def __init__(self, cores: CoreSet, block_periods: int = 100) -> None:
        if block_periods < 1:
            raise ValueError(f'block_periods must be >= 1, got {block_periods}')
        types = {t.name: t.type for t in names.TOPICS}
        coordinates = cores.plant_model.coordinate_names
        self._enc = StreamEncoders(cores.actuator_names, names.joint_names(cores.n_joints),
                                   coordinates)
        #: ``(topic, msgtype)`` of the period's messages, in :meth:`take` order.
        self.topics = tuple((topic, types[topic]) for topic in (
            names.CLOCK_TOPIC, names.STATE_ODOMETRY_TOPIC, names.STATE_JOINTS_TOPIC,
            names.STATE_END_EFFECTOR_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC,
            names.GROUND_TRUTH_JOINTS_TOPIC, names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
            names.ACTUATORS_APPLIED_TOPIC, names.ACTUATORS_COMMAND_TOPIC,
            names.ACTUATORS_DEMAND_TOPIC, names.REFERENCE_SETPOINT_TOPIC,
            names.WRENCH_TOPIC))
        dof, p, nc = 6 + cores.n_joints, len(cores.actuator_names), len(coordinates)
        # columns of a row, in record() order
        widths = (('q_m', dof), ('w_m', dof), ('q_t', dof), ('w_t', dof),
                  ('applied', p), ('command', p), ('demand', p),
                  ('sp_q', nc), ('sp_qd', nc), ('sp_qdd', nc), ('wrench', 6))
        self._model = cores.plant_model
        self._cols: dict[str, slice] = {}
        pos = 0
        for key, width in widths:
            self._cols[key] = slice(pos, pos + width)
            pos += width
        self._rows = np.empty((block_periods, pos))
        self._stamps = np.empty(block_periods, dtype=np.int64)
        self._odom_m: list[Sequence[float]] = []  # the wire tuples (immutable floats)
        self._k = 0

    @property
    def pending(self) -> int:
        """Periods recorded and not yet taken."""
        return self._k

    def record(self, stamp_ns: int, odom_m: Sequence[float], q_m: np.ndarray,
               w_m: np.ndarray, q_t: np.ndarray, w_t: np.ndarray, applied: np.ndarray,
               out: Any) -> bool:
        """Copy one period's values into the block; return whether the block is full.

        ``odom_m`` is the tuple of the measured state's 13 odometry wire values
        (:func:`uvms_msgs_py.convert.odometry_wire`), ``q_m, w_m`` / ``q_t, w_t`` the
        measured / true coordinates and velocities (their end-effector poses are
        computed in :meth:`take`), ``applied`` the plant's
        applied efforts, ``out`` the allocator's output (command, demand, setpoint,
        wrench). A full block must be taken (:meth:`take`) before the next period.
        """
        k = self._k
        if k == len(self._stamps):
            raise RuntimeError('StepRecorder: the block is full; take() it first')
        sp = out.setpoint
        if type(odom_m) is not tuple or len(odom_m) != 13:
            raise ValueError(f'odom_m: the 13-tuple of convert.odometry_wire expected, '
                             f'got {type(odom_m).__name__} of {len(odom_m)}')
        np.concatenate((q_m, w_m, q_t, w_t, applied, out.command, out.demand,
                        sp[0], sp[1], sp[2], out.wrench), out=self._rows[k])
        self._stamps[k] = stamp_ns
        self._odom_m.append(odom_m)
        self._k = k + 1
        return self._k == len(self._stamps)

    def take(self) -> RecordedBlock:
        """Return the recorded periods' stamps, messages and true end-effector positions.

        Empties the block. The messages are one (N, size) ``uint8`` array per topic of
        :attr:`topics` (:meth:`uvms_bringup.bag.FrameWriter.write_block` writes them).
        """
        n, self._k = self._k, 0
        rows, c, enc = self._rows[:n], self._cols, self._enc
        stamps = cdr.StampBlock(self._stamps[:n])  # checked and converted once
        q_t, w_t = rows[:, c['q_t']], rows[:, c['w_t']]
        q_m, w_m = rows[:, c['q_m']], rows[:, c['w_m']]
        # the end-effector poses of the measured and the true states (the simulator's
        # state and ground-truth topics): one compiled call over the block, bit for bit
        # end_effector_pose of each row; their wire values in one vectorised call
        positions, rotations = self._model.end_effector_poses(np.concatenate((q_m, q_t)))
        ee_wire = wire_blocks.ee_pose_wire_block(positions, rotations)
        odom_t = wire_kernels.odometry_wire_rows(np.ascontiguousarray(q_t[:, :6]),
                                                 np.ascontiguousarray(w_t[:, :6]))
        odom_m = np.array(self._odom_m, dtype=np.float64).reshape(n, 13)
        self._odom_m.clear()
        return RecordedBlock(stamps.ns, [
            enc.clock_block(stamps),
            enc.odometry_wire_block(stamps, odom_m),
            enc.joints_block(stamps, q_m[:, 6:], w_m[:, 6:]),
            enc.ee_pose_wire_block(stamps, ee_wire[:n]),
            enc.odometry_wire_block(stamps, odom_t),
            enc.joints_block(stamps, q_t[:, 6:], w_t[:, 6:]),
            enc.ee_pose_wire_block(stamps, ee_wire[n:]),
            enc.actuators_block(stamps, rows[:, c['applied']]),
            enc.actuators_block(stamps, rows[:, c['command']]),
            # the allocator node publishes the demand with the command's stamp
            enc.actuators_block(stamps, rows[:, c['demand']]),
            enc.setpoint_block(stamps, rows[:, c['sp_q']], rows[:, c['sp_qd']],
                               rows[:, c['sp_qdd']]),
            enc.wrench_block(stamps, rows[:, c['wrench']]),
        ], positions[n:])
