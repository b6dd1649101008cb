"""Run metrics as pure numpy functions (no ROS): path error, recovery, motion, limits, power.

Definitions (``docs/report.md`` states them for users):

- **Time-indexed path error** ``e(t) = |p(t) - p_d(t)|``: the end effector's ground-truth
  position against the reference path (the scenario's exact task path) at the *same* time
  (``p_d`` linearly interpolated between its poses), both in ``world_ned`` (m). Samples
  outside the path's time span are not scored.
- **Geometric path distance** ``d(t) = min_s |p(t) - c(s)|``: distance to the nearest point
  of the reference path's polyline, whatever the time (how far off the *shape* the end
  effector is; ``d <= e``).
- **Time to recover** after a fault at ``t_f`` (:func:`settling_time`): ``t_r - t_f`` for
  the first ``t_r >= t_f`` from which the error stays within a *fixed* band for
  ``hold_s``; ``0`` if it never leaves the band, ``None`` if it does not settle.
- **Power**: per actuator the signed mechanical power ``F_i (E^T w)_i`` (Eq. 9's ``E``;
  for a thruster the speed of its mount point along its axis, for a joint its rate), the
  thrusters' actuator-disk (momentum-theory) power, and the effort rate
  ``sum_i (F_i / F_max,i)^2``; energies are their trapezoid integrals.
- **Saturation depth**: peak demand / limit and time shares (:func:`saturation_stats`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


# --- stamps ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class GridGaps:
    """Continuity of a stream's stamps on its control grid.

    Attributes
    ----------
    period_ns : int
        Grid period used (ns): given (the control period), else the median positive stamp
        step, which hides a stream recorded at every other period (its median step is two
        periods): give the period wherever it is known.
    missing : int
        Grid points missing: skipped between consecutive distinct stamps (outliers left
        out), plus ``head`` and ``tail``.
    repeats : int
        Samples whose stamp equals the previous one (lockstep re-publication).
    gap_starts_ns : ndarray
        Stamp (ns) after which each gap begins.
    out_of_order : int
        Samples whose stamp is older than the previous one (outliers left out).
    outliers : int
        Single samples stamped far out of sequence (more than 1.5 periods) on both sides,
        in opposite directions: a stamp in the future or the past among on-time ones.
    """

    period_ns: int
    missing: int
    repeats: int
    gap_starts_ns: IntArray
    out_of_order: int
    outliers: int = 0
    head: int = 0
    tail: int = 0


def _edge_missing(gap_ns: int, period_ns: int) -> int:
    """Grid points missing over ``gap_ns`` at an edge of the run (0 within half a period)."""
    return max(0, int(np.rint(gap_ns / period_ns))) if period_ns > 0 else 0


def grid_gaps(stamps_ns: ArrayLike, period_ns: int | None = None,
              start_ns: int | None = None, end_ns: int | None = None) -> GridGaps:
    """Count missing control periods in a stream of stamps (ns, reception order).

    A step ``s`` between consecutive distinct stamps misses ``round(s / T) - 1`` grid
    points (``T`` the period); steps within half a period of ``T`` miss none. Without
    ``period_ns``, ``T`` is the median forward step. A bad stamp recorded as it came (one
    message from the future or the past) is an outlier, counted and left out: it must not
    halve the grid, nor count the periods up to it and back as lost.

    ``start_ns`` and ``end_ns``: the run's first and last grid instants (the stream
    should have a sample at both). The ``round((first - start_ns) / T)`` points before
    the stream's first stamp (``head``) and the ``round((end_ns - last) / T)`` after its
    last (``tail``) are missing too; without them, losses at the edges are not seen.
    """
    s = np.asarray(stamps_ns, dtype=np.int64)
    if s.size == 0:
        return GridGaps(int(period_ns or 0), 0, 0, np.zeros(0, np.int64), 0)
    if s.size < 2:
        p = int(period_ns or 0)
        head = _edge_missing(int(s[0]) - start_ns, p) if start_ns is not None else 0
        tail = _edge_missing(end_ns - int(s[0]), p) if end_ns is not None else 0
        return GridGaps(p, head + tail, 0, np.zeros(0, np.int64), 0, 0, head, tail)
    steps = np.diff(s)
    if period_ns is None or period_ns <= 0:
        forward = steps[steps > 0]
        period_ns = int(np.median(forward)) if forward.size else 0
    outlier = np.zeros(s.size, bool)
    if period_ns > 0 and s.size >= 3:
        far = np.abs(steps) > 1.5 * period_ns
        outlier[1:-1] = far[:-1] & far[1:] & (np.sign(steps[:-1]) != np.sign(steps[1:]))
        s = s[~outlier]
        steps = np.diff(s)
    repeats = int(np.count_nonzero(steps == 0))
    backwards = int(np.count_nonzero(steps < 0))
    n_outliers = int(np.count_nonzero(outlier))
    if period_ns <= 0:
        return GridGaps(0, 0, repeats, np.zeros(0, np.int64), backwards, n_outliers)
    n_steps = np.rint(steps / period_ns).astype(np.int64)
    gap = (steps > 0) & (n_steps > 1)
    missing = int(np.sum(n_steps[gap] - 1))
    head = _edge_missing(int(s.min()) - start_ns, period_ns) if start_ns is not None else 0
    tail = _edge_missing(end_ns - int(s.max()), period_ns) if end_ns is not None else 0
    return GridGaps(int(period_ns), missing + head + tail, repeats, s[:-1][gap], backwards,
                    n_outliers, head, tail)


# --- end-effector path error --------------------------------------------------------------
def interpolate_path(
    path_t: ArrayLike, path_p: ArrayLike, t: ArrayLike, hold_end: bool = False
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Return the desired positions ``p_d(t)`` (linear in time) and the mask of scored samples.

    ``path_t`` (M,) absolute sim times (s, non-decreasing), ``path_p`` (M, 3) positions;
    samples before ``path_t[0]`` are masked out (NaN rows), and so are those after
    ``path_t[-1]`` unless ``hold_end``: then the path's last pose is their desired
    position (the allocator holds a plan's last setpoint; a stop's end pose is where the
    vehicle has to stay).
    """
    pt = np.asarray(path_t, dtype=np.float64)
    pp = np.asarray(path_p, dtype=np.float64).reshape(-1, 3)
    tt = np.asarray(t, dtype=np.float64)
    inside = (tt >= pt[0] - 1e-9) & (hold_end | (tt <= pt[-1] + 1e-9))
    pd = np.full((tt.size, 3), np.nan)
    for k in range(3):
        pd[inside, k] = np.interp(tt[inside], pt, pp[:, k])
    return pd, inside


