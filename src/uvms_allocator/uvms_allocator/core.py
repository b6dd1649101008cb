"""The controller and allocator core.

Third-order law (NOTES.md item 3, Eqs. 13-23), fault-saturation allocation with a
priority layer, and the baseline allocator.

No ROS here: ``allocator_node`` converts messages and calls :class:`Allocator`; an
in-process loop calling the same methods gets the same commands. Equation numbers are
the paper's (``shared/paper/udmp-uvms-paper.txt``); decisions: ``docs/allocator.md``.
Frames: ``q`` in ``world_ned`` (ZYX Euler angles), ``w`` and the wrench in
``base_link_frd``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_allocator import kernels
from uvms_allocator.allocation import (
    box_lsq,
    fault_saturation_matrix,
    least_change_step,
    lost_directions,
    saturation_gradient,
    saturation_weights,
    weighted_pinv,
)
from uvms_allocator.config import AllocatorConfig, AllocatorConfigError
from uvms_allocator.trajectory import (
    BlendSampler,
    HoldSampler,
    PlanSampler,
    Sampler,
    Setpoint,
    TrajectoryError,
    wrap_angle,
)
from uvms_model import UvmsModel

FloatArray = NDArray[np.float64]

# Step (s) of the directional differences that give etadot and lambda_ddot along the
# model's own motion (q + h qdot, w + h wdot): small against the 10 ms period, large
# enough that the differences of the ~1e-3-sized eta entries keep 9+ digits.
DERIVATIVE_STEP = 1e-3
# |pitch| beyond this is refused (the Euler-angle rates are singular at 90 deg).
PITCH_LIMIT = math.radians(85.0)
# A command within this fraction of its range from a limit counts as saturated.
SATURATION_BAND = 1e-3

__all__ = ['Allocator', 'AllocatorStatus', 'StateCheck', 'StepOutput']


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
        ``weighted`` (Eq. 22 law inside the limits), ``priority`` (box-constrained
        priority allocation), ``baseline``, ``safe`` or ``waiting``.
    saturated : tuple of str
        Actuators at a limit.
    faults : dict
        Reported efficiency of every actuator below 1 (0: failed).
    cond : float
        Condition number of the row-scaled ``eta Gamma eta^T`` (unit-free).
    lost_directions : tuple of str
        Generalized-acceleration directions the healthy actuators cannot produce
        (``eta psi`` loses rank), as ``coordinate weight`` lists.
    safe_output : bool
        The command is the safe output (invalid or stale input, internal failure).
    reason : str
        Why (empty when not safe).
    waiting_for_plan : bool
        No plan yet: nothing to command (the node publishes nothing).
    hbar : (p,) saturation weights of Eq. 20.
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


@dataclass(frozen=True)
class StepOutput:
    """Result of one control period.

    Attributes
    ----------
    t : float
        Time the command is for (s).
    command : (p,) actuator efforts (N thrusters, N m joints); always finite and within
        the (efficiency-scaled) limits, exactly 0 for a failed actuator.
    setpoint : (q_d, qd_d, qdd_d, qddd_d), each (6+n,), the reference tracked at ``t``.
    wrench : (6,) body wrench of the command on the vehicle (``base_link_frd``; N, N m).
    status : :class:`AllocatorStatus`.
    """

    t: float
    command: FloatArray
    setpoint: Setpoint
    wrench: FloatArray
    status: AllocatorStatus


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
        self.actuator_names: tuple[str, ...] = tuple(model.actuator_names)
        self.coordinate_names: tuple[str, ...] = tuple(model.coordinate_names)
        self.joint_names: tuple[str, ...] = self.coordinate_names[6:]
        if config.actuator_names and tuple(config.actuator_names) != self.actuator_names:
            raise AllocatorConfigError(
                f'actuator_names: {list(config.actuator_names)} differ from the model\'s '
                f'{list(self.actuator_names)}')
        for name, values, size in (('gains.k1', config.k1, n), ('gains.k2', config.k2, n),
                                   ('gains.k3', config.k3, n),
                                   ('priority_weights', config.priority_weights, n),
                                   ('error_limits.position', config.position_error_limit, n),
                                   ('error_limits.velocity', config.velocity_error_limit, n),
                                   ('saturation.c', config.saturation_c, p),
                                   ('reported_efficiency', config.reported_efficiency, p)):
            if len(values) != size:
                raise AllocatorConfigError(f'{name}: needs {size} values for this model '
                                           f'(got {len(values)})')
        self._K1, self._K2, self._K3 = config.gains()
        self._T = config.period
        self._E = model.actuator_matrix()
        self._fmin0 = np.array(model.actuator_min, dtype=np.float64)
        self._fmax0 = np.array(model.actuator_max, dtype=np.float64)
        self._range0 = self._fmax0 - self._fmin0
        self._c = np.array(config.saturation_c, dtype=np.float64)
        self._P = np.array(config.priority_weights, dtype=np.float64)
        self._e_max = np.array(config.position_error_limit, dtype=np.float64)
        self._v_max = np.array(config.velocity_error_limit, dtype=np.float64)
        self._eff = np.array(config.reported_efficiency, dtype=np.float64)
        self._angles = np.zeros(n, dtype=bool)
        self._angles[3:6] = True
        # Row scaling of eta: 1/norm of each row of the healthy eta at the rest pose, so
        # eigenvalues, cond and rank decisions are unit-free (m/s^2 vs rad/s^2 rows).
        eta0 = model.eta(np.zeros(n))
        self._scale = 1.0 / np.linalg.norm(eta0, axis=1)
        self._scale_E = 1.0 / np.linalg.norm(self._E, axis=1)
        self._attitude = np.zeros(n, dtype=bool)  # rows allocated in acceleration space
        self._attitude[0:6] = True
        self._F: FloatArray | None = None
        self._ref: Sampler | None = None
        self._pending: PlanSampler | None = None
        self._last: StepOutput | None = None
        self._baseline_cache: tuple[tuple[float, ...], FloatArray] | None = None
        self._lost_cache: tuple[str, ...] = ()
        # Compiled step (uvms_allocator.kernels); False runs the numpy reference path of
        # uvms_allocator.allocation (the equivalence tests compare the two).
        self._use_kernels = True
        # Active-set start of the box LSQ: cold (from the clipped free solution), as the
        # reference. A warm start from the last active set was tried and rejected: Q is
        # ill-conditioned (cond ~1e12: the vertical thrusters' near-null combination is
        # held only by the regularization) and it stopped at a different point inside
        # the multiplier tolerance (0.85 N apart), a change of behaviour, not rounding.
        self._box_state = np.zeros(p, dtype=np.int8)
        self._fault_cache: tuple[bytes, tuple[FloatArray, FloatArray, NDArray[np.bool_],
                                              FloatArray, bool, dict[str, float]]] | None = None
        self._half_range = np.ascontiguousarray(0.5 * self._range0)
        self._E_c = np.ascontiguousarray(self._E, dtype=np.float64)
        kernels.warm_up(n, p)  # compile or load from numba's cache now, not in a step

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
        self._pending = PlanSampler(start_time, times, qa, qda, qdda, self.n)

    @property
    def has_plan(self) -> bool:
        """Whether a plan has been received."""
        return self._ref is not None or self._pending is not None

    @property
    def efficiency(self) -> FloatArray:
        """Reported efficiency per actuator (1 healthy, 0 failed)."""
        return self._eff.copy()

    def report_fault(self, actuator: str | int, efficiency: float) -> str:
        """Set the reported efficiency of one actuator; takes effect from the next step.

        Parameters
        ----------
        actuator : str or int
            Actuator name (``thruster_1``..) or index.
        efficiency : float
            1 healthy, 0 failed, in between a partial fault (its limits scale).

        Returns
        -------
        str
            What changed.

        Raises
        ------
        ValueError
            Unknown actuator or efficiency outside ``[0, 1]``.
        """
        i = self._actuator_index(actuator)
        e = float(efficiency)
        if not (math.isfinite(e) and 0.0 <= e <= 1.0):
            raise ValueError(f'efficiency of {self.actuator_names[i]} must be in [0, 1] '
                             f'(got {efficiency})')
        self._eff[i] = e
        return f'{self.actuator_names[i]} efficiency {e:g}'

    def set_efficiencies(self, efficiency: ArrayLike) -> None:
        """Set every reported efficiency at once (validated first: all or nothing)."""
        e = np.array(efficiency, dtype=np.float64)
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
        """Return the current limits ``(f_min, f_max)``: the model's, scaled by efficiency."""
        return self._fmin0 * self._eff, self._fmax0 * self._eff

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
            The caller's clock (s); the age is ``max(t, now) - state_time``.
        joint_names : sequence of str, optional
            Names of the joint entries (reordered to the model's; must match as a set).
        """
        if not isinstance(t, int | float) or not math.isfinite(t):
            return StateCheck(False, f'time is not finite ({t!r})')
        try:
            qa = np.array(q, dtype=np.float64).reshape(-1)
            wa = np.array(w, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return StateCheck(False, 'state is not numeric')
        if qa.size != self.n or wa.size != self.n:
            return StateCheck(False, f'state has {qa.size} coordinates and {wa.size} '
                                     f'velocities, expected {self.n}')
        if joint_names is not None:
            jn = list(joint_names)
            if len(jn) != len(self.joint_names) or set(jn) != set(self.joint_names):
                return StateCheck(False, f'joint names {jn} are not {list(self.joint_names)}')
            order = [6 + jn.index(j) for j in self.joint_names]
            qa[6:] = qa[order]
            wa[6:] = wa[order]
        if not (np.all(np.isfinite(qa)) and np.all(np.isfinite(wa))):
            return StateCheck(False, 'state has NaN or Inf')
        if abs(qa[4]) > PITCH_LIMIT:
            return StateCheck(False, f'pitch {math.degrees(qa[4]):.1f} deg is beyond '
                                     f'{math.degrees(PITCH_LIMIT):.0f} deg')
        st = t if state_time is None else float(state_time)
        ref = t if now is None else max(t, float(now))
        age = ref - st
        if not math.isfinite(age) or age > self.config.max_state_age:
            return StateCheck(False, f'state is {age:.3f} s old (max_state_age '
                                     f'{self.config.max_state_age} s)')
        return StateCheck(True, '', qa, wa)

    # ------------------------------------------------------------------ the step
    def step(self, t: float, q: ArrayLike, w: ArrayLike, *, state_time: float | None = None,
             now: float | None = None,
             joint_names: Sequence[str] | None = None) -> StepOutput:
        """Compute the command for control time ``t`` (s) from the measured state.

        Called once per control period. A state with the stamp of the last answered one
        gets the same output again (the lockstep simulator may resend). Invalid or stale
        input gives the safe output (``status.safe_output``, ``status.reason``); before
        any plan the output has ``status.waiting_for_plan`` (nothing to publish).
        See :meth:`check_state` for the arguments.
        """
        last = self._last
        if last is not None and isinstance(t, int | float) and t == last.t:
            return last
        check = self.check_state(t, q, w, state_time=state_time, now=now,
                                 joint_names=joint_names)
        if check.ok and last is not None and t < last.t:
            check = StateCheck(False, f'stamp {t} s is older than the last answered '
                                      f'{last.t} s')
        if not check.ok or check.q is None or check.w is None:
            out = self._safe(float(t) if isinstance(t, int | float) else float('nan'),
                             check.reason)
            if out.status.waiting_for_plan:
                return out
            self._remember(out)
            return out
        if not self.has_plan:
            return self._waiting(float(t))
        try:
            out = self._control(float(t), check.q, check.w)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
            out = self._safe(float(t), f'control step failed: {exc}')
        self._remember(out)
        return out

    def _remember(self, out: StepOutput) -> None:
        if math.isfinite(out.t):
            self._last = out

    def _fault_terms(self) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray,
                                    bool, dict[str, float]]:
        """Return ``(lo, hi, failed, psi, any_failed, faults)`` of the current efficiency.

        Cached until the efficiency changes (it is edited in place by ``report_fault``,
        so the key is its content): the per-step constants of the fault state.
        """
        key = self._eff.tobytes()
        cache = self._fault_cache
        if cache is None or cache[0] != key:
            lo, hi = self.limits()
            failed = self._eff <= 0.0
            psi = (~failed).astype(np.float64)  # Eq. 15
            # Shared between steps: _control never edits them in place (writeable on
            # purpose: a read-only array would make numba compile another signature).
            cache = (key, (lo, hi, failed, psi, bool(np.any(failed)), self._faults()))
            self._fault_cache = cache
        return cache[1]

    def _faults(self) -> dict[str, float]:
        return {n: float(e) for n, e in zip(self.actuator_names, self._eff, strict=True)
                if e < 1.0}

    def _waiting(self, t: float) -> StepOutput:
        z = np.zeros(self.n)
        return StepOutput(t, np.zeros(self.p), (z, z.copy(), z.copy(), z.copy()),
                          np.zeros(6), AllocatorStatus('waiting', faults=self._faults(),
                                                       waiting_for_plan=True,
                                                       reason='waiting for plan'))

    def _safe(self, t: float, reason: str) -> StepOutput:
        if not self.has_plan:
            out = self._waiting(t)
            return StepOutput(t, out.command, out.setpoint, out.wrench,
                              AllocatorStatus('waiting', faults=self._faults(),
                                              waiting_for_plan=True,
                                              reason=f'waiting for plan; {reason}'))
        lo, hi = self.limits()
        if self.config.safe_output == 'zero_rate' and self._F is not None:
            cmd = np.minimum(np.maximum(self._F, lo), hi)
            cmd[self._eff <= 0.0] = 0.0
            self._F = cmd.copy()
        else:
            cmd = np.zeros(self.p)
            self._F = None  # resume bumplessly (re-initialized from the state)
        sp = self._last.setpoint if self._last is not None else self._waiting(t).setpoint
        return StepOutput(t, cmd, sp, self._E[:6] @ cmd,
                          AllocatorStatus('safe', saturated=self._saturated(cmd, lo, hi),
                                          faults=self._faults(), safe_output=True,
                                          reason=reason))

    def _saturated(self, F: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[str, ...]:
        band = SATURATION_BAND * self._range0
        live = self._eff > 0.0
        sat = live & ((F >= hi - band) | (F <= lo + band))
        return tuple(n for n, s in zip(self.actuator_names, sat, strict=True) if s)

    def _reference(self, t: float, q: FloatArray) -> Setpoint:
        if self._pending is not None:
            new = self._pending
            self._pending = None
            old = self._ref if self._ref is not None else HoldSampler(q)
            if self.config.blend_time > 0.0:
                self._ref = BlendSampler(old, new, t, self.config.blend_time, self._angles)
            else:
                self._ref = new
        ref = self._ref
        assert ref is not None
        if isinstance(ref, BlendSampler) and t >= ref.end_time:
            self._ref = ref = ref.new  # blend finished: drop the old reference
        return ref.sample(t)

    def _control(self, t: float, q: FloatArray, w: FloatArray) -> StepOutput:
        cfg = self.config
        model = self.model
        T = self._T
        setpoint = self._reference(t, q)
        q_d, qd_d, qdd_d, qddd_d = setpoint
        lo, hi, failed, psi, any_failed, faults = self._fault_terms()
        terms = model.control_terms(q, w)
        eta, lam = terms.eta, terms.lambda_dot
        B = model.velocity_transform(q)
        M = terms.mass_matrix
        if self._F is None:
            # Bumpless start: the thrust whose model acceleration is the plan's (so the
            # acceleration error starts at zero), within the limits.
            b0 = qdd_d - lam
            self._F = self._allocate_box(eta, b0, M @ np.linalg.solve(B, b0),
                                         np.zeros(self.p), lo, hi, np.ones(self.p))
        F = np.minimum(np.maximum(self._F, lo), hi)  # limits may have shrunk (faults)
        F[failed] = 0.0
        h = DERIVATIVE_STEP
        if self._use_kernels:
            # The same algebra as the reference branch below, in two compiled calls.
            qd, qdd, q_h, w_h = kernels.derivative_point(
                eta, lam, M, terms.bias, self._E_c, B, F, q, w, h)
            terms_h = model.control_terms(q_h, w_h)
            r = kernels.law_rhs(eta, lam, terms_h.eta, terms_h.lambda_dot, h, F, q, qd, qdd,
                                q_d, qd_d, qdd_d, qddd_d, self._angles, self._K1, self._K2,
                                self._K3, self._e_max, self._v_max)
        else:
            qd = B @ w
            # Acceleration of the system from the model (Eq. 13), not a differentiated
            # (noisy) velocity: qdd = eta F + lambda_dot with the thrust being applied.
            qdd = eta @ F + lam
            # etadot and lambda_ddot: directional differences along the model's motion.
            wdot = np.linalg.solve(terms.mass_matrix, self._E @ F - terms.bias)
            terms_h = model.control_terms(q + h * qd, w + h * wdot)
            eta_dot = (terms_h.eta - eta) / h
            lam_dd = (terms_h.lambda_dot - lam) / h
            e = q_d - q
            e[self._angles] = wrap_angle(e[self._angles])
            # Third-order law (NOTES.md item 3): eta Fdot = qddd_d + K1 e'' + K2 e' + K3 e
            # - (etadot F + lambda_ddot), with the error terms in nested saturation
            # (K2 e' + K3 e -> K2 sat(e' + K3/K2 sat(e))): identical while the errors are
            # small; with large errors a bounded catch-up velocity, no outer-loop windup.
            e_sat = np.minimum(np.maximum(e, -self._e_max), self._e_max)
            s = qd_d - qd + (self._K3 / self._K2) * e_sat
            s = np.minimum(np.maximum(s, -self._v_max), self._v_max)
            v = qddd_d + self._K1 * (qdd_d - qdd) + self._K2 * s
            r = v - eta_dot @ F - lam_dd
        if self._use_kernels:
            # The same Eqs. 19, 20, 22 and damped inverse, fused into one compiled call.
            hbar, winv_mat, cond, _, _ = kernels.weighted_terms(
                eta, self._scale, psi, r, F, lo, hi, self._c, cfg.rank_tolerance)
            cond = float(cond)
        else:
            grad = saturation_gradient(F, lo, hi, self._c)
            # Approaching or departing (Eq. 20 rule): along the fault-only candidate step.
            candidate = least_change_step(eta, psi, self._scale, r)
            hbar = saturation_weights(grad, candidate)
            gamma = fault_saturation_matrix(psi, hbar)  # Eq. 22
            winv = weighted_pinv(eta, gamma, self._scale, cfg.rank_tolerance)
            winv_mat, cond = winv.matrix, winv.cond
        if cfg.allocation == 'baseline':
            Fn = self._baseline(F, T * r, M, B)
            mode = 'baseline'
        else:
            Fn = F + T * (winv_mat @ r)  # Eqs. 22-23, one Euler step of the integral
            mode = 'weighted'
            if not (np.all(Fn >= lo) and np.all(Fn <= hi)):
                # Demand beyond the limits: the box-constrained priority allocation of
                # the same target acceleration (attitude first), then clamp (anti-windup:
                # the integrated thrust never leaves the limits).
                b = eta @ F + T * r
                Fn = self._allocate_box(eta, b, M @ np.linalg.solve(B, b), F, lo, hi, hbar)
                mode = 'priority'
        Fn = np.minimum(np.maximum(Fn, lo), hi)
        Fn[failed] = 0.0
        if not np.all(np.isfinite(Fn)):
            return self._safe(t, 'non-finite command computed (kept the last thrust)')
        self._F = Fn
        lost = self._lost(eta, psi) if any_failed else ()
        status = AllocatorStatus(mode, self._saturated(Fn, lo, hi), dict(faults),
                                 cond, lost, hbar=hbar)
        return StepOutput(t, Fn.copy(), setpoint, self._E[:6] @ Fn, status)

    def _allocate_box(self, eta: FloatArray, b: FloatArray, tau: FloatArray,
                      F0: FloatArray, lo: FloatArray, hi: FloatArray,
                      hbar: FloatArray) -> FloatArray:
        """Box-constrained priority least squares for the law's target.

        The target is ``eta F = b`` (generalized accelerations, Eq. 13), equivalently
        ``E F = tau = M B^-1 b`` (generalized forces). The residual is weighed per row:

        - vehicle roll and pitch in acceleration space, ``eta_a F - b_a`` (the attitude
          acceleration that the chosen efforts really give, the arm's reaction
          included), with weight ``P_a`` (1000): attitude first;
        - every other row in force space, ``E_o F - tau_o``, weight ``P_o`` (1): there
          ``E`` is block-structured (thrusters act on the vehicle rows, each joint motor
          on its joint), so a saturated joint never makes the thrusters chase its
          acceleration through the inertial coupling, nor the reverse.

        Inside the limits the two row sets have the same unique solution as ``eta F = b``
        (the attitude block of ``B M^-1`` is invertible), so this is the same allocation;
        beyond them it is the priority order. ``min ||P (A F - y)||^2 +
        mu c sum hbar_i ((F_i - F0_i) / r_i)^2`` subject to ``lo <= F <= hi``; rows are
        scaled by 1/norm of the healthy row (unit-free), ``r_i`` is the healthy half range,
        ``mu`` (``regularization``) makes it strictly convex.
        """
        if self._use_kernels:
            # Compiled: the same problem and the same active-set iteration.
            x, _, _, _ = kernels.priority_qp(
                eta, self._E_c, self._scale, self._scale_E, self._attitude, self._P, b, tau,
                F0, hbar, self._half_range, self.config.regularization, lo, hi,
                self._box_state, 60)
            return np.asarray(x, dtype=np.float64)
        att = self._attitude
        A0 = np.where(att[:, None], eta * self._scale[:, None],
                      self._E * self._scale_E[:, None])
        y0 = np.where(att, b * self._scale, tau * self._scale_E)
        A = A0 * self._P[:, None]
        Q = A.T @ A
        rr = 0.5 * self._range0
        # Scale of the regularization: the unit-weight (not the priority-weighted)
        # effect of each actuator over its half range, so mu is relative to the task rows.
        c = float(np.mean(np.sum(A0 * A0, axis=0) * rr * rr))
        reg = self.config.regularization * c * hbar / (rr * rr)
        Q[np.diag_indices_from(Q)] += reg
        g = A.T @ (self._P * y0) + reg * F0
        F_free = np.linalg.solve(Q, g)
        return box_lsq(Q, g, lo, hi, F_free).x

    def _baseline(self, F: FloatArray, dqdd: FloatArray, M: FloatArray,
                  B: FloatArray) -> FloatArray:
        """Baseline: ``F = clip(pinv(E psi) tau)``, ``tau`` the generalized force demanded.

        ``tau = E F + M B^-1 dqdd`` is the generalized force (Eq. 8) whose acceleration
        is the law's target (``eta F_next = eta F + T r``); the plain pseudoinverse of
        the healthy columns of ``E`` and per-actuator clipping is what common ROS thruster
        managers do (no weights, no priorities).
        """
        key = tuple(self._eff > 0.0)
        key_f = tuple(float(k) for k in key)
        if self._baseline_cache is None or self._baseline_cache[0] != key_f:
            Epsi = self._E * np.array(key_f)[None, :]
            self._baseline_cache = (key_f, np.linalg.pinv(Epsi))
        tau = self._E @ F + M @ np.linalg.solve(B, dqdd)
        return np.asarray(self._baseline_cache[1] @ tau, dtype=np.float64)

    def _lost(self, eta: FloatArray, psi: FloatArray) -> tuple[str, ...]:
        winv = weighted_pinv(eta, psi, self._scale, self.config.rank_tolerance)
        out = []
        for vec in lost_directions(winv.eigenvalues, winv.eigenvectors,
                                   self.config.rank_tolerance):
            vec = vec / np.max(np.abs(vec))
            order = np.argsort(-np.abs(vec))
            parts = [f'{self.coordinate_names[i]} {vec[i]:+.2f}' for i in order
                     if abs(vec[i]) >= 0.05]
            out.append(' '.join(parts))
        return tuple(out)
