"""``uvms run --in-process``: the planner, allocator and plant cores in one process, no DDS.

The loop steps the cores in the order of the lockstep graph (``docs/architecture.md``,
"one control period") and passes every value through the same message conversions the
nodes use (``uvms_msgs_py.convert``: ENU/FLU on the wire, stamps at 1 ns), so it is the
oracle of the graph run: same scenario and seed, same ground truth (tested to 1e-6 m),
and the same canonical CDR on the command and ground-truth topics (tested).
It writes the same bag layout as the recorder (the contract topics the loop produces).

Speed: no message objects in the loop. The allocator's input takes the odometry round
trip on the wire values (``convert.odometry_wire`` / ``odometry_from_wire``, which the
nodes use; the message holds float64 values exactly), in one compiled call
(:func:`uvms_bringup.wire_kernels.odometry_round_trip`, bit for bit those functions,
tested). For the bag a period only
copies its numbers into a row of :class:`uvms_bringup.cores.StepRecorder`'s block; every
:data:`BLOCK_S` of sim time the block is encoded at once into the bytes the nodes publish
(``StreamEncoders.*_block``, bit for bit the per-message encoders) and written as whole
MCAP chunks (:meth:`uvms_bringup.bag.FrameWriter.write_block`), then flushed: a killed
run leaves its bag readable up to the last block.
:class:`StageTimer` splits each period's cost (``run.json``, ``stage_us_per_period``;
``benchmarks/bench_loop.py``; ``docs/architecture.md``, "The in-process twin's control
period").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
import json
from pathlib import Path
import time
from types import ModuleType
from typing import Any

import numpy as np

from uvms_bringup.bag_messages import header_stamp_ns
from uvms_msgs_py import convert, names

#: Stages of a control period in :class:`StageTimer` (the loop benchmark's split).
STAGES = ('plant', 'allocator', 'conversions', 'bag', 'other')
#: Sim time (s) of a bag block: its periods are encoded, written and flushed together,
#: so a killed twin loses at most this much of its bag (docs/architecture.md: a block
#: costs about 0.5 ms besides its periods, so 5 s, about 0.13 s of wall time at 40x).
BLOCK_S = 5.0


class StageTimer:
    """Wall time of a loop, split by stage: each :meth:`lap` charges the time since the last.

    A lap costs about 0.1-0.2 us (``time.perf_counter_ns``). Reusable by any loop (the
    in-process twin, a node's callback): ``timer.lap('plant')`` after the plant's work,
    and so on; :meth:`per_period_us` divides by the periods run.
    """

    def __init__(self, stages: tuple[str, ...] = STAGES) -> None:
        self.totals_ns = dict.fromkeys(stages, 0)
        self._last = time.perf_counter_ns()

    def restart(self) -> None:
        """Start the next lap now (the time since the last lap is charged to nothing)."""
        self._last = time.perf_counter_ns()

    def lap(self, stage: str) -> None:
        """Charge the time since the previous lap (or :meth:`restart`) to ``stage``."""
        now = time.perf_counter_ns()
        self.totals_ns[stage] += now - self._last
        self._last = now

    def per_period_us(self, periods: int) -> dict[str, float]:
        """Return the mean time per period of each stage (us)."""
        n = max(int(periods), 1)
        return {k: v / n / 1e3 for k, v in self.totals_ns.items()}


@dataclass
class InProcessResult:
    """Outcome of one in-process run.

    ``wall_time_s`` is the loop (first period to the last message written),
    ``setup_time_s`` the cores' construction before it (planning is done before, in
    :func:`uvms_bringup.params.node_parameters`), ``stage_us`` the loop's mean cost per
    control period by stage (:data:`STAGES`, us), ``bag_close_s`` the bag's close after
    the loop (summary, ``metadata.yaml``).
    """

    run_dir: Path
    bag_dir: Path
    wall_time_s: float
    sim_time_s: float
    steps: int
    ee_positions: np.ndarray  # (steps, 3) ground-truth end effector, world_ned (m)
    setup_time_s: float = 0.0
    stage_us: dict[str, float] = field(default_factory=dict)
    bag_close_s: float = 0.0

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float('nan')


def _ns(t: float) -> int:
    msg = convert.time_to_msg(t)
    return int(msg.sec) * 1_000_000_000 + int(msg.nanosec)


def _exact_path(plan: Any) -> Any:
    """Return the planner node's ``/uvms/reference/exact_task_path`` message of ``plan``."""
    from uvms_planner import planner_node

    return planner_node.exact_path_message(plan, planner_node.load_model(
        plan.config.model_config))