def distance_to_polyline(points: ArrayLike, vertices: ArrayLike) -> FloatArray:
    """Return the distance (m) of each point (N, 3) to the polyline through ``vertices`` (M, 3).

    Per point and segment ``A -> A + D``: ``s = clip((P - A) . D / (D . D), 0, 1)`` (``s =
    0`` for a zero-length segment), the distance that of ``R = (P - A) - s D``; the least
    over the segments. Compiled (:func:`_polyline_distances`): segments in chunks of
    :data:`_CHUNK`, a chunk whose bounding box is farther from the point than the nearest
    segment found so far (by more than 1 nm, far beyond any rounding) is not evaluated,
    which cannot change the least value. A NaN point or vertex gives NaN.
    """
    P = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    V = np.ascontiguousarray(np.asarray(vertices, dtype=np.float64).reshape(-1, 3))
    if V.shape[0] == 1:
        return np.linalg.norm(P - V[0], axis=1)
    return _polyline_distances(P, V, _CHUNK)


_CHUNK = 32  # segments per bounding box of distance_to_polyline


def _jit(fn):  # type: ignore[no-untyped-def]
    import numba

    return numba.njit(cache=True, nogil=True)(fn)  # strict IEEE: no fast-math


@_jit
def _segment_r2(P: FloatArray, V: FloatArray, i: int, j: int) -> float:
    """Squared distance of point ``i`` to segment ``j`` (see :func:`distance_to_polyline`)."""
    x0, x1, x2 = P[i, 0] - V[j, 0], P[i, 1] - V[j, 1], P[i, 2] - V[j, 2]
    d0, d1, d2 = V[j + 1, 0] - V[j, 0], V[j + 1, 1] - V[j, 1], V[j + 1, 2] - V[j, 2]
    # Dot products summed (first + third) + second: as numpy's einsum sums a 3-vector
    # with two SIMD lanes, so the values are those of the earlier einsum implementation.
    dd = (d0 * d0 + d2 * d2) + d1 * d1
    s = 0.0
    if dd > 0.0:
        s = ((x0 * d0 + x2 * d2) + x1 * d1) / dd
        s = 0.0 if s < 0.0 else s  # np.clip: NaN stays NaN
        s = 1.0 if s > 1.0 else s
    r0, r1, r2 = x0 - s * d0, x1 - s * d1, x2 - s * d2
    return (r0 * r0 + r2 * r2) + r1 * r1


