"""Throughput of the numpy <-> message conversions of uvms_msgs_py (message boundary)."""

from __future__ import annotations

from typing import Any

from benchtools import per_call_us  # benchmarks/benchtools.py: run.py's directory
import numpy as np


def run() -> list[dict[str, Any]]:
    from rclpy.serialization import serialize_message

    from uvms_msgs_py import convert, names

    stamp = convert.time_to_msg(1.0)
    eta = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    nu = np.array([0.5, 0.1, 0.0, 0.01, 0.02, 0.03])
    odom = convert.odometry_to_msg(eta, nu, stamp)
    actuators = names.actuator_names(3)
    effort = np.linspace(-100, 100, len(actuators))
    act = convert.actuators_to_msg(actuators, effort, stamp)
    coords = names.coordinate_names(3)
    k = len(coords)
    q = np.zeros(k)
    setpoint = convert.setpoint_to_msg(coords, q, q, q, stamp)
    n_traj = 1000
    traj_arrays = np.zeros((3, n_traj, k))
    times = np.linspace(0, 10, n_traj)
    traj = convert.trajectory_to_msg(coords, times, *traj_arrays, stamp)

    from uvms_msgs_py import cdr, frames

    R = frames.rotation_from_euler(0.1, 0.2, 0.3)
    odom_enc, pose_enc = cdr.odometry(), cdr.pose_stamped()
    act_enc = cdr.joint_state(actuators, nan_fields=('position', 'velocity'))
    rows = [
        ('odometry_to_msg', lambda: convert.odometry_to_msg(eta, nu, stamp)),
        ('odometry_from_msg', lambda: convert.odometry_from_msg(odom)),
        ('actuators_to_msg (11 actuators)', lambda: convert.actuators_to_msg(actuators, effort,
                                                                             stamp)),
        ('actuators_from_msg (11 actuators)', lambda: convert.actuators_from_msg(act)),
        ('setpoint_to_msg (9 coordinates)', lambda: convert.setpoint_to_msg(coords, q, q, q,
                                                                            stamp)),
        ('setpoint_from_msg (9 coordinates)', lambda: convert.setpoint_from_msg(setpoint)),
        ('serialize_message(setpoint) (rclpy CDR, reference)',
         lambda: serialize_message(setpoint)),
        # the in-process twin's per-message path: wire values + pre-built CDR (cdr.pack)
        ('odometry_wire + cdr odometry pack (twin path)',
         lambda: odom_enc.pack(1_000_000_000, convert.odometry_wire(eta, nu))),
        ('serialize_message(odometry_to_msg) (rclpy, reference)',
         lambda: serialize_message(convert.odometry_to_msg(eta, nu, stamp))),
        ('ee_pose_wire + cdr pose pack (twin path)',
         lambda: pose_enc.pack(1_000_000_000, convert.ee_pose_wire(eta[:3], R))),
        ('cdr actuators pack (11 efforts, NaN fields constant; twin path)',
         lambda: act_enc.pack(1_000_000_000, effort.tolist())),
    ]
    out: list[dict[str, Any]] = [
        {'name': name, 'value': per_call_us(func), 'unit': 'us/call', 'note': ''}
        for name, func in rows
    ]
    for name, func in [
        (f'trajectory_to_msg ({n_traj} points x {k})',
         lambda: convert.trajectory_to_msg(coords, times, *traj_arrays, stamp)),
        (f'trajectory_from_msg ({n_traj} points x {k})',
         lambda: convert.trajectory_from_msg(traj)),
    ]:
        out.append({'name': name, 'value': per_call_us(func) / 1e3, 'unit': 'ms/call',
                    'note': 'once per plan (transient-local topic)'})
    return out
