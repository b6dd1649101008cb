"""Test-side references and a closed loop for the allocator tests (no planner, no simulator).

- :func:`square_offset`: the paper's square (Eqs. 26-27) as its Fourier series truncated
  at ``r = 30`` (coefficients of NOTES.md, "findings"), and its first two derivatives.
- :func:`clik_square`: that path for the end effector mapped to joint space by an
  acceleration-level closed-loop inverse kinematics (weighted pseudoinverse of the
  position rows of ``J``, vehicle roll and pitch frozen, null-space pull to the start
  posture). Independent of the planner under development.
- :func:`smooth_joint_plan`: a smooth joint-space trajectory (sums of sines).
- :func:`run_loop`: the allocator core against the model's own RK4 as the plant.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uvms_allocator import Allocator
from uvms_model import kernels as model_kernels
from uvms_model import UvmsModel
from uvms_msgs_py.paths import model_config_path

BENT_ARM = (1.0, -1.6, -0.4)  # rad, keeps clear of singularities on the square (NOTES)


def load_model() -> UvmsModel:
    return UvmsModel.from_yaml(model_config_path())


def rest_pose(model: UvmsModel) -> np.ndarray:
    q = np.zeros(model.dof)
    q[6:9] = BENT_ARM
    return q


def square_offset(t: float, L: float, k: float = 1.0, r_max: int = 30
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Square path offset (x, y) of Eqs. 26-27 by its series and its two derivatives."""
    p, v, a = np.zeros(2), np.zeros(2), np.zeros(2)
    for r in range(1, r_max + 1, 2):
        w = r * np.pi / L
        c = 8.0 * k / (r * np.pi) ** 2
        ax, ay, b = -c, c, c * np.sin(r * np.pi / 2)
        cs, sn = np.cos(w * t), np.sin(w * t)
        p += [ax * cs + b * sn, ay * cs + b * sn]
        v += [w * (-ax * sn + b * cs), w * (-ay * sn + b * cs)]
        a += [-w * w * (ax * cs + b * sn), -w * w * (ay * cs + b * sn)]
    return p, v, a


def clik_square(model: UvmsModel, q0: np.ndarray, L: float, duration: float,
                dt: float = 0.002, every: int = 10, kp: float = 100.0, kd: float = 20.0,
                kn: float = 1.0, dn: float = 2.0):
    """Joint-space reference for the square (start corner at the initial end effector).

    Returns ``(times, q, qd, qdd, ee)``: points every ``every * dt`` s and the desired
    end-effector positions at those times.
    """
    n = model.dof
    winv = np.ones(n)
    winv[3:5] = 0.0  # roll and pitch frozen: the reference keeps the vehicle level
    p_start = model.end_effector_pose(q0)[0]
    p0, _, _ = square_offset(0.0, L)
    centre = p_start.copy()
    centre[:2] -= p0
    q, qd = q0.copy(), np.zeros(n)
    times, Q, QD, QDD, EE = [], [], [], [], []
    steps = int(round(duration / dt))
    for i in range(steps + 1):
        t = i * dt
        off, doff, ddoff = square_offset(t, L)
        x_d = centre.copy()
        x_d[:2] += off
        xd_d = np.array([doff[0], doff[1], 0.0])
        xdd_d = np.array([ddoff[0], ddoff[1], 0.0])
        kin = model.end_effector_kinematics(q, qd)
        J = kin.jacobian[:3]
        JW = J * winv
        Jp = JW.T @ np.linalg.inv(JW @ J.T)
        acc = xdd_d - kin.jdot_qdot[:3] + kd * (xd_d - J @ qd) + kp * (x_d - kin.position)
        null = -kn * (q - q0) - dn * qd
        null *= winv
        qdd = Jp @ acc + (np.eye(n) - Jp @ J) @ null
        if i % every == 0:
            times.append(t)
            Q.append(q.copy())
            QD.append(qd.copy())
            QDD.append(qdd.copy())
            EE.append(x_d)
        qd = qd + dt * qdd
        q = q + dt * qd
    return (np.array(times), np.array(Q), np.array(QD), np.array(QDD), np.array(EE))