@_jit
def _polyline_distances(P: FloatArray, V: FloatArray, chunk: int) -> FloatArray:
    """:func:`distance_to_polyline` of ``P`` (N, 3) to ``V`` (M >= 2, 3), compiled."""
    n, m = P.shape[0], V.shape[0] - 1
    nc = (m + chunk - 1) // chunk
    lo, hi = np.empty((nc, 3)), np.empty((nc, 3))
    for c in range(nc):
        for k in range(3):
            seg = V[c * chunk:min((c + 1) * chunk, m) + 1, k]
            if np.all(np.isfinite(seg)):
                lo[c, k], hi[c, k] = seg.min(), seg.max()
            else:  # a NaN or infinite vertex: the chunk is always evaluated
                lo[c, k], hi[c, k] = -np.inf, np.inf
    out = np.empty(n)
    start = 0  # the previous point's nearest chunk first: the bound prunes more
    for i in range(n):
        best, nan, first = np.inf, False, start
        for step in range(nc):
            c = (first + step) % nc
            g = 0.0
            for k in range(3):
                below, above = lo[c, k] - P[i, k], P[i, k] - hi[c, k]
                gap = below if below > above else above
                if gap > 0.0:
                    g += gap * gap
            if best < np.inf and np.sqrt(g) > (np.sqrt(best) + 1e-9) * (1.0 + 1e-9):
                continue
            for j in range(c * chunk, min((c + 1) * chunk, m)):
                r2 = _segment_r2(P, V, i, j)
                if r2 != r2:
                    nan = True
                elif r2 < best:
                    best, start = r2, c
        out[i] = np.nan if nan else np.sqrt(best)
    return out


def rms(x: ArrayLike) -> float | None:
    """Root mean square of the finite values, ``None`` if there are none."""
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else None


def maximum(x: ArrayLike) -> float | None:
    """Largest finite value, ``None`` if there are none."""
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.max(a)) if a.size else None


