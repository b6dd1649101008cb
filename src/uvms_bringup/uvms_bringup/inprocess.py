"""``uvms run --in-process``: the planner, allocator and plant cores in one process, no DDS.

The loop steps the cores in the order of the lockstep graph (``docs/architecture.md``,
"one control period") and passes every value through the same message conversions the
nodes use (``uvms_msgs_py.convert``: ENU/FLU on the wire, stamps at 1 ns), so it is the
oracle of the graph run: same scenario and seed, same ground truth (tested to 1e-6 m).
It writes the same bag layout as the recorder (the contract topics the loop produces).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
import json
from pathlib import Path
import time
from typing import Any

import numpy as np

from uvms_msgs_py import convert, names


@dataclass
class InProcessResult:
    """Outcome of one in-process run."""

    run_dir: Path
    bag_dir: Path
    wall_time_s: float
    sim_time_s: float
    steps: int
    ee_positions: np.ndarray  # (steps, 3) ground-truth end effector, world_ned (m)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float('nan')


Writer = Callable[[str, Any, int], None]  # (topic, message, stamp_ns)


def _ns(t: float) -> int:
    msg = convert.time_to_msg(t)
    return int(msg.sec) * 1_000_000_000 + int(msg.nanosec)


def _exact_path(plan: Any) -> Any:
    """Return the planner node's ``/uvms/reference/exact_task_path`` message of ``plan``."""
    from uvms_planner import planner_node

    return planner_node.exact_path_message(plan, planner_node.load_model(
        plan.config.model_config))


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
    """
    from uvms_bringup import cores

    run_dir.mkdir(parents=True, exist_ok=True)
    setup = cores.build(params)
    plan_msg = setup.trajectory_msg
    _names, times, q_p, qd_p, qdd_p = convert.trajectory_from_msg(plan_msg)
    start = convert.time_from_msg(plan_msg.header.stamp)
    setup.allocator.set_trajectory(start, times, q_p, qd_p, qdd_p)
    end = float(end_time_s if end_time_s is not None else start + times[-1])
    rate = float(params[names.SIM_NODE]['control_rate_hz'])
    steps = round(end * rate)
    pending = sorted(events, key=lambda e: e.at)

    writer = None
    if write_bag:
        from uvms_bringup.bag import BagWriter

        writer = BagWriter(run_dir / 'bag', metadata={**metadata, 'mode': 'in_process'})
        writer.write(names.REFERENCE_TRAJECTORY_TOPIC, plan_msg, _ns(start))
        writer.write(names.REFERENCE_TASK_PATH_TOPIC, setup.task_path_msg, _ns(start))
        writer.write(names.REFERENCE_EXACT_TASK_PATH_TOPIC, _exact_path(setup.plan),
                     _ns(start))

    ee = np.empty((steps, 3))
    wall0 = time.monotonic()  # the loop only, as the graph's wall time starts at t = 0
    n_joints = setup.n_joints
    joint_names = names.joint_names(n_joints)
    actuators = setup.actuator_names
    try:
        # The graph's simulator pauses at the end before it publishes the state of t_end:
        # states t_0 .. t_{steps-1}, each followed by its period.
        for k in range(steps):
            t_nom = k / rate
            stamp = convert.time_to_msg(t_nom)
            t = convert.time_from_msg(stamp)
            stamp_ns = _ns(t_nom)
            # 1. scenario events at t_k
            while pending and abs(pending[0].at - t) < 1e-6:
                cores.apply_event(setup, pending.pop(0))
            # 2. health-monitor reports due at t_k
            for actuator, efficiency in setup.plant.due_fault_reports():
                setup.allocator.report_fault(actuator, efficiency)
            # 3. measure (noise drawn) and convert as the nodes do
            q_m, w_m = setup.plant.measure()
            q_t, w_t = setup.plant.true_state()
            odom = convert.odometry_to_msg(q_m[:6], w_m[:6], stamp)
            joints = convert.joint_state_to_msg(joint_names, q_m[6:], w_m[6:], stamp)
            eta, nu = convert.odometry_from_msg(odom)
            _n, jq, jw, _e = convert.joint_state_from_msg(joints, joint_names)
            q_in = np.concatenate([eta, jq])
            w_in = np.concatenate([nu, jw])
            # 4. the allocator's command for t_k
            out = setup.allocator.step(t, q_in, w_in)
            cmd_msg = convert.actuators_to_msg(actuators, out.command, stamp)
            _n, command = convert.actuators_from_msg(cmd_msg, actuators)
            p_ee, _R = setup.plant_model.end_effector_pose(q_t)
            ee[k] = p_ee
            if writer is not None:
                cores.record_step(writer, setup, stamp, stamp_ns, q_m, w_m, q_t, w_t, odom,
                                  joints, cmd_msg, out)
            if progress is not None and k % 50 == 0:
                progress(t, end)
            # 5. integrate [t_k, t_k+1] with the command held
            setup.plant.advance(command, 1.0 / rate)
    finally:
        wall = time.monotonic() - wall0
        if writer is not None:
            writer.update_metadata({'wall_time_s': f'{wall:.6f}', 'sim_time_s': f'{end:.6f}',
                                    'real_time_factor': f'{end / wall:.6f}'})
            writer.close()
    (run_dir / 'run.json').write_text(json.dumps({
        'mode': 'in_process', 'wall_time_s': wall, 'sim_time_s': end, 'steps': steps,
        'real_time_factor': end / wall if wall > 0 else None}, indent=2))
    if progress is not None:
        progress(end, end)
    return InProcessResult(run_dir, run_dir / 'bag', wall, end, steps, ee)
