"""Configuration of the controller and allocator (``allocator_node: ros__parameters:``).

One frozen dataclass, built from the same parameters the node declares (flat dotted
names as ROS 2 gives them, or nested mappings as YAML holds them), validated once.
Every error names the field (:class:`AllocatorConfigError`, a ``ValueError``).
Choices and their reasons: ``docs/allocator.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
import difflib
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from uvms_allocator import sampled
from uvms_msgs_py.names import flatten_parameters

FloatArray = NDArray[np.float64]

ALLOCATIONS = ('weighted', 'baseline')
SAFE_OUTPUTS = ('zero_rate', 'zero_command')
BEFORE_PLAN = ('hold', 'wait')
THRUSTER_MODELS = ('yoerger', 'first_order', 'ideal')  # the plant's (uvms_sim)
JOINT_MODELS = ('first_order', 'ideal')
NODE_KEY = 'allocator_node'
# Parameters of the node that are not the core's (ROS declares use_sim_time itself).
IGNORED_KEYS = frozenset({'use_sim_time'})

# Closed-loop poles (rad/s), a triple pole at -omega per coordinate. Vehicle x, y, z,
# roll, pitch, yaw: 2.0 rad/s (the model-based law cancels the modelled dynamics, so the
# vehicle's 0.15 Hz = 0.94 rad/s natural frequency does not bound it; the compensated
# thruster lag and the noise do; 1.0 for x, y, z, yaw tracked CMP to 3.5 cm, 2.0 to
# 2.8 cm: docs/allocator.md "Gains"); joints: 8.0 rad/s, below the arm's 1.5 Hz
# (9.4 rad/s) (paper Sec. 3.1).
DEFAULT_OMEGA = (2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 8.0, 8.0, 8.0)
# Integral gain K0 = 0.1 omega^4: s^4 + K1 s^3 + K2 s^2 + K3 s + K0 stays Hurwitz (with
# the triple-pole K1..K3 the Routh bound is K0 < 8/9 omega^4); real slow poles at
# -0.32 omega and -0.18 omega (no overshoot of the integral mode).
INTEGRAL_FRACTION = 0.1


class AllocatorConfigError(ValueError):
    """An invalid allocator parameter; the message names the field."""


@dataclass(frozen=True)
class AllocatorConfig:
    """Validated parameters of the controller and allocator.

    Attributes
    ----------
    model_config : str
        Model file (``uvms.yaml``: looked up in ``share/uvms_model/config``; else a path).
    actuator_names : tuple of str
        Expected actuator names (empty: take the model's); checked against the model.
    control_rate_hz : float
        Control rate (Hz); ``step`` is called every ``1 / control_rate_hz`` s.
    allocation : str
        ``weighted`` (fault-saturation matrix, Eqs. 15-23, with the priority layer) or
        ``baseline`` (plain pseudoinverse of the generalized force, clipped).
    k1, k2, k3 : tuple of float
        Per-coordinate gains of the error equation ``e''' + K1 e'' + K2 e' + K3 e = 0``
        (1/s, 1/s^2, 1/s^3); each cubic must be Hurwitz.
    saturation_c : tuple of float
        ``C_i`` of Eq. 18 per actuator (N or N m); larger C: weights grow later.
    position_error_limit, velocity_error_limit : tuple of float
        Nested saturation of the error terms per coordinate (m or rad; m/s or rad/s):
        ``K2 e' + K3 e`` becomes ``K2 sat(e' + (K3/K2) sat(e))``, the same for small
        errors, a bounded catch-up velocity for large ones (no outer-loop windup).
    k0 : tuple of float
        Integral gain per coordinate (1/s^4): ``+ K0 integral(sat(e))`` in the law;
        ``s^4 + K1 s^3 + K2 s^2 + K3 s + K0`` must be Hurwitz (0: no integral action).
    integral_max_bias : tuple of float
        Largest acceleration bias (m/s^2, rad/s^2) the integral may cancel per
        coordinate: ``|K0 z| <= K1 max_bias`` (anti-windup clamp).
    arm_assist : tuple of float
        How far (N m) each joint motor may leave its own tracking torque to help the
        vehicle's roll and pitch when the thrusters cannot (0: never).
    rank_tolerance : float
        Eigenvalues of the row-scaled ``eta Gamma eta^T`` below ``rank_tolerance`` times
        the largest are damped (selective damped least squares) and reported lost.
    regularization : float
        Weight of the change of thrust in the box-constrained allocation (relative).
    blend_time : float
        Shortest blend (s) into a new plan that does not start at the held state.
    blend_tolerance : float
        A plan whose first point is within this (m, rad per coordinate; m/s, rad/s for
        the rates) of the held reference starts at once, without a blend.
    blend_acceleration : tuple of float
        Peak acceleration (m/s^2, rad/s^2) a blend may ask per coordinate; sizes the
        blend duration from the distance.
    safe_output : str
        ``zero_rate`` (hold the integrated thrust) or ``zero_command`` (all zero).
    before_plan : str
        Before the first plan: ``hold`` (regulate the first measured state at rest with
        the model-based law, gravity and buoyancy compensated; the plan is blended in
        from there) or ``wait`` (command nothing; a lockstep simulator then waits).
    max_state_age : float
        A state older than this (s) is refused (safe output).
    future_tolerance : float
        A state stamped more than this (s) after the caller's clock is refused.
    state_timeout : float
        Watchdog (node): no valid state for this long (s, steady clock) gives the safe
        output until states return.
    min_efficiency : float
        A reported efficiency below this counts as failed (command exactly 0).
    thruster_model, joint_model : str
        Actuator dynamics the controller compensates (the plant's: ``config/sim.yaml``).
    thruster_alpha, thruster_coefficient, thruster_time_constant, joint_time_constant
        Their parameters (Yoerger alpha 1/rad, C_t N s^2/rad^2; time constants s), one
        value or one per thruster / joint.
    compensate_actuators : bool
        Predict and invert the actuator dynamics (false: command = desired effort).
    max_lead : float
        Largest difference between the command and the effort it aims at, as a fraction
        of the actuator's half range (bounds the inverse's gain near zero thrust).
    lead_filter_s : float
        Time constant (s) of the low-pass filter of the effort rate whose linear lead the
        command carries (``u = F + tau fdot``); 0: the one-period-ahead inverse of the
        actuator model (the previous design, noise amplified near zero thrust).
    thruster_command_rate, joint_command_rate : tuple of float
        Command-rate limits (N/s, N m/s), one value or one per thruster / joint: no
        command changes by more than this times the period from the last one.
    reported_efficiency : tuple of float
        Initial efficiency per actuator (1 healthy, 0 failed, partial in between).
    model_error_scale, model_error_seed : float, int
        The controller's model is ``model.perturbed(scale, seed)`` if ``scale > 0``.
    """

    model_config: str = 'uvms.yaml'
    actuator_names: tuple[str, ...] = ()
    control_rate_hz: float = 100.0
    allocation: str = 'weighted'
    k1: tuple[float, ...] = tuple(3.0 * w for w in DEFAULT_OMEGA)
    k2: tuple[float, ...] = tuple(3.0 * w * w for w in DEFAULT_OMEGA)
    k3: tuple[float, ...] = tuple(w ** 3 for w in DEFAULT_OMEGA)
    saturation_c: tuple[float, ...] = (1.0,) * 11
    position_error_limit: tuple[float, ...] = (0.5, 0.5, 0.5, 0.3, 0.3, 0.5, 0.5, 0.5, 0.5)
    velocity_error_limit: tuple[float, ...] = (0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 1.0, 1.0, 1.0)
    k0: tuple[float, ...] = tuple(INTEGRAL_FRACTION * w ** 4 for w in DEFAULT_OMEGA)
    integral_max_bias: tuple[float, ...] = (0.1, 0.1, 0.1, 0.2, 0.2, 0.1, 2.0, 2.0, 2.0)
    arm_assist: tuple[float, ...] = (0.0, 0.0, 0.0)
    rank_tolerance: float = 1e-6
    regularization: float = 1e-6
    blend_time: float = 1.0
    blend_tolerance: float = 0.02
    # a quarter of what all actuators give per coordinate at the rest pose (docs)
    blend_acceleration: tuple[float, ...] = (0.3, 0.15, 0.15, 0.8, 0.6, 0.45, 2.0, 4.0, 8.0)
    safe_output: str = 'zero_rate'
    before_plan: str = 'hold'
    max_state_age: float = 0.1
    future_tolerance: float = 0.25
    state_timeout: float = 0.5
    min_efficiency: float = 1e-3
    thruster_model: str = 'yoerger'
    thruster_alpha: tuple[float, ...] = (0.064,)
    thruster_coefficient: tuple[float, ...] = (0.0162,)
    thruster_time_constant: tuple[float, ...] = (0.1,)
    joint_model: str = 'first_order'
    joint_time_constant: tuple[float, ...] = (0.02,)
    compensate_actuators: bool = True
    max_lead: float = 0.5
    lead_filter_s: float = 0.15
    thruster_command_rate: tuple[float, ...] = (1.0e6,)
    joint_command_rate: tuple[float, ...] = (1.0e6,)
    reported_efficiency: tuple[float, ...] = (1.0,) * 11
    model_error_scale: float = 0.0
    model_error_seed: int = 0

    # parameter name (ROS, dotted) -> attribute
    PARAMETERS: ClassVar[dict[str, str]] = {
        'model_config': 'model_config',
        'actuator_names': 'actuator_names',
        'control_rate_hz': 'control_rate_hz',
        'allocation': 'allocation',
        'gains.k1': 'k1',
        'gains.k2': 'k2',
        'gains.k3': 'k3',
        'saturation.c': 'saturation_c',
        'error_limits.position': 'position_error_limit',
        'error_limits.velocity': 'velocity_error_limit',
        'gains.k0': 'k0',
        'integral.max_bias': 'integral_max_bias',
        'arm_assist': 'arm_assist',
        'rank_tolerance': 'rank_tolerance',
        'regularization': 'regularization',
        'blend_time': 'blend_time',
        'blend_tolerance': 'blend_tolerance',
        'blend_acceleration': 'blend_acceleration',
        'safe_output': 'safe_output',
        'before_plan': 'before_plan',
        'max_state_age': 'max_state_age',
        'future_tolerance': 'future_tolerance',
        'state_timeout': 'state_timeout',
        'min_efficiency': 'min_efficiency',
        'actuator_dynamics.compensate': 'compensate_actuators',
        'actuator_dynamics.max_lead': 'max_lead',
        'actuator_dynamics.lead_filter_s': 'lead_filter_s',
        'actuator_dynamics.thrusters.command_rate': 'thruster_command_rate',
        'actuator_dynamics.joints.command_rate': 'joint_command_rate',
        'actuator_dynamics.thrusters.model': 'thruster_model',
        'actuator_dynamics.thrusters.yoerger.alpha': 'thruster_alpha',
        'actuator_dynamics.thrusters.yoerger.thrust_coefficient': 'thruster_coefficient',
        'actuator_dynamics.thrusters.first_order.time_constant_s': 'thruster_time_constant',
        'actuator_dynamics.joints.model': 'joint_model',
        'actuator_dynamics.joints.time_constant_s': 'joint_time_constant',
        'reported_efficiency': 'reported_efficiency',
        'model_error.scale': 'model_error_scale',
        'model_error.seed': 'model_error_seed',
    }

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def period(self) -> float:
        """Control period ``T = 1 / control_rate_hz`` (s)."""
        return 1.0 / self.control_rate_hz

    def gains(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return ``(K1, K2, K3, K0)`` as arrays (one entry per coordinate)."""
        return (np.array(self.k1), np.array(self.k2), np.array(self.k3), np.array(self.k0))

    def parameters(self) -> dict[str, Any]:
        """Return the config as flat ROS parameters (inverse of :meth:`from_parameters`)."""
        out: dict[str, Any] = {}
        for name, attr in self.PARAMETERS.items():
            value = getattr(self, attr)
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> AllocatorConfig:
        """Build from ROS parameters (flat dotted names or nested mappings)."""
        flat = _flatten(params)
        kwargs: dict[str, Any] = {}
        for name, value in flat.items():
            if name in IGNORED_KEYS:
                continue
            if name not in cls.PARAMETERS:
                close = difflib.get_close_matches(name, cls.PARAMETERS, n=3)
                hint = f'did you mean {", ".join(close)}?' if close else \
                    'the parameters are in config/allocator.yaml'
                raise AllocatorConfigError(f'{name}: unknown parameter ({hint})')
            kwargs[cls.PARAMETERS[name]] = _convert(name, cls.PARAMETERS[name], value)
        return cls(**kwargs)

    @classmethod
    def from_yaml(cls, path: str | Path) -> AllocatorConfig:
        """Build from a parameter file (``allocator_node: ros__parameters: ...``)."""
        import yaml

        text = Path(path).read_text()
        data = yaml.safe_load(text) or {}
        try:
            params = data[NODE_KEY]['ros__parameters']
        except (KeyError, TypeError) as exc:
            raise AllocatorConfigError(
                f'{path}: expected {NODE_KEY}: ros__parameters: (a mapping)') from exc
        try:
            return cls.from_parameters(params or {})
        except AllocatorConfigError as exc:
            raise AllocatorConfigError(f'{path}: {exc}') from exc


_TUPLE_FLOAT = {'k1', 'k2', 'k3', 'k0', 'saturation_c', 'reported_efficiency',
                'position_error_limit', 'velocity_error_limit', 'integral_max_bias',
                'arm_assist', 'blend_acceleration', 'thruster_alpha', 'thruster_coefficient',
                'thruster_time_constant', 'joint_time_constant', 'thruster_command_rate',
                'joint_command_rate'}
_FLOAT = {'control_rate_hz', 'rank_tolerance', 'regularization', 'blend_time',
          'max_state_age', 'model_error_scale', 'blend_tolerance', 'future_tolerance',
          'state_timeout', 'min_efficiency', 'max_lead', 'lead_filter_s'}
# One value for all or one per actuator of the group (as uvms_sim reads them).
_SCALAR_OR_TUPLE = {'thruster_alpha', 'thruster_coefficient', 'thruster_time_constant',
                    'joint_time_constant', 'thruster_command_rate', 'joint_command_rate'}


# Nested mappings -> dotted parameter names, as ROS reads a params file.
_flatten = flatten_parameters


def _convert(name: str, attr: str, value: Any) -> Any:
    try:
        if attr in _SCALAR_OR_TUPLE and not isinstance(value, str | bytes) and not hasattr(
                value, '__iter__'):
            return (_number(value),)
        if attr == 'compensate_actuators':
            if not isinstance(value, bool):
                raise TypeError('true or false')
            return value
        if attr in _TUPLE_FLOAT:
            if isinstance(value, str | bytes) or not hasattr(value, '__iter__'):
                raise TypeError('a list of numbers')
            return tuple(_number(v) for v in value)
        if attr == 'actuator_names':
            if isinstance(value, str) or not hasattr(value, '__iter__'):
                raise TypeError('a list of names')
            return tuple(str(v) for v in value)
        if attr in _FLOAT:
            return _number(value)
        if attr == 'model_error_seed':
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise TypeError('an integer')
            return int(value)
        if not isinstance(value, str):
            raise TypeError('a string')
        return value
    except (TypeError, ValueError) as exc:
        raise AllocatorConfigError(f'{name}: must be {exc} (got {value!r})') from None


def _number(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise TypeError('a number')
    return float(v)


def hurwitz(k1: float, k2: float, k3: float, k0: float = 0.0) -> bool:
    """Return whether the error polynomial is Hurwitz (Routh-Hurwitz).

    ``s^4 + k1 s^3 + k2 s^2 + k3 s + k0`` for ``k0 > 0``, ``s^3 + k1 s^2 + k2 s + k3``
    for ``k0 = 0``.
    """
    cubic = k1 > 0.0 and k2 > 0.0 and k3 > 0.0 and k1 * k2 > k3
    if k0 == 0.0:
        return cubic
    return cubic and k0 > 0.0 and k3 * (k1 * k2 - k3) > k1 * k1 * k0


def _validate(c: AllocatorConfig) -> None:
    def fail(name: str, why: str) -> None:
        raise AllocatorConfigError(f'{name}: {why}')

    def finite(name: str, v: float) -> None:
        if not math.isfinite(v):
            fail(name, f'must be finite (got {v})')

    if not c.model_config:
        fail('model_config', 'must not be empty')
    finite('control_rate_hz', c.control_rate_hz)
    if not 10.0 <= c.control_rate_hz <= 2000.0:
        fail('control_rate_hz', f'must be in [10, 2000] Hz (got {c.control_rate_hz})')
    if c.allocation not in ALLOCATIONS:
        fail('allocation', f'must be one of {ALLOCATIONS} (got {c.allocation!r})')
    if c.safe_output not in SAFE_OUTPUTS:
        fail('safe_output', f'must be one of {SAFE_OUTPUTS} (got {c.safe_output!r})')
    if c.before_plan not in BEFORE_PLAN:
        fail('before_plan', f'must be one of {BEFORE_PLAN} (got {c.before_plan!r})')
    n = len(c.k1)
    for name, gains in (('gains.k1', c.k1), ('gains.k2', c.k2), ('gains.k3', c.k3),
                        ('gains.k0', c.k0), ('integral.max_bias', c.integral_max_bias),
                        ('blend_acceleration', c.blend_acceleration),
                        ('error_limits.position', c.position_error_limit),
                        ('error_limits.velocity', c.velocity_error_limit)):
        if len(gains) != n or n < 6:
            fail(name, f'must have one value per coordinate, as gains.k1 ({n}) (got '
                       f'{len(gains)})')
        for v in gains:
            finite(name, v)
    for i, (a, b, g, z) in enumerate(zip(c.k1, c.k2, c.k3, c.k0, strict=True)):
        if z < 0.0 or not hurwitz(a, b, g, z):
            fail('gains', f'coordinate {i}: s^4 + {a} s^3 + {b} s^2 + {g} s + {z} is not '
                          'Hurwitz (need k1, k2, k3 > 0, k1 k2 > k3, k0 >= 0 and '
                          'k3 (k1 k2 - k3) > k1^2 k0)')
    for name, values in (('integral.max_bias', c.integral_max_bias),
                         ('blend_acceleration', c.blend_acceleration),
                         ('error_limits.position', c.position_error_limit),
                         ('error_limits.velocity', c.velocity_error_limit)):
        if any(v <= 0.0 for v in values):
            fail(name, f'must be > 0 (got {list(values)})')
    if any(not math.isfinite(v) or v <= 0.0 for v in c.saturation_c):
        fail('saturation.c', f'must be finite and > 0 (got {list(c.saturation_c)})')
    if any(not math.isfinite(v) or not 0.0 <= v <= 1.0 for v in c.reported_efficiency):
        fail('reported_efficiency', f'must be in [0, 1] (got {list(c.reported_efficiency)})')
    for name, v, lo, hi in (('rank_tolerance', c.rank_tolerance, 0.0, 1.0),
                            ('regularization', c.regularization, 0.0, 1.0)):
        finite(name, v)
        if not lo < v < hi:
            fail(name, f'must be in ({lo}, {hi}) (got {v})')
    if any(not math.isfinite(v) or v < 0.0 for v in c.arm_assist):
        fail('arm_assist', f'must be finite and >= 0 N m (got {list(c.arm_assist)})')
    for name, v, lo, hi in (('blend_tolerance', c.blend_tolerance, 0.0, 10.0),
                            ('future_tolerance', c.future_tolerance, 0.0, 60.0),
                            ('state_timeout', c.state_timeout, 0.0, 60.0),
                            ('min_efficiency', c.min_efficiency, 0.0, 0.5),
                            ('actuator_dynamics.max_lead', c.max_lead, 0.0, 2.0)):
        finite(name, v)
        if not lo < v <= hi:
            fail(name, f'must be in ({lo}, {hi}] (got {v})')
    if c.thruster_model not in THRUSTER_MODELS:
        fail('actuator_dynamics.thrusters.model',
             f'must be one of {THRUSTER_MODELS} (got {c.thruster_model!r})')
    if c.joint_model not in JOINT_MODELS:
        fail('actuator_dynamics.joints.model',
             f'must be one of {JOINT_MODELS} (got {c.joint_model!r})')
    for name, values in (('actuator_dynamics.thrusters.yoerger.alpha', c.thruster_alpha),
                         ('actuator_dynamics.thrusters.yoerger.thrust_coefficient',
                          c.thruster_coefficient),
                         ('actuator_dynamics.thrusters.first_order.time_constant_s',
                          c.thruster_time_constant),
                         ('actuator_dynamics.joints.time_constant_s', c.joint_time_constant),
                         ('actuator_dynamics.thrusters.command_rate',
                          c.thruster_command_rate),
                         ('actuator_dynamics.joints.command_rate', c.joint_command_rate)):
        if not values or any(not math.isfinite(v) or v <= 0.0 for v in values):
            fail(name, f'must be finite and > 0, one value or one per actuator (got '
                       f'{list(values)})')
    finite('actuator_dynamics.lead_filter_s', c.lead_filter_s)
    if not 0.0 <= c.lead_filter_s <= 10.0:
        fail('actuator_dynamics.lead_filter_s', f'must be in [0, 10] s (got {c.lead_filter_s})')
    _check_sampled(c, fail)
    finite('blend_time', c.blend_time)
    if not 0.0 <= c.blend_time <= 60.0:
        fail('blend_time', f'must be in [0, 60] s (got {c.blend_time})')
    finite('max_state_age', c.max_state_age)
    if not c.max_state_age > 0.0:
        fail('max_state_age', f'must be > 0 s (got {c.max_state_age})')
    finite('model_error.scale', c.model_error_scale)
    if not 0.0 <= c.model_error_scale < 1.0:
        fail('model_error.scale', f'must be in [0, 1) (got {c.model_error_scale})')
    if len(set(c.actuator_names)) != len(c.actuator_names):
        fail('actuator_names', f'must be unique (got {list(c.actuator_names)})')


def coordinate_speeds(c: AllocatorConfig, i: int
                      ) -> tuple[str, Any]:
    """Return ``(field, speeds_at)`` of coordinate ``i``: its actuators' response shapes.

    Vehicle coordinates (0-5) are driven by the thrusters, the others by the joint
    motors (coordinate ``6 + j``: joint ``j``'s time constant, or the only one given).
    ``speeds_at(T)`` is :func:`sampled.response_speeds` at period ``T``.
    """
    comp = c.compensate_actuators
    if i < 6:
        model = c.thruster_model
        taus = c.thruster_time_constant
        name = 'actuator_dynamics.thrusters'
    else:
        model = c.joint_model
        j = i - 6
        taus = (c.joint_time_constant[j],) if len(c.joint_time_constant) > j and len(
            c.joint_time_constant) > 1 else c.joint_time_constant[:1]
        name = 'actuator_dynamics.joints'

    def speeds_at(period: float) -> tuple[float, ...]:
        return sampled.response_speeds(model, period, taus, comp)

    return name, speeds_at


def _check_sampled(c: AllocatorConfig, fail: Any) -> None:
    """Refuse gains, rate and actuator lag whose sampled error dynamics are unstable.

    Per coordinate, the one-period transition matrix of the error with the law, the
    control period and the actuator's response (:mod:`uvms_allocator.sampled`); its
    spectral radius must be below 1. The message names the fields and the smallest
    stable rate with these gains.
    """
    T = c.period
    for i, (a, b, g, z) in enumerate(zip(c.k1, c.k2, c.k3, c.k0, strict=True)):
        act, speeds_at = coordinate_speeds(c, i)
        rho = sampled.spectral_radius(a, b, g, z, T, speeds_at(T), c.compensate_actuators)
        if rho < sampled.STABLE_RADIUS:
            continue
        need = sampled.smallest_stable_rate(a, b, g, z, speeds_at, c.compensate_actuators)
        fail('control_rate_hz', f'{c.control_rate_hz} Hz with gains.k1..k0 of coordinate '
             f'{i} ({a}, {b}, {g}, {z}) and {act} is unstable as a sampled loop '
             f'(spectral radius {rho:.3f} of the error dynamics over one period; '
             f'docs/allocator.md "Sampled-data stability"); these gains need at least '
             f'{need:.1f} Hz, or lower gains')


def config_fields() -> tuple[str, ...]:
    """Return the attribute names of :class:`AllocatorConfig` (documentation, tests)."""
    return tuple(f.name for f in fields(AllocatorConfig) if not f.name.startswith('_'))
