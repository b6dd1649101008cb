"""Onboard fault response: the rest of a plan re-planned from its own state (issue 23).

When the availability of the actuators changes during a run (a fault reported to the
allocator, a partial efficiency, a restore), :func:`respond` decides, from the published
plan and the new availability alone (nothing known in advance), how the rest of the task
goes on, and returns the continuation:

- ``keep``: the rest of the plan is feasible with what is left; it goes on unchanged
  (republished, with the new availability in its feasibility report);
- ``retime``: within redundancy (every wrench direction of the vehicle can still be
  produced) but too fast for the remaining actuators: the path phase rate is ramped from
  1 to the fastest rate ``r < 1`` whose remainder is feasible, by the same phase-wise
  check the planner uses (:func:`uvms_planner.feasibility.feasibility`), with the larger
  reserve ``limit_scale * time_scaling.limit_fraction``;
- ``stop``: beyond redundancy (a wrench direction the task needs is gone) or no rate
  down to ``min_rate`` is feasible: a planned, controlled stop on the path (the phase
  rate ramped to 0, vehicle and arm to rest at the pose reached, the plan's level attitude
  kept), reported. Its duration, in ``[stop_min_s, stop_s]``, is the one whose stop asks
  the least of what no working actuator produces (the lost direction), within the
  limits (:func:`choose_stop`): a stop on the path that runs into the path's next sway and
  yaw motion asks for a wrench that is gone, and the vehicle drifts by it.

The continuation is a *time warp* of the published plan: ``q_new(t) = q(sigma(t))``
with ``sigma(t) = t`` up to the splice time ``t_s``, then ``sigma' `` ramped by the
lead-in's quintic smoothstep from 1 to ``r`` over ``ramp_s``. So the end effector stays
on exactly the planned path (the same geometric split between vehicle and arm), the
splice is continuous in position, velocity, acceleration and jerk by construction
(``sigma' = 1``, ``sigma'' = sigma''' = 0`` at ``t_s``), the samples up to ``t_s`` are
the published ones bit for bit, and the re-plan costs milliseconds (no re-integration
of the band kernel). docs/planner.md, "Fault response", says why this over a full
re-plan and what it leaves out.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uvms_model import UvmsModel
from uvms_msgs_py.names import ACTUATORS_AVAILABILITY_TOPIC
from uvms_msgs_py.parameter_spec import DOUBLE, ParameterSpec, Range, STRING
from uvms_planner import resample
from uvms_planner.feasibility import allocate_min_norm, feasibility, Phase
from uvms_planner.hermite import quintic_hermite
from uvms_planner.planner import model_ensemble, Plan, ramp, ramp_integral, ramp_rate

FloatArray = NDArray[np.float64]

MODES = ("replan", "none")
#: ratio of successive stop durations tried, from ``stop_s`` down (:func:`stop_candidates`)
STOP_STEP = 0.75
#: unreachable impulse (N s, N m s) within which two stops count as equal; the longer
#: (gentler) is taken (1 N s is 0.5 mm/s of drift of the 2 t vehicle)
STOP_IMPULSE_TOL = 1.0
ACTIONS = ("keep", "retime", "stop")
#: wrench directions of the vehicle (body FRD), in the order of the rows of ``E``
WRENCH_DIRECTIONS = ("surge", "sway", "heave", "roll", "pitch", "yaw")


class FaultResponseConfigError(ValueError):
    """An invalid ``fault_response.*`` parameter (the message names it)."""


@dataclass(frozen=True)
class FaultResponseConfig:
    """Parameters of the onboard fault response (``fault_response.*``).

    Attributes
    ----------
    mode : str
        ``replan`` (answer every availability change with a continuation) or ``none``.
    delay_s : float
        Splice time after the report (s of sim time): the part of the plan before it is
        kept as published, so a plan computed and delivered within it takes effect
        without a transient.
    ramp_s : float
        Duration of the phase-rate ramp from 1 to the new rate (s).
    stop_s : float
        Longest ramp to rest of a controlled stop (s).
    stop_min_s : float
        Shortest ramp to rest tried (s): the stop's duration is chosen in
        ``[stop_min_s, stop_s]`` (:func:`stop_candidates`, :meth:`_Response.stop`).
    min_rate : float
        Slowest phase rate tried (-); below it the task is stopped.
    rate_tolerance : float
        Relative accuracy of the rate search (-).
    search_rate_hz : float
        Sample rate of the demand while the rate is searched (Hz; nominal model only);
        the rate found is checked at ``feasibility.rate_hz`` with the ensemble.
    rank_tolerance : float
        Singular value of the vehicle's thruster matrix (relative to the healthy one's
        largest) below which a wrench direction counts as lost (-).
    limit_scale : float
        A re-timed rest may use ``limit_scale * time_scaling.limit_fraction`` of the
        actuator limits (-; 1: the plan's own reserve). A rest feasible as it is within the
        plan's own reserve is kept.
    """

    mode: str = "replan"
    delay_s: float = 0.1
    ramp_s: float = 1.0
    stop_s: float = 6.0
    stop_min_s: float = 0.5
    min_rate: float = 0.2
    rate_tolerance: float = 0.02
    search_rate_hz: float = 25.0
    rank_tolerance: float = 1e-6
    limit_scale: float = 0.7

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> FaultResponseConfig:
        """Build from ``fault_response.*`` parameters (dotted names, prefix optional)."""
        kw: dict[str, Any] = {}
        known = {f: f for f in cls.__dataclass_fields__}
        for name, value in params.items():
            key = name.removeprefix("fault_response.")
            if key not in known:
                raise FaultResponseConfigError(
                    f"fault_response.{key}: unknown parameter (known: {', '.join(known)})")
            kw[key] = value
        cfg = cls(**kw)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        """Raise :class:`FaultResponseConfigError` naming the first invalid field."""
        if self.mode not in MODES:
            raise FaultResponseConfigError(
                f"fault_response.mode: must be one of {', '.join(MODES)} (got {self.mode!r})")
        for spec in FAULT_RESPONSE_SPECS[1:]:
            name = spec.name.removeprefix("fault_response.")
            assert spec.range is not None
            lo, hi = spec.range.lo, spec.range.hi
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or not lo <= v <= hi:
                raise FaultResponseConfigError(
                    f"fault_response.{name}: must be a number in [{lo:g}, {hi:g}] (got {v!r})")
        if self.min_rate <= 0.0:
            raise FaultResponseConfigError("fault_response.min_rate: must be > 0")
        if self.limit_scale <= 0.0:
            raise FaultResponseConfigError("fault_response.limit_scale: must be > 0")
        if self.ramp_s <= 0.0 or self.stop_s <= 0.0:
            raise FaultResponseConfigError(
                "fault_response.ramp_s, fault_response.stop_s: must be > 0")
        if not 0.0 < self.stop_min_s <= self.stop_s:
            raise FaultResponseConfigError(
                "fault_response.stop_min_s: must be in (0, fault_response.stop_s]")


_FR = FaultResponseConfig()
#: The one declaration of every ``fault_response.*`` parameter (the node declares them,
#: :meth:`FaultResponseConfig.validate` checks the ranges, docs/planner.md lists them).
FAULT_RESPONSE_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("fault_response.mode", _FR.mode, STRING, "", None,
                  f"replan (answer every availability change on {ACTUATORS_AVAILABILITY_TOPIC} "
                  "with a continuation of the plan) or none", True, MODES),
    ParameterSpec("fault_response.delay_s", _FR.delay_s, DOUBLE, "s", Range(0.0, 60.0),
                  "splice time after the change (sim time)"),
    ParameterSpec("fault_response.ramp_s", _FR.ramp_s, DOUBLE, "s",
                  Range(0.0, 600.0, lo_open=True), "phase-rate ramp of a re-timing"),
    ParameterSpec("fault_response.stop_s", _FR.stop_s, DOUBLE, "s",
                  Range(0.0, 600.0, lo_open=True), "longest ramp to rest of a controlled "
                  "stop"),
    ParameterSpec("fault_response.stop_min_s", _FR.stop_min_s, DOUBLE, "s",
                  Range(0.0, 600.0, lo_open=True), "shortest ramp to rest of a controlled "
                  "stop"),
    ParameterSpec("fault_response.min_rate", _FR.min_rate, DOUBLE, "-",
                  Range(0.0, 1.0, lo_open=True), "slowest phase rate tried before a stop"),
    ParameterSpec("fault_response.rate_tolerance", _FR.rate_tolerance, DOUBLE, "-",
                  Range(1e-6, 0.5), "relative accuracy of the rate"),
    ParameterSpec("fault_response.search_rate_hz", _FR.search_rate_hz, DOUBLE, "Hz",
                  Range(1.0, 1000.0), "demand sample rate of the rate search"),
    ParameterSpec("fault_response.rank_tolerance", _FR.rank_tolerance, DOUBLE, "-",
                  Range(0.0, 1.0), "relative singular value below which a wrench direction "
                  "is lost"),
    ParameterSpec("fault_response.limit_scale", _FR.limit_scale, DOUBLE, "-",
                  Range(0.0, 1.0, lo_open=True), "a re-timed rest may use this times "
                  "time_scaling.limit_fraction of the limits (a rest kept as it is: the "
                  "plan's own reserve)"),
)


@dataclass(frozen=True)
class Decision:
    """What :func:`respond` decided, and why (diagnostics and ``uvms report`` read it).

    Attributes
    ----------
    action : str
        ``keep``, ``retime`` or ``stop``.
    reason : str
        One line for people.
    report_time, splice_time : float
        Sim time of the availability change and of the splice (s).
    rate : float
        Path phase rate after the ramp (1 keep, 0 stop).
    efficiency : tuple of float
        The availability answered (per actuator).
    lost_directions : tuple of str
        Vehicle wrench directions no working thruster can produce.
    peak_demand : float
        Peak demand of the continuation after the splice (fraction of the limits; inf
        where a needed wrench cannot be produced).
    trials : int
        Continuations evaluated.
    wall_s : float
        Wall time of the decision (s).
    extra : dict
        Numbers of the decision for tests and tools (a stop: ``stop_s``, its duration;
        ``stop_peak_demand``; ``stop_unreachable_impulse``, N s).
    """

    action: str
    reason: str
    report_time: float
    splice_time: float
    rate: float
    efficiency: tuple[float, ...]
    lost_directions: tuple[str, ...]
    peak_demand: float
    trials: int
    wall_s: float
    extra: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, str | float]:
        """Flat key/values for ``/diagnostics`` (``fault_response.*``)."""
        return {
            "fault_response.action": self.action,
            "fault_response.reason": self.reason,
            "fault_response.report_time_s": self.report_time,
            "fault_response.splice_time_s": self.splice_time,
            "fault_response.rate": self.rate,
            "fault_response.lost_directions": ", ".join(self.lost_directions) or "none",
            "fault_response.peak_demand": self.peak_demand,
            "fault_response.trials": float(self.trials),
            "fault_response.wall_s": self.wall_s,
        }


def split_parameters(params: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split node parameters into the planner core's and the ``fault_response.*`` ones."""
    core = {k: v for k, v in params.items() if not k.startswith("fault_response.")}
    response = {k: v for k, v in params.items() if k.startswith("fault_response.")}
    return core, response


# --- the time warp -------------------------------------------------------------------------
def phase_warp(t: FloatArray, t_s: float, rate: float, ramp_s: float
               ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Old plan time ``sigma(t)`` and ``sigma', sigma'', sigma'''`` at new plan times ``t``.

    ``sigma = t`` for ``t <= t_s``; on ``[t_s, t_s + D]`` (``D = ramp_s``, ``u = (t -
    t_s) / D``) ``sigma' = 1 - (1 - r) s(u)`` with the quintic smoothstep ``s``
    (:func:`uvms_planner.planner.ramp`), after it ``sigma' = r``. ``sigma', sigma''`` and
    ``sigma'''`` are continuous (``s'(0) = s''(0) = s'(1) = s''(1) = 0``).
    """
    t = np.asarray(t, dtype=np.float64)
    u = np.clip((t - t_s) / ramp_s, 0.0, 1.0)
    k = 1.0 - rate
    s = ramp(u)
    after = np.maximum(t - t_s - ramp_s, 0.0)
    sigma = np.where(t <= t_s, t, t_s + ramp_s * (u - k * ramp_integral(u)) + rate * after)
    sd = np.where(t <= t_s, 1.0, 1.0 - k * s)
    inside = (t > t_s) & (t < t_s + ramp_s)
    sdd = np.where(inside, -k * ramp_rate(u) / ramp_s, 0.0)
    # s''(u) = 60u - 180u^2 + 120u^3
    sddd = np.where(inside, -k * (60.0 * u - 180.0 * u * u + 120.0 * u ** 3) / ramp_s ** 2,
                    0.0)
    return sigma, sd, sdd, sddd


def warped_plan(p: Plan, splice_index: int, rate: float, ramp_s: float) -> Plan:
    """Return the continuation of ``p``: its samples up to ``splice_index``, then time-warped.

    Same time step as ``p``; the new plan ends when the warped time reaches ``p``'s end
    (``rate > 0``), or ``ramp_s`` after the splice at rest (``rate = 0``: a stop). Chain
    rule: ``q' = q_p'(sigma) sigma'``, ``q'' = q_p'' sigma'^2 + q_p' sigma''``,
    ``q''' = q_p''' sigma'^3 + 3 q_p'' sigma' sigma'' + q_p' sigma'''``; task arrays
    (positions) are resampled at ``sigma``, task velocities scaled by ``sigma'``. The
    resampling is compiled (:mod:`uvms_planner.resample`: the numpy expressions it
    replaced, the same bits).
    """
    t_old = p.times
    dt = float(t_old[1] - t_old[0])
    k_s = int(splice_index)
    t_s = float(t_old[k_s])
    rate, ramp_s, n_tail = on_grid(p, t_s, rate, ramp_s)
    t_new = np.arange(k_s + 1 + n_tail, dtype=np.float64) * dt
    tail = t_new[k_s + 1:]
    sigma, sd, sdd, sddd = phase_warp(tail, t_s, rate, ramp_s)
    sigma = np.minimum(sigma, p.duration)
    sigma[-1] = p.duration if rate > 0.0 else sigma[-1]  # exactly p's last sample (at rest)
    head = k_s + 1
    q, qd, qdd, qddd = _warped_joints(p, head, sigma, sd, sdd, sddd)
    # linear interpolation weights of sigma on the old grid, shared by every task array
    i = np.clip(np.searchsorted(t_old, sigma, side="right") - 1, 0, t_old.size - 2)
    w = (sigma - t_old[i]) / (t_old[i + 1] - t_old[i])
    sd2 = sd ** 2

    def at(a: FloatArray, fa: FloatArray | None = None, banded: bool = False,
           b: FloatArray | None = None, fb: FloatArray | None = None) -> FloatArray:
        return _resampled(a, head, i, w, fa, banded, b, fb)

    phase = None if p.path_phase is None else at(p.path_phase)
    return replace(
        p, times=t_new, q=q, qd=qd, qdd=qdd, qddd=qddd, task_path=at(p.task_path),
        requested_task_path=at(p.requested_task_path), raw_task_path=at(p.raw_task_path),
        task_fk=at(p.task_fk), task_velocity_fk=at(p.task_velocity_fk, sd),
        task_velocity=at(p.task_velocity, sd), band_qd=at(p.band_qd, sd, True),
        band_qdd=at(p.band_qdd, sd2, True, p.band_qd, sdd),
        unrealized=at(p.unrealized, sd2, True), band_sigma=at(p.band_sigma, banded=True),
        path_phase=phase, lead_out=p.lead_out / rate if rate > 0.0 else ramp_s)


def _warped_joints(p: Plan, head: int, sigma: FloatArray, sd: FloatArray, sdd: FloatArray,
                   sddd: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``q, qd, qdd, qddd`` of the continuation: ``p``'s first ``head`` rows, then warped.

    :meth:`Plan.sample` at ``sigma`` (quintic Hermite, the jerk linearly) and the chain
    rule of :func:`warped_plan`, compiled (:func:`resample.hermite_warped_into`).
    """
    tt = np.clip(sigma, p.times[0], p.times[-1])
    seg = np.clip(np.searchsorted(p.times, tt, side="right") - 1, 0, p.times.size - 2)
    tj = np.clip(sigma, 0.0, p.duration)
    jerk = np.stack([np.interp(tj, p.times, p.qddd[:, c]) for c in range(p.qddd.shape[1])],
                    axis=-1)
    f = np.ascontiguousarray(np.stack([sd, sd ** 2, sd ** 3, sdd, sddd]))
    rows = head + sigma.size
    out = tuple(np.empty((rows, p.q.shape[1])) for _ in range(4))
    for o, a in zip(out, (p.q, p.qd, p.qdd, p.qddd), strict=True):
        o[:head] = a[:head]
    resample.hermite_warped_into(p.times, np.ascontiguousarray(p.q),
                                 np.ascontiguousarray(p.qd), np.ascontiguousarray(p.qdd),
                                 jerk, tt, seg, f, head, out)
    return out[0], out[1], out[2], out[3]


def _resampled(a: FloatArray, head: int, seg: NDArray[np.int64], w: FloatArray,
               fa: FloatArray | None, banded: bool, b: FloatArray | None,
               fb: FloatArray | None) -> FloatArray:
    """``a``'s first ``head`` samples, then ``lerp(a) fa (+ lerp(b) fb)`` at ``seg, w``.

    The sample axis is ``a``'s first (``banded``: its second, per band);
    :func:`resample.lerp_into` per band.
    """
    lead = a.shape[0] if banded else 1
    n_old = a.shape[1] if banded else a.shape[0]
    a3 = np.ascontiguousarray(a).reshape((lead, n_old, -1))
    b3 = None if b is None else np.ascontiguousarray(b).reshape((lead, n_old, -1))
    ones = np.ones(seg.size)
    none = np.empty((0, a3.shape[2]))
    out = np.empty((lead, head + seg.size, a3.shape[2]))
    for j in range(lead):
        resample.lerp_into(a3[j], seg, w, ones if fa is None else fa,
                           none if b3 is None else b3[j], ones if fb is None else fb, head,
                           out[j])
    shape = list(a.shape)
    shape[1 if banded else 0] = head + seg.size
    return out.reshape(shape)


# --- availability --------------------------------------------------------------------------
def lost_directions(model: UvmsModel, efficiency: Sequence[float] | FloatArray,
                    rank_tolerance: float
                    ) -> tuple[str, ...]:
    """Vehicle wrench directions (body FRD) that no working thruster produces.

    The singular vectors of ``E_v diag(e)`` (the vehicle rows of the thruster columns)
    with a singular value below ``rank_tolerance`` times the healthy ``E_v``'s largest;
    each is named by its dominant component (``sway+yaw`` when two share it).
    """
    nt = model.n_thrusters
    E = np.asarray(model.actuator_matrix())[:6, :nt]
    e = np.asarray(efficiency, dtype=np.float64)[:nt]
    u, s, _ = np.linalg.svd(E * e, full_matrices=True)
    scale = float(np.linalg.svd(E, compute_uv=False)[0])
    s_full = np.zeros(6)
    s_full[:s.size] = s
    out = []
    for i in np.flatnonzero(s_full <= rank_tolerance * scale):
        v = np.abs(u[:, i])
        big = np.flatnonzero(v >= 0.3 * v.max())
        out.append("+".join(WRENCH_DIRECTIONS[j] for j in big))
    return tuple(out)


def on_grid(p: Plan, t_s: float, rate: float, ramp_s: float) -> tuple[float, float, int]:
    """``(rate, ramp_s, n)``: the warp adjusted so that the continuation ends on the grid.

    The continuation's last sample must be ``p``'s last (at rest) exactly, ``n`` plan
    steps after ``t_s``: a stop's ramp is rounded to whole steps; a re-timing's rate is
    lowered (never raised) so that the warped time reaches ``p``'s end after a whole
    number of steps: ``r (N - D/2) = T_end - t_s - D/2`` with ``N = n dt``.
    """
    dt = float(p.times[1] - p.times[0])
    if rate <= 0.0:
        n = max(2, int(round(ramp_s / dt)))
        return 0.0, n * dt, n
    ramp_s = max(2, int(round(ramp_s / dt))) * dt
    left = p.duration - t_s - 0.5 * ramp_s  # old time left after the ramp, at rate 1 in it
    if left <= 0.5 * ramp_s * rate:  # the plan ends within the ramp: no room to slow down
        n = max(1, int(math.ceil((p.duration - t_s) / dt - 1e-9)))
        return 1.0, ramp_s, n
    n = int(math.ceil((ramp_s + (left - 0.5 * ramp_s * rate) / rate) / dt - 1e-9))
    return left / (n * dt - 0.5 * ramp_s), ramp_s, n


def _warped_samples(p: Plan, t_s: float, rate: float, ramp_s: float, t: FloatArray
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``q, qd, qdd`` of the continuation at new plan times ``t >= t_s`` (chain rule)."""
    sigma, sd, sdd, _ = phase_warp(t, t_s, rate, ramp_s)
    q, qd, qdd, _ = quintic_hermite(p.times, p.q, p.qd, p.qdd, np.minimum(sigma, p.duration))
    return q, qd * sd[:, None], qdd * (sd * sd)[:, None] + qd * sdd[:, None]


@dataclass(frozen=True)
class _Check:
    """Demand of a continuation after the splice: the ramp and the steady rest."""

    ramp_peak: float  # peak demand fraction during the ramp (-)
    steady_peak: float  # after the ramp (-); inf where a wrench cannot be produced
    feasible: bool


def _check(model: UvmsModel, p: Plan, t_s: float, rate: float, ramp_s: float,
           efficiency: FloatArray, ensemble: bool, rate_hz: float | None = None,
           limit: float | None = None) -> _Check:
    """Check a continuation as the planner does (:func:`feasibility.feasibility`).

    The allocator's rule, the compensated lag and (``ensemble``) the model-error
    ensemble, at ``feasibility.rate_hz``, with ``efficiency`` from ``t_s`` on. The rest
    after the ramp must keep within ``limit`` (default ``time_scaling.limit_fraction``,
    the plan's reserve);
    the ramp itself starts at the demand the fault left at full speed (whatever the new
    rate), so it is reported, not judged.
    """
    cfg = p.config
    limit = cfg.limit_fraction if limit is None else limit
    rate, ramp_s, n_tail = on_grid(p, t_s, rate, ramp_s)
    end = t_s + n_tail * float(p.times[1] - p.times[0])
    t = np.arange(t_s, end, 1.0 / (rate_hz or cfg.feasibility_rate_hz))
    t = np.append(t, end) if t[-1] < end - 1e-9 else t
    q, qd, qdd = _warped_samples(p, t_s, rate, ramp_s, t)
    tc = np.full(model.dof, cfg.joint_time_constant)
    tc[:6] = cfg.thruster_time_constant
    ens = model_ensemble(model, cfg.ensemble_size, cfg.ensemble_scale,
                         cfg.ensemble_seed) if ensemble else ()
    rep = feasibility(model, t, q, qd, qdd, limit,
                      [Phase("after the change", float(t[0]), float(t[-1]), efficiency)],
                      ens, tc, False)
    demand = rep.demand.max(axis=1)
    in_ramp = t < t_s + ramp_s
    ramp_peak = float(demand[in_ramp].max(initial=0.0))
    steady = float(demand[~in_ramp].max(initial=0.0))
    if rep.phases[0].residual > 1e-6:
        steady = math.inf
    return _Check(ramp_peak, steady, steady <= limit)


def stop_candidates(config: FaultResponseConfig) -> list[float]:
    """Stop durations tried (s), longest first: ``stop_s``, ``STOP_STEP`` times it, ...

    down to ``stop_min_s`` (always included).
    """
    out: list[float] = []
    d = config.stop_s
    while d > config.stop_min_s * (1.0 + 1e-9):
        out.append(d)
        d *= STOP_STEP
    return [*out, config.stop_min_s]


@dataclass(frozen=True)
class StopCheck:
    """What a stop of one duration asks of the actuators (:func:`_stop_check`)."""

    duration: float  # ramp to rest (s), on the plan's grid
    peak: float  # peak demand by the allocator's rule, working actuators (fraction, -)
    impulse: float  # time integral of |the wrench no working actuator produces| (N s)


def _stop_check(model: UvmsModel, p: Plan, t_s: float, duration: float,
                efficiency: FloatArray) -> StopCheck:
    """Demand and unreachable impulse of a stop over ``duration`` from plan time ``t_s``.

    The stop's samples at ``feasibility.rate_hz`` (nominal model, the compensated lag):
    the peak demand as the planner's check has it, and the integral over the stop of the
    residual ``|E_eff F - tau|`` of the allocator's rule (:func:`allocate_min_norm`):
    the part of the stop's generalized forces the working actuators cannot produce at
    all (beyond redundancy: the lost direction), which becomes drift.
    """
    cfg = p.config
    _, duration, n = on_grid(p, t_s, 0.0, duration)
    end = t_s + n * float(p.times[1] - p.times[0])
    t = np.arange(t_s, end, 1.0 / cfg.feasibility_rate_hz)
    t = np.append(t, end) if t[-1] < end - 1e-9 else t
    q, qd, qdd = _warped_samples(p, t_s, 0.0, duration, t)
    tc = np.full(model.dof, cfg.joint_time_constant)
    tc[:6] = cfg.thruster_time_constant
    rep = feasibility(model, t, q, qd, qdd, cfg.limit_fraction,
                      [Phase("stop", float(t[0]), float(t[-1]), efficiency)], (), tc, False)
    _, res = allocate_min_norm(np.asarray(model.actuator_matrix()), efficiency, rep.tau)
    impulse = float(np.sum(0.5 * (res[1:] + res[:-1]) * np.diff(t)))
    return StopCheck(duration, float(rep.demand.max()), impulse)


def choose_stop(checks: Sequence[StopCheck]) -> StopCheck:
    """Return the stop to take: the least unreachable impulse within the limits.

    Among the stops whose peak demand is within the limits (all of them when none is,
    then the least demanding), the least unreachable impulse (what drifts); of those
    within ``STOP_IMPULSE_TOL`` (plus 10 %) of it, the longest (the gentlest).
    """
    pool = [c for c in checks if c.peak <= 1.0] or [min(checks, key=lambda c: c.peak)]
    best = min(c.impulse for c in pool)
    near = [c for c in pool if c.impulse <= 1.1 * best + STOP_IMPULSE_TOL]
    return max(near, key=lambda c: c.duration)


def respond(model: UvmsModel, p: Plan, efficiency: Sequence[float] | FloatArray,
            report_time: float, config: FaultResponseConfig) -> tuple[Plan, Decision]:
    """Answer an availability change at sim time ``report_time`` (s) with a continuation.

    The steps, in order: the splice (``delay_s`` after the report, on the plan's grid);
    ``keep`` when the plan has ended; ``stop`` beyond redundancy; ``keep`` when the rest
    is feasible as it is; else ``retime`` to the fastest feasible rate, or ``stop`` when
    none down to ``min_rate`` is (:class:`_Response`).

    Parameters
    ----------
    model : UvmsModel
        The planner's model.
    p : Plan
        The plan in force (its ``start_time`` is sim time of its first sample).
    efficiency : sequence of float
        The reported efficiency of every actuator from ``report_time`` on (1 healthy,
        0 failed).
    report_time : float
        Sim time (s) from which the allocator uses the new availability.
    config : FaultResponseConfig

    Returns
    -------
    (Plan, Decision)
        The continuation (``p`` itself when nothing changes) and what was decided.
    """
    r = _Response.start(model, p, efficiency, report_time, config)
    if r.k_s >= p.times.size - 1:
        return r.decided("keep", "the plan has ended (at rest): nothing to re-plan", 1.0,
                         0.0, p)
    if r.lost:
        return r.stop(f"beyond redundancy: no working thruster produces "
                      f"{', '.join(r.lost)}", math.inf)
    now = r.check_as_it_is()
    if now.feasible:
        return r.decided("keep", f"the rest is feasible with what is left (peak "
                         f"{now.steady_peak:.2f} of the limits, reserve "
                         f"{p.config.limit_fraction:g})", 1.0, now.steady_peak, p)
    return r.retime_or_stop(now)


@dataclass
class _Response:
    """One call of :func:`respond`: its inputs, the splice, and the trials counted.

    Every continuation evaluated (:meth:`check`) counts as one trial.
    """

    model: UvmsModel
    p: Plan
    e: FloatArray
    report_time: float
    config: FaultResponseConfig
    wall0: float
    lost: tuple[str, ...]
    k_s: int  # index of the splice sample in ``p``
    t_splice: float  # sim time of the splice (s)
    trials: int = 0

    @classmethod
    def start(cls, model: UvmsModel, p: Plan, efficiency: Sequence[float] | FloatArray,
              report_time: float, config: FaultResponseConfig) -> _Response:
        """Validate ``efficiency``, find the lost directions and the splice sample."""
        wall0 = time.perf_counter()
        e = np.asarray(efficiency, dtype=np.float64)
        if e.shape != (model.n_actuators,) or not np.all(np.isfinite(e)):
            raise ValueError(f"efficiency: {model.n_actuators} finite values expected, got "
                             f"{e.tolist()}")
        lost = lost_directions(model, e, config.rank_tolerance)
        dt = float(p.times[1] - p.times[0])
        k_s = max(0, int(math.ceil((report_time + config.delay_s - p.start_time) / dt
                                   - 1e-9)))
        return cls(model, p, e, report_time, config, wall0, lost, k_s,
                   p.start_time + k_s * dt)

    @property
    def t_s(self) -> float:
        """Plan time of the splice (s)."""
        return float(self.p.times[self.k_s])

    @property
    def limit(self) -> float:
        """A re-timed rest's reserve: ``limit_scale * time_scaling.limit_fraction``."""
        return self.config.limit_scale * self.p.config.limit_fraction

    def decided(self, action: str, reason: str, rate: float, peak: float, plan: Plan,
                extra: dict[str, float] | None = None) -> tuple[Plan, Decision]:
        """Return the continuation and its :class:`Decision` (wall time up to now)."""
        return plan, Decision(action, reason, float(self.report_time), float(self.t_splice),
                              float(rate), tuple(float(v) for v in self.e), self.lost,
                              float(peak), self.trials, time.perf_counter() - self.wall0,
                              dict(extra or {}))

    def check(self, rate: float, ensemble: bool, search: bool = False,
              limit: float | None = None) -> _Check:
        """:func:`_check` of the continuation at ``rate`` (``search``: nominal, cheap).

        Within ``limit`` (default :attr:`limit`, the reserve of a re-timed rest).
        """
        self.trials += 1
        return _check(self.model, self.p, self.t_s, rate, self.config.ramp_s, self.e,
                      ensemble=ensemble,
                      rate_hz=self.config.search_rate_hz if search else None,
                      limit=self.limit if limit is None else limit)

    def check_as_it_is(self) -> _Check:
        """Check the rest at full speed: nominal at the search rate, then fully.

        The nominal model at ``search_rate_hz`` first (cheap); the full check (ensemble,
        ``feasibility.rate_hz``) only where that passes. Within the plan's own reserve
        (``time_scaling.limit_fraction``): a rest that needs no re-timing is kept; only a
        re-timed one takes the larger reserve of ``limit_scale``.
        """
        own = self.p.config.limit_fraction
        now = self.check(1.0, ensemble=False, search=True, limit=own)
        if now.feasible:
            now = self.check(1.0, ensemble=True, limit=own)
        return now

    def retime_or_stop(self, now: _Check) -> tuple[Plan, Decision]:
        """``retime`` to the fastest feasible rate, else a ``stop`` (``now``: at rate 1)."""
        cfg, limit = self.config, self.limit
        rate = _search_rate(lambda r: self.check(r, ensemble=False, search=True).steady_peak,
                            now.steady_peak, limit, cfg)
        if rate is not None:  # found on the nominal model at the search rate: checked fully
            final = self.check(rate, ensemble=True)
            while not final.feasible and rate * 0.97 >= cfg.min_rate:
                rate *= 0.97
                final = self.check(rate, ensemble=True)
            if final.feasible:
                rate = on_grid(self.p, self.t_s, rate, cfg.ramp_s)[0]
                return self.decided(
                    "retime", f"re-timed: phase rate 1 -> {rate:.3f} over {cfg.ramp_s:g} s "
                    f"(peak {now.steady_peak:.2f} -> {final.steady_peak:.2f} of the limits, "
                    f"reserve {limit:g}; ramp peak {final.ramp_peak:.2f})", rate,
                    final.steady_peak, warped_plan(self.p, self.k_s, rate, cfg.ramp_s))
        return self.stop(f"no phase rate down to {cfg.min_rate:g} keeps the rest within "
                         f"{limit:g} of the limits (at 1: {now.steady_peak:.2f})",
                         now.steady_peak)

    def stop(self, why: str, peak: float) -> tuple[Plan, Decision]:
        """Return a controlled stop on the path, its duration by :func:`choose_stop`."""
        checks = [_stop_check(self.model, self.p, self.t_s, d, self.e)
                  for d in stop_candidates(self.config)]
        self.trials += len(checks)
        c = choose_stop(checks)
        longest = checks[0]
        return self.decided(
            "stop", f"{why}; controlled stop on the path over {c.duration:.2f} s (peak "
            f"{c.peak:.2f} of the limits, unreachable impulse {c.impulse:.0f} N s; over "
            f"{longest.duration:.2f} s: {longest.peak:.2f}, {longest.impulse:.0f} N s)", 0.0,
            peak, warped_plan(self.p, self.k_s, 0.0, c.duration),
            {"stop_s": c.duration, "stop_peak_demand": c.peak,
             "stop_unreachable_impulse": c.impulse})


def _search_rate(peak: Any, peak_at_1: float, limit: float,
                 config: FaultResponseConfig) -> float | None:
    """Fastest phase rate in ``[min_rate, 1)`` with ``peak(rate) <= limit``; None if none.

    Model-based: the peak demand of a time-warped plan is close to ``a + b r^2``
    (inertia and quadratic drag scale with ``r^2``, restoring forces do not). The first
    guess takes ``a = 0``; each next one fits ``a, b`` through the two measured rates
    nearest the limit and aims 1 % inside it. Stops when the fastest feasible rate is
    within ``rate_tolerance`` of the slowest infeasible one or of the fit's prediction
    (a few trials); ``min_rate`` is tried when nothing faster was feasible.
    """
    target = 0.99 * limit
    known: dict[float, float] = {1.0: peak_at_1}
    lo_r, hi_r = config.min_rate, 0.995

    def clamp(r: float) -> float:
        return min(max(r, lo_r), hi_r)

    guess = clamp(math.sqrt(target / peak_at_1)) if peak_at_1 > 0.0 else hi_r
    for _ in range(5):
        known[guess] = peak(guess)
        ok = [r for r, v in known.items() if v <= limit]
        bad = [r for r, v in known.items() if v > limit]
        best = max(ok) if ok else None
        worst = min(bad)
        if best is not None and worst - best <= config.rate_tolerance * worst:
            return best
        # the two rates nearest the limit (one each side when there are both)
        pair = sorted(known, key=lambda r: abs(known[r] - limit))[:2]
        if best is not None:
            pair = [best, worst]
        (r1, p1), (r2, p2) = ((r, known[r]) for r in pair)
        if not (math.isfinite(p1) and math.isfinite(p2)) or r1 == r2:
            break
        b = (p1 - p2) / (r1 * r1 - r2 * r2)
        a = p1 - b * r1 * r1
        nxt = clamp(math.sqrt((target - a) / b)) if b > 0.0 and target > a else lo_r
        if best is not None:
            nxt = min(max(nxt, best), worst)
            if abs(nxt - best) <= config.rate_tolerance * worst:
                return best
        if nxt in known:
            break
        guess = nxt
    ok = [r for r, v in known.items() if v <= limit]
    if ok:
        return max(ok)
    if lo_r not in known and peak(lo_r) <= limit:
        return lo_r
    return None
