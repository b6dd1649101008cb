"""Configuration of the simulated plant (``config/sim.yaml``, ``sim_node: ros__parameters:``).

Every value is representable as a ROS 2 parameter: scalars, homogeneous arrays, and nested
mappings that become dotted parameter names (``thrusters.model``). ``SimConfig`` is built
once from those parameters, validated, and frozen; an invalid value raises
:class:`SimConfigError` naming the field (``sim_node.thrusters.model: ...``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
import yaml

from uvms_msgs_py.names import flatten_parameters

FloatArray = NDArray[np.float64]

NODE_KEY = 'sim_node'
THRUSTER_MODELS = ('yoerger', 'first_order', 'ideal')
JOINT_MODELS = ('first_order', 'ideal')
INTEGRATORS = ('rk4', 'heun', 'euler')
TIMING_MODES = ('lockstep', 'realtime')
# What the plant does when the controller falls silent (command_timeout.action).
TIMEOUT_ACTIONS = ('hold', 'zero')
MODEL_ERROR_MODES = ('nominal', 'perturbed')

# Paper (Sec. 3): linear quantities mean 1.0 mm, sd 1.0 mm; angular mean 0.01 deg, sd 0.05 deg.
PAPER_LINEAR_MEAN = 1.0e-3  # m
PAPER_LINEAR_SD = 1.0e-3  # m
PAPER_ANGULAR_MEAN = math.radians(0.01)  # rad
PAPER_ANGULAR_SD = math.radians(0.05)  # rad
DEFAULT_ARM_Q = (1.0, -1.6, -0.4)  # rad, clear of singularities on the square (NOTES.md)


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

    model: str = 'yoerger'
    alpha: tuple[float, ...] = ()  # 1/rad, per thruster
    thrust_coefficient: tuple[float, ...] = ()  # N s^2/rad^2, per thruster
    time_constant_s: tuple[float, ...] = ()  # s, per thruster (first_order)


@dataclass(frozen=True)
class NoiseConfig:
    """Gaussian sensor noise ``N(mean, sd^2)`` per measured quantity (seeded)."""

    enabled: bool = True
    seed: int = 0
    position_mean_m: float = PAPER_LINEAR_MEAN
    position_sd_m: float = PAPER_LINEAR_SD
    angle_mean_rad: float = PAPER_ANGULAR_MEAN
    angle_sd_rad: float = PAPER_ANGULAR_SD
    linear_velocity_mean_mps: float = PAPER_LINEAR_MEAN
    linear_velocity_sd_mps: float = PAPER_LINEAR_SD
    angular_velocity_mean_radps: float = PAPER_ANGULAR_MEAN
    angular_velocity_sd_radps: float = PAPER_ANGULAR_SD


@dataclass(frozen=True)
class CurrentConfig:
    """Water current in ``world_ned`` (m/s): ``v_c(t) = velocity + amplitude sin(2 pi t / P)``."""

    velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s
    amplitude_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s
    period_s: float = 600.0  # s

    def at(self, t: float) -> FloatArray:
        """Return the current velocity at sim time ``t`` (s), ``world_ned``, m/s."""
        s = math.sin(2.0 * math.pi * t / self.period_s)
        return np.array([v + a * s for v, a in zip(self.velocity_ned, self.amplitude_ned,
                                                    strict=True)])


@dataclass(frozen=True)
class SimConfig:
    """Validated simulator configuration (see ``docs/sim.md`` for every key)."""

    actuator_names: tuple[str, ...]
    model_config: str = 'uvms.yaml'
    plant_rate_hz: float = 1000.0
    control_rate_hz: float = 100.0
    integrator: str = 'rk4'
    thrusters: ThrusterConfig = field(default_factory=ThrusterConfig)
    joint_model: str = 'first_order'
    joint_time_constant_s: tuple[float, ...] = ()
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    model_error: str = 'nominal'
    model_error_scale: float = 0.1
    model_error_seed: int = 1
    current: CurrentConfig = field(default_factory=CurrentConfig)
    initial_q: tuple[float, ...] = ()
    initial_w: tuple[float, ...] = ()
    actuator_efficiency: tuple[float, ...] = ()
    timing_mode: str = 'lockstep'
    realtime_factor: float = 1.0
    lockstep_timeout_s: float = 1.0
    lockstep_resend_interval_s: float = 0.1
    command_timeout_action: str = 'hold'
    realtime_command_timeout_s: float = 0.2
    realtime_start_paused: bool = False
    pause_times_s: tuple[float, ...] = ()
    fault_report: bool = True
    fault_detection_delay_s: float = 0.0
    fault_flag_below: float = 0.5
    marker_rate_hz: float = 10.0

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


class _Reader:
    def __init__(self, flat: dict[str, Any]) -> None:
        self.flat = flat
        self.used: set[str] = set()

    def fail(self, key: str, why: str) -> SimConfigError:
        return SimConfigError(f'{NODE_KEY}.{key}: {why}')

    def get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        return self.flat.get(key, default)

    def number(self, key: str, default: float, lo: float | None = None,
               hi: float | None = None, lo_open: bool = False) -> float:
        raw = self.get(key, default)
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise self.fail(key, f'must be a number (got {raw!r})')
        val = float(raw)
        if not math.isfinite(val):
            raise self.fail(key, f'must be finite (got {val})')
        if lo is not None and (val < lo or (lo_open and val == lo)):
            raise self.fail(key, f'must be {">" if lo_open else ">="} {lo} (got {val})')
        if hi is not None and val > hi:
            raise self.fail(key, f'must be <= {hi} (got {val})')
        return val

    def integer(self, key: str, default: int, lo: int = 0) -> int:
        raw = self.get(key, default)
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < lo:
            raise self.fail(key, f'must be an integer >= {lo} (got {raw!r})')
        return int(raw)

    def flag(self, key: str, default: bool) -> bool:
        raw = self.get(key, default)
        if not isinstance(raw, bool):
            raise self.fail(key, f'must be true or false (got {raw!r})')
        return raw

    def choice(self, key: str, default: str, options: Sequence[str]) -> str:
        raw = self.get(key, default)
        if raw not in options:
            raise self.fail(key, f'must be one of {", ".join(options)} (got {raw!r})')
        return str(raw)

    def array(self, key: str, default: Sequence[float], size: int | None,
              lo: float | None = None, hi: float | None = None,
              lo_open: bool = False, broadcast: bool = False) -> tuple[float, ...]:
        raw = self.get(key, default)
        if broadcast and isinstance(raw, int | float) and not isinstance(raw, bool):
            raw = [raw] * (size or 1)
        if isinstance(raw, str | bytes) or not isinstance(raw, Sequence):
            raise self.fail(key, f'must be an array of numbers (got {raw!r})')
        vals = []
        for v in raw:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise self.fail(key, f'entries must be finite numbers (got {list(raw)!r})')
            vals.append(float(v))
        if broadcast and size is not None and len(vals) == 1:
            vals = vals * size
        if size is not None and len(vals) != size:
            raise self.fail(key, f'needs {size} entries (got {len(vals)})')
        for v in vals:
            if lo is not None and (v < lo or (lo_open and v == lo)):
                raise self.fail(key, f'entries must be {">" if lo_open else ">="} {lo} '
                                f'(got {vals})')
            if hi is not None and v > hi:
                raise self.fail(key, f'entries must be <= {hi} (got {vals})')
        return tuple(vals)

    def build(self) -> SimConfig:
        names_raw = self.get('actuator_names', None)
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
        n_joints = len(names) - n_thr
        dof = 6 + n_joints
        plant_rate = self.number('plant_rate_hz', 1000.0, 1.0, 1e6)
        control_rate = self.number('control_rate_hz', 100.0, 0.1, plant_rate)
        ratio = plant_rate / control_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise self.fail('control_rate_hz', f'must divide plant_rate_hz ({plant_rate}) '
                            f'into whole plant steps (got {control_rate})')
        model_config = self.get('model_config', 'uvms.yaml')
        if not isinstance(model_config, str) or not model_config:
            raise self.fail('model_config', f'must be a file name or path (got {model_config!r})')
        thr_model = self.choice('thrusters.model', 'yoerger', THRUSTER_MODELS)
        # Yoerger defaults: C_t from 400 N at 157 rad/s (25 rev/s), alpha from a 0.1 s rise
        # constant 1/(alpha Omega) at full thrust: values of a 1 kN-class ROV thruster.
        thrusters = ThrusterConfig(
            model=thr_model,
            alpha=self.array('thrusters.yoerger.alpha', [0.064], n_thr, 0.0,
                             lo_open=True, broadcast=True),
            thrust_coefficient=self.array('thrusters.yoerger.thrust_coefficient', [0.0162],
                                          n_thr, 0.0, lo_open=True, broadcast=True),
            time_constant_s=self.array('thrusters.first_order.time_constant_s', [0.1], n_thr,
                                       0.0, lo_open=True, broadcast=True),
        )
        plant_dt = 1.0 / plant_rate
        if thr_model == 'first_order' and min(thrusters.time_constant_s) < plant_dt:
            raise self.fail('thrusters.first_order.time_constant_s',
                            f'must be >= the plant step {plant_dt} s (explicit integration)')
        joint_model = self.choice('joints.model', 'first_order', JOINT_MODELS)
        joint_tau = self.array('joints.time_constant_s', [0.02], n_joints, 0.0,
                               lo_open=True, broadcast=True) if n_joints else ()
        if joint_model == 'first_order' and joint_tau and min(joint_tau) < plant_dt:
            raise self.fail('joints.time_constant_s',
                            f'must be >= the plant step {plant_dt} s (explicit integration)')
        noise = NoiseConfig(
            enabled=self.flag('noise.enabled', True),
            seed=self.integer('noise.seed', 0),
            position_mean_m=self.number('noise.position_mean_m', PAPER_LINEAR_MEAN),
            position_sd_m=self.number('noise.position_sd_m', PAPER_LINEAR_SD, 0.0),
            angle_mean_rad=self.number('noise.angle_mean_rad', PAPER_ANGULAR_MEAN),
            angle_sd_rad=self.number('noise.angle_sd_rad', PAPER_ANGULAR_SD, 0.0),
            linear_velocity_mean_mps=self.number('noise.linear_velocity_mean_mps',
                                                 PAPER_LINEAR_MEAN),
            linear_velocity_sd_mps=self.number('noise.linear_velocity_sd_mps',
                                               PAPER_LINEAR_SD, 0.0),
            angular_velocity_mean_radps=self.number('noise.angular_velocity_mean_radps',
                                                    PAPER_ANGULAR_MEAN),
            angular_velocity_sd_radps=self.number('noise.angular_velocity_sd_radps',
                                                  PAPER_ANGULAR_SD, 0.0),
        )
        vel = self.array('current.velocity_ned', [0.0, 0.0, 0.0], 3)
        amp = self.array('current.amplitude_ned', [0.0, 0.0, 0.0], 3)
        current = CurrentConfig(
            velocity_ned=(vel[0], vel[1], vel[2]), amplitude_ned=(amp[0], amp[1], amp[2]),
            period_s=self.number('current.period_s', 600.0, 0.0, lo_open=True))
        default_q = [0.0] * 6 + list(DEFAULT_ARM_Q[:n_joints]) + [0.0] * max(0, n_joints - 3)
        initial_q = self.array('initial_q', default_q, dof)
        if abs(math.cos(initial_q[4])) < 1e-3:
            raise self.fail('initial_q', 'pitch at +-90 deg (Euler-angle singularity)')
        initial_w = self.array('initial_w', [0.0] * dof, dof)
        efficiency = self.array('actuator_efficiency', [1.0] * len(names), len(names), 0.0,
                                1.0)
        delay_raw = self.get('fault_detection_delay_s', 0.0)
        report = self.flag('fault_report', True)
        # 'off' = never reported; YAML 1.1 (and `-p fault_detection_delay_s:=off`) reads a
        # bare off as false
        if delay_raw == 'off' or delay_raw is False:
            report, delay_raw = False, 0.0
            self.flat['fault_detection_delay_s'] = 0.0
        delay = self.number('fault_detection_delay_s', 0.0, 0.0)
        pauses = self.array('lockstep.pause_times_s', [], None, 0.0)
        timeout = self.number('lockstep.timeout_s', 1.0, 0.0, lo_open=True)
        resend = self.number('lockstep.resend_interval_s', 0.1, 0.0, lo_open=True)
        if resend > timeout:
            raise self.fail('lockstep.resend_interval_s',
                            f'must be <= lockstep.timeout_s ({timeout})')
        cfg = SimConfig(
            actuator_names=names,
            model_config=model_config,
            plant_rate_hz=plant_rate,
            control_rate_hz=control_rate,
            integrator=self.choice('integrator', 'rk4', INTEGRATORS),
            thrusters=thrusters,
            joint_model=joint_model,
            joint_time_constant_s=joint_tau,
            noise=noise,
            model_error=self.choice('model_error.mode', 'nominal', MODEL_ERROR_MODES),
            model_error_scale=self.number('model_error.scale', 0.1, 0.0, 0.99),
            model_error_seed=self.integer('model_error.seed', 1),
            current=current,
            initial_q=initial_q,
            initial_w=initial_w,
            actuator_efficiency=efficiency,
            timing_mode=self.choice('timing_mode', 'lockstep', TIMING_MODES),
            realtime_factor=self.number('realtime_factor', 1.0, 0.0, 1000.0, lo_open=True),
            lockstep_timeout_s=timeout,
            lockstep_resend_interval_s=resend,
            command_timeout_action=self.choice('command_timeout.action', 'hold',
                                               TIMEOUT_ACTIONS),
            realtime_command_timeout_s=self.number('command_timeout.realtime_s', 0.2, 0.0,
                                                   lo_open=True),
            realtime_start_paused=self.flag('realtime.start_paused', False),
            pause_times_s=tuple(sorted(pauses)),
            fault_report=report,
            fault_detection_delay_s=delay,
            fault_flag_below=self.number('fault_flag_below', 0.5, 0.0, 1.0, lo_open=True),
            marker_rate_hz=self.number('marker_rate_hz', 10.0, 0.0, control_rate),
        )
        unknown = sorted(k for k in self.flat if k not in self.used and k not in _IGNORED
                         and not k.startswith('qos_overrides.'))
        if unknown:
            raise self.fail(unknown[0], 'unknown parameter (a typo?)')
        return cfg