# --- vehicle motion ---------------------------------------------------------------------------
def rotations_zyx(eta: ArrayLike) -> FloatArray:
    """Return ``R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll)`` (N, 3, 3) of poses ``eta`` (N, 6)."""
    e = np.asarray(eta, dtype=np.float64).reshape(-1, 6)
    cr, sr = np.cos(e[:, 3]), np.sin(e[:, 3])
    cp, sp = np.cos(e[:, 4]), np.sin(e[:, 4])
    cy, sy = np.cos(e[:, 5]), np.sin(e[:, 5])
    R = np.empty((e.shape[0], 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = -sy * cr + cy * sp * sr
    R[:, 0, 2] = sy * sr + cy * cr * sp
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = cy * cr + sr * sp * sy
    R[:, 1, 2] = -cy * sr + sp * sy * cr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R


def path_length(positions: ArrayLike) -> float:
    """Length (m) of the polyline through positions (N, 3)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if p.shape[0] < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def world_velocity(eta: ArrayLike, nu: ArrayLike) -> FloatArray:
    """World (NED) velocity (N, 3) of the body origin: ``R(eta) [u, v, w]`` (m/s)."""
    n = np.asarray(nu, dtype=np.float64).reshape(-1, 6)
    return np.einsum('nij,nj->ni', rotations_zyx(eta), n[:, :3])


def peak_acceleration(t: ArrayLike, eta: ArrayLike, nu: ArrayLike) -> float | None:
    """Return max |d/dt (R v)| (m/s^2): world acceleration of the body origin.

    Central differences (``numpy.gradient``) of the NED velocity ``R(eta) [u, v, w]``.
    """
    tt = np.asarray(t, dtype=np.float64)
    if tt.size < 3:
        return None
    a = np.gradient(world_velocity(eta, nu), tt, axis=0)
    return maximum(np.linalg.norm(a, axis=1))


# --- actuators -------------------------------------------------------------------------------
@dataclass(frozen=True)
class LimitStats:
    """Per-actuator use of the limits over a stream of efforts (N, p)."""

    peak_abs: FloatArray  # max |F| (N or N m)
    fraction_at_limit: FloatArray  # share of samples within tol of a limit
    violations: IntArray  # samples beyond a limit by more than eps, or non-finite


def limit_stats(
    effort: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    *,
    at_limit_frac: float = 1e-3,
    violation_frac: float = 1e-9,
) -> LimitStats:
    """Return peak, time at a limit and violations of efforts against ``[lower, upper]``.

    A sample is *at* a limit when it is within ``at_limit_frac`` of the range of it, a
    *violation* when it lies beyond it by more than ``violation_frac`` of the range
    (rounding) or is not finite.
    """
    F = np.asarray(effort, dtype=np.float64)
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    span = hi - lo
    finite = np.isfinite(F)
    Ff = np.where(finite, F, 0.0)
    at = finite & ((Ff >= hi - at_limit_frac * span) | (Ff <= lo + at_limit_frac * span))
    beyond = (Ff > hi + violation_frac * span) | (Ff < lo - violation_frac * span)
    n = max(F.shape[0], 1)
    peak = np.max(np.abs(Ff), axis=0) if F.shape[0] else np.zeros(F.shape[1])
    return LimitStats(
        peak_abs=np.asarray(peak, dtype=np.float64),
        fraction_at_limit=at.sum(axis=0) / n,
        violations=(beyond | ~finite).sum(axis=0).astype(np.int64),
    )


def actuator_velocities(E: ArrayLike, w: ArrayLike) -> FloatArray:
    """Return ``E^T w`` (N, p): thruster axial mount-point speeds (m/s), joint rates (rad/s)."""
    return np.asarray(w, dtype=np.float64) @ np.asarray(E, dtype=np.float64)


def cumulative_energy(t: ArrayLike, power: ArrayLike) -> FloatArray:
    """Return the running integral of power (J), trapezoid rule, starting at 0."""
    tt = np.asarray(t, dtype=np.float64)
    P = np.asarray(power, dtype=np.float64)
    if tt.size == 0:
        return np.zeros(0)
    inc = 0.5 * (P[1:] + P[:-1]) * np.diff(tt)
    return np.concatenate([[0.0], np.cumsum(inc)])


def zero_runs(t: ArrayLike, effort: ArrayLike, min_samples: int = 10) -> list[tuple[int, float]]:
    """Return ``(actuator index, time)`` where an actuator's effort becomes exactly 0 and stays.

    A fault shows as an applied effort of exactly 0.0 (the plant produces nothing) for at
    least ``min_samples`` consecutive samples after a non-zero sample (so a thruster that
    merely starts at rest is not a fault).
    """
    tt = np.asarray(t, dtype=np.float64)
    F = np.asarray(effort, dtype=np.float64)
    found: list[tuple[int, float]] = []
    for j in range(F.shape[1]):
        zero = F[:, j] == 0.0
        k = 1
        while k < zero.size:
            if zero[k] and not zero[k - 1]:
                end = k
                while end < zero.size and zero[end]:
                    end += 1
                if end - k >= min_samples:
                    found.append((j, float(tt[k])))
                k = end
            else:
                k += 1
    return sorted(found, key=lambda x: (x[1], x[0]))


# --- power and energy as paid ----------------------------------------------------------------
def actuator_power(E: ArrayLike, effort: ArrayLike, w: ArrayLike) -> FloatArray:
    """Return the signed mechanical power of each actuator ``F_i (E^T w)_i`` (N, p) in W.

    Positive: the actuator does work on the system; negative: the system does work on it
    (braking). ``effort`` (N, p) N / N m, ``w`` (N, 6+n), ``E`` (6+n, p) (Eq. 9).
    """
    return np.asarray(effort, dtype=np.float64) * actuator_velocities(E, w)


def actuator_disk_power(
    thrust: ArrayLike, advance_speed: ArrayLike, rho: float, diameter: ArrayLike
) -> FloatArray:
    """Return the ideal (momentum-theory) power of thrusters (W), elementwise.

    Rankine-Froude actuator disk of area ``A = pi D^2 / 4`` giving thrust ``|T|`` while
    advancing at ``V`` (m/s) along the direction of its thrust (``V > 0``: the inflow
    enters from ahead, the usual propulsive state)::

        v_i = -V / 2 + sqrt(V^2 / 4 + |T| / (2 rho A))       induced velocity (m/s)
        P   = |T| (V + v_i) = |T| (V / 2 + sqrt(V^2 / 4 + |T| / (2 rho A)))

    At ``V = 0`` (bollard) ``P = |T|^{3/2} / sqrt(2 rho A)``. ``P >= 0`` always: it is the
    kinetic energy put into the jet per unit time plus the useful work ``|T| V``, a lower
    bound of an *open* propeller's shaft power (figure of merit <= 1). A ducted thruster
    can pay less (:func:`ducted_disk_power`, 0.71x at ``V = 0``). For ``V < 0`` the
    formula is the momentum-theory continuation (an estimate: the windmill and vortex-ring
    states are outside momentum theory).
    """
    T = np.abs(np.asarray(thrust, dtype=np.float64))
    V = np.asarray(advance_speed, dtype=np.float64)
    area = np.pi * np.asarray(diameter, dtype=np.float64) ** 2 / 4.0
    return T * (0.5 * V + np.sqrt(0.25 * V * V + T / (2.0 * rho * area)))


def ducted_disk_power(
    thrust: ArrayLike, advance_speed: ArrayLike, rho: float, diameter: ArrayLike
) -> FloatArray:
    """Return the ideal power of ducted thrusters (W), elementwise: the lower bound of a duct.

    Momentum theory of an ideal duct whose exit area equals the disk area ``A`` (no wake
    contraction; the duct carries part of the thrust): the jet leaves at ``V_j`` with
    ``|T| = rho A V_j (V_j - V)`` and the power is the jet's kinetic energy flux::

        V_j = V / 2 + sqrt(V^2 / 4 + |T| / (rho A))
        P   = rho A V_j (V_j^2 - V^2) / 2 = |T| (V + V_j) / 2

    At ``V = 0``: ``P = |T|^{3/2} / sqrt(4 rho A)``, ``1 / sqrt(2)`` (0.71) of the open
    actuator disk's :func:`actuator_disk_power`: a ducted thruster can pay less than the
    open disk's "lower bound", so for ducted thrusters this is the bound.
    """
    T = np.abs(np.asarray(thrust, dtype=np.float64))
    V = np.asarray(advance_speed, dtype=np.float64)
    area = np.pi * np.asarray(diameter, dtype=np.float64) ** 2 / 4.0
    vj = 0.5 * V + np.sqrt(0.25 * V * V + T / (rho * area))
    return 0.5 * T * (V + vj)


def thruster_advance_speed(
    thrust: ArrayLike, axial_speed: ArrayLike
) -> FloatArray:
    """Return ``V = sign(T) d_i . v_i`` (m/s): the speed along the thrust's own direction.

    ``axial_speed`` is ``(E^T w)_i``, the mount point's speed along the thruster axis
    ``d_i``; a reversed thrust pushes along ``-d_i``, so its advance speed flips sign.
    """
    T = np.asarray(thrust, dtype=np.float64)
    return np.where(T < 0.0, -1.0, 1.0) * np.asarray(axial_speed, dtype=np.float64)


def effort_index_rate(effort: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
    """Return ``sum_i (F_i / F_max,i)^2`` (N,), dimensionless; ``F_max,i`` the limit on F's side.

    Its time integral (s) is the model-free effort index of ``docs/report.md``.
    """
    F = np.asarray(effort, dtype=np.float64)
    lo = np.abs(np.asarray(lower, dtype=np.float64))
    hi = np.abs(np.asarray(upper, dtype=np.float64))
    limit = np.where(F < 0.0, lo, hi)
    return np.sum((F / limit) ** 2, axis=1)


def integral(t: ArrayLike, rate: ArrayLike) -> float:
    """Trapezoid integral of ``rate`` over ``t`` (0 for fewer than two samples)."""
    e = cumulative_energy(t, rate)
    return float(e[-1]) if e.size else 0.0


# --- saturation depth ------------------------------------------------------------------------
@dataclass(frozen=True)
class SaturationStats:
    """Per actuator: how deep into saturation a run goes (see :func:`saturation_stats`)."""

    peak_demand_ratio: FloatArray  # max_t F_dem / limit on its side (-); nan: no demand
    time_demand_beyond: FloatArray  # share of demand samples with |F_dem| > limit
    time_applied_at_limit: FloatArray  # share of applied samples within the band of a limit


def limit_ratio(effort: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
    """Return ``F / F_max`` on F's side (>= 0): ``F / upper`` if ``F >= 0``, else ``F / lower``."""
    F = np.asarray(effort, dtype=np.float64)
    lo = np.abs(np.asarray(lower, dtype=np.float64))
    hi = np.abs(np.asarray(upper, dtype=np.float64))
    return np.where(F < 0.0, -F / lo, F / hi)


def saturation_stats(
    lower: ArrayLike,
    upper: ArrayLike,
    *,
    demand: ArrayLike | None = None,
    applied: ArrayLike | None = None,
    band: float = 0.02,
) -> SaturationStats:
    """Return the saturation depth of a run.

    Parameters
    ----------
    lower, upper : array_like (p,)
        Actuator limits (N, N m).
    demand : array_like (N, p), optional
        What the allocation asked for before clipping.
    applied : array_like (M, p), optional
        What the actuators produced.
    band : float
        An applied effort is *at a limit* when ``|F| >= (1 - band) F_max`` on its side.
    """
    lo = np.asarray(lower, dtype=np.float64)
    p = lo.size
    nan = np.full(p, np.nan)
    peak, beyond, at = nan.copy(), nan.copy(), nan.copy()
    if demand is not None and np.asarray(demand).shape[0]:
        r = limit_ratio(demand, lower, upper)
        finite = np.isfinite(r)
        peak = np.max(np.where(finite, r, -np.inf), axis=0)
        peak = np.where(np.isfinite(peak), peak, np.nan)
        beyond = np.sum(finite & (r > 1.0 + 1e-12), axis=0) / r.shape[0]
    if applied is not None and np.asarray(applied).shape[0]:
        r = limit_ratio(applied, lower, upper)
        at = np.sum(np.isfinite(r) & (r >= 1.0 - band), axis=0) / r.shape[0]
    return SaturationStats(peak, beyond, at)


# --- recovery against a fixed band -----------------------------------------------------------
def settling_time(
    t: ArrayLike,
    err: ArrayLike,
    t_fault: float,
    band: float,
    t_end: float | None = None,
    *,
    hold_s: float = 1.0,
) -> tuple[float | None, float | None]:
    """Return ``(time to recover, peak error)`` after ``t_fault`` against a fixed band.

    The recovery time is ``t_r - t_fault`` for the first sample ``t_r >= t_fault`` from
    which ``err <= band`` holds for ``hold_s`` (without a sample above it); ``0`` if
    ``err`` never exceeds the band in ``[t_fault, t_end]``; ``None`` if it does not settle
    before ``t_end`` (default: the last sample) or there is no sample.
    """
    tt = np.asarray(t, dtype=np.float64)
    ee = np.asarray(err, dtype=np.float64)
    end = float(tt[-1]) if t_end is None else float(t_end)
    sel = (tt >= t_fault) & (tt <= end) & np.isfinite(ee)
    ts, es = tt[sel], ee[sel]
    if ts.size == 0:
        return None, None
    peak = float(es.max())
    above = np.flatnonzero(es > band)
    if above.size == 0:
        return 0.0, peak
    for k in range(above.size):
        start = above[k] + 1
        if start >= ts.size:
            break
        t_start = ts[start]
        t_next = ts[above[k + 1]] if k + 1 < above.size else np.inf
        if t_next - t_start >= hold_s and t_start + hold_s <= end + 1e-12:
            return float(t_start - t_fault), peak
    return None, peak


def wrap_angle(a: ArrayLike) -> FloatArray:
    """Wrap angles (rad) to ``[-pi, pi)`` (:func:`uvms_model.angles.wrap_angle`)."""
    from uvms_model.angles import wrap_angle as wrap

    return np.asarray(wrap(np.asarray(a, dtype=np.float64)), dtype=np.float64)