def smooth_joint_plan(q0: np.ndarray, duration: float, amplitude: np.ndarray,
                      period: float, dt: float = 0.05):
    """``q(t) = q0 + amplitude (1 - cos(2 pi t / period)) / 2`` sampled every ``dt``."""
    times = np.arange(0.0, duration + 1e-9, dt)
    w = 2 * np.pi / period
    s = 0.5 * (1 - np.cos(w * times))[:, None]
    sd = 0.5 * w * np.sin(w * times)[:, None]
    sdd = 0.5 * w * w * np.cos(w * times)[:, None]
    return times, q0 + amplitude * s, amplitude * sd, amplitude * sdd


@dataclass
class LoopLog:
    t: np.ndarray
    q: np.ndarray
    w: np.ndarray
    command: np.ndarray
    q_d: np.ndarray
    modes: list[str] = field(default_factory=list)
    outputs: list = field(default_factory=list)


# The simulator's actuator models (config/sim.yaml; test_allocator_core checks they are
# the allocator's defaults): Yoerger thrusters, first-order joint motors.
SIM_YOERGER = (0.064, 0.0162)  # alpha (1/rad), C_t (N s^2/rad^2)
SIM_JOINT_TAU = 0.02  # s


def plant_stepper(plant: UvmsModel, actuators: str = 'plant'):
    """The plant's own kernel (``UvmsModel.actuated_stepper``, as uvms_sim's Plant).

    ``actuators``: ``plant`` (Yoerger thrusters, first-order joints, as config/sim.yaml)
    or ``ideal``. The kernel clips the command and scales each output by its efficiency.
    """
    p = plant.n_actuators
    nt = p - (plant.dof - 6)
    kind = np.zeros(p, dtype=np.int64)
    p1, p2 = np.ones(p), np.ones(p)
    if actuators == 'plant':
        kind[:nt] = model_kernels.ACTUATOR_YOERGER
        p1[:nt], p2[:nt] = SIM_YOERGER
        kind[nt:] = model_kernels.ACTUATOR_FIRST_ORDER
        p1[nt:] = SIM_JOINT_TAU
    return plant.actuated_stepper(kind, p1, p2)


def run_loop(plant: UvmsModel, alloc: Allocator, q0: np.ndarray, duration: float,
             substeps: int = 5, events=None, noise=None, keep_outputs: bool = False,
             actuators: str = 'plant') -> LoopLog:
    """Step ``alloc`` against the plant kernel (zero-order hold over each period).

    ``events``: {step index: callable(alloc, plant_efficiency)}; ``noise``: callable
    ``(rng-free) (q, w) -> (q_meas, w_meas)``. The plant produces ``efficiency *
    output`` (failed: nothing); ``actuators`` as :func:`plant_stepper`.
    """
    T = alloc.config.period
    steps = int(round(duration / T))
    q, w = q0.copy(), np.zeros(plant.dof)
    xa = np.zeros(plant.n_actuators)
    stepper = plant_stepper(plant, actuators)
    eff = np.ones(plant.n_actuators)
    ts, qs, ws, cs, qds, modes, outs = [], [], [], [], [], [], []
    for k in range(steps + 1):
        if events and k in events:
            events[k](alloc, eff)
        t = k * T
        qm, wm = (q, w) if noise is None else noise(q, w)
        out = alloc.step(t, qm, wm)
        ts.append(t)
        qs.append(q.copy())
        ws.append(w.copy())
        cs.append(out.command.copy())
        qds.append(out.setpoint[0].copy())
        modes.append(out.status.mode)
        if keep_outputs:
            outs.append(out)
        q, w, xa, _ = stepper(q, w, xa, out.command, T / substeps, substeps, eff)
    return LoopLog(np.array(ts), np.array(qs), np.array(ws), np.array(cs), np.array(qds),
                   modes, outs)
