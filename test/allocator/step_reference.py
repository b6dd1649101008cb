"""The allocator's step as formulated before the fast paths (issue 17): the tests' oracle.

:class:`PreviousAllocator` is :class:`uvms_allocator.Allocator` with the previous
Python of one period (session 4): :meth:`check_state` by the general conversion alone
(``np.array`` copies, per-element finiteness), the reference sampled in Python before
the compiled call (:func:`previous_plan_sample`: ``searchsorted`` and
``kernels.quintic_eval``), the internal actuator model advanced by its own compiled
call, the outputs as the compiled period returns them (``kernels.control_period``, not
packed into one array) and the status built from scratch. The compiled period is called
with no plan segments and no advance (the folded parts off), so what is compared is
exactly the fast paths of the package against this formulation.
"""

from __future__ import annotations

import math

import numpy as np

from uvms_allocator import Allocator, kernels
from uvms_allocator.core import (  # noqa: I001
    _holding_reason,
    AllocatorStatus,
    DERIVATIVE_STEP,
    PITCH_LIMIT,
    StateCheck,
    StepOutput,
)
from uvms_allocator.trajectory import PlanSampler


def previous_plan_sample(sampler: PlanSampler, t: float):
    """``PlanSampler.sample`` as it was: ``searchsorted`` and one ``quintic_eval``."""
    tt, coef, q_first, q_last = sampler.segments
    tau = float(t) - sampler.start_time
    zero = np.zeros(q_first.size)
    if tau < tt[0] or tt.size == 1:
        return q_first.copy(), zero.copy(), zero.copy(), zero.copy()
    if tau >= tt[-1]:
        return q_last.copy(), zero.copy(), zero.copy(), zero.copy()
    i = int(tt.searchsorted(tau, side='right')) - 1
    return kernels.quintic_eval(coef[i], tau - tt[i])


class PreviousAllocator(Allocator):
    """:class:`Allocator` with the previous formulation of the step (the oracle).

    Use with ``PlanSampler.sample`` patched to :func:`previous_plan_sample`.
    """

    def check_state(self, t, q, w, *, state_time=None, now=None, joint_names=None):
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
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
        if not (np.isfinite(qa).all() and np.isfinite(wa).all()):
            return StateCheck(False, 'state has NaN or Inf')
        if abs(qa[4]) > PITCH_LIMIT:
            return StateCheck(False, f'pitch {math.degrees(qa[4]):.1f} deg is beyond '
                                     f'{math.degrees(PITCH_LIMIT):.0f} deg')
        if now is not None and math.isfinite(float(now)) and \
                t > float(now) + self.config.future_tolerance:
            return StateCheck(False, f'state stamped {t - float(now):.3f} s in the future '
                                     f'(future_tolerance {self.config.future_tolerance} s)')
        st = t if state_time is None else float(state_time)
        ref = t if now is None else max(t, float(now))
        age = ref - st
        if not math.isfinite(age) or age > self.config.max_state_age:
            return StateCheck(False, f'state is {age:.3f} s old (max_state_age '
                                     f'{self.config.max_state_age} s)')
        return StateCheck(True, '', qa, wa)

    def _step(self, t, q, w, state_time, now, joint_names):
        last = self._last
        if last is not None and t == last.t:
            return self._resend(last)
        check = self.check_state(t, q, w, state_time=state_time, now=now,
                                 joint_names=joint_names)
        if check.ok and self._after_stale:
            self._last_time = -math.inf
        if check.ok and t < self._last_time:
            check = StateCheck(False, f'stamp {t} s is older than the last answered '
                                      f'{self._last_time} s')
        if not check.ok or check.q is None or check.w is None:
            return self._safe(t, check.reason)
        if not self.has_plan and self.config.before_plan == 'wait':
            return self._waiting(t)
        out = self._control(t, check.q, check.w)
        self._after_stale = False
        self._last = out
        self._last_eff = self._fault_key()
        self._last_time = t
        return out

    def _control(self, t, q, w):
        setpoint = self._reference(t, q)
        lo, hi, failed, psi, e, faults = self._fault_terms()
        if self._xa is None or self._u is None:
            self._xa, self._u, self._t_act = np.zeros(self.p), np.zeros(self.p), t
            self._e_applied = e.copy()
        self._advance_actuators(t)
        if self._fresh or self._F is None:
            self._F = np.zeros(self.p)
            self._z = np.zeros(self.n)
            self._fdot = np.zeros(self.p)
            self._prio_steps = 0
        u, demand, Fn, mode_i, hbar, cond, z_new, wrench, sat, eta_e, finite, _, _, fdot = \
            kernels.control_period(q, w, setpoint, self._no_plan, 0.0, self._F, self._z,
                                   self._xa, self._u, (0.0, 1), self._e_applied,
                                   self._fault_args(), self._fresh, self._law, self._lim,
                                   self._alloc_args, self._act_model, self._angles,
                                   self._T, DERIVATIVE_STEP, self._E_ro, self._mdl,
                                   self._fdot, self._prio_steps)
        if not finite:
            return self._safe(t, 'non-finite command computed (held the last command)')
        self._z = z_new
        self._F = Fn
        self._u = u
        self._fdot = fdot
        self._prio_steps = self._prio_steps + 1 if mode_i == kernels.MODE_PRIORITY else 0
        self._e_applied = e.copy()
        self._fresh = False
        lost = self._lost(eta_e, psi) if bool(failed.any()) else ()
        holding = not self._planned
        names = self.actuator_names
        saturated = tuple(names[i] for i in sat) if sat.size else ()
        status = AllocatorStatus(kernels.MODE_NAMES[mode_i], saturated, dict(faults),
                                 float(cond), lost, hbar=hbar, effort=Fn.copy(),
                                 waiting_for_plan=holding,
                                 reason=_holding_reason(saturated, lost) if holding else '')
        return StepOutput(t, u.copy(), setpoint, wrench, status, demand)
