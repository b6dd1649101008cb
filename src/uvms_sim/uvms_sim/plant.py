"""The simulated plant: vehicle-manipulator dynamics, actuator dynamics, faults, sensors.

``Plant(model, config)`` integrates Eqs. 10-11 of the paper (``qdot = B(q) w``,
``M wdot + xi = E F``) together with the thruster and joint-actuator dynamics, one
compiled call per control period (``UvmsModel.actuated_steps``), with the command held
over the period (zero-order hold). Time is kept as an integer count of plant steps, so
``time`` is exact at every control instant ``t_k = k T``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_model.actuators import actuator_parameters
from uvms_model.model import RK4_TABLEAU, UvmsModel
from uvms_sim.command import CommandCheck, CommandValidator
from uvms_sim.config import SimConfig, SimConfigError

FloatArray = NDArray[np.float64]
__all__ = ['CommandCheck', 'CommandValidator', 'Plant', 'TABLEAUS', 'plant_model']

# Butcher tableaus (A, b) of the selectable explicit methods.
TABLEAUS: dict[str, tuple[FloatArray, FloatArray]] = {
    'rk4': RK4_TABLEAU,
    'heun': (np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.5, 0.5])),
    'euler': (np.array([[0.0]]), np.array([1.0])),
}
ORDERS = {'rk4': 4, 'heun': 2, 'euler': 1}


def plant_model(model: UvmsModel, config: SimConfig) -> UvmsModel:
    """Return the plant's model: ``model`` (nominal) or ``model.perturbed(scale, seed)``."""
    if config.model_error == 'perturbed':
        return model.perturbed(config.model_error_scale, config.model_error_seed)
    return model


