"""The simulated plant (uvms_sim): real-time factor of the plant alone and of sim_node.

- Plant.advance (thruster and joint dynamics fused with the RK4 plant, one compiled call
  per control period) beside the plain per-step ``UvmsModel.rk4_step`` loop and
  ``rk4_steps`` (no actuator dynamics), at the configured 1 kHz step;
- cost per simulated second against the number of arm links (3, 6, 12);
- sim_node in lockstep against a minimal command echo (a second process in a private ROS
  domain): simulated seconds per wall second over the graph.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any

from benchtools import per_call_us  # benchmarks/benchtools.py: run.py's directory
import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
MODEL_CONFIG = REPO / 'config' / 'uvms.yaml'
SIM_CONFIG = REPO / 'config' / 'sim.yaml'


def _params() -> dict[str, Any]:
    return yaml.safe_load(SIM_CONFIG.read_text())['sim_node']['ros__parameters']


def _long_arm(model: Any, n_links: int) -> Any:
    """The paper's system with ``n_links`` copies of its last link (a longer arm)."""
    from uvms_model import UvmsModel

    cfg = model.config
    links = list(cfg.links)
    last = links[-1]
    while len(links) < n_links:
        j = len(links) + 1
        links.append(dataclasses.replace(
            last, name=f'link_{j}', joint=dataclasses.replace(last.joint, name=f'joint_{j}')))
    return UvmsModel(dataclasses.replace(cfg, links=tuple(links[:n_links])))


def _plant(model: Any, **over: Any) -> Any:
    from uvms_msgs_py.names import flatten_parameters
    from uvms_sim import Plant, SimConfig

    flat = flatten_parameters(_params())
    n = model.n_joints
    flat.update({'actuator_names': list(model.actuator_names),
                 'initial_q': [0.0] * 6 + [0.3] * n, 'initial_w': [0.0] * (6 + n),
                 'actuator_efficiency': [1.0] * model.n_actuators})
    flat.update(over)
    return Plant(model, SimConfig.from_parameters(flat))


_NODE_RTF = r"""
import os, sys, threading, time
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from uvms_msgs_py import names, qos
ctx = Context(); rclpy.init(context=ctx)
node = rclpy.create_node('bench_echo', context=ctx)
pub = node.create_publisher(JointState, names.ACTUATORS_COMMAND_TOPIC, qos.QOS_STREAM)
acts = list(names.actuator_names(3)); seen = []
def on_state(msg):
    cmd = JointState(); cmd.header.stamp = msg.header.stamp; cmd.name = acts
    cmd.effort = [20.0] * len(acts); pub.publish(cmd)
    seen.append((time.monotonic(), msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))
node.create_subscription(Odometry, names.STATE_ODOMETRY_TOPIC, on_state, qos.QOS_STREAM)
ex = SingleThreadedExecutor(context=ctx); ex.add_node(node)
deadline = time.monotonic() + 60
while time.monotonic() < deadline and (len(seen) <= 50 or seen[-1][0] - seen[50][0] < 5.0):
    ex.spin_once(timeout_sec=0.05)
(w0, s0), (w1, s1) = seen[50], seen[-1]
print((s1 - s0) / (w1 - w0))
"""


