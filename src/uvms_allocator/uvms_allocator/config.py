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

from uvms_allocator import parameters, sampled
from uvms_allocator.parameters import (  # noqa: F401 - re-exported
    ALLOCATIONS,
    BEFORE_PLAN,
    DEFAULT_OMEGA,
    INTEGRAL_FRACTION,
    JOINT_MODELS,
    SAFE_OUTPUTS,
    THRUSTER_MODELS,
)
from uvms_msgs_py.names import flatten_parameters
from uvms_msgs_py.parameter_spec import BOOL, DOUBLE, DOUBLE_OR_ARRAY, INTEGER, SpecReader, STRING

FloatArray = NDArray[np.float64]

NODE_KEY = 'allocator_node'
# Parameters of the node that are not the core's (ROS declares use_sim_time itself; the
# node's own are validated by uvms_allocator.loop.LoopConfig).
IGNORED_KEYS = frozenset({'use_sim_time'}) | parameters.NODE_KEYS
_D = parameters.default_of  # the defaults are the declarations' (parameters.py)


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
    reference_box_s : float
        Width (s) of the centred box filter of a followed plan (the law's reference and
        its derivatives: an acceleration step becomes a bounded jerk,
        ``kernels.plan_box_sample``); 0: the plan itself.
    thruster_command_rate, joint_command_rate : tuple of float
        Command-rate limits (N/s, N m/s), one value or one per thruster / joint: no
        command changes by more than this times the period from the last one.
    reported_efficiency : tuple of float
        Initial efficiency per actuator (1 healthy, 0 failed, partial in between).
    model_error_scale, model_error_seed : float, int
        The controller's model is ``model.perturbed(scale, seed)`` if ``scale > 0``.
    """

    model_config: str = _D('model_config')
    actuator_names: tuple[str, ...] = ()
    control_rate_hz: float = _D('control_rate_hz')
    allocation: str = _D('allocation')
    k1: tuple[float, ...] = _D('k1')
    k2: tuple[float, ...] = _D('k2')
    k3: tuple[float, ...] = _D('k3')
    saturation_c: tuple[float, ...] = _D('saturation_c')
    position_error_limit: tuple[float, ...] = _D('position_error_limit')
    velocity_error_limit: tuple[float, ...] = _D('velocity_error_limit')
    k0: tuple[float, ...] = _D('k0')
    integral_max_bias: tuple[float, ...] = _D('integral_max_bias')
    arm_assist: tuple[float, ...] = _D('arm_assist')
    rank_tolerance: float = _D('rank_tolerance')
    regularization: float = _D('regularization')
    blend_time: float = _D('blend_time')
    blend_tolerance: float = _D('blend_tolerance')
    blend_acceleration: tuple[float, ...] = _D('blend_acceleration')
    safe_output: str = _D('safe_output')
    before_plan: str = _D('before_plan')
    max_state_age: float = _D('max_state_age')
    future_tolerance: float = _D('future_tolerance')
    state_timeout: float = _D('state_timeout')
    min_efficiency: float = _D('min_efficiency')
    thruster_model: str = _D('thruster_model')
    thruster_alpha: tuple[float, ...] = _D('thruster_alpha')
    thruster_coefficient: tuple[float, ...] = _D('thruster_coefficient')
    thruster_time_constant: tuple[float, ...] = _D('thruster_time_constant')
    joint_model: str = _D('joint_model')
    joint_time_constant: tuple[float, ...] = _D('joint_time_constant')
    compensate_actuators: bool = _D('compensate_actuators')
    max_lead: float = _D('max_lead')
    lead_filter_s: float = _D('lead_filter_s')
    reference_box_s: float = _D('reference_box_s')
    thruster_command_rate: tuple[float, ...] = _D('thruster_command_rate')
    joint_command_rate: tuple[float, ...] = _D('joint_command_rate')
    reported_efficiency: tuple[float, ...] = _D('reported_efficiency')
    model_error_scale: float = _D('model_error_scale')
    model_error_seed: int = _D('model_error_seed')

    # parameter name (ROS, dotted) -> attribute (the declarations': parameters.py)
    PARAMETERS: ClassVar[dict[str, str]] = parameters.ATTRIBUTES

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
                shown = name if name.isprintable() else \
                    name.encode('unicode_escape').decode('ascii')  # one line, always
                raise AllocatorConfigError(f'{shown}: unknown parameter ({hint})')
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
          'state_timeout', 'min_efficiency', 'max_lead', 'lead_filter_s',
          'reference_box_s'}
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


class FieldReader(SpecReader):
    """Single-field checks against the declarations; messages name the bare key."""

    def fail(self, key: str, why: str) -> Exception:
        """Return the config's error naming ``key`` (``control_rate_hz: ...``)."""
        return self.error(f'{key}: {why}')


def _fail(name: str, why: str) -> None:
    raise AllocatorConfigError(f'{name}: {why}')


def _validate(c: AllocatorConfig) -> None:
    """Validate every field (declared ranges and choices), then the cross-field rules."""
    _check_fields(c)
    _check_gains(c)
    _check_sampled(c, _fail)
    if len(set(c.actuator_names)) != len(c.actuator_names):
        _fail('actuator_names', f'must be unique (got {list(c.actuator_names)})')


def _check_fields(c: AllocatorConfig) -> None:
    """Check each field alone against its declaration (``parameters.py``)."""
    reader = FieldReader(c.parameters(), parameters.SPECS, '', AllocatorConfigError)
    for name in c.PARAMETERS:
        spec = reader.spec(name)
        if spec.choices:
            reader.choice(name)
        elif spec.type == DOUBLE:
            reader.number(name)
        elif spec.type == INTEGER:
            reader.integer(name)
        elif spec.type == BOOL:
            reader.flag(name)
        elif spec.type == STRING:
            if not reader.get(name):
                _fail(name, 'must not be empty')
        elif spec.range is not None:  # the double arrays
            values = reader.array(name, None)
            if spec.type == DOUBLE_OR_ARRAY and not values:
                _fail(name, 'needs one value or one per actuator (got [])')


def _check_gains(c: AllocatorConfig) -> None:
    """One value per coordinate (as gains.k1) and a Hurwitz error polynomial each."""
    n = len(c.k1)
    for name, gains in (('gains.k1', c.k1), ('gains.k2', c.k2), ('gains.k3', c.k3),
                        ('gains.k0', c.k0), ('integral.max_bias', c.integral_max_bias),
                        ('blend_acceleration', c.blend_acceleration),
                        ('error_limits.position', c.position_error_limit),
                        ('error_limits.velocity', c.velocity_error_limit)):
        if len(gains) != n or n < 6:
            _fail(name, f'must have one value per coordinate, as gains.k1 ({n}) (got '
                        f'{len(gains)})')
        for v in gains:
            if not math.isfinite(v):
                _fail(name, f'must be finite (got {v})')
    for i, (a, b, g, z) in enumerate(zip(c.k1, c.k2, c.k3, c.k0, strict=True)):
        if z < 0.0 or not hurwitz(a, b, g, z):
            _fail('gains', f'coordinate {i}: s^4 + {a} s^3 + {b} s^2 + {g} s + {z} is not '
                           'Hurwitz (need k1, k2, k3 > 0, k1 k2 > k3, k0 >= 0 and '
                           'k3 (k1 k2 - k3) > k1^2 k0)')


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