class Plant:
    """The simulated vehicle-manipulator system (see ``docs/sim.md``).

    Parameters
    ----------
    model : UvmsModel
        The plant's model (use :func:`plant_model` for the configured model error).
    config : SimConfig
        Validated configuration; its actuator names must be the model's.
    """

    def __init__(self, model: UvmsModel, config: SimConfig) -> None:
        if tuple(model.actuator_names) != config.actuator_names:
            raise SimConfigError(f'sim_node.actuator_names: {list(config.actuator_names)} '
                                 f'differ from the model\'s {list(model.actuator_names)}')
        if len(config.initial_q) != model.dof:
            raise SimConfigError(f'sim_node.initial_q: needs {model.dof} entries')
        self.model = model
        self.config = config
        p = model.n_actuators
        nt = config.n_thrusters
        thr = config.thrusters
        act = actuator_parameters(
            nt, p - nt, thr.model, config.joint_model, alpha=thr.alpha,
            thrust_coefficient=thr.thrust_coefficient,
            thruster_time_constant_s=thr.time_constant_s,
            joint_time_constant_s=config.joint_time_constant_s, prefix='sim_node.')
        self._tableau = TABLEAUS[config.integrator]
        self._stepper = model.actuated_stepper(act.kind, act.p1, act.p2, self._tableau)
        self._steps = config.steps_per_period
        self._period = config.control_period
        self._dt = config.plant_dt
        self._rng = np.random.default_rng(config.noise.seed)
        self._noise_enabled = config.noise.enabled  # the config is frozen
        self._dof = model.dof
        n = config.noise
        dof = model.dof
        nj = dof - 6
        self._noise_mean = np.array(
            [n.position_mean_m] * 3 + [n.angle_mean_rad] * (3 + nj)
            + [n.linear_velocity_mean_mps] * 3 + [n.angular_velocity_mean_radps] * (3 + nj))
        self._noise_sd = np.array(
            [n.position_sd_m] * 3 + [n.angle_sd_rad] * (3 + nj)
            + [n.linear_velocity_sd_mps] * 3 + [n.angular_velocity_sd_radps] * (3 + nj))
        self._step_count = 0
        cur = config.current
        self._still_water = not any(cur.velocity_ned) and not any(cur.amplitude_ned)
        self._efficiency = np.array(config.actuator_efficiency, dtype=np.float64)
        self._flagged = self._efficiency < config.fault_flag_below
        self._pending: list[tuple[int, str, float]] = []  # (due step, actuator, reported)
        self._q: FloatArray = np.zeros(dof)
        self._w: FloatArray = np.zeros(dof)
        self._xa: FloatArray = np.zeros(p)
        self._command: FloatArray = np.zeros(p)
        self._applied: FloatArray = np.zeros(p)
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return self._step_count * self._dt

    @property
    def step_count(self) -> int:
        """Plant steps taken since construction."""
        return self._step_count

    def true_state(self) -> tuple[FloatArray, FloatArray]:
        """Exact ``(q, w)``: coordinates (m, rad; ``world_ned``) and body velocities (FRD)."""
        return self._q.copy(), self._w.copy()

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """Measured ``(q, w)``: the true state plus one seeded Gaussian draw (bias + noise).

        Linear quantities get the position / linear-velocity noise, angles and joint
        angles the angular noise, angular and joint rates the angular-velocity noise.
        """
        if not self._noise_enabled:
            return self.true_state()
        dof = self._dof
        draw = self._noise_mean + self._noise_sd * self._rng.standard_normal(2 * dof)
        return self._q + draw[:dof], self._w + draw[dof:]  # new arrays: no copies needed

    def current_velocity(self) -> FloatArray:
        """Water current now (``world_ned``, m/s)."""
        return self.config.current.at(self.time)

    def _current(self) -> FloatArray | None:
        """Return the current held over the next period (``None``: still water, fast path)."""
        if self._still_water:
            return None
        current = self.config.current.at(self.time)  # a new array: frozen without a copy
        current.setflags(write=False)
        return current

    def actuator_state(self) -> FloatArray:
        """Return the actuator states (rad/s: Yoerger thrusters; N, N m: first order)."""
        return self._xa.copy()

    def applied_efforts(self) -> FloatArray:
        """Efforts the actuators produce now (N, N m): dynamics, faults and limits included."""
        return self._applied.copy()

    def commanded(self) -> FloatArray:
        """Return the command held over the last period (N, N m, clipped to the limits)."""
        return self._command.copy()

    # ------------------------------------------------------------------ stepping
    def advance(self, command: ArrayLike, duration: float | None = None) -> None:
        """Integrate one control period with ``command`` (N, N m) held (zero-order hold).

        ``duration`` (s) must be the control period (``None``: the period). The plant takes
        ``plant_rate_hz / control_rate_hz`` steps of the configured integrator in one
        compiled call; the thruster states step with the plant's own step.

        Raises
        ------
        ValueError
            A command of the wrong length or with non-finite entries (check commands
            with :class:`CommandValidator` first), or another duration.
        """
        u = command
        if not (isinstance(u, np.ndarray) and u.dtype == np.float64 and u.ndim == 1
                and u.flags.c_contiguous and u.flags.writeable):
            # one compiled signature: a read-only or strided array is copied first
            u = np.array(command, dtype=np.float64).reshape(-1)
        if u.shape[0] != self.model.n_actuators:
            raise ValueError(f'command: {self.model.n_actuators} finite efforts needed '
                             f'(got {u.shape[0]})')
        period = self._period
        if duration is not None and abs(float(duration) - period) > 1e-9:
            raise ValueError(f'duration: the plant advances by its control period {period} s '
                             f'(got {duration})')
        # In place, all or nothing: the kernel checks the command's finiteness, clips it
        # into _command and advances _q, _w, _xa; on an error none of them changes.
        # State, efficiency and current are the plant's own, already valid: no re-checks.
        self._stepper.advance_into(self._q, self._w, self._xa, self._command, self._applied,
                                   u, self._dt, self._steps, self._efficiency,
                                   self._current())
        self._step_count += self._steps

    def _outputs(self) -> FloatArray:
        """Compute the applied efforts of the current actuator state (no time passes)."""
        *_, applied = self._stepper(self._q, self._w, self._xa, self._command, self._dt, 0,
                                    self._efficiency, None)
        return applied

    # ------------------------------------------------------------------ faults
    def efficiency(self) -> FloatArray:
        """Actuator efficiencies (1 healthy, 0 failed, between: partial)."""
        return self._efficiency.copy()

    def set_actuator_efficiency(self, actuator: str, efficiency: float) -> None:
        """Fail (0), restore (1) or degrade an actuator from now on; its output scales at once.

        A change of the health monitor's flag (efficiency below ``fault_flag_below``)
        schedules a fault report ``fault_detection_delay_s`` later (none when
        ``fault_report`` is false).
        """
        if actuator not in self.config.actuator_names:
            raise ValueError(f'unknown actuator {actuator!r}')
        eff = float(efficiency)
        if not 0.0 <= eff <= 1.0:
            raise ValueError(f'efficiency of {actuator} must be in [0, 1] (got {efficiency})')
        i = self.config.actuator_names.index(actuator)
        self._efficiency[i] = eff
        self._applied = self._outputs()
        flagged = eff < self.config.fault_flag_below
        if flagged != self._flagged[i]:
            self._flagged[i] = flagged
            if self.config.fault_report:
                delay_steps = math.ceil(self.config.fault_detection_delay_s / self._dt - 1e-9)
                self._pending.append((self._step_count + delay_steps, actuator,
                                      0.0 if flagged else 1.0))

    def due_fault_reports(self) -> list[tuple[str, float]]:
        """Health monitor: the reports due now, ``[(actuator, 0.0 faulty | 1.0 healthy)]``.

        Each is returned once, in the order the faults happened.
        """
        due = [(a, e) for s, a, e in self._pending if s <= self._step_count]
        self._pending = [item for item in self._pending if item[0] > self._step_count]
        return due

    # ------------------------------------------------------------------ reset
    def reset(self, new_instant: bool = False) -> None:
        """Restore the initial state (config): ``q``, ``w``, actuator states, held command.

        Time, faults (efficiencies) and the noise generator go on (``/sim_node/reset``
        keeps the clock monotonic and the injected faults). ``new_instant``: time moves
        on by one control period (nothing integrated), so that the restored state has a
        stamp of its own when the state of the present one was already published (a
        controller answers a stamp it has seen with its cached command).
        """
        if new_instant:
            self._step_count += self._steps
        self._q = np.array(self.config.initial_q, dtype=np.float64)
        self._w = np.array(self.config.initial_w, dtype=np.float64)
        self._xa = np.zeros(self.model.n_actuators)
        self._command = np.zeros(self.model.n_actuators)
        self._applied = self._outputs()
