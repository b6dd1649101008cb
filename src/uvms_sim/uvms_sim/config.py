"""Configuration of the simulated plant (``config/sim.yaml``, ``sim_node: ros__parameters:``).

Every value is representable as a ROS 2 parameter: scalars, homogeneous arrays, and nested
mappings that become dotted parameter names (``thrusters.model``). ``SimConfig`` is built
once from those parameters, validated, and frozen; an invalid value raises
:class:`SimConfigError` naming the field (``sim_node.thrusters.model: ...``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
import yaml

from uvms_msgs_py.names import flatten_parameters
from uvms_msgs_py.parameter_spec import SpecReader
from uvms_sim.parameters import DEFAULT_ARM_Q, SPECS

FloatArray = NDArray[np.float64]

NODE_KEY = 'sim_node'


class SimConfigError(ValueError):
    """An invalid simulator parameter; the message names the field."""


@dataclass(frozen=True)
class ThrusterConfig:
    """Thruster dynamics (one model for all thrusters, parameters per thruster).

    ``yoerger``: Yoerger, Cooke & Slotine (1990), ``Omegadot = beta u - alpha Omega|Omega|``,
    ``T = C_t Omega|Omega|``; the driver's input ``u`` is set so that the steady thrust is
    the command, which leaves ``alpha`` (1/rad) and ``C_t`` (N s^2/rad^2). ``first_order``:
    ``Tdot = (T_cmd - T) / tau``. ``ideal``: ``T = T_cmd``.
    """

    model: str
    alpha: tuple[float, ...]  # 1/rad, per thruster
    thrust_coefficient: tuple[float, ...]  # N s^2/rad^2, per thruster
    time_constant_s: tuple[float, ...]  # s, per thruster (first_order)


@dataclass(frozen=True)
class NoiseConfig:
    """Gaussian sensor noise ``N(mean, sd^2)`` per measured quantity (seeded)."""

    enabled: bool
    seed: int
    position_mean_m: float  # m
    position_sd_m: float  # m
    angle_mean_rad: float  # rad
    angle_sd_rad: float  # rad
    linear_velocity_mean_mps: float  # m/s
    linear_velocity_sd_mps: float  # m/s
    angular_velocity_mean_radps: float  # rad/s
    angular_velocity_sd_radps: float  # rad/s


@dataclass(frozen=True)
class CurrentConfig:
    """Water current in ``world_ned`` (m/s): ``v_c(t) = velocity + amplitude sin(2 pi t / P)``."""

    velocity_ned: tuple[float, float, float]  # m/s
    amplitude_ned: tuple[float, float, float]  # m/s
    period_s: float  # s

    def at(self, t: float) -> FloatArray:
        """Return the current velocity at sim time ``t`` (s), ``world_ned``, m/s."""
        s = math.sin(2.0 * math.pi * t / self.period_s)
        return np.array([v + a * s for v, a in zip(self.velocity_ned, self.amplitude_ned,
                                                    strict=True)])


@dataclass(frozen=True)
class SimConfig:
    """Validated simulator configuration (``uvms_sim.parameters``: every key, its default).

    Built only by :meth:`from_parameters` / :meth:`from_yaml`: the defaults are the
    parameter declarations', not the dataclass's.
    """

    actuator_names: tuple[str, ...]
    model_config: str
    plant_rate_hz: float  # Hz
    control_rate_hz: float  # Hz
    integrator: str
    thrusters: ThrusterConfig
    joint_model: str
    joint_time_constant_s: tuple[float, ...]  # s, per joint
    noise: NoiseConfig
    model_error: str
    model_error_scale: float
    model_error_seed: int
    current: CurrentConfig
    initial_q: tuple[float, ...]  # m, rad
    initial_w: tuple[float, ...]  # m/s, rad/s
    actuator_efficiency: tuple[float, ...]
    timing_mode: str
    realtime_factor: float
    lockstep_timeout_s: float  # s wall
    lockstep_first_command_timeout_s: float  # s wall
    lockstep_resend_interval_s: float  # s wall
    command_timeout_action: str
    realtime_command_timeout_s: float  # s sim
    realtime_start_paused: bool
    pause_times_s: tuple[float, ...]  # s sim, sorted
    fault_report: bool
    fault_detection_delay_s: float  # s sim
    fault_flag_below: float
    marker_rate_hz: float  # Hz sim
    marker_wall_rate_hz: float  # Hz wall
    autostart: bool  # the node configures and activates itself

    # ------------------------------------------------------------------ derived
    @property
    def n_actuators(self) -> int:
        """Number of actuators (thrusters first, then joints)."""
        return len(self.actuator_names)

    @property
    def n_thrusters(self) -> int:
        """Number of thrusters (actuators named ``thruster_*``)."""
        return sum(1 for n in self.actuator_names if n.startswith('thruster_'))

    @property
    def plant_dt(self) -> float:
        """Plant integration step (s)."""
        return 1.0 / self.plant_rate_hz

    @property
    def control_period(self) -> float:
        """Control period ``T`` (s): state publication and command hold."""
        return 1.0 / self.control_rate_hz

    @property
    def steps_per_period(self) -> int:
        """Plant steps per control period."""
        return round(self.plant_rate_hz / self.control_rate_hz)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_yaml(cls, path: str | Path) -> SimConfig:
        """Load ``sim_node: ros__parameters:`` of a ROS parameter file."""
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream) or {}
        try:
            params = data[NODE_KEY]['ros__parameters']
        except (KeyError, TypeError) as exc:
            raise SimConfigError(f'{path}: no {NODE_KEY}: ros__parameters: section') from exc
        return cls.from_parameters(params)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> SimConfig:
        """Build from parameters: a nested mapping or dotted names (``thrusters.model``)."""
        return _Reader(_flatten(params)).build()


# ---------------------------------------------------------------------- parsing
# Nested mappings -> dotted parameter names, as ROS reads a params file.
_flatten = flatten_parameters


# Keys the node knows but the plant core does not use.
_IGNORED = {'use_sim_time', 'start_type_description_service', 'qos_overrides'}


class _Reader(SpecReader):
    """Reads the flat parameters; defaults, types and ranges from ``uvms_sim.parameters``."""

    def __init__(self, flat: dict[str, Any]) -> None:
        super().__init__(flat, SPECS, NODE_KEY, SimConfigError)

    # ------------------------------------------------------------------ groups
    def actuators(self) -> tuple[str, ...]:
        names_raw = self.get('actuator_names')
        if (not isinstance(names_raw, Sequence) or isinstance(names_raw, str)
                or not names_raw or not all(isinstance(n, str) and n for n in names_raw)):
            raise self.fail('actuator_names', f'must be a non-empty array of names '
                            f'(got {names_raw!r})')
        names = tuple(names_raw)
        if len(set(names)) != len(names):
            raise self.fail('actuator_names', f'names must be unique (got {list(names)})')
        n_thr = sum(1 for n in names if n.startswith('thruster_'))
        if names[:n_thr] != tuple(n for n in names if n.startswith('thruster_')):
            raise self.fail('actuator_names', 'thrusters come first, then the joints')
        return names

    def rates(self) -> tuple[float, float]:
        plant_rate = self.number('plant_rate_hz')
        control_rate = self.number('control_rate_hz', hi=plant_rate)
        ratio = plant_rate / control_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise self.fail('control_rate_hz', f'must divide plant_rate_hz ({plant_rate}) '
                            f'into whole plant steps (got {control_rate})')
        return plant_rate, control_rate

    def model_config(self) -> str:
        model_config = self.get('model_config')
        if not isinstance(model_config, str) or not model_config:
            raise self.fail('model_config', f'must be a file name or path (got {model_config!r})')
        return model_config

    def thrusters(self, n_thr: int, plant_dt: float) -> ThrusterConfig:
        # Yoerger defaults: C_t from 400 N at 157 rad/s (25 rev/s), alpha from a 0.1 s rise
        # constant 1/(alpha Omega) at full thrust: values of a 1 kN-class ROV thruster.
        thrusters = ThrusterConfig(
            model=self.choice('thrusters.model'),
            alpha=self.array('thrusters.yoerger.alpha', n_thr, broadcast=True),
            thrust_coefficient=self.array('thrusters.yoerger.thrust_coefficient', n_thr,
                                          broadcast=True),
            time_constant_s=self.array('thrusters.first_order.time_constant_s', n_thr,
                                       broadcast=True),
        )
        if thrusters.model == 'first_order' and min(thrusters.time_constant_s) < plant_dt:
            raise self.fail('thrusters.first_order.time_constant_s',
                            f'must be >= the plant step {plant_dt} s (explicit integration)')
        return thrusters

    def joints(self, n_joints: int, plant_dt: float) -> tuple[str, tuple[float, ...]]:
        joint_model = self.choice('joints.model')
        joint_tau = self.array('joints.time_constant_s', n_joints,
                               broadcast=True) if n_joints else ()
        if joint_model == 'first_order' and joint_tau and min(joint_tau) < plant_dt:
            raise self.fail('joints.time_constant_s',
                            f'must be >= the plant step {plant_dt} s (explicit integration)')
        return joint_model, joint_tau

    def noise(self) -> NoiseConfig:
        n = self.number
        return NoiseConfig(
            enabled=self.flag('noise.enabled'), seed=self.integer('noise.seed'),
            position_mean_m=n('noise.position_mean_m'),
            position_sd_m=n('noise.position_sd_m'),
            angle_mean_rad=n('noise.angle_mean_rad'), angle_sd_rad=n('noise.angle_sd_rad'),
            linear_velocity_mean_mps=n('noise.linear_velocity_mean_mps'),
            linear_velocity_sd_mps=n('noise.linear_velocity_sd_mps'),
            angular_velocity_mean_radps=n('noise.angular_velocity_mean_radps'),
            angular_velocity_sd_radps=n('noise.angular_velocity_sd_radps'))

    def current(self) -> CurrentConfig:
        vel = self.array('current.velocity_ned', 3)
        amp = self.array('current.amplitude_ned', 3)
        return CurrentConfig(velocity_ned=(vel[0], vel[1], vel[2]),
                             amplitude_ned=(amp[0], amp[1], amp[2]),
                             period_s=self.number('current.period_s'))

    def initial_state(self, n_joints: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        dof = 6 + n_joints
        # the declared default is the paper's 3-joint arm; other arms: zeros beyond it
        default_q = [0.0] * 6 + list(DEFAULT_ARM_Q[:n_joints]) + [0.0] * max(0, n_joints - 3)
        initial_q = self.array('initial_q', dof, default_q)
        if abs(math.cos(initial_q[4])) < 1e-3:
            raise self.fail('initial_q', 'pitch at +-90 deg (Euler-angle singularity)')
        return initial_q, self.array('initial_w', dof, [0.0] * dof)

    def fault_reporting(self) -> tuple[bool, float]:
        delay_raw = self.get('fault_detection_delay_s')
        report = self.flag('fault_report')
        # 'off' = never reported; YAML 1.1 (and `-p fault_detection_delay_s:=off`) reads a
        # bare off as false
        if delay_raw == 'off' or delay_raw is False:
            report = False
            self.flat['fault_detection_delay_s'] = 0.0
        return report, self.number('fault_detection_delay_s')

    def lockstep(self) -> tuple[float, float, float, tuple[float, ...]]:
        timeout = self.number('lockstep.timeout_s')
        first = self.number('lockstep.first_command_timeout_s')
        resend = self.number('lockstep.resend_interval_s')
        if resend > timeout:
            raise self.fail('lockstep.resend_interval_s',
                            f'must be <= lockstep.timeout_s ({timeout})')
        pauses = tuple(sorted(self.array('lockstep.pause_times_s', None)))
        return timeout, first, resend, pauses

    def build(self) -> SimConfig:
        names = self.actuators()
        n_thr = sum(1 for n in names if n.startswith('thruster_'))
        plant_rate, control_rate = self.rates()
        joint_model, joint_tau = self.joints(len(names) - n_thr, 1.0 / plant_rate)
        initial_q, initial_w = self.initial_state(len(names) - n_thr)
        report, delay = self.fault_reporting()
        timeout, first, resend, pauses = self.lockstep()
        cfg = SimConfig(
            actuator_names=names, model_config=self.model_config(),
            plant_rate_hz=plant_rate, control_rate_hz=control_rate,
            integrator=self.choice('integrator'),
            thrusters=self.thrusters(n_thr, 1.0 / plant_rate),
            joint_model=joint_model, joint_time_constant_s=joint_tau,
            noise=self.noise(), model_error=self.choice('model_error.mode'),
            model_error_scale=self.number('model_error.scale'),
            model_error_seed=self.integer('model_error.seed'),
            current=self.current(), initial_q=initial_q, initial_w=initial_w,
            actuator_efficiency=self.array('actuator_efficiency', len(names),
                                           [1.0] * len(names)),
            timing_mode=self.choice('timing_mode'),
            realtime_factor=self.number('realtime_factor'),
            lockstep_timeout_s=timeout, lockstep_first_command_timeout_s=first,
            lockstep_resend_interval_s=resend,
            command_timeout_action=self.choice('command_timeout.action'),
            realtime_command_timeout_s=self.number('command_timeout.realtime_s'),
            realtime_start_paused=self.flag('realtime.start_paused'),
            pause_times_s=pauses, fault_report=report, fault_detection_delay_s=delay,
            fault_flag_below=self.number('fault_flag_below'),
            marker_rate_hz=self.number('marker_rate_hz', hi=control_rate),
            marker_wall_rate_hz=self.number('marker_wall_rate_hz'),
            autostart=self.flag('autostart'),
        )
        unknown = sorted(k for k in self.flat if k not in self.used and k not in _IGNORED
                         and not k.startswith('qos_overrides.'))
        if unknown:
            raise self.fail(unknown[0], 'unknown parameter (a typo?)')
        return cfg