def _planner_status(plan: Any, start: float) -> Any:
    """Return the ``/diagnostics`` message of planner_node's status after ``plan``.

    The node's own status (``uvms_planner.service.plan_status``), so the report reads the
    twin's feasibility and realizability numbers as it reads the graph's.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from uvms_planner.service import plan_status, WARN

    level, message, values = plan_status(plan)
    status = DiagnosticStatus(
        level=DiagnosticStatus.WARN if level == WARN else DiagnosticStatus.OK,
        name='/' + names.PLANNER_NODE, hardware_id='uvms', message=message,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = convert.time_to_msg(start)
    return msg


def _write_block(frame: Any, recorder: Any, ee: np.ndarray, written: int) -> int:
    """Encode and write the recorder's block, log its true end-effector positions.

    Returns the periods written so far (``written`` plus the block's).
    """
    block = recorder.take()
    frame.write_block(block.stamps_ns, block.payloads)
    n = len(block.stamps_ns)
    ee[written:written + n] = block.ee_true
    return written + n


@dataclass
class _Bag:
    """The twin's bag: its writer, the block recorder and the block frame of the loop."""

    writer: Any
    recorder: Any
    frame: Any


@dataclass
class _Loop:
    """The loop's state, kept where the ``finally`` of :func:`run_in_process` reads it.

    ``ee`` (steps, 3): the ground-truth end-effector positions, world_ned (m), logged with
    each written block; ``written``: the periods logged so far; ``answers``: the fault
    responses' messages ``(topic, msg, stamp_ns)``, written to the bag at the end.
    """

    setup: Any
    bag: _Bag | None
    rate: float
    steps: int
    pending: list[Any]
    ee: np.ndarray
    answers: list[tuple[str, Any, int]] = field(default_factory=list)
    written: int = 0
    timer: StageTimer = field(default_factory=StageTimer)


def run_in_process(
    run_dir: Path,
    params: Mapping[str, Mapping[str, Any]],
    events: list[Any],
    end_time_s: float | None,
    metadata: Mapping[str, Any],
    progress: Callable[[float, float], None] | None = None,
    write_bag: bool = True,
) -> InProcessResult:
    """Run one scenario method with the cores stepped in one process.

    Parameters are those of :func:`uvms_bringup.harness.run_graph`: ``params`` holds the
    ``ros__parameters`` of each node (the same dicts the graph's params files hold).
    Steps: the cores built and the plan handed to the allocator (:func:`_set_up`), the
    bag opened (:func:`_open_bag`), the periods (:func:`_run_periods`), the last block
    and the bag closed (:func:`_finish`), ``run.json``.
    """
    from uvms_bringup import cores  # (and its compiled wire_kernels) before the clock

    t_setup = time.monotonic()
    run_dir.mkdir(parents=True, exist_ok=True)
    setup, start, end, rate, steps = _set_up(cores, params, end_time_s)
    pending = sorted(events, key=lambda e: e.at)
    bag = _open_bag(cores, run_dir, metadata, setup, start, rate) if write_bag else None
    setup_time = time.monotonic() - t_setup

    loop = _Loop(setup, bag, rate, steps, pending, np.empty((steps, 3)))
    wall0 = time.monotonic()  # the loop only, as the graph's wall time starts at t = 0
    loop.timer.restart()
    try:
        _run_periods(loop, cores, end, progress)
    finally:
        wall, close_s = _finish(loop, wall0, end)
    stage_us = loop.timer.per_period_us(steps)
    (run_dir / 'run.json').write_text(json.dumps({
        'mode': 'in_process', 'wall_time_s': wall, 'sim_time_s': end, 'steps': steps,
        'real_time_factor': end / wall if wall > 0 else None, 'setup_time_s': setup_time,
        'bag_close_s': close_s, 'stage_us_per_period': stage_us,
        'fault_responses': [dict(d.summary()) for d in setup.decisions]}, indent=2))
    if progress is not None:
        progress(end, end)
    return InProcessResult(run_dir, run_dir / 'bag', wall, end, steps, loop.ee, setup_time,
                           stage_us, close_s)


def _set_up(cores: ModuleType, params: Mapping[str, Mapping[str, Any]],
            end_time_s: float | None) -> tuple[Any, float, float, float, int]:
    """Build the cores and hand the planned trajectory to the allocator.

    Returns ``(setup, start, end, rate, steps)``: the :func:`uvms_bringup.cores.build`
    setup, the plan's start and the run's end (sim time, s; the plan's end unless
    ``end_time_s``), the control rate (Hz) and the number of periods. ``cores`` is
    :mod:`uvms_bringup.cores` (imported by the caller before its setup clock starts).
    """
    setup = cores.build(params)
    plan_msg = setup.trajectory_msg
    _names, times, q_p, qd_p, qdd_p = convert.trajectory_from_msg(plan_msg)
    start = convert.time_from_msg(plan_msg.header.stamp)
    setup.allocator.set_trajectory(start, times, q_p, qd_p, qdd_p)
    end = float(end_time_s if end_time_s is not None else start + times[-1])
    rate = float(params[names.SIM_NODE]['control_rate_hz'])
    return setup, start, end, rate, round(end * rate)


def _open_bag(cores: ModuleType, run_dir: Path, metadata: Mapping[str, Any], setup: Any,
              start: float, rate: float) -> _Bag:
    """Open the bag and write what the graph's nodes publish before the first period."""
    from uvms_bringup.bag import BagWriter

    plan_msg = setup.trajectory_msg
    writer = BagWriter(run_dir / 'bag', metadata={**metadata, 'mode': 'in_process'})
    writer.write(names.REFERENCE_TRAJECTORY_TOPIC, plan_msg, _ns(start))
    writer.write(names.REFERENCE_TASK_PATH_TOPIC, setup.task_path_msg, _ns(start))
    writer.write(names.REFERENCE_EXACT_TASK_PATH_TOPIC, _exact_path(setup.plan),
                 _ns(start))
    # the planner's status as planner_node reports its plan (the report reads the
    # feasibility and realizability numbers from it)
    writer.write(names.DIAGNOSTICS_TOPIC, _planner_status(setup.plan, start), _ns(start))
    writer.write(names.ACTUATORS_AVAILABILITY_TOPIC, convert.availability_to_msg(
        setup.actuator_names, setup.answered_efficiency, convert.time_to_msg(0.0)), 0)
    # one block = BLOCK_S of sim time: encoded and written (and flushed) together
    recorder = cores.StepRecorder(setup, block_periods=max(1, round(rate * BLOCK_S)))
    return _Bag(writer, recorder, writer.frame(recorder.topics))


def _events_due(loop: _Loop, cores: ModuleType, t: float, stamp_ns: int) -> None:
    """Apply what is due at ``t_k`` (steps 1-2b of a period, before the measurement).

    The scenario's events at ``t``, the health monitor's reports due, and the planner's
    answer to the allocator's new availability (its messages kept for the bag).
    """
    setup, pending = loop.setup, loop.pending
    while pending and abs(pending[0].at - t) < 1e-6:
        cores.apply_event(setup, pending.pop(0))
    for actuator, efficiency in setup.plant.due_fault_reports():
        setup.allocator.report_fault(actuator, efficiency)
    if not np.array_equal(setup.allocator.efficiency, setup.answered_efficiency):
        loop.answers += [(topic, msg, stamp_ns) for topic, msg in
                         cores.answer_availability(setup, t)]


def _run_periods(loop: _Loop, cores: ModuleType, end: float,
                 progress: Callable[[float, float], None] | None) -> None:
    """Step the periods ``t_0 .. t_{steps-1}`` in the lockstep graph's order."""
    from uvms_bringup import wire_kernels

    setup, rate, timer, ee = loop.setup, loop.rate, loop.timer, loop.ee
    wire = np.empty(convert.ODOMETRY_WIRE_SIZE)  # the measured odometry's wire values
    plant, allocator, model = setup.plant, setup.allocator, setup.plant_model
    recorder, frame = (loop.bag.recorder, loop.bag.frame) if loop.bag else (None, None)
    dt = 1.0 / rate
    # The graph's simulator pauses at the end before it publishes the state of t_end:
    # states t_0 .. t_{steps-1}, each followed by its period.
    for k in range(loop.steps):
        # the stamp of t_k at 1 ns, and its time in s as a node reads it back
        # (convert.time_to_msg / time_from_msg without the message)
        stamp_ns = convert.time_to_ns(k / rate)
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        t = sec + nsec * 1e-9
        _events_due(loop, cores, t, stamp_ns)  # 1-2b. events, fault reports, the answer
        timer.lap('other')
        # 3. measure (noise drawn) and convert as the nodes do
        q_m, w_m = plant.measure()
        q_t, w_t = plant.true_state()
        timer.lap('plant')
        # Odometry on the wire and back (float64 fields hold the wire values exactly,
        # so this is the allocator node's reading); joint states pass unchanged.
        # (wire_kernels: convert.odometry_wire and odometry_from_wire compiled, bit
        # for bit; the joints as measured, the vehicle as read back)
        q_in, w_in = np.empty_like(q_m), np.empty_like(w_m)
        wire_kernels.odometry_round_trip(q_m, w_m, wire, q_in, w_in)
        odom_m = tuple(wire.tolist())
        timer.lap('conversions')
        # 4. the allocator's command for t_k (on the wire: float64, unchanged)
        out = allocator.step(t, q_in, w_in)
        timer.lap('allocator')
        if frame is not None and recorder is not None:
            # the end-effector poses (bag and ee log) are computed with the block
            full = recorder.record(stamp_ns, odom_m, q_m, w_m, q_t, w_t,
                                   plant.applied_efforts(), out)
            timer.lap('conversions')
            if full:  # the block's messages: encoded and written at once
                loop.written = _write_block(frame, recorder, ee, loop.written)
                timer.lap('bag')
        else:
            ee[k] = model.end_effector_pose(q_t)[0]
            timer.lap('conversions')
        if progress is not None and k % 50 == 0:
            progress(t, end)
        timer.lap('other')
        # 5. integrate [t_k, t_k+1] with the command held
        plant.advance(np.array(out.command, dtype=np.float64), dt)
        timer.lap('plant')


def _finish(loop: _Loop, wall0: float, end: float) -> tuple[float, float]:
    """Write the last, partial block, the answers and close the bag (also after an error).

    The loop's wall time ends with its last message written, as the graph's ends at the
    final pause (the recorder closes its bag afterwards); the close is timed on its own
    (rosbags writes the summary and metadata.yaml: 0.1-0.3 s). Returns
    ``(wall_s, close_s)``.
    """
    bag = loop.bag
    if bag is not None and bag.recorder.pending:
        loop.written = _write_block(bag.frame, bag.recorder, loop.ee, loop.written)
        loop.timer.lap('bag')
    wall = time.monotonic() - wall0
    close_s = 0.0
    if bag is not None:
        for topic, msg, ns in loop.answers:
            # at the message's own stamp, as the recorder stores it (bag.py "Timestamps"):
            # a continuation's JointTrajectory keeps its plan's start (t = 0)
            own = header_stamp_ns(msg)
            bag.writer.write(topic, msg, ns if own is None else own)
        t_close = time.monotonic()
        bag.writer.update_metadata({'wall_time_s': f'{wall:.6f}', 'sim_time_s': f'{end:.6f}',
                                    'real_time_factor': f'{end / wall:.6f}'})
        bag.writer.close()
        close_s = time.monotonic() - t_close
    return wall, close_s
