"""Unified dynamics-based motion planning (UDMP, Sec. 2.1 and 2.4) and the CMP baseline.

``plan(model, config, q0)`` returns a :class:`Plan`: the dense joint-space reference
``q_d, qd_d, qdd_d, qddd_d`` over ``config.periods`` periods, the task path, the band
split, and the realizability, feasibility and time-scaling reports. See
``docs/planner.md`` for every decision on the paper's open points.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
import math
import weakref

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_model import UvmsModel
from uvms_model.angles import wrap_angle
from uvms_planner import blas, kernel
from uvms_planner.bands import BandSplit, derive_bands
from uvms_planner.config import PlannerConfig, TASK_COORDINATES
from uvms_planner.feasibility import availability_phases, feasibility, FeasibilityReport
from uvms_planner.hermite import quintic_hermite
from uvms_planner.paths import (
    blended_polygon,
    BlendedPolygon,
    fit_fourier,
    FourierPath,
    raw_path_function,
    truncation_error,
)

FloatArray = NDArray[np.float64]


# The admissibility requirement: FK(q_d) follows the task path to 1 mm (m, rad).
# A plan beyond it is refused (PlanningError), never returned silently.
ADMISSIBLE_ERROR = 1e-3


class PlanningError(ValueError):
    """The plan cannot be made (bad initial state, model/config mismatch); says why."""


@dataclass(frozen=True)
class RealizabilityReport:
    """What each band could not realize (Sec. 2.1, NOTES.md 'Rank loss in a band').

    ``unrealized`` is, per band, the task acceleration its subsystems could not produce:
    moved to the next slower band (``reassign``) or removed (``filter``).

    Attributes
    ----------
    policy : str
    band_names, coordinates : tuple of str
    accel_rms, accel_peak : (nb, m) arrays
        RMS and peak of the unrealized task acceleration (m/s^2, rad/s^2), whole plan.
    position_rms, position_peak : (nb, m) arrays
        The same as a displacement (m, rad): the periodic double integral of the
        unrealized acceleration over the last period (its mean removed).
    deviation_rms, deviation_peak : (m,) arrays
        ``FK(q_d) -`` requested path over the whole plan (m, rad): about zero with
        ``reassign``, the visible drop with ``filter``.
    lost_peak : (m,) array
        Peak of what not even the slowest band could realize (m/s^2; 0 unless singular).
    sigma_min : (nb,) array
        Smallest retained singular value of each band's ``J W_j^-1/2`` over the plan
        (m/rad for unit weights): the distance of that band's subsystems from a
        singularity.
    damping_time : (nb,) array
        Time (s) during which each band's inverse was damped (``sigma < threshold``).
    damping_peak : (nb,) array
        Largest damping factor ``lambda`` used in each band (same unit as ``sigma``).
    damped_rms, damped_peak : (nb, m) arrays
        RMS (whole plan) and peak of the task acceleration that damping withheld in each
        band (m/s^2, rad/s^2): part of ``accel_*`` (it was reassigned or removed with
        the rank loss), shown separately so that the cost of damping is visible.
    """

    policy: str
    band_names: tuple[str, ...]
    coordinates: tuple[str, ...]
    accel_rms: FloatArray
    accel_peak: FloatArray
    position_rms: FloatArray
    position_peak: FloatArray
    deviation_rms: FloatArray
    deviation_peak: FloatArray
    lost_peak: FloatArray
    sigma_min: FloatArray
    damping_time: FloatArray
    damping_peak: FloatArray
    damped_rms: FloatArray
    damped_peak: FloatArray


@dataclass(frozen=True)
class TimeScalingReport:
    """How the period was chosen (``time_scaling.mode``).

    Attributes
    ----------
    mode : str
    requested_period, period : float
        The configured ``2L`` and the one planned (s).
    trials : tuple of (period, peak demand, worst actuator)
    feasible : bool
        Whether the chosen plan keeps every actuator within ``limit_fraction``.
    reason : str
    scan_step : float
        Relative step of the period grid (``auto``; 0 for ``none``): the resolution at
        which shorter feasible periods are excluded.
    plans : int
        Plans computed to choose the period, the final one included (1 for ``none``).
    """

    mode: str
    requested_period: float
    period: float
    trials: tuple[tuple[float, float, str], ...]
    feasible: bool
    reason: str
    scan_step: float = 0.0
    plans: int = 1


@dataclass(frozen=True)
class Plan:
    """A planned joint-space reference and its reports (see module docstring).

    Arrays over time have one row per internal sample ``times`` (s, plan time from 0);
    ``q`` are the generalized coordinates (``coordinate_names``), ``qd, qdd, qddd`` their
    time derivatives (not body quasi-velocities). Task arrays are over
    ``task_coordinates`` in ``world_ned`` (m) and ZYX Euler angles (rad).
    """

    method: str
    config: PlannerConfig
    start_time: float
    period: float
    coordinate_names: tuple[str, ...]
    times: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    qddd: FloatArray
    task_coordinates: tuple[str, ...]
    task_path: FloatArray
    requested_task_path: FloatArray
    raw_task_path: FloatArray
    task_fk: FloatArray
    task_velocity_fk: FloatArray
    task_velocity: FloatArray
    series: FourierPath | None
    polygon: BlendedPolygon | None
    bands: BandSplit
    band_qd: FloatArray
    band_qdd: FloatArray
    unrealized: FloatArray
    band_sigma: FloatArray
    realizability: RealizabilityReport
    feasibility: FeasibilityReport
    time_scaling: TimeScalingReport
    truncation_peak: float
    truncation_rms: float
    periodicity_residual: float
    output_rate_hz: float
    extra: dict[str, float] = field(default_factory=dict)
    lead_in: float = 0.0
    lead_out: float = 0.0
    path_phase: FloatArray | None = None
    level_warning: str = ""

    @property
    def task_times(self) -> FloatArray:
        """Times of the task-path samples (s): the internal grid."""
        return self.times

    @property
    def duration(self) -> float:
        """Length of the plan (s): lead-in + periods x period + lead-out."""
        return float(self.times[-1])

    @property
    def periodic_end(self) -> int:
        """Index of the first sample after the periodic part (where the lead-out starts)."""
        dt = float(self.times[1] - self.times[0])
        return int(round((self.lead_in + self.config.periods * self.period) / dt))

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(q, qd, qdd, qddd)`` at plan time(s) ``t`` (s), quintic Hermite on the dense plan.

        Clamped to ``[0, duration]``. ``q, qd, qdd`` come from the quintic through the
        dense samples; ``qddd`` is the dense jerk interpolated linearly (the quintic's own
        third derivative oscillates within a 1 ms interval, because the dense plan holds
        the acceleration constant over each integration step).
        """
        q, qd, qdd, _ = quintic_hermite(self.times, self.q, self.qd, self.qdd, t)
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        jerk = np.stack([np.interp(tt, self.times, self.qddd[:, i])
                         for i in range(self.qddd.shape[1])], axis=-1)
        return q, qd, qdd, jerk

    def trajectory_points(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return ``(times, q, qd, qdd)`` at ``output_rate_hz`` (the JointTrajectory)."""
        n = int(math.floor(self.duration * self.output_rate_hz + 1e-9)) + 1
        t = np.arange(n) / self.output_rate_hz
        if t[-1] < self.duration - 1e-9:
            t = np.append(t, self.duration)
        q, qd, qdd, _ = self.sample(t)
        return t, q, qd, qdd

    def task_sample(self, t: ArrayLike) -> FloatArray:
        """Return the target task path at plan time(s) ``t`` (linear between internal samples)."""
        tt = np.asarray(t, dtype=np.float64)
        return np.stack([np.interp(tt, self.times, self.task_path[:, i])
                         for i in range(self.task_path.shape[1])], axis=-1)

    def summary(self) -> dict[str, float | str]:
        """Headline numbers (diagnostics and bag reports read these keys; docs/planner.md).

        In this order: the headline, the realizability per band and coordinate, the
        deviation per coordinate, the feasibility per actuator and per phase.
        """
        out = self._headline()
        out.update(self._realizability_summary())
        out.update(self._feasibility_summary())
        return out

    def _headline(self) -> dict[str, float | str]:
        """Return the headline numbers: period, bands, errors, feasibility, level."""
        return {
            "method": self.method,
            "period_s": self.period,
            "requested_period_s": self.time_scaling.requested_period,
            "time_scaling": self.time_scaling.mode,
            "time_scaling_reason": self.time_scaling.reason,
            "time_scaling_scan_step": self.time_scaling.scan_step,
            "time_scaling_plans": float(self.time_scaling.plans),
            "periods": float(self.config.periods),
            "duration_s": self.duration,
            "harmonics": float(self.config.harmonics),
            "bands": ", ".join(
                f"{n}: r={_ranges(self.bands.harmonics_of(i))}"
                for i, n in enumerate(self.bands.names)),
            "realizability_policy": self.realizability.policy,
            "truncation_peak_m": self.truncation_peak,
            "truncation_rms_m": self.truncation_rms,
            "task_error_peak_m": float(np.max(np.linalg.norm(
                (self.task_fk - self.task_path)[:, _pos_cols(self.task_coordinates)], axis=1),
                initial=0.0)),
            "periodicity_residual": self.periodicity_residual,
            "feasible": "true" if self.feasibility.feasible else "false",
            "worst_actuator": self.feasibility.worst[0],
            "worst_demand": self.feasibility.worst[1],
            "trajectory_points": float(self.trajectory_points()[0].size),
            "lead_in_s": self.lead_in,
            "lead_out_s": self.lead_out,
            "plan_roll_peak_rad": float(np.max(np.abs(self.q[:, 3]), initial=0.0)),
            "plan_pitch_peak_rad": float(np.max(np.abs(self.q[:, 4]), initial=0.0)),
            "plan_roll_pitch_motion_rad": float(np.max(np.abs(self.q[:, 3:5] - self.q[:1, 3:5]),
                                                       initial=0.0)),
            "level_bound_rad": self.config.level_max_angle,
            "level_ok": "false" if self.level_warning else "true",
            "level_warning": self.level_warning,
            "feasibility_availability": self.config.availability,
            "feasibility_bound_peak": _nanmax(self.feasibility.bound),
        }

    def _realizability_summary(self) -> dict[str, float | str]:
        """``realizability.<band>.*`` and ``deviation.<coordinate>.*`` of the summary."""
        out: dict[str, float | str] = {}
        rep = self.realizability
        for j, band in enumerate(rep.band_names):
            for i, c in enumerate(rep.coordinates):
                out[f"realizability.{band}.{c}.accel_rms"] = float(rep.accel_rms[j, i])
                out[f"realizability.{band}.{c}.accel_peak"] = float(rep.accel_peak[j, i])
                out[f"realizability.{band}.{c}.position_rms"] = float(rep.position_rms[j, i])
                out[f"realizability.{band}.{c}.position_peak"] = float(rep.position_peak[j, i])
            out[f"realizability.{band}.sigma_min"] = float(rep.sigma_min[j])
            out[f"realizability.{band}.damping_time_s"] = float(rep.damping_time[j])
            out[f"realizability.{band}.damping_peak"] = float(rep.damping_peak[j])
            for i, c in enumerate(rep.coordinates):
                out[f"realizability.{band}.{c}.damped_rms"] = float(rep.damped_rms[j, i])
                out[f"realizability.{band}.{c}.damped_peak"] = float(rep.damped_peak[j, i])
        for i, c in enumerate(rep.coordinates):
            out[f"deviation.{c}.rms"] = float(rep.deviation_rms[i])
            out[f"deviation.{c}.peak"] = float(rep.deviation_peak[i])
        return out

    def _feasibility_summary(self) -> dict[str, float | str]:
        """``feasibility.<actuator>.*`` and ``feasibility.phase<k>.*`` of the summary."""
        out: dict[str, float | str] = {}
        fe = self.feasibility
        for i, a in enumerate(fe.actuator_names):
            out[f"feasibility.{a}.peak_demand"] = float(fe.peak_fraction[i])
            out[f"feasibility.{a}.time_beyond_limit_s"] = float(fe.time_beyond_limit[i])
        for k, ph in enumerate(fe.phases):
            key = f"feasibility.phase{k}"
            w = int(np.argmax(ph.peak_rule))
            out[f"{key}.name"] = ph.name
            out[f"{key}.worst_actuator"] = fe.actuator_names[w]
            out[f"{key}.peak_rule"] = float(ph.peak_rule[w])
            out[f"{key}.peak_bound"] = ph.peak_bound
            out[f"{key}.residual"] = ph.residual
            out[f"{key}.feasible"] = "true" if (ph.peak_rule.max() <= fe.limit_fraction
                                                and ph.residual <= 1e-6) else "false"
            for i, a in enumerate(fe.actuator_names):
                out[f"{key}.{a}.peak_rule"] = float(ph.peak_rule[i])
                out[f"{key}.{a}.bound_demand"] = float(ph.bound_demand[i])
        return out


def _nanmax(a: FloatArray | None) -> float:
    if a is None or not np.any(np.isfinite(a)):
        return float("nan")
    return float(np.nanmax(a))


def _ranges(rs: list[int]) -> str:
    if not rs:
        return "-"
    parts, start, prev = [], rs[0], rs[0]
    for r in [*rs[1:], None]:
        if r is not None and r == prev + 1:
            prev = r
            continue
        parts.append(f"{start}" if start == prev else f"{start}..{prev}")
        if r is not None:
            start = prev = r
    return ",".join(parts)


def _pos_cols(coords: tuple[str, ...]) -> list[int]:
    return [i for i, c in enumerate(coords) if c in ("x", "y", "z")]


def _periodic_double_integral(acc: FloatArray, dt: float) -> FloatArray:
    """Zero-mean periodic ``x`` with ``xdd = acc - mean(acc)`` over one period ``(N, m)``."""
    n = acc.shape[0]
    c = np.fft.rfft(acc, axis=0)
    w = 2.0 * np.pi * np.fft.rfftfreq(n, dt)
    c[0] = 0.0
    c[1:] = -c[1:] / (w[1:, None] ** 2)
    return np.fft.irfft(c, n=n, axis=0)


def _check_q0(model: UvmsModel, config: PlannerConfig, q0: ArrayLike | None) -> FloatArray:
    q = np.asarray(config.initial_q if q0 is None else q0, dtype=np.float64)
    if q.shape != (model.dof,):
        src = "initial_q" if q0 is None else "q0"
        raise PlanningError(f"{src}: the model has {model.dof} coordinates "
                            f"({', '.join(model.coordinate_names)}), got {q.shape[0]} values")
    if not np.all(np.isfinite(q)):
        raise PlanningError("q0: must be finite")
    return q


def ramp(u: FloatArray) -> FloatArray:
    """Quintic smoothstep ``sigma(u) = 10u^3 - 15u^4 + 6u^5`` on ``[0, 1]``.

    ``sigma, sigma', sigma''`` are 0 at ``u = 0`` and ``(1, 0, 0)`` at ``u = 1``: as the
    path phase rate ``sdot`` it is C2, so the task jerk of the lead-in is continuous.
    """
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def ramp_integral(u: FloatArray) -> FloatArray:
    """``int_0^u sigma = 2.5u^4 - 3u^5 + u^6`` (``1/2`` at ``u = 1``)."""
    return u ** 4 * (2.5 + u * (-3.0 + u))


def ramp_rate(u: FloatArray) -> FloatArray:
    """``sigma'(u) = 30u^2 - 60u^3 + 30u^4`` (peak 15/8 at ``u = 1/2``)."""
    return 30.0 * u * u * (1.0 - u) ** 2


@dataclass(frozen=True)
class PhaseTiming:
    """The plan's time grid and its path phase ``s(t)`` (s of path time).

    Lead-in (``n_in`` steps): ``sdot = sigma(t / D_in)`` from 0 to 1, ``s`` ends at
    ``D_in / 2``; periodic part (``n_periodic = periods * per`` steps) at ``sdot = 1``;
    lead-out (``n_out`` steps, plus the plan's last sample): ``sdot = 1 - sigma``, ending
    at rest. ``rows`` are the path-input rows (lead-in, one period, lead-out) and
    ``index()`` maps every plan step to its row (:func:`kernel.input_index`).
    """

    dt: float
    per: int
    n_in: int
    n_periodic: int
    n_out: int
    s: FloatArray  # (L,) path phase of each input row (s)
    sd: FloatArray  # (L,) sdot (-)
    sdd: FloatArray  # (L,) sddot (1/s)

    @property
    def n(self) -> int:
        """Samples of the plan (the last one at rest after the lead-out)."""
        return self.n_in + self.n_periodic + self.n_out + 1

    @property
    def offset(self) -> int:
        """Path phase where the lead-in ends, in steps (``n_in`` is even)."""
        return self.n_in // 2

    def ints(self) -> NDArray[np.int64]:
        """Return the kernel's input segments ``[n_in, per, n_periodic, offset]`` (``ints``)."""
        return np.array([self.n_in, self.per, self.n_periodic, self.offset], np.int64)

    def index(self) -> NDArray[np.int64]:
        """Input row of every plan step (:func:`kernel.input_index`, the kernel's own)."""
        return kernel.input_indices(self.n, self.ints())

    def phase(self) -> FloatArray:
        """Path phase ``s`` at every plan step (s), unwrapped."""
        k = np.arange(self.n)
        idx = self.index()
        return np.where((k >= self.n_in) & (k < self.n_in + self.n_periodic),
                        (k - self.n_in + self.offset) * self.dt, self.s[idx])


def phase_timing(config: PlannerConfig, T: float) -> PhaseTiming:
    """Return the lead-in / periodic / lead-out grid of a plan at period ``T`` (s)."""
    per = max(2, int(round(T * config.internal_rate_hz)))
    dt = T / per
    n_in = 2 * int(round(0.5 * config.lead_in_periods * T / dt))
    n_out = 2 * int(round(0.5 * config.lead_out_periods * T / dt))
    n_periodic = config.periods * per
    rows: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    if n_in:
        u = np.arange(n_in, dtype=np.float64) / n_in
        d = n_in * dt
        rows.append((d * ramp_integral(u), ramp(u), ramp_rate(u) / d))
    rows.append((np.arange(per, dtype=np.float64) * dt, np.ones(per), np.zeros(per)))
    s_end = 0.5 * n_in * dt + n_periodic * dt
    if n_out:
        u = np.arange(n_out + 1, dtype=np.float64) / n_out
        d = n_out * dt
        rows.append((s_end + d * (u - ramp_integral(u)), 1.0 - ramp(u), -ramp_rate(u) / d))
    else:
        rows.append((np.array([s_end]), np.ones(1), np.zeros(1)))
    s, sd, sdd = (np.concatenate([r[i] for r in rows]) for i in range(3))
    return PhaseTiming(dt, per, n_in, n_periodic, n_out, s, sd, sdd)


def _time_scaled(x: FloatArray, xs: FloatArray, xss: FloatArray, sd: FloatArray,
                 sdd: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``x(s(t))``, ``xdot = x'(s) sdot``, ``xddot = x''(s) sdot^2 + x'(s) sddot``.

    Rows of ``xs, xss`` (..., N, m) are derivatives w.r.t. the path phase ``s``.
    """
    return x, xs * sd[:, None], xss * (sd * sd)[:, None] + xs * sdd[:, None]


@blas.single_threaded()
def plan_once(model: UvmsModel, config: PlannerConfig, q0: ArrayLike | None = None,
              start_time: float | None = None, bound: bool | None = None) -> Plan:
    """Plan at the configured period (no time scaling).

    ``bound``: evaluate the feasibility's min-max LP (default ``feasibility.bound_lp``).
    Steps: the motion (:func:`_plan_core`: the band split and the time grid, the path
    (Fourier fit, anchored at the initial pose) and its band inputs, the kernel's
    integration, the admissibility check), then the reports (:func:`_complete`). With
    one OpenBLAS thread (:func:`blas.single_threaded`; docs/planner.md, "Planning speed").
    """
    core = _plan_core(model, config, q0)
    return _complete(model, config, core, start_time,
                     config.bound_lp if bound is None else bound)


@dataclass(frozen=True)
class _Core:
    """A plan's motion before its reports (:func:`_plan_core`), what :func:`_complete` reads."""

    f: Callable[[FloatArray], FloatArray]  # the raw path
    fitted: FourierPath  # its fit before the anchor offset (the truncation error's)
    series: FourierPath  # anchored
    bands: BandSplit
    timing: PhaseTiming
    rows: NDArray[np.int64]
    polygon: BlendedPolygon | None
    arrays: _PlanArrays
    damping: _DampingStats


def _plan_core(model: UvmsModel, config: PlannerConfig, q0: ArrayLike | None) -> _Core:
    """Compute the motion of :func:`plan_once`: everything up to the admissibility check.

    The period search's trials (:class:`_PeriodSearch`) check the feasibility of this
    alone; the reports are made for the one plan kept (:func:`_complete`).
    """
    q_init = _check_q0(model, config, q0)
    T = config.path_period
    rows = np.array([TASK_COORDINATES.index(c) for c in config.path_coordinates], np.int64)
    bands = derive_bands(config, tuple(model.coordinate_names), T)
    # a whole number of steps per period (dt = T / per, at most half a step off the
    # configured rate): the path inputs are computed over one period and reused
    timing = phase_timing(config, T)
    dt, n = timing.dt, timing.n
    t: FloatArray = np.arange(n, dtype=np.float64) * dt
    f, corners = raw_path_function(config)
    kin = model.end_effector_kinematics(q_init)
    x0 = model.task_coordinates(q_init)[rows]
    fitted = fit_fourier(f, T, config.harmonics)
    offset = _anchor_offset(config, fitted, x0)
    series = fitted.shifted(offset)
    inputs = _path_inputs(config, f, corners, series, offset, x0, timing, bands)
    band_vel0 = inputs.band_vel[:, 0].copy()
    # the whole plan's task arrays (the kernel reads the rows; the plan keeps them all)
    idx = timing.index()
    x_ref, v_ref, raw = inputs.x[idx], inputs.v[idx], inputs.raw[idx]
    filter_mode = config.realizability_policy == "filter" and config.method != "cmp"
    gains, ints = _kernel_parameters(config, timing, filter_mode)
    qdb0 = kernel.initial_band_velocities(kin.jacobian[rows], band_vel0,
                                          bands.inverse_weights, gains, ints[kernel.I_POLICY])
    kappa = (bands.kappa if config.drag_enabled and config.method != "cmp"
             else np.zeros(bands.n_bands))
    out = _integrate(q_init, qdb0, timing, rows, (inputs.band_acc, inputs.band_vel, inputs.x,
                                                  inputs.v, inputs.a),
                     gains, ints, bands, kappa, model)
    (q, qd, qdd, band_qd, band_qdd, unreal, lost, x_target, x_fk, xd_fk, sigma, lam2,
     damped_sq, damped_peak) = out
    _check_admissible(x_fk, x_target, config.path_coordinates, sigma)
    qddd = np.gradient(qdd, dt, axis=0)
    damping = _DampingStats(sigma, np.sqrt(np.max(lam2, axis=1)), dt * np.sum(lam2 > 0, axis=1),
                            np.sqrt(damped_sq / n), damped_peak)
    arrays = _PlanArrays(t, x_ref, v_ref, raw, q, qd, qdd, qddd, band_qd, band_qdd, unreal,
                         lost, x_target, x_fk, xd_fk)
    return _Core(f, fitted, series, bands, timing, rows, inputs.polygon, arrays, damping)


def _complete(model: UvmsModel, config: PlannerConfig, core: _Core, start_time: float | None,
              bound: bool, feas: FeasibilityReport | None = None) -> Plan:
    """Return the plan of ``core`` with its reports (``feas``: its feasibility, if known)."""
    tr_peak_c, tr_rms_c, tr_peak, tr_rms = truncation_error(core.f, core.fitted)
    return _finish(model, config, core.bands, core.timing, core.rows, config.path_coordinates,
                   core.rows.size, core.bands.n_bands, core.series, core.polygon, core.arrays,
                   tr_peak, tr_rms, tr_peak_c, tr_rms_c, start_time, core.damping, bound, feas)


def _anchor_offset(config: PlannerConfig, series: FourierPath, x0: FloatArray) -> FloatArray:
    """Where the path-local series goes in the task space (``path.anchor``, m and rad).

    ``start``: the series starts at the initial task pose ``x0``; ``center``: its mean
    ``a0`` sits at ``x0`` plus ``path.offset`` (positions only).
    """
    if config.path_anchor == "start":
        return x0 - series.evaluate(np.zeros(1))[0]
    offset = x0 - series.a0
    for i, c in enumerate(config.path_coordinates):
        if c in ("x", "y", "z"):
            offset[i] += config.path_offset[("x", "y", "z").index(c)]
    return offset


@dataclass(frozen=True)
class _PathInputs:
    """The kernel's path inputs over the rows of :meth:`PhaseTiming.index` (time-scaled)."""

    x: FloatArray  # (L, m) target path (m, rad)
    v: FloatArray  # (L, m) its velocity
    a: FloatArray  # (L, m) its acceleration
    band_vel: FloatArray  # (nb, L, m) each band's share of v
    band_acc: FloatArray  # (nb, L, m) and of a
    raw: FloatArray  # (L, m) the untruncated path, anchored
    polygon: BlendedPolygon | None  # the CMP reference (None for UDMP)


def _path_inputs(config: PlannerConfig, f: Callable[[FloatArray], FloatArray],
                 corners: FloatArray, series: FourierPath, offset: FloatArray,
                 x0: FloatArray, timing: PhaseTiming, bands: BandSplit) -> _PathInputs:
    """Return the time-scaled path and band inputs: CMP polygon or the series bands."""
    ph, sd, sdd = timing.s, timing.sd, timing.sdd
    if config.method == "cmp":
        polygon = blended_polygon(f, config, corners)
        poly_off = offset if config.path_anchor == "center" else (
            x0 - polygon.evaluate(np.zeros(1))[0])
        polygon = BlendedPolygon(polygon.period, polygon.times, polygon.vertices + poly_off,
                                 polygon.blend)
        x1, v1, a1 = _time_scaled(polygon.evaluate(ph, 0), polygon.evaluate(ph, 1),
                                  polygon.evaluate(ph, 2), sd, sdd)
        return _PathInputs(x1, v1, a1, v1[None].copy(), a1[None].copy(), f(ph) + poly_off,
                           polygon)
    xp0, xp1, xp2, bvs, bas = _series_and_bands(series, ph, bands, timing)
    x1, v1, a1 = _time_scaled(xp0, xp1, xp2, sd, sdd)
    band_vel = bvs * sd[None, :, None]
    band_acc = bas * (sd * sd)[None, :, None] + bvs * sdd[None, :, None]
    return _PathInputs(x1, v1, a1, band_vel, band_acc, f(ph) + offset, None)


def _series_and_bands(series: FourierPath, t: FloatArray, bands: BandSplit,
                      timing: PhaseTiming
                      ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Evaluate the series (Eq. 1) and each band's share (Eqs. 5, 30-31) at ``t`` at once.

    ``t`` are the path phases of ``timing``'s input rows: the period's rows (uniform,
    ``j T / per``) take :meth:`FourierPath.periodic_stacked_basis`, the lead-in and
    lead-out rows :meth:`FourierPath.stacked_basis`. Returns ``x, x', x''`` (N, m) of the
    whole series and ``x'_j, x''_j`` (nb, N, m) of the harmonics in band ``j``
    (:meth:`FourierPath.evaluate_blocks`).
    """
    nb = bands.n_bands
    masks = [bands.mask(j) for j in range(nb)]
    a, b = timing.n_in, timing.n_in + timing.per
    cs = np.empty((t.size, 2 * series.harmonics))
    cs[:a] = series.stacked_basis(t[:a])
    cs[a:b] = series.periodic_stacked_basis(timing.per)
    cs[b:] = series.stacked_basis(t[b:])
    out = series.evaluate_blocks(t, [(0, None), (1, None), (2, None)]
                                 + [(1, mk) for mk in masks] + [(2, mk) for mk in masks],
                                 stacked=cs)
    x = out[0] + series.a0
    return (np.ascontiguousarray(x), out[1], out[2], np.stack(out[3:3 + nb]),
            np.stack(out[3 + nb:]))


def _check_admissible(x_fk: FloatArray, x_target: FloatArray, coords: tuple[str, ...],
                      sigma: FloatArray) -> None:
    """Refuse a plan whose ``FK(q_d)`` left the task path by more than ADMISSIBLE_ERROR."""
    err = x_fk - x_target
    for i, c in enumerate(coords):
        if c not in ("x", "y", "z"):
            err[:, i] = wrap_angle(err[:, i])
    worst = float(np.max(np.abs(err)))
    if not worst <= ADMISSIBLE_ERROR:
        raise PlanningError(
            f"the reference diverged: FK(q_d) left the task path by {worst:.3g} m or rad "
            f"(admissible: {ADMISSIBLE_ERROR:g}), sigma_min of the bands "
            f"{', '.join(f'{v:.3g}' for v in sigma.min(axis=1))}: a kinematic singularity "
            "of the allowed subsystems; check singularity.* (damping, avoidance), "
            "initial_q or path.period")


@dataclass(frozen=True)
class _PlanArrays:
    t: FloatArray
    x_ref: FloatArray
    v_ref: FloatArray
    raw: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    qddd: FloatArray
    band_qd: FloatArray
    band_qdd: FloatArray
    unreal: FloatArray
    lost: FloatArray
    x_target: FloatArray
    x_fk: FloatArray
    xd_fk: FloatArray


@dataclass(frozen=True)
class _DampingStats:
    sigma: FloatArray  # (nb, n) smallest retained singular value per band and step
    peak: FloatArray  # (nb,) largest lambda
    time: FloatArray  # (nb,) s with lambda > 0
    rms: FloatArray  # (nb, m) withheld task acceleration, RMS over the plan
    max_abs: FloatArray  # (nb, m) and its peak


def _kernel_parameters(config: PlannerConfig, timing: PhaseTiming, filter_mode: bool
                       ) -> tuple[FloatArray, NDArray[np.int64]]:
    """Pack the kernel's scalar parameters: ``gains`` (``kernel.G_*``), ``ints`` (``I_*``)."""
    wc = 2.0 * math.pi * config.clik_frequency
    we = 2.0 * math.pi * config.exchange_frequency
    gains = np.zeros(kernel.N_GAINS)
    gains[kernel.G_K_EXCHANGE], gains[kernel.G_D_EXCHANGE] = we * we, 2.0 * we
    gains[kernel.G_KP], gains[kernel.G_KD] = wc * wc, 2.0 * wc
    gains[kernel.G_K_POST] = config.posture_stiffness
    gains[kernel.G_D_POST] = config.posture_damping
    gains[kernel.G_POSITION_TIME] = config.drag_position_gradient_time
    gains[kernel.G_RANK_TOL] = config.rank_tolerance
    gains[kernel.G_SING_THRESHOLD] = config.singularity_damping_threshold
    gains[kernel.G_SING_MAX_DAMPING] = config.singularity_max_damping
    gains[kernel.G_AVOID_THRESHOLD] = config.singularity_avoidance_threshold
    gains[kernel.G_AVOID_GAIN] = config.singularity_avoidance_gain
    ints = np.zeros(kernel.N_INTS, np.int64)
    ints[kernel.I_DRAG_EVERY] = max(1, int(round(config.internal_rate_hz
                                                 / config.drag_gradient_rate_hz)))
    ints[kernel.I_AVOID_EVERY] = max(1, int(round(config.internal_rate_hz
                                                  / config.singularity_gradient_rate_hz)))
    ints[kernel.I_POLICY] = kernel.POLICY_FILTER if filter_mode else kernel.POLICY_REASSIGN
    ints[kernel.I_N_IN:kernel.I_OFFSET + 1] = timing.ints()
    return gains, ints


def _integrate(q_init: FloatArray, qdb0: FloatArray, timing: PhaseTiming, rows: np.ndarray,
               inputs: tuple[FloatArray, ...], gains: FloatArray, ints: NDArray[np.int64],
               bands: BandSplit, kappa: FloatArray, model: UvmsModel) -> tuple[FloatArray, ...]:
    """Integrate the plan in the kernel (:func:`kernel.integrate`).

    Raises :class:`PlanningError` where the model refuses a non-finite state (the
    reference diverged).
    """
    packed = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in inputs)
    try:
        return tuple(kernel.integrate(q_init, qdb0, timing.dt, timing.n, rows, packed, gains,
                                      ints, np.ascontiguousarray(bands.inverse_weights),
                                      np.ascontiguousarray(kappa, dtype=np.float64),
                                      q_init.copy(), model.kernel_arrays()))
    except ValueError as exc:  # the model refuses a non-finite state
        raise PlanningError(
            f"the reference diverged ({exc}): the configuration reached a kinematic "
            "singularity of the allowed subsystems; try another initial_q, a longer "
            "path.period or realizability.rank_tolerance") from exc


_ENSEMBLES: weakref.WeakKeyDictionary[UvmsModel, dict[tuple[float, int, int],
                                                       tuple[UvmsModel, ...]]] = (
    weakref.WeakKeyDictionary())


def model_ensemble(model: UvmsModel, size: int, scale: float, seed: int
                   ) -> tuple[UvmsModel, ...]:
    """``size`` perturbed copies of ``model`` (``perturbed(scale, seed + i)``), cached."""
    if size == 0 or scale == 0.0:
        return ()
    cache = _ENSEMBLES.setdefault(model, {})
    key = (scale, seed, size)
    if key not in cache:
        cache[key] = tuple(model.perturbed(scale, seed + i) for i in range(size))
    return cache[key]


def plan_feasibility(model: UvmsModel, config: PlannerConfig, times: FloatArray,
                     q: FloatArray, qd: FloatArray, qdd: FloatArray, start_time: float,
                     bound: bool) -> FeasibilityReport:
    """Return the feasibility report of a plan's samples with the configured availability.

    Phases from ``feasibility.faults.*`` (sim time, shifted by the plan's start) or
    ``worst_bracket``; the model-error ensemble and the actuator lag of
    ``feasibility.ensemble.*`` and ``feasibility.lag.*``; the LP bound if ``bound``.
    """
    duration = float(times[-1]) if times.size else 0.0
    for i, a in enumerate(config.fault_actuators):
        if a not in model.actuator_names:
            raise PlanningError(f"feasibility.faults.actuators[{i}]: the model has no "
                                f"actuator {a!r} (has {', '.join(model.actuator_names)})")
    phases = availability_phases(model.actuator_names, model.n_thrusters, duration,
                                 config.fault_times, config.fault_actuators,
                                 config.fault_efficiencies, start_time, config.availability)
    tc = np.full(model.dof, config.joint_time_constant)
    tc[:6] = config.thruster_time_constant
    ens = model_ensemble(model, config.ensemble_size, config.ensemble_scale,
                         config.ensemble_seed)
    return feasibility(model, times, q, qd, qdd, config.limit_fraction, phases, ens, tc,
                       bound)


def _start(config: PlannerConfig, start_time: float | None) -> float:
    """Sim time of a plan's first sample (s): ``start_time``, else ``config.start_time``.

    ``start_time -1``: "when the plan is ready" (plan_when_ready places the schedule
    from the clock and restamps the plan); a bare -1 here plans the availability from 0.
    """
    return max(0.0, config.start_time if start_time is None else float(start_time))


def _sampled_feasibility(model: UvmsModel, config: PlannerConfig, timing: PhaseTiming,
                         a: _PlanArrays, st: float, bound: bool) -> FeasibilityReport:
    """:func:`plan_feasibility` of a plan's samples at ``feasibility.rate_hz`` (start ``st``)."""
    stride = max(1, int(round(config.internal_rate_hz / config.feasibility_rate_hz)))
    idx = np.arange(0, timing.n, stride)
    if idx[-1] != timing.n - 1:
        idx = np.append(idx, timing.n - 1)  # the plan's last sample (at rest) included
    return plan_feasibility(model, config, a.t[idx], a.q[idx], a.qd[idx], a.qdd[idx], st,
                            bound)


def _finish(model: UvmsModel, config: PlannerConfig, bands: BandSplit, timing: PhaseTiming,
            rows: np.ndarray, coords: tuple[str, ...], m: int, nb: int, series: FourierPath,
            polygon: BlendedPolygon | None, a: _PlanArrays, tr_peak: float, tr_rms: float,
            tr_peak_c: FloatArray, tr_rms_c: FloatArray, start_time: float | None,
            damping: _DampingStats, bound: bool, feas: FeasibilityReport | None = None) -> Plan:
    T = config.path_period
    dt, per = timing.dt, timing.per
    end_periodic = timing.n_in + timing.n_periodic  # first lead-out step
    # realizability: the last period of the periodic part
    last = slice(end_periodic - per, end_periodic)
    pos_rms = np.zeros((nb, m))
    pos_peak = np.zeros((nb, m))
    for j in range(nb):
        disp = _periodic_double_integral(a.unreal[j, last], dt)
        pos_rms[j] = np.sqrt(np.mean(disp ** 2, axis=0))
        pos_peak[j] = np.max(np.abs(disp), axis=0)
    dev = a.x_fk - a.x_ref
    for i, c in enumerate(coords):
        if c not in ("x", "y", "z"):
            dev[:, i] = wrap_angle(dev[:, i])
    real = RealizabilityReport(
        config.realizability_policy if config.method != "cmp" else "none",
        bands.names, coords, np.sqrt(np.mean(a.unreal ** 2, axis=1)),
        np.max(np.abs(a.unreal), axis=1), pos_rms, pos_peak,
        np.sqrt(np.mean(dev ** 2, axis=0)), np.max(np.abs(dev), axis=0),
        np.max(np.abs(a.lost), axis=0), np.min(damping.sigma, axis=1), damping.time,
        damping.peak, damping.rms, damping.max_abs)
    st = _start(config, start_time)
    if feas is None:
        feas = _sampled_feasibility(model, config, timing, a, st, bound)
    if config.periods >= 2:
        resid = float(np.max(np.abs(a.q[end_periodic] - a.q[end_periodic - per])))
    else:
        resid = float("nan")
    scaling = TimeScalingReport("none", T, T, ((T, feas.worst[1], feas.worst[0]),),
                                feas.feasible, "time_scaling.mode is none")
    extra = {"truncation_peak_" + c: float(tr_peak_c[i]) for i, c in enumerate(coords)}
    extra.update({"truncation_rms_" + c: float(tr_rms_c[i]) for i, c in enumerate(coords)})
    return Plan(config.method, config, st, T, tuple(model.coordinate_names), a.t, a.q, a.qd,
                a.qdd, a.qddd, coords, a.x_target, a.x_ref, a.raw, a.x_fk, a.xd_fk, a.v_ref,
                series if config.method != "cmp" else None, polygon, bands, a.band_qd,
                a.band_qdd, a.unreal, damping.sigma, real, feas, scaling, tr_peak, tr_rms,
                resid, config.output_rate_hz, extra, timing.n_in * dt, timing.n_out * dt,
                timing.phase())


def infeasibility_line(p: Plan) -> str:
    """One line naming each infeasible phase and its actuators ('' for a feasible plan).

    e.g. ``cmp plan INFEASIBLE (period 24.00 s, reserve 0.80): phase 6.0-36.0 s:
    thruster_1 0, thruster_5 0: thruster_2 1.24, thruster_6 0.91 x limit``; a phase the
    working actuators cannot produce at all says so with its residual (N, N m).
    """
    fe = p.feasibility
    if fe.feasible:
        return ""
    parts = []
    for ph in fe.phases:
        over = [(fe.actuator_names[i], float(ph.peak_rule[i]))
                for i in np.argsort(-ph.peak_rule) if ph.peak_rule[i] > fe.limit_fraction]
        what = ", ".join(f"{a} {v:.2f}" for a, v in over[:4]) + (
            f" (+{len(over) - 4} more)" if len(over) > 4 else "") + (" x limit" if over else "")
        if ph.residual > 1e-6:
            what = (f"the working actuators cannot produce the demand (residual "
                    f"{ph.residual:.3g})" + (f"; {what}" if what else ""))
        if what:
            parts.append(f"phase {ph.name}: {what}")
    return (f"{p.method} plan INFEASIBLE (period {p.period:.2f} s, reserve "
            f"{fe.limit_fraction:.2f}): " + "; ".join(parts))


# Roll/pitch motion (rad) above which a plan whose bands all give roll and pitch zero
# inverse weight has moved them (the planner's own invariant; about 1e-15 in practice).
LEVEL_MOTION_TOL = 1e-9


def level_held(p: Plan) -> bool:
    """Whether the configuration keeps the vehicle level: roll and pitch are no band's resource.

    True when every band gives the ``roll`` and ``pitch`` coordinates zero inverse
    weight (the default subsystems, docs/planner.md item 15): the plan may then not move
    them at all.
    """
    cols = [i for i, c in enumerate(p.coordinate_names) if c in ("roll", "pitch")]
    return bool(cols) and bool(np.all(p.bands.inverse_weights[:, cols] == 0.0))


def _level_check(p: Plan) -> Plan:
    """Check the plan's roll and pitch (``level.*``; warn or refuse).

    Two claims, both checked:

    - where :func:`level_held` (the configuration keeps the vehicle level), the plan does
      not move roll or pitch: their excursion from the first sample stays within
      :data:`LEVEL_MOTION_TOL`;
    - the roll and pitch of the whole plan stay within ``level.max_roll_pitch`` (a plan
      from a tilted initial state holds the tilt: said as such).
    """
    rp = p.q[:, 3:5]
    motion = float(np.max(np.abs(rp - rp[:1]), initial=0.0))
    peak = float(np.max(np.abs(rp), initial=0.0))
    bound = p.config.level_max_angle
    problems = []
    if level_held(p) and motion > LEVEL_MOTION_TOL:
        problems.append(f"the plan moves roll/pitch by {math.degrees(motion):.3g} deg although "
                        "no band may move them (zero inverse weight in every band)")
    if peak > bound:
        what = ("the plan rolls/pitches the vehicle" if motion > LEVEL_MOTION_TOL else
                "the initial state is tilted and the plan holds it at")
        problems.append(f"{what} {math.degrees(peak):.1f} deg, beyond level.max_roll_pitch "
                        f"({math.degrees(bound):.1f} deg)")
    if not problems:
        return p
    msg = "; ".join(problems)
    if p.config.level_policy == "refuse":
        raise PlanningError(msg + " (level.policy: refuse)")
    return replace(p, level_warning=msg)


@blas.single_threaded()
def plan(model: UvmsModel, config: PlannerConfig, q0: ArrayLike | None = None,
         start_time: float | None = None) -> Plan:
    """Plan the configured path from ``q0`` (default ``config.initial_q``).

    With ``time_scaling.mode: auto`` the period ``T = s T0`` is stretched until every
    actuator stays within ``limit_fraction`` of its limit in every phase of the
    availability (``feasibility.faults.*`` / ``worst_bracket``), lead-in and lead-out
    included; bands are re-derived for each trial period (trials without the LP bound,
    one period when no fault is scheduled, else the whole plan; the final plan has all
    periods and the bound). The candidates are the scan grid ``s_i = (1 + scan_step)^i``
    (``i >= 0``, capped at ``max_scale``) and the result is the one the scan-and-bisect
    search gives (docs/planner.md, "Period search"):

    1. find the first feasible grid point ``s_k`` with ``s_(k-1)`` infeasible, by the
       demand model ``peak(s) = a + b / s^2`` (accelerations and quadratic drag scale
       with ``1/T^2``, restoring forces not): a secant in ``u = 1/s^2`` through the two
       measured peaks nearest to the limit predicts the grid index, which is planned
       and measured; the bracket of known (infeasible, feasible) indices shrinks until
       they are adjacent;
    2. bisect ``[s_(k-1), s_k]`` (infeasible, feasible) down to ``tolerance``, as the
       scan did.

    Guarantee: the returned period is feasible (planned and checked), the grid point
    below its bracket and a period within ``tolerance`` below it were planned and are
    infeasible. Not guaranteed: a feasible period below ``s_(k-1)`` that the model does
    not predict (the demand is not monotonic in ``s``: the band split jumps when a
    harmonic crosses a natural frequency); the scan before it planned every grid point
    but could also miss a feasible window narrower than one step. The number of plans
    is ``TimeScalingReport.plans``.
    """
    if config.time_scaling == "none":
        return _level_check(plan_once(model, config, q0, start_time))
    return _auto_period(_PeriodSearch(model, config, q0, start_time))


class _PeriodSearch:
    """The trials of :func:`plan`'s period search and its final plan.

    Trials plan one period unless a fault is scheduled (then the whole plan, kept for
    the final plan), without the LP bound; ``trials`` lists (period, peak, worst
    actuator) in the order planned, ``plans`` counts every plan computed.
    """

    def __init__(self, model: UvmsModel, config: PlannerConfig, q0: ArrayLike | None,
                 start_time: float | None) -> None:
        self.model, self.config, self.q0, self.start_time = model, config, q0, start_time
        self.T0 = config.path_period
        timed = bool(config.fault_times) and config.availability == "scheduled"
        self.search = config if (config.periods == 1 or timed) else replace(config, periods=1)
        self.trials: list[tuple[float, float, str]] = []
        self.planned: dict[float, tuple[_Core, FeasibilityReport]] = {}
        self.results: dict[float, tuple[float, bool]] = {}
        self.plans = 0

    def trial(self, scale: float) -> bool:
        """Whether the period ``scale T0`` is feasible (planned once per scale)."""
        if scale not in self.results:
            self.plans += 1
            cfg = self.search.with_period(self.T0 * scale)
            core = _plan_core(self.model, cfg, self.q0)
            fe = _sampled_feasibility(self.model, cfg, core.timing, core.arrays,
                                      _start(cfg, self.start_time), False)
            self.trials.append((self.T0 * scale, fe.worst[1], fe.worst[0]))
            self.results[scale] = (fe.worst[1], fe.feasible)
            if self.search is self.config:
                self.planned[scale] = (core, fe)
        return self.results[scale][1]

    def final_at(self, scale: float) -> Plan:
        """Return the final plan: the trial's own when it is the whole plan (bound added).

        A trial's motion gets its reports here (:func:`_complete`), with the trial's
        feasibility report, or that report evaluated again with the LP bound.
        """
        got = self.planned.get(scale)
        cfg = self.config.with_period(self.T0 * scale)
        if got is None:
            self.plans += 1
            return plan_once(self.model, cfg, self.q0, self.start_time)
        core, fe = got
        if self.config.bound_lp:
            return _complete(self.model, cfg, core, self.start_time, True)
        return _complete(self.model, cfg, core, self.start_time, False, fe)

    def report(self, p: Plan, scale: float, feasible: bool, reason: str) -> Plan:
        """``p`` with the search's time-scaling report, level-checked."""
        return _level_check(_with_scaling(p, TimeScalingReport(
            "auto", self.T0, self.T0 * scale, tuple(self.trials), feasible, reason,
            self.config.scan_step, self.plans)))


def _auto_period(sr: _PeriodSearch) -> Plan:
    """Run the scan-and-bisect search of :func:`plan` (steps 1 and 2 of its docstring)."""
    config, T0, trials = sr.config, sr.T0, sr.trials
    if sr.trial(1.0):
        final = sr.final_at(1.0)
        return sr.report(final, 1.0, final.feasibility.feasible,
                         f"the requested period is feasible (peak {trials[0][1]:.2f} of the "
                         f"limit, {trials[0][2]})")
    k, hi_k = _grid_bracket(config, sr.trial, sr.results)
    if hi_k is None:
        lo = _grid_scale(config, k)
        final = sr.final_at(lo)
        return sr.report(final, lo, False,
                         f"no feasible period up to time_scaling.max_scale x "
                         f"{config.max_scale:g} (grid of x{1 + config.scan_step:g} steps; peak "
                         f"{final.feasibility.worst[1]:.2f}, {final.feasibility.worst[0]})")
    lo, hi = _grid_scale(config, k), _grid_scale(config, hi_k)
    while (hi - lo) / hi > config.scale_tolerance:
        mid = 0.5 * (lo + hi)
        if sr.trial(mid):
            hi = mid
        else:
            lo = mid
    final = sr.final_at(hi)
    if hi not in sr.planned:
        trials.append((T0 * hi, final.feasibility.worst[1], final.feasibility.worst[0]))
    reason = (f"shortest feasible period on a grid of x{1 + config.scan_step:g} steps "
              f"(grid point {k} infeasible, {hi_k} feasible, found by the demand model "
              f"a + b/T^2), bisected to {config.scale_tolerance:.0%}: {T0 * hi:.2f} s "
              f"(x{hi:.3f}); peak {final.feasibility.worst[1]:.2f} of the limit "
              f"({final.feasibility.worst[0]}) against {trials[0][1]:.2f} ({trials[0][2]}) "
              f"at {T0:g} s")
    return sr.report(final, hi, final.feasibility.feasible, reason)


def _grid_scale(config: PlannerConfig, i: int) -> float:
    """Scale of grid point ``i``: ``min(max_scale, (1 + scan_step)^i)`` (as the scan had it)."""
    return 1.0 if i == 0 else min(config.max_scale, (1.0 + config.scan_step) ** i)


def _grid_bracket(config: PlannerConfig, trial: Callable[[float], bool],
                  results: dict[float, tuple[float, bool]]) -> tuple[int, int | None]:
    """Adjacent grid indices ``(k, k + 1)``: ``k`` infeasible, ``k + 1`` feasible.

    Grid point 0 (the requested period) is known infeasible. The next index is the
    first grid point at or above the period the demand model predicts: a secant of the
    measured peaks in ``u = s^-2`` (``peak = a + b u``) through the two points nearest
    to the limit (with one point, ``a = 0``), clamped strictly inside the known bracket
    of (infeasible, feasible) indices. Where the model has no answer (the peak does not
    fall with ``s`` between those points) the index doubles (no feasible point yet) or
    the bracket is halved. Every index planned is a grid point; every one below the
    returned ``k`` that was planned is infeasible. Returns ``(k, None)`` when the last
    grid point (``max_scale``) is infeasible.
    """
    step = math.log1p(config.scan_step)
    i_max = max(1, math.ceil(math.log(config.max_scale) / step - 1e-9))
    limit = config.limit_fraction
    lo_i, hi_i = 0, None
    while hi_i is None or hi_i - lo_i > 1:
        pts = sorted(((s ** -2, pk) for s, (pk, _) in results.items()),
                     key=lambda x: abs(x[1] - limit))
        s_star = math.nan
        if len(pts) == 1 and pts[0][1] > limit:
            s_star = math.sqrt(pts[0][1] / limit / pts[0][0])
        elif len(pts) >= 2 and pts[0][0] != pts[1][0]:
            (u1, p1), (u2, p2) = pts[0], pts[1]
            b = (p1 - p2) / (u1 - u2)
            u_star = u1 + (limit - p1) / b if b > 0.0 else math.nan
            s_star = u_star ** -0.5 if u_star > 0.0 else math.nan
        top = i_max if hi_i is None else hi_i - 1
        if math.isfinite(s_star):
            i = math.ceil(math.log(max(s_star, 1.0)) / step - 1e-9)
        else:
            i = lo_i + max(1, lo_i) if hi_i is None else (lo_i + hi_i) // 2
        i = min(max(i, lo_i + 1), top)
        if trial(_grid_scale(config, i)):
            hi_i = i
        else:
            lo_i = i
            if i >= i_max:
                return lo_i, None
    return lo_i, hi_i


def _evaluated(model: UvmsModel, p: Plan, start_time: float, bound: bool) -> Plan:
    """``p`` with its feasibility report evaluated again for ``start_time`` (sim s)."""
    idx = np.searchsorted(p.times, p.feasibility.times)
    return replace(p, feasibility=plan_feasibility(
        model, p.config, p.feasibility.times, p.q[idx], p.qd[idx], p.qdd[idx], start_time,
        bound))


def restamp(model: UvmsModel, p: Plan, start_time: float) -> Plan:
    """Return the same motion starting at sim time ``start_time`` (s), reported for it.

    The plan's motion does not depend on its start; the availability phases do (the
    schedule ``feasibility.faults.times`` is in sim time): the feasibility report (LP
    bound as configured) is evaluated again with the schedule placed from the new start,
    and the time-scaling report's ``feasible`` follows it.
    """
    st = float(start_time)
    out = _evaluated(model, p, st, p.config.bound_lp)
    return replace(out, start_time=st, time_scaling=replace(
        p.time_scaling, feasible=out.feasibility.feasible))


def plan_when_ready(model: UvmsModel, config: PlannerConfig, q0: ArrayLike | None,
                    start_time: float, now: Callable[[], float]) -> Plan:
    """:func:`plan` with the start rule of planner_node's ``start_time`` (s).

    ``start_time >= 0``: the plan starts then. ``-1``: it starts when it is ready: the
    availability schedule is placed from the sim time ``now()`` when planning begins
    (the period search sees the faults where they will be), and the finished plan is
    stamped ``now()`` again and its report evaluated for that start (:func:`restamp`),
    so a scheduled fault stays at its sim time (it was placed from sim time 0 and the
    plan then restamped, shifting the schedule by "now").
    """
    if start_time >= 0.0:
        return plan(model, config, q0, start_time=start_time)
    p = plan(model, config, q0, start_time=float(now()))
    return restamp(model, p, float(now()))


def _with_scaling(p: Plan, report: TimeScalingReport) -> Plan:
    return replace(p, time_scaling=report)


def warm_up(model: UvmsModel) -> None:
    """Compile (or load from numba's cache) the planner's kernel with a tiny plan.

    The first compile takes one to three minutes on a loaded 2-core host; later
    processes load the cache in about a second. ``make setup`` should call this.
    """
    cfg = PlannerConfig.from_parameters({"periods": 1, "path.period": 4.0, "harmonics": 3,
                                         "path.size": 0.01,
                                         "internal_rate_hz": 400.0, "output_rate_hz": 10.0,
                                         "initial_q": list(DEFAULT_Q0_FOR(model))})
    plan_once(model, cfg)


def DEFAULT_Q0_FOR(model: UvmsModel) -> FloatArray:  # noqa: N802 - a constant-like helper
    """Return the default initial configuration padded/cut to the model's joints."""
    q = np.zeros(model.dof)
    q[6:] = (list(PlannerConfig().initial_q[6:]) + [0.0] * model.n_joints)[:model.n_joints]
    return q
