"""The controller and allocator core.

Third-order law (NOTES.md item 3, Eqs. 13-23) with integral action, compensation of the
plant's actuator dynamics, fault-saturation allocation (Eqs. 15-22) with a strict-priority
layer, and the baseline allocator.

No ROS here: ``allocator_node`` converts messages and calls :class:`Allocator`; an
in-process loop calling the same methods gets the same commands. Equation numbers are
the paper's (``shared/paper/udmp-uvms-paper.txt``); decisions: ``docs/allocator.md``.
Frames: ``q`` in ``world_ned`` (ZYX Euler angles), ``w`` and the wrench in
``base_link_frd``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
import math
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_allocator import kernels
from uvms_allocator.config import AllocatorConfig, AllocatorConfigError
from uvms_allocator.trajectory import (
    BlendSampler,
    HoldSampler,
    MotionSampler,
    PlanSampler,
    Sampler,
    Setpoint,
    TrajectoryError,
    wrap_angle,
)
from uvms_model import UvmsModel
from uvms_model.actuators import actuator_parameters

FloatArray = NDArray[np.float64]
_T = TypeVar('_T')

# Step (s) of the directional differences that give etadot and lambda_ddot along the
# model's own motion (q + h qdot, w + h wdot): small against the 10 ms period, large
# enough that the differences of the ~1e-3-sized eta entries keep 9+ digits.
DERIVATIVE_STEP = 1e-3
# |pitch| beyond this is refused (the Euler-angle rates are singular at 90 deg).
PITCH_LIMIT = math.radians(85.0)
# A command within this fraction of its range from a limit counts as saturated.
SATURATION_BAND = 1e-3
# Internal actuator model: RK4 step (s) of the Yoerger thruster (the plant's 1 kHz) and
# the longest gap it integrates (s; the actuators have settled long before).
ACTUATOR_STEP = 1e-3
ACTUATOR_MAX_GAP = 2.0
# max |s''| and max |s'| of the septic smoothstep (trajectory.smoothstep7): a blend of
# distance d over T asks at most S2 d / T^2 (and 2 S1 dv / T from a rate difference dv).
SMOOTHSTEP_S2 = 7.5132
SMOOTHSTEP_S1 = 2.1875
# Priority levels of the allocation beyond the limits (docs/allocator.md).
LEVEL_ATTITUDE, LEVEL_JOINTS, LEVEL_VEHICLE = 0, 1, 2
# Alternations of thrusters and joint motors in the priority allocation (the coupling).
PRIORITY_ROUNDS = 3
# Conditional integration (issue 24 item 2, docs/allocator.md "Integral action"): a
# coordinate's integral runs only while its velocity error is within this fraction of
# its velocity error limit (and its position error inside the position limit).
INTEGRAL_VELOCITY_FRACTION = 1.0 / 6.0
# While the mode dwell holds the strict priority on a target inside the limits, the
# command is the lead of the smooth rate when the effort is inside by this fraction of
# each range (issue 24 item 1; > 0.5: never, the one-period-ahead inverse). Never:
# tried with 0, 0.05 and 0.1, it tilted the saturated square to 17-19 deg (5.3 deg
# without; docs/allocator.md "Command quality").
DWELL_LEAD_MARGIN = 1.0

__all__ = ['Allocator', 'AllocatorStatus', 'StateCheck', 'StepOutput']

_F64 = np.dtype(np.float64)
HOLDING_REASON = 'waiting for plan: holding the first measured state'

# (lo, hi, failed, psi, e, faults) of one efficiency state (Allocator._fault_terms).
FaultTerms = tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray, FloatArray,
                   dict[str, float]]


@dataclass(frozen=True)
class StateCheck:
    """Outcome of :meth:`Allocator.check_state`: ``ok`` or the ``reason`` it is refused."""

    ok: bool
    reason: str = ''
    q: FloatArray | None = None
    w: FloatArray | None = None


@dataclass(frozen=True)
class AllocatorStatus:
    """What the allocator did in one step (diagnostics).

    Attributes
    ----------
    mode : str
        ``weighted`` (Eq. 22 law inside the limits), ``priority`` (strict-priority
        allocation), ``baseline``, ``safe`` or ``waiting``.
    saturated : tuple of str
        Actuators commanded at a limit.
    faults : dict
        Reported efficiency of every actuator below 1 (0: failed).
    cond : float
        Condition number of the row-scaled ``eta Gamma eta^T`` (unit-free).
    lost_directions : tuple of str
        Generalized-acceleration directions the healthy actuators cannot produce.
    safe_output : bool
        The command is the safe output (invalid or stale input, internal failure).
    reason : str
        Why (empty when not safe).
    waiting_for_plan : bool
        No plan yet. With ``before_plan: wait`` there is nothing to command
        (``has_command`` False, the node publishes nothing); with ``hold`` the command
        regulates the first measured state (``reason`` says so).
    has_command : bool
        The output carries a command to publish (False only while waiting for a plan
        with ``before_plan: wait``).
    hbar : (p,) saturation weights of Eq. 20.
    effort : (p,) the law's effort for the end of the period (N, N m, before the
        efficiency): what the inverted actuator model makes the outputs reach.
    converged : bool
        The allocation is at its optimum: False only for a strict-priority step whose
        lexicographic solve stopped at its iteration cap (the efforts are then the
        best feasible point found, lexicographically no worse than the alternation's;
        ``Allocator.non_converged_steps`` counts them; issue 24 item 3).
    """

    mode: str
    saturated: tuple[str, ...] = ()
    faults: dict[str, float] = field(default_factory=dict)
    cond: float = float('nan')
    lost_directions: tuple[str, ...] = ()
    safe_output: bool = False
    reason: str = ''
    waiting_for_plan: bool = False
    hbar: FloatArray | None = None
    has_command: bool = True
    effort: FloatArray | None = None
    converged: bool = True


@dataclass(frozen=True)
class StepOutput:
    """Result of one control period.

    Attributes
    ----------
    t : float
        Time the command is for (s).
    command : (p,) actuator commands (N thrusters, N m joints); always finite, within
        the model's limits, exactly 0 for a failed actuator.
    setpoint : (q_d, qd_d, qdd_d, qddd_d), each (6+n,), the reference tracked at ``t``.
    wrench : (6,) body wrench of the command with the reported efficiencies
        (``base_link_frd``; N, N m): the vehicle rows of ``E diag(e) u``.
    status : :class:`AllocatorStatus`.
    demand : (p,) what the allocation asked for before clipping to the limits (N, N m;
        the saturation depth); equal to ``command`` inside the limits, 0 if failed.
    """

    t: float
    command: FloatArray
    setpoint: Setpoint
    wrench: FloatArray
    status: AllocatorStatus
    demand: FloatArray = field(default_factory=lambda: np.zeros(0))


def _frozen(cls: type[_T], values: dict[str, Any]) -> _T:
    """Return the frozen dataclass ``cls`` with the field ``values`` (every field given).

    What its ``__init__`` makes, without the per-field ``object.__setattr__`` of a frozen
    dataclass (2.7 us for ``AllocatorStatus``, 0.5 us this way; once per step). Tested:
    the same fields as the constructor's (``test_allocator_fast_paths.py``).
    """
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj


def _holding_reason(saturated: tuple[str, ...], lost: tuple[str, ...]) -> str:
    """Return the reason while holding before a plan, saturation and rank loss named."""
    parts = [HOLDING_REASON]
    if lost:
        parts.append('rank lost: ' + '; '.join(lost))
    if saturated:
        parts.append('saturated: ' + ', '.join(saturated))
    return '; '.join(parts)


def _copied(out: StepOutput) -> StepOutput:
    """Return ``out`` with fresh copies of its arrays (setpoint, status arrays included).

    Built as :func:`_frozen` builds (about 3 us a step: the cache of a resend).
    """
    st = dict(out.status.__dict__)
    for key in ('hbar', 'effort'):
        if st[key] is not None:
            st[key] = st[key].copy()
    st['faults'] = dict(st['faults'])
    o = dict(out.__dict__)
    o.update(command=out.command.copy(), demand=out.demand.copy(),
             wrench=out.wrench.copy(), setpoint=tuple(a.copy() for a in out.setpoint),
             status=_frozen(AllocatorStatus, st))
    return _frozen(StepOutput, o)


class Allocator:
    """Third-order model-based controller with fault-tolerant, saturation-aware allocation.

    Parameters
    ----------
    model : UvmsModel
        The nominal model. If ``config.model_error_scale > 0`` the controller uses
        ``model.perturbed(scale, seed)`` (model error, paper: 10 %).
    config : AllocatorConfig
        Validated parameters; sizes are checked against the model here.
    """

    def __init__(self, model: UvmsModel, config: AllocatorConfig) -> None:
        if config.model_error_scale > 0.0:
            model = model.perturbed(config.model_error_scale, config.model_error_seed)
        self.model = model
        self.config = config
        n, p = model.dof, model.n_actuators
        self.n, self.p = n, p
        self._shape = (n,)
        self.actuator_names: tuple[str, ...] = tuple(model.actuator_names)
        self.coordinate_names: tuple[str, ...] = tuple(model.coordinate_names)
        self.joint_names: tuple[str, ...] = self.coordinate_names[6:]
        nj = n - 6
        nt = p - nj
        self.n_thrusters = nt
        self._check_sizes(config, n, p)
        self._init_law(model, config, n, p, nt, nj)
        self._init_state(n, p)
        self._init_kernel_args(model, config, n, p, nt, nj)

    def _check_sizes(self, config: AllocatorConfig, n: int, p: int) -> None:
        """Refuse a config whose per-coordinate or per-actuator sizes differ from the model."""
        nj = n - 6
        if config.actuator_names and tuple(config.actuator_names) != self.actuator_names:
            raise AllocatorConfigError(
                f'actuator_names: {list(config.actuator_names)} differ from the model\'s '
                f'{list(self.actuator_names)}')
        for name, values, size in (('gains.k1', config.k1, n), ('gains.k2', config.k2, n),
                                   ('gains.k3', config.k3, n), ('gains.k0', config.k0, n),
                                   ('integral.max_bias', config.integral_max_bias, n),
                                   ('blend_acceleration', config.blend_acceleration, n),
                                   ('error_limits.position', config.position_error_limit, n),
                                   ('error_limits.velocity', config.velocity_error_limit, n),
                                   ('arm_assist', config.arm_assist, nj),
                                   ('saturation.c', config.saturation_c, p),
                                   ('reported_efficiency', config.reported_efficiency, p)):
            if len(values) != size:
                raise AllocatorConfigError(f'{name}: needs {size} values for this model '
                                           f'(got {len(values)})')

    def _init_law(self, model: UvmsModel, config: AllocatorConfig, n: int, p: int, nt: int,
                  nj: int) -> None:
        """Set the law's gains, limits, actuator models and row scalings (constants)."""
        self._K1, self._K2, self._K3, self._K0 = config.gains()
        self._z_max = np.where(self._K0 > 0.0, self._K1 * np.array(config.integral_max_bias)
                               / np.where(self._K0 > 0.0, self._K0, 1.0), 0.0)
        self._T = config.period
        self._E = np.ascontiguousarray(model.actuator_matrix(), dtype=np.float64)
        self._fmin0 = np.array(model.actuator_min, dtype=np.float64)
        self._fmax0 = np.array(model.actuator_max, dtype=np.float64)
        self._range0 = self._fmax0 - self._fmin0
        self._half_range = np.ascontiguousarray(0.5 * self._range0)
        self._c = np.array(config.saturation_c, dtype=np.float64)
        self._e_max = np.array(config.position_error_limit, dtype=np.float64)
        self._v_max = np.array(config.velocity_error_limit, dtype=np.float64)
        self._assist = np.array(config.arm_assist, dtype=np.float64)
        self._blend_acc = np.array(config.blend_acceleration, dtype=np.float64)
        self._eff = np.array(config.reported_efficiency, dtype=np.float64)
        self._angles = np.zeros(n, dtype=bool)
        self._angles[3:6] = True
        self._kind, self._p1, self._p2 = self._actuator_models(config, nt, nj)
        self._substeps = max(1, round(self._T / ACTUATOR_STEP))
        self._lead = config.max_lead * 0.5 * (self._fmax0 - self._fmin0)
        # Row scaling: 1/norm of each row of the healthy eta at the rest pose (and of E),
        # so eigenvalues, cond, rank decisions and the priority rows are unit-free.
        self._scale = 1.0 / np.linalg.norm(model.eta(np.zeros(n)), axis=1)
        self._scale_E = 1.0 / np.linalg.norm(self._E, axis=1)
        level = np.full(n, LEVEL_VEHICLE, dtype=np.int64)
        level[3:5] = LEVEL_ATTITUDE
        level[6:] = LEVEL_JOINTS if np.any(self._assist > 0.0) else -1
        self._level = level

    def _init_state(self, n: int, p: int) -> None:
        """Set the reference and the controller state to the start (no plan, at rest)."""
        self._ref: Sampler | None = None  # the tracked reference (a hold before a plan)
        self._pending: PlanSampler | None = None
        self._resuming = False  # the pending plan re-enters after a pause (resume)
        self._planned = False  # a plan has been taken into the reference
        self._last: StepOutput | None = None
        self._last_eff: bytes = b''
        self._last_time = -math.inf  # stamp of the last valid state answered
        self._after_stale = False  # stale_output since the last valid state
        self._fault_args_cache: tuple[bytes, tuple[Any, ...]] | None = None
        self._fault_cache: tuple[bytes, FaultTerms] | None = None
        self._any_failed = False  # of the cached efficiency state (_fault_terms)
        self._lost_cache: tuple[bytes, tuple[str, ...]] | None = None
        # Controller state: internal actuator model (states, last command, its time, the
        # efficiency that command is applied with), integral of the error; None: start.
        self._xa: FloatArray | None = None
        self._u: FloatArray | None = None
        self._t_act = -math.inf
        self._e_applied = np.ones(p)
        self._z = np.zeros(n)
        self._F: FloatArray | None = None
        self._fdot = np.zeros(p)  # low-passed effort rate (the command's lead)
        self._prio_steps = 0  # strict-priority steps in a row (mode hysteresis)
        self.non_converged_steps = 0  # strict-priority steps not at their optimum
        self._fresh = True  # next step starts bumplessly (first, or after zero_command)
        self.last_blend: tuple[float, float] | None = None  # (start, duration) or None

    def _init_kernel_args(self, model: UvmsModel, config: AllocatorConfig, n: int, p: int,
                          nt: int, nj: int) -> None:
        """Build the constant arguments of :func:`kernels.control_step`; compile or load it."""
        # The constant arguments of kernels.control_step, built once (float64, contiguous:
        # one compiled signature); the model's packed arrays through its public API.
        def f64(a: ArrayLike) -> FloatArray:
            return np.ascontiguousarray(a, dtype=np.float64)

        self._E_ro = f64(self._E).copy()
        self._E_ro.setflags(write=False)  # as the model's own E (same compiled signature)
        self._mdl = model.kernel_arrays()
        self._law = tuple(f64(a) for a in (self._K1, self._K2, self._K3, self._K0,
                                           self._e_max, self._v_max,
                                           INTEGRAL_VELOCITY_FRACTION * self._v_max))
        self._lim = (f64(self._z_max), f64(10.0 * self._range0),
                     f64(SATURATION_BAND * self._range0), float(config.reference_box_s))
        prio = (f64(self._half_range), float(config.regularization), f64(self._assist),
                np.ascontiguousarray(self._level, dtype=np.int64), int(nt), PRIORITY_ROUNDS)
        self._alloc_args = (f64(self._c), f64(self._scale), float(config.rank_tolerance),
                            prio)
        rate = np.concatenate([
            self._actuator_values('actuator_dynamics.thrusters.command_rate',
                                  config.thruster_command_rate, nt),
            self._actuator_values('actuator_dynamics.joints.command_rate',
                                  config.joint_command_rate, nj)])
        self._act_model = (np.ascontiguousarray(self._kind, dtype=np.int64), f64(self._p1),
                           f64(self._p2), f64(self._lead), int(self._substeps),
                           f64(rate * self._T), float(config.lead_filter_s),
                           float(DWELL_LEAD_MARGIN))
        self._T = float(self._T)
        # The reference argument of control_step when it is not a PlanSampler's (no
        # segments: the setpoint given is tracked), and the setpoint given when it is.
        zn = np.zeros(n)
        self._no_plan = (np.zeros(0), np.zeros((0, 6, n)), zn, zn.copy())
        self._no_setpoint = (zn.copy(), zn.copy(), zn.copy(), zn.copy())
        self._sat_names: dict[bytes, tuple[str, ...]] = {}
        self._layout = kernels.step_layout(n, p)
        kernels.warm_up(n, p)  # compile or load from numba's cache now
        self._warm_up_step()

    def _warm_up_step(self) -> None:
        """Call :func:`kernels.control_step` once with this allocator's argument types.

        Compiles it (or loads it from numba's cache) at construction, never in a step;
        the zero state at rest, the controller state is not touched.
        """
        n, p = self.n, self.p
        zn = np.zeros(n)
        sp = (zn.copy(), zn.copy(), zn.copy(), zn.copy())
        for plan in (self._no_plan, (np.arange(2.0), np.zeros((1, 6, n)), zn.copy(),
                                     zn.copy())):
            kernels.control_step(zn, zn.copy(), sp, plan, 0.5, np.zeros(p), zn.copy(),
                                 np.zeros(p), np.zeros(p), (0.01, 10), np.ones(p),
                                 self._fault_args(), True, self._law, self._lim,
                                 self._alloc_args, self._act_model, self._angles, self._T,
                                 DERIVATIVE_STEP, self._E_ro, self._mdl, np.zeros(p), 0)

    @staticmethod
    def _actuator_values(name: str, values: tuple[float, ...], size: int) -> FloatArray:
        """One value for all or one per actuator of the group (``name`` in the error)."""
        if len(values) == 1:
            return np.full(size, values[0])
        if len(values) != size:
            raise AllocatorConfigError(f'{name}: one value or {size} (got {len(values)})')
        return np.array(values, dtype=np.float64)

    @staticmethod
    def _actuator_models(config: AllocatorConfig, nt: int, nj: int
                         ) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        """Per-actuator model kind and parameters (``kernels.ACTUATOR_*``).

        The one mapping of the model package (:func:`uvms_model.actuators.actuator_parameters`,
        the simulator's plant uses it too); uncompensated actuators count as ideal.
        """
        if not config.compensate_actuators:
            par = actuator_parameters(nt, nj, 'ideal', 'ideal')
        else:
            try:
                par = actuator_parameters(
                    nt, nj, config.thruster_model, config.joint_model,
                    alpha=config.thruster_alpha, thrust_coefficient=config.thruster_coefficient,
                    thruster_time_constant_s=config.thruster_time_constant,
                    joint_time_constant_s=config.joint_time_constant)
            except ValueError as exc:
                raise AllocatorConfigError(str(exc)) from None
        return par.kind, par.p1, par.p2

    # ------------------------------------------------------------------ inputs
    def set_trajectory(self, start_time: float, times: ArrayLike, q: ArrayLike,
                       qd: ArrayLike, qdd: ArrayLike,
                       names: Sequence[str] | None = None) -> None:
        """Take a new plan (the arrays of a ``JointTrajectory``); used from the next step.

        Parameters
        ----------
        start_time : float
            Sim time (s) of the plan's ``time_from_start = 0`` (``header.stamp``).
        times : (N,) ``time_from_start`` of the points (s), strictly increasing.
        q, qd, qdd : (N, 6+n) generalized coordinates and their first two time
            derivatives (m, rad; ``dq/dt``, not body velocities).
        names : sequence of str, optional
            ``joint_names`` of the message; must be the model's coordinate names (any
            order: columns are reordered).

        Raises
        ------
        TrajectoryError
            With the reason; the current plan is kept.
        """
        qa, qda, qdda = (np.array(a, dtype=np.float64) for a in (q, qd, qdd))
        if names is not None:
            names = list(names)
            if sorted(names) != sorted(self.coordinate_names) or len(names) != self.n:
                raise TrajectoryError(
                    f'joint_names {names} are not the coordinates {list(self.coordinate_names)}')
            order = [names.index(c) for c in self.coordinate_names]
            try:
                qa, qda, qdda = qa[:, order], qda[:, order], qdda[:, order]
            except IndexError as exc:
                raise TrajectoryError(f'arrays do not match joint_names: {exc}') from None
        self._pending = PlanSampler(start_time, times, qa, qda, qdda, self.n,
                                    self.config.reference_box_s)

    @property
    def has_plan(self) -> bool:
        """Whether a plan has been received."""
        return self._planned or self._pending is not None

    @property
    def commanding(self) -> bool:
        """Whether commands are being given (a plan, or the hold before the first one)."""
        return self._ref is not None or self._pending is not None

    @property
    def efficiency(self) -> FloatArray:
        """Reported efficiency per actuator (1 healthy, 0 failed)."""
        return self._eff.copy()

    @property
    def last_time(self) -> float:
        """Stamp (s) of the last valid state answered.

        -inf before the first, and after :meth:`stale_output` until a valid state (then
        any stamp resumes).
        """
        return -math.inf if self._after_stale else self._last_time

    def report_fault(self, actuator: str | int, efficiency: float) -> str:
        """Set the reported efficiency of one actuator; takes effect from the next step.

        Parameters
        ----------
        actuator : str or int
            Actuator name (``thruster_1``..) or index.
        efficiency : float
            1 healthy, 0 failed, in between a partial fault (the plant produces
            ``efficiency * command``: the allocator scales the actuator's column). Below
            ``min_efficiency`` (1e-3, e.g. 1e-320) it counts as failed (command 0).

        Returns
        -------
        str
            What changed.

        Raises
        ------
        ValueError
            Unknown actuator or efficiency outside ``[0, 1]`` or NaN.
        """
        i = self._actuator_index(actuator)
        try:
            e = float(efficiency)
        except (TypeError, ValueError):
            raise ValueError(f'efficiency of {self.actuator_names[i]} must be a number '
                             f'(got {efficiency!r})') from None
        if not (math.isfinite(e) and 0.0 <= e <= 1.0):
            raise ValueError(f'efficiency of {self.actuator_names[i]} must be in [0, 1] '
                             f'(got {efficiency})')
        self._eff[i] = e
        failed = ' (below min_efficiency: failed)' if 0.0 < e < self.config.min_efficiency \
            else ''
        return f'{self.actuator_names[i]} efficiency {e:g}{failed}'

    def set_efficiencies(self, efficiency: ArrayLike) -> None:
        """Set every reported efficiency at once (validated first: all or nothing)."""
        try:
            e = np.array(efficiency, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f'efficiency must be {self.p} numbers (got {efficiency!r})') \
                from None
        if e.shape != (self.p,):
            raise ValueError(f'efficiency needs {self.p} values (one per actuator), got '
                             f'{e.size}')
        if not np.all(np.isfinite(e)) or np.any(e < 0.0) or np.any(e > 1.0):
            raise ValueError(f'efficiency values must be in [0, 1] (got {e.tolist()})')
        self._eff = e

    def _actuator_index(self, actuator: str | int) -> int:
        if isinstance(actuator, str):
            if actuator not in self.actuator_names:
                raise ValueError(f'unknown actuator {actuator!r} (known: '
                                 f'{", ".join(self.actuator_names)})')
            return self.actuator_names.index(actuator)
        if isinstance(actuator, bool) or not isinstance(actuator, int | np.integer) or not (
                0 <= int(actuator) < self.p):
            raise ValueError(f'actuator index must be in 0..{self.p - 1} (got {actuator!r})')
        return int(actuator)

    def limits(self) -> tuple[FloatArray, FloatArray]:
        """Return the command limits ``(f_min, f_max)``: the model's, ``[0, 0]`` if failed.

        A partial fault keeps the limits (the plant produces ``efficiency * command``;
        the allocator scales the actuator's column instead).
        """
        lo, hi, *_ = self._fault_terms()
        return lo.copy(), hi.copy()

    # ------------------------------------------------------------------ validation
    def check_state(self, t: float, q: ArrayLike, w: ArrayLike, *,
                    state_time: float | None = None, now: float | None = None,
                    joint_names: Sequence[str] | None = None) -> StateCheck:
        """Validate a measured state; return it in model order or the reason it is refused.

        Parameters
        ----------
        t : float
            Control time (s), the stamp of the command.
        q, w : (6+n,) generalized coordinates and body quasi-velocities (``world_ned``,
            ``base_link_frd``); with ``joint_names`` the joint entries are in that order.
        state_time : float, optional
            When the oldest part of the state was measured (s); default ``t``.
        now : float, optional
            The caller's clock (s); the age is ``max(t, now) - state_time``, and a stamp
            more than ``future_tolerance`` after ``now`` is refused.
        joint_names : sequence of str, optional
            Names of the joint entries (reordered to the model's; must match as a set).
        """
        reason, qa, wa = self._check(t, q, w, state_time, now, joint_names)
        return StateCheck(False, reason) if reason else StateCheck(True, '', qa, wa)

    def _check(self, t: float, q: ArrayLike, w: ArrayLike, state_time: float | None,
               now: float | None, joint_names: Sequence[str] | None
               ) -> tuple[str, FloatArray | None, FloatArray | None]:
        """Return ``(reason, q, w)`` of :meth:`check_state` (``reason`` empty: valid).

        Fast path for the common input (float64 arrays of shape ``(6+n,)``, no joint
        names): copies and one scalar finiteness test (a sum of finite values that is
        not finite, an overflow, takes the exact per-element test); any other input the
        general conversion. Same decisions and reasons either way (tested).
        """
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
            return f'time is not finite ({t!r})', None, None
        if joint_names is None and type(q) is np.ndarray and type(w) is np.ndarray and \
                q.dtype == _F64 and w.dtype == _F64 and q.shape == self._shape and \
                w.shape == self._shape:
            qa, wa = q.copy(), w.copy()
            ql = qa.tolist()
            if not math.isfinite(sum(ql) + sum(wa.tolist())) and not (
                    np.isfinite(qa).all() and np.isfinite(wa).all()):
                return 'state has NaN or Inf', None, None
            pitch = ql[4]
        else:
            reason, qa, wa = self._state_arrays(q, w, joint_names)
            if reason:
                return reason, None, None
            pitch = float(qa[4])
        if abs(pitch) > PITCH_LIMIT:
            return (f'pitch {math.degrees(pitch):.1f} deg is beyond '
                    f'{math.degrees(PITCH_LIMIT):.0f} deg'), None, None
        if now is not None and math.isfinite(float(now)) and \
                t > float(now) + self.config.future_tolerance:
            return (f'state stamped {t - float(now):.3f} s in the future '
                    f'(future_tolerance {self.config.future_tolerance} s)'), None, None
        st = t if state_time is None else float(state_time)
        ref = t if now is None else max(t, float(now))
        age = ref - st
        if not math.isfinite(age) or age > self.config.max_state_age:
            return (f'state is {age:.3f} s old (max_state_age '
                    f'{self.config.max_state_age} s)'), None, None
        return '', qa, wa

    def _state_arrays(self, q: ArrayLike, w: ArrayLike, joint_names: Sequence[str] | None
                      ) -> tuple[str, FloatArray, FloatArray]:
        """Return ``(reason, q, w)``: any input as float64 copies in model order, finite."""
        empty = np.zeros(0)
        try:
            qa = np.array(q, dtype=np.float64).reshape(-1)
            wa = np.array(w, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return 'state is not numeric', empty, empty
        if qa.size != self.n or wa.size != self.n:
            return (f'state has {qa.size} coordinates and {wa.size} velocities, expected '
                    f'{self.n}'), empty, empty
        if joint_names is not None:
            jn = list(joint_names)
            if len(jn) != len(self.joint_names) or set(jn) != set(self.joint_names):
                return f'joint names {jn} are not {list(self.joint_names)}', empty, empty
            order = [6 + jn.index(j) for j in self.joint_names]
            qa[6:] = qa[order]
            wa[6:] = wa[order]
        if not (np.isfinite(qa).all() and np.isfinite(wa).all()):
            return 'state has NaN or Inf', empty, empty
        return '', qa, wa

    # ------------------------------------------------------------------ the step
    def step(self, t: float, q: ArrayLike, w: ArrayLike, *, state_time: float | None = None,
             now: float | None = None,
             joint_names: Sequence[str] | None = None) -> StepOutput:
        """Compute the command for control time ``t`` (s) from the measured state.

        Called once per control period. A state with the stamp of the last answered one
        gets the same output again (the lockstep simulator may resend), with every
        actuator reported failed since then at exactly 0. Invalid or stale input, and
        any failure inside the step, give the safe output (``status.safe_output``,
        ``status.reason``); before any plan the output has ``status.waiting_for_plan``
        (nothing to publish). See :meth:`check_state` for the arguments.
        """
        tf = float(t) if isinstance(t, int | float) and not isinstance(t, bool) \
            else float('nan')
        try:
            return self._step(tf, q, w, state_time, now, joint_names)
        except Exception as exc:  # noqa: BLE001 - every failure becomes the safe output
            return self._fallback(tf, f'control step failed: {type(exc).__name__}: {exc}')

    def stale_output(self, t: float, reason: str, zero: bool = False) -> StepOutput:
        """Return the safe output for time ``t`` (s) without a state (the node's watchdog).

        The next valid state resumes tracking (bumplessly after ``zero_command``), whatever
        its stamp (a restarted simulator may count from 0 again). ``zero``: all zero
        whatever ``safe_output`` says (the deactivated node's ``deactivate_output: zero``).
        """
        self._after_stale = True
        try:
            return self._safe(float(t), reason, zero)
        except Exception as exc:  # noqa: BLE001 - the safe output must not raise
            return self._fallback(float(t), f'{reason}; {type(exc).__name__}: {exc}')

    def resume(self) -> None:
        """Re-enter the plan from the next measured state, as a new plan (a blend).

        After a pause of the tracking (the node deactivated) the plan has moved on; the
        next step blends into it from the measured state moving at its measured rate
        (:class:`~uvms_allocator.trajectory.MotionSampler`, :meth:`_reference`) instead
        of jumping to it; within ``blend_tolerance`` of the plan in position and rate it
        takes the plan at once. Before the first plan: nothing to re-enter.
        """
        plan = self._ref.new if isinstance(self._ref, BlendSampler) else self._ref
        if self._pending is None and self._planned and isinstance(plan, PlanSampler):
            self._pending = plan
            self._ref = None
            self._resuming = True

    def _step(self, t: float, q: ArrayLike, w: ArrayLike, state_time: float | None,
              now: float | None, joint_names: Sequence[str] | None) -> StepOutput:
        last = self._last
        if last is not None and t == last.t:
            return self._resend(last)
        reason, qa, wa = self._check(t, q, w, state_time, now, joint_names)
        if not reason and self._after_stale:
            self._last_time = -math.inf  # after a stale period any stamp may resume
        if not reason and t < self._last_time:
            reason = f'stamp {t} s is older than the last answered {self._last_time} s'
        if reason or qa is None or wa is None:
            return self._safe(t, reason)
        if not self.has_plan and self.config.before_plan == 'wait':
            return self._waiting(t)
        out = self._control(t, qa, wa)
        self._after_stale = False
        self._last = _copied(out)  # a caller that writes into out changes no resend
        self._last_eff = self._fault_key()
        self._last_time = t
        return out

    def _resend(self, last: StepOutput) -> StepOutput:
        """Return the cached output of a re-sent stamp (actuators failed since: 0).

        Always a copy of the arrays: a caller that writes into an output never changes
        what a later resend returns (issue 24 item 5).
        """
        if self._fault_key() == self._last_eff:
            return _copied(last)
        failed = self._fault_terms()[2]
        cmd, dem = last.command.copy(), last.demand.copy()
        cmd[failed] = 0.0
        dem[failed] = 0.0
        if self._u is not None:
            self._u[failed] = 0.0
        e = self._fault_terms()[4]
        out = replace(last, command=cmd, demand=dem, wrench=self._E[:6] @ (e * cmd))
        self._last = out
        self._last_eff = self._fault_key()
        return _copied(out)

    def _fault_key(self) -> bytes:
        return self._eff.tobytes()

    def _fault_terms(self) -> FaultTerms:
        """Return ``(lo, hi, failed, psi, e, faults)`` of the current efficiency.

        ``e`` is the efficiency used in the columns (0 where failed: below
        ``min_efficiency``); cached until the efficiency changes.
        """
        key = self._fault_key()
        cache = self._fault_cache
        if cache is None or cache[0] != key:
            failed = self._eff < self.config.min_efficiency
            psi = (~failed).astype(np.float64)  # Eq. 15
            e = np.where(failed, 0.0, self._eff)
            lo = np.where(failed, 0.0, self._fmin0)
            hi = np.where(failed, 0.0, self._fmax0)
            cache = (key, (lo, hi, failed, psi, e, self._faults()))
            self._fault_cache = cache
            self._any_failed = bool(failed.any())
        return cache[1]

    def _faults(self) -> dict[str, float]:
        return {n: float(e) for n, e in zip(self.actuator_names, self._eff, strict=True)
                if e < 1.0}

    def _waiting(self, t: float, reason: str = 'waiting for plan') -> StepOutput:
        z = np.zeros(self.n)
        return StepOutput(t, np.zeros(self.p), (z, z.copy(), z.copy(), z.copy()),
                          np.zeros(6), AllocatorStatus('waiting', faults=self._faults(),
                                                       waiting_for_plan=True,
                                                       reason=reason, has_command=False),
                          np.zeros(self.p))

    def _safe(self, t: float, reason: str, zero: bool = False) -> StepOutput:
        """Safe output: hold the last command (``zero_rate``) or all zero (``zero_command``).

        Failed actuators exactly 0; the internal actuator model follows the command.
        """
        if not self.commanding:
            return self._waiting(t, f'waiting for plan; {reason}')
        lo, hi, failed, _, e, _ = self._fault_terms()
        if math.isfinite(t):
            self._advance_actuators(t)
        if self.config.safe_output == 'zero_rate' and self._u is not None and not zero:
            # Hold the effort the law had reached (the command that keeps an actuator's
            # output there: its steady state is the command), not the last command,
            # which carries the lead (up to max_lead from it; issue 24 item 5).
            held = self._F if self._F is not None and not self._fresh else self._u
            cmd = np.minimum(np.maximum(held, lo), hi)
        else:
            cmd = np.zeros(self.p)
            self._fresh = True  # resume bumplessly (law state re-initialized)
        cmd[failed] = 0.0
        if not np.all(np.isfinite(cmd)):
            cmd = np.zeros(self.p)
        if self._xa is not None:
            self._u = cmd.copy()
            self._e_applied = e.copy()
        sp = self._last.setpoint if self._last is not None else self._waiting(t).setpoint
        return StepOutput(t, cmd, sp, self._E[:6] @ (e * cmd),
                          AllocatorStatus('safe', saturated=self._saturated(cmd, lo, hi),
                                          faults=self._faults(), safe_output=True,
                                          reason=reason), cmd.copy())

    def _fallback(self, t: float, reason: str) -> StepOutput:
        """Return the safe output, all zero if computing it failed too (never raises)."""
        try:
            return self._safe(t, reason)
        except Exception:  # noqa: BLE001 - last resort
            z = np.zeros(self.n)
            self._fresh = True
            self._u = np.zeros(self.p) if self._u is not None else None
            return StepOutput(t, np.zeros(self.p), (z, z.copy(), z.copy(), z.copy()),
                              np.zeros(6), AllocatorStatus('safe', safe_output=True,
                                                           reason=reason),
                              np.zeros(self.p))

    def _saturated(self, u: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[str, ...]:
        sat = kernels.saturated_mask(u, lo, hi, self._lim[2])
        return tuple(self.actuator_names[i] for i in np.flatnonzero(sat))

    # ------------------------------------------------------------------ reference
    def _reference(self, t: float, q: FloatArray, w: FloatArray) -> Setpoint:
        """Return the reference at ``t``; take a pending plan (blended in if needed).

        Before the first plan (``before_plan: hold``) the reference is the first
        measured state ``q`` at rest (:class:`HoldSampler`), kept until the plan, which
        is blended in from it (:meth:`_blend_duration`). A plan re-entered after a pause
        (:meth:`resume`) is blended in from the measured state moving at its measured
        rate ``qd = B(q) w`` (Eq. 11).
        """
        if self._pending is not None:
            new = self._pending
            self._pending = None
            self._planned = True
            if self._ref is not None:
                old: Sampler = self._ref
            elif self._resuming:
                old = MotionSampler(q, self.model.velocity_transform(q) @ w, t)
            else:
                old = HoldSampler(q)
            self._resuming = False
            duration = self._blend_duration(old.sample(t), new.sample(t))
            self.last_blend = None if duration == 0.0 else (t, duration)
            self._ref = new if duration == 0.0 else BlendSampler(old, new, t, duration,
                                                                 self._angles)
        if self._ref is None:
            self._ref = HoldSampler(q)  # before_plan: hold the first measured state
        ref = self._ref
        if isinstance(ref, BlendSampler) and t >= ref.end_time:
            self._ref = ref = ref.new  # blend finished: drop the old reference
        return ref.sample(t)

    def _blend_duration(self, old: Setpoint, new: Setpoint) -> float:
        """Duration (s) of the blend from ``old`` to ``new``; 0: start ``new`` at once.

        No blend when positions and rates agree within ``blend_tolerance`` (a plan that
        starts at the held state). Otherwise the septic blend of a distance ``d`` and a
        rate difference ``dv`` over ``T`` asks at most ``S2 d / T^2 + 2 S1 dv / T`` more
        than the two references; ``T`` is the shortest that keeps this within
        ``blend_acceleration`` for every coordinate (the positive root of
        ``a T^2 - 2 S1 dv T - S2 d = 0``), at least ``blend_time``, at most 60 s.
        """
        d = new[0] - old[0]
        d[self._angles] = wrap_angle(d[self._angles])
        dv = np.abs(new[1] - old[1])
        d = np.abs(d)
        tol = self.config.blend_tolerance
        if float(np.max(d)) <= tol and float(np.max(dv)) <= tol:
            return 0.0
        a = self._blend_acc
        bv = SMOOTHSTEP_S1 * dv
        need = float(np.max((bv + np.sqrt(bv * bv + a * SMOOTHSTEP_S2 * d)) / a))
        return float(min(60.0, max(self.config.blend_time, need, self._T)))

    # ------------------------------------------------------------------ actuators
    def _advance_actuators(self, t: float) -> None:
        """Advance the internal actuator model to ``t`` with the last command held."""
        if self._xa is None or self._u is None:
            return
        dt, sub = self._advance_args(t)
        if dt <= 0.0:
            return
        self._xa = kernels.actuator_advance(self._xa, self._u, self._kind, self._p1,
                                            self._p2, dt, sub)
        self._t_act = t

    def _advance_args(self, t: float) -> tuple[float, int]:
        """Return ``(dt, substeps)`` of the actuator model's advance to ``t`` (``dt <= 0``: none).

        ``dt`` at most ``ACTUATOR_MAX_GAP`` (the actuators have settled long before),
        RK4 steps of at most ``ACTUATOR_STEP``.
        """
        dt = t - self._t_act
        if not dt > 0.0:
            return 0.0, 1
        dt = min(dt, ACTUATOR_MAX_GAP)
        return dt, max(1, math.ceil(dt / ACTUATOR_STEP - 1e-9))

    # ------------------------------------------------------------------ the law
    def _control(self, t: float, q: FloatArray, w: FloatArray) -> StepOutput:
        """One period of the law and the allocation from the validated state ``(q, w)``.

        The math is one compiled call, :func:`kernels.control_step` (the actuator model's
        advance, the plan's sample, the law, Eqs. 13, 17, 23; the allocation, Eqs. 15,
        19-23 or the strict priority; the actuator inversion); what changes only with
        the efficiency is cached (:meth:`_fault_terms`, :meth:`_fault_args`), the
        model's packed arrays are taken once.
        """
        plan, tau, setpoint = self._reference_args(t, q, w)
        key = self._fault_key()
        fc, tc = self._fault_args_cache, self._fault_cache
        fault = fc[1] if fc is not None and fc[0] == key else self._fault_args()
        if self._xa is None or self._u is None:
            # The plant's actuators start at rest (uvms_sim: zero states).
            self._xa, self._u, self._t_act = np.zeros(self.p), np.zeros(self.p), t
            self._e_applied = fault[4].copy()
        if self._fresh or self._F is None:
            self._F = np.zeros(self.p)
            self._z = np.zeros(self.n)
            self._fdot = np.zeros(self.p)
            self._prio_steps = 0
        advance = self._advance_args(t)
        buf, mode_i, cond, finite, n_sat, converged = \
            kernels.control_step(q, w, setpoint, plan, tau, self._F, self._z, self._xa,
                                 self._u, advance, self._e_applied, fault, self._fresh,
                                 self._law, self._lim, self._alloc_args, self._act_model,
                                 self._angles, self._T, DERIVATIVE_STEP, self._E_ro,
                                 self._mdl, self._fdot, self._prio_steps)
        # Views of the one new output array (disjoint; nothing else refers to it).
        at = self._layout
        if advance[0] > 0.0:
            self._xa, self._t_act = buf[at['actuator_state']], t
        if plan is not self._no_plan:
            setpoint = (buf[at['q_d']], buf[at['qd_d']], buf[at['qdd_d']], buf[at['qddd_d']])
        if not finite:
            return self._safe(t, 'non-finite command computed (held the last command)')
        # Integral action with anti-windup (in the kernel): integrate only while the
        # allocation delivers the law's demand, and clamp |K0 z| <= K1 max_bias.
        self._z = buf[at['integral']]
        self._F = buf[at['effort']]
        self._u = buf[at['command']]
        self._fdot = buf[at['effort_rate']]
        self._prio_steps = self._prio_steps + 1 if mode_i == kernels.MODE_PRIORITY else 0
        self._e_applied = fault[4].copy()
        self._fresh = False
        if not converged:
            self.non_converged_steps += 1
        return self._output(t, buf, setpoint, mode_i, cond, n_sat, key, tc, converged)

    def _output(self, t: float, buf: FloatArray, setpoint: Setpoint, mode_i: int,
                cond: float, n_sat: int, key: bytes, tc: Any,
                converged: bool = True) -> StepOutput:
        """Return the step's output from the kernel's buffer (status: mode, saturation)."""
        at = self._layout
        _, _, _, psi, _, faults = tc[1] if tc is not None and tc[0] == key \
            else self._fault_terms()
        lc = self._lost_cache
        lost = () if not self._any_failed else lc[1] if lc is not None and lc[0] == key \
            else self._lost(buf[at['eta_e']].reshape(self.n, self.p), psi)
        holding = not self._planned
        saturated = self._saturated_names(buf[at['saturated']][:n_sat]) if n_sat else ()
        status = _frozen(AllocatorStatus, {
            'mode': kernels.MODE_NAMES[mode_i], 'saturated': saturated,
            'faults': dict(faults), 'cond': float(cond), 'lost_directions': lost,
            'safe_output': False, 'reason': _holding_reason(saturated, lost) if holding else '',
            'waiting_for_plan': holding, 'hbar': buf[at['hbar']], 'has_command': True,
            'effort': buf[at['effort']].copy(), 'converged': bool(converged)})
        return _frozen(StepOutput, {'t': t, 'command': buf[at['command']].copy(),
                                    'setpoint': setpoint,
                                    'wrench': buf[at['wrench']], 'status': status,
                                    'demand': buf[at['demand']]})

    def _reference_args(self, t: float, q: FloatArray, w: FloatArray
                        ) -> tuple[tuple[FloatArray, ...], float, Setpoint]:
        """Return ``(plan, tau, setpoint)``, the reference arguments of ``control_step``.

        A plan being followed is sampled inside the compiled call (its segments, ``tau``
        s after its start: :func:`kernels.plan_sample`, as :meth:`PlanSampler.sample`);
        anything else (a new plan, a blend, the hold before the plan) through
        :meth:`_reference` here (no segments).
        """
        ref = self._ref
        if self._pending is None and type(ref) is PlanSampler:
            return ref.segments, t - ref.start_time, self._no_setpoint
        return self._no_plan, 0.0, self._reference(t, q, w)

    def _saturated_names(self, sat: FloatArray) -> tuple[str, ...]:
        """Names of the actuators at the indices ``sat`` (floats; cached per set)."""
        key = sat.tobytes()
        names = self._sat_names.get(key)
        if names is None:
            names = tuple(self.actuator_names[int(i)] for i in sat)
            if len(self._sat_names) < 4096:
                self._sat_names[key] = names
        return names

    def _fault_args(self) -> tuple[Any, ...]:
        """``(lo, hi, failed, psi, e, baseline)`` of :func:`kernels.control_step`.

        ``baseline`` is ``pinv(E psi)`` with ``allocation: baseline`` (:meth:`_baseline`),
        else empty (the weighted law). Cached with the efficiency state.
        """
        key = self._fault_key()
        cache = self._fault_args_cache
        if cache is None or cache[0] != key:
            lo, hi, failed, psi, e, _ = self._fault_terms()
            base = self._baseline(psi) if self.config.allocation == 'baseline' \
                else np.zeros((0, self.n))
            cache = self._fault_args_cache = (key, (lo, hi, failed, psi, e, base))
        return cache[1]

    def _baseline(self, psi: FloatArray) -> FloatArray:
        """Baseline: ``F = pinv(E psi) tau``, ``tau = M B^-1 b`` the generalized force.

        Returns ``pinv(E psi)`` (:func:`kernels.allocate` applies it). ``tau`` is the
        generalized force (Eq. 8) whose acceleration is the law's target; the plain
        pseudoinverse of the healthy columns of ``E`` and per-actuator clipping is what
        common ROS thruster managers do (no weights, no priorities, no knowledge of
        partial efficiencies).
        """
        return np.ascontiguousarray(np.linalg.pinv(self._E * psi[None, :]), dtype=np.float64)

    def _lost(self, eta_e: FloatArray, psi: FloatArray) -> tuple[str, ...]:
        """Return the directions the healthy actuators cannot produce.

        Small eigenvalues of the row-scaled ``eta psi eta^T`` (the left null space of
        ``S eta psi``), as coordinate weights. Computed in the first step of an
        efficiency state and kept until it changes (which directions are lost is the
        fault's; the weights, a diagnostic, move little with the pose; issue 17).
        """
        key = self._fault_key()
        if self._lost_cache is not None and self._lost_cache[0] == key:
            return self._lost_cache[1]
        lost = self._lost_now(eta_e, psi)
        self._lost_cache = (key, lost)
        return lost

    def _lost_now(self, eta_e: FloatArray, psi: FloatArray) -> tuple[str, ...]:
        """Return the lost directions from the eigendecomposition (:meth:`_lost`)."""
        _, _, d, V = kernels.weighted_pinv(eta_e, psi, self._scale, self.config.rank_tolerance)
        dmax = float(d[-1])
        tol = self.config.rank_tolerance
        out = []
        for i in range(d.size):
            if dmax > 0.0 and d[i] >= tol * dmax:
                continue
            vec = V[:, i] / np.max(np.abs(V[:, i]))
            order = np.argsort(-np.abs(vec))
            parts = [f'{self.coordinate_names[j]} {vec[j]:+.2f}' for j in order
                     if abs(vec[j]) >= 0.05]
            out.append(' '.join(parts))
        return tuple(out)