def _node_rtf() -> float:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(90 + os.getpid() % 10)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    exe = REPO / 'install' / 'uvms_sim' / 'lib' / 'uvms_sim' / 'sim_node'
    sim = subprocess.Popen([str(exe)], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        out = subprocess.run([sys.executable, '-c', _NODE_RTF], env=env, check=True,
                             capture_output=True, text=True, timeout=120)
        return float(out.stdout.strip().splitlines()[-1])
    finally:
        os.killpg(sim.pid, 2)
        sim.wait(10)


def _windowed(plant: Any, cmd: Any) -> dict[str, Any]:
    """Plant.advance in chunks of 1 s simulated (100 periods) for a fixed wall time.

    This host's speed drifts by up to 2x within minutes (a shared VM): the distribution
    over many chunks says more than one minimum. ``UVMS_BENCH_SIM_WINDOW_S`` sets the
    window (default 20 s).
    """
    window = float(os.environ.get('UVMS_BENCH_SIM_WINDOW_S', '20'))
    rtf = []
    end = time.perf_counter() + window
    while time.perf_counter() < end:
        plant.reset()
        t0 = time.perf_counter()
        for _ in range(100):
            plant.advance(cmd)
        rtf.append(1.0 / (time.perf_counter() - t0))
    arr = np.array(rtf)
    return {'name': f'Plant.advance in 1 s chunks over {window:.0f} s wall (median)',
            'value': float(np.median(arr)), 'unit': 'x real time',
            'note': f'{arr.size} chunks: best {arr.max():.0f}x, '
                    f'p10 {np.percentile(arr, 10):.0f}x, worst {arr.min():.0f}x; '
                    f'{100 * np.mean(arr >= 100):.0f} % of chunks >= 100x'}


def run() -> list[dict[str, Any]]:
    from uvms_model import UvmsModel

    model = UvmsModel.from_yaml(MODEL_CONFIG)
    model.warm_up()
    rows: list[dict[str, Any]] = []
    plant = _plant(model, **{'noise.enabled': False})
    cmd = np.full(model.n_actuators, 20.0)
    period = plant.config.control_period
    us = per_call_us(lambda: plant.advance(cmd))
    rows.append({'name': 'Plant.advance, 1 kHz RK4 + Yoerger thrusters + joint dynamics',
                 'value': period * 1e6 / us, 'unit': 'x real time',
                 'note': f'{us:.0f} us per 10 ms control period (10 steps, one kernel call); '
                         'goal >= 100x'})
    q = np.zeros(model.dof)
    w = np.zeros(model.dof)
    us_step = per_call_us(lambda: model.rk4_step(q, w, cmd, 1e-3))
    rows.append({'name': 'plain UvmsModel.rk4_step loop (1 ms, no actuator dynamics)',
                 'value': 1e3 / us_step, 'unit': 'x real time',
                 'note': f'{us_step:.1f} us per step through the Python API'})
    us_10 = per_call_us(lambda: model.rk4_steps(q, w, cmd, 1e-3, 10))
    rows.append({'name': 'UvmsModel.rk4_steps, 10 steps per call', 'value': 1e4 / us_10,
                 'unit': 'x real time', 'note': f'{us_10 / 10:.1f} us per step'})
    # The host's speed drifts by 2x between days: this ratio does not (same kernels,
    # same process, interleaved). The baseline: rk4_step through the API at 72x.
    rows.append({'name': 'Plant.advance / rk4_step real-time ratio', 'value': us_step * 10 / us,
                 'unit': 'x', 'note': 'machine-independent; x 72 = the plant on the host '
                                      'speed the issue measured rk4_step at (72x)'})
    stepper = plant._stepper  # the compiled call alone: 1 s of plant in one call
    qa, wa = plant.true_state()
    xa = plant.actuator_state()
    ones = np.ones(model.n_actuators)
    held, applied = np.empty(model.n_actuators), np.empty(model.n_actuators)
    us_k = per_call_us(lambda: stepper.advance_into(qa.copy(), wa.copy(), xa.copy(), held,
                                                    applied, cmd, 1e-3, 1000, ones, None),
                       min_time_s=0.5, repeats=5)
    rows.append({'name': 'plant kernel alone, 1000 steps per call', 'value': 1e6 / us_k,
                 'unit': 'x real time',
                 'note': f'{us_k / 1000:.1f} us per RK4 step (4 forward dynamics + actuators)'})
    rows.append(_windowed(plant, cmd))
    noisy = _plant(model)
    rows.append({'name': 'Plant.measure (seeded noise draw)',
                 'value': per_call_us(noisy.measure), 'unit': 'us/call'})
    current = _plant(model, **{'noise.enabled': False, 'current.velocity_ned': [0.3, 0.1, 0.0]})
    us_c = per_call_us(lambda: current.advance(cmd))
    rows.append({'name': 'Plant.advance with a water current', 'value': period * 1e6 / us_c,
                 'unit': 'x real time', 'note': f'{us_c:.0f} us per control period'})
    for n_links in (3, 6, 12):
        m = _long_arm(model, n_links)
        p = _plant(m, **{'noise.enabled': False})
        u = np.zeros(m.n_actuators)
        us_n = per_call_us(lambda p=p, u=u: p.advance(u), min_time_s=0.1, repeats=5)
        rows.append({'name': f'Plant cost per simulated second, {n_links} links',
                     'value': us_n / period / 1e3, 'unit': 'ms',
                     'note': f'{period * 1e6 / us_n:.0f}x real time ({6 + n_links} dof)'})
    t0 = time.perf_counter()
    try:
        rows.append({'name': 'sim_node lockstep vs a command echo', 'value': _node_rtf(),
                     'unit': 'x real time',
                     'note': 'two processes, one round trip per 10 ms period, '
                             f'{time.perf_counter() - t0:.0f} s run'})
    except (subprocess.SubprocessError, OSError, ValueError, IndexError) as exc:
        rows.append({'name': 'sim_node lockstep vs a command echo', 'value': float('nan'),
                     'unit': 'x real time', 'note': f'failed: {exc}'})
    return rows


if __name__ == '__main__':
    for row in run():
        print(row)
