"""Dynamic feasibility of a plan: the actuator efforts it needs, phase by phase.

Along the plan the generalized forces come from the model's inverse dynamics (Eq. 8:
``tau = M wdot + C w + D w + G`` with ``w = B^-1 qdot``, ``wdot = B^-1 (qddot - Bdot w)``,
Eqs. 11-12). The plan is split into *phases*, the intervals between changes of the
actuator availability (the scenario's faults, ``feasibility.faults.*``), and each phase is
allocated with the actuators it has:

- an actuator at efficiency ``e`` produces ``e`` times its command and keeps its command
  limits, i.e. its column of ``E`` is scaled by ``e`` (``E_eff = E diag(e)``; ``e = 0``:
  failed). The plant applies the same semantics (project-wide decision, docs/planner.md);
- the *rule* is the allocator's own one inside the limits, the minimum-norm allocation
  ``F = Gamma E_eff^T (E_eff Gamma E_eff^T)^-1 tau`` with ``Gamma = diag(psi)``,
  ``psi_i = 1`` for a working and 0 for a failed actuator (Eqs. 14-15; ``eta F = c`` is
  ``E F = M B^-1 c``, so the minimum-norm solution in ``eta`` is that of ``E``);
- the *bound* is an independent min-max linear programme per sample:
  ``min t`` s.t. ``E_eff F = tau``, ``-t |F_min,i| <= F_i <= t F_max,i``: no allocator can
  need less of its most loaded actuator than ``t``. It is solved in closed form per
  block of ``E_eff`` with a null space of dimension 0 or 1 (every block of the paper's
  vehicle, healthy or not), by scipy's HiGHS otherwise (:func:`minmax_bound`). Where
  the allocation is unique (as many working actuators as rows in each block, e.g.
  thrusters 1 and 5 failed) the rule and the bound agree; elsewhere the bound is lower
  or equal.

The demand can include a model-error ensemble (the worst over perturbed copies of the
model) and the lead a lag-compensating controller commands (``tau + T_c dtau/dt``, the
actuators' first-order time constant per row). The joints have one actuator each, so
their torques are exactly the joint rows of ``tau``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

from uvms_model import UvmsModel
from uvms_planner import blas, kernel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Phase:
    """An interval of constant actuator availability (plan time, s)."""

    name: str
    start: float
    end: float
    efficiency: FloatArray  # (p,) 0 = failed, 1 = healthy


@dataclass(frozen=True)
class PhaseReport:
    """Demand of one phase.

    Attributes
    ----------
    name : str
        e.g. ``0.0-6.0 s: all healthy`` or ``6.0-40.1 s: thruster_1 0, thruster_5 0``.
    start, end : float
        Plan time (s).
    efficiency : (p,) array
    peak_rule : (p,) array
        Peak demand per actuator by the allocator's rule (fraction of the limit on its
        side; ensemble worst and lag lead included when configured).
    peak_bound : float
        Peak over the phase of the per-sample min-max bound (LP, nominal model, same
        ``tau``); NaN when the LP was not evaluated.
    bound_demand : (p,) array
        Per actuator, the peak of the LP solution's demand (one optimal allocation; not
        unique); NaN when not evaluated.
    residual : float
        Peak of ``|E_eff F - tau|`` (N, N m): > 0 when the working actuators cannot
        produce ``tau`` at all (the phase is infeasible whatever the limits).
    """

    name: str
    start: float
    end: float
    efficiency: FloatArray
    peak_rule: FloatArray
    peak_bound: float
    bound_demand: FloatArray
    residual: float


@dataclass(frozen=True)
class FeasibilityReport:
    """Actuator demand of a plan.

    Attributes
    ----------
    actuator_names : tuple of str
    times : (K,) array
        Plan times of the evaluated samples (s).
    tau : (K, 6+n) array
        Generalized forces (N, N m; body frame for the vehicle), nominal model.
    efforts : (K, p) array
        Efforts by the rule in each sample's phase (N, N m), nominal model (with
        overlapping phases, ``worst_bracket``, the last phase's).
    demand : (K, p) array
        Worst (ensemble; overlapping phases) effort as a fraction of the limit on its side
        (1 = at the limit).
    peak_fraction : (p,) array
        Peak of ``demand`` per actuator over the whole plan.
    time_beyond_limit, time_beyond_fraction : (p,) arrays
        Time (s) with ``demand > 1`` and ``> limit_fraction``.
    limit_fraction : float
    phases : tuple of PhaseReport
    bound : (K,) array
        Per-sample min-max bound (LP); NaN where not evaluated.
    """

    actuator_names: tuple[str, ...]
    times: FloatArray
    tau: FloatArray
    efforts: FloatArray
    demand: FloatArray
    peak_fraction: FloatArray
    time_beyond_limit: FloatArray
    time_beyond_fraction: FloatArray
    limit_fraction: float
    phases: tuple[PhaseReport, ...] = ()
    bound: FloatArray | None = None

    @property
    def worst(self) -> tuple[str, float]:
        """The actuator with the highest peak demand and that peak."""
        i = int(np.argmax(self.peak_fraction))
        return self.actuator_names[i], float(self.peak_fraction[i])

    @property
    def unreachable(self) -> bool:
        """Whether some phase cannot produce ``tau`` with its working actuators."""
        return any(ph.residual > 1e-6 for ph in self.phases)

    @property
    def feasible(self) -> bool:
        """Every actuator within ``limit_fraction`` of its limit in every phase."""
        return bool(np.all(self.peak_fraction <= self.limit_fraction)) and not self.unreachable


# --- availability ----------------------------------------------------------------------------
def bracket_pairs(n_thrusters: int) -> list[tuple[int, int]]:
    """Thruster index pairs ``(k, k + n/2)`` that share a bracket (uvms.yaml: k and k+4).

    The model file has no bracket field; its layout comment (bracket k holds thrusters k
    and k+4) is the convention for any even number of thrusters.
    """
    if n_thrusters % 2:
        raise ValueError(f"feasibility.availability: worst_bracket needs an even number of "
                         f"thrusters (k and k + n/2 share a bracket), the model has "
                         f"{n_thrusters}")
    h = n_thrusters // 2
    return [(k, k + h) for k in range(h)]


def availability_phases(actuator_names: Sequence[str], n_thrusters: int, duration: float,
                        fault_times: Sequence[float], fault_actuators: Sequence[str],
                        fault_efficiencies: Sequence[float], start_time: float = 0.0,
                        mode: str = "scheduled") -> list[Phase]:
    """Phases of constant availability over plan time ``[0, duration]`` (s).

    ``scheduled``: the schedule ``(time (sim s), actuator, efficiency)`` applied in time
    order from all healthy; an entry at or before ``start_time`` holds from the plan's
    start. ``worst_bracket``: one phase per bracket, each the whole plan without that
    bracket (the schedule is not used): a plan feasible in all of them survives the loss
    of any one bracket at any time.
    """
    names = list(actuator_names)
    p = len(names)
    if mode == "worst_bracket":
        out = []
        for a, b in bracket_pairs(n_thrusters):
            e = np.ones(p)
            e[[a, b]] = 0.0
            out.append(Phase(f"0-{duration:.1f} s: without bracket {a + 1} ({names[a]}, "
                             f"{names[b]})", 0.0, duration, e))
        return out
    e = np.ones(p)
    events = sorted(zip((float(t) - start_time for t in fault_times), fault_actuators,
                        (float(v) for v in fault_efficiencies), strict=True),
                    key=lambda x: x[0])
    cuts: list[tuple[float, FloatArray]] = []
    for t, name, value in events:
        e = e.copy()
        e[names.index(name)] = value
        t = max(0.0, t)
        if t >= duration:
            break
        if cuts and abs(cuts[-1][0] - t) < 1e-12:
            cuts[-1] = (t, e)
        else:
            cuts.append((t, e))
    starts = [(0.0, np.ones(p))] + cuts
    if len(starts) > 1 and starts[1][0] == 0.0:
        starts = starts[1:]
    phases = []
    for i, (t0, eff) in enumerate(starts):
        t1 = starts[i + 1][0] if i + 1 < len(starts) else duration
        bad = [f"{names[j]} {eff[j]:g}" for j in range(p) if eff[j] != 1.0]
        phases.append(Phase(f"{t0:.1f}-{t1:.1f} s: {', '.join(bad) or 'all healthy'}", t0, t1,
                            eff))
    return phases


# --- allocation -----------------------------------------------------------------------------
def allocate_min_norm(E: FloatArray, efficiency: FloatArray, tau: FloatArray
                      ) -> tuple[FloatArray, FloatArray]:
    """Allocate rows of ``tau`` (K, 6+n) by the allocator's rule inside the limits (Eqs. 14-15).

    ``F = Gamma E_eff^T (E_eff Gamma E_eff^T)^+ tau`` (Eq. 15 on ``tau = E F``, Eq. 9),
    ``E_eff = E diag(e)``,
    ``Gamma = diag(psi)``, ``psi_i = 1`` if ``e_i > 0`` else 0. Returns the efforts
    ``(K, p)`` (N, N m: commands, before the efficiency) and the residual
    ``|E_eff F - tau|`` per sample (0 when the working actuators span ``tau``).
    """
    e = np.asarray(efficiency, dtype=np.float64)
    ee = E * e
    psi = (e > 0.0).astype(np.float64)
    a = ee * psi
    pinv = psi[:, None] * ee.T @ np.linalg.pinv(a @ ee.T)
    F = tau @ pinv.T
    res = np.linalg.norm(F @ ee.T - tau, axis=1)
    return np.asarray(F), np.asarray(res)



# --- the min-max bound --------------------------------------------------------------------
# Relative size below which an entry of E_eff, a singular value or a null-space component
# counts as zero in the structure detection (E's entries are O(1) lever arms and cosines;
# the model's "-0." entries are 1e-17 round-off of r x d).
_STRUCT_TOL = 1e-12
# Least-squares residual above which a block's tau is out of its range (infeasible), as a
# fraction of max(1, |tau_block|) (N, N m).
_RANGE_TOL = 1e-9


@dataclass(frozen=True)
class _Block:
    """One independent block of ``E_eff``: ``rows`` x working ``cols``, null space ``null``.

    ``pinv`` (c, r) gives the minimum-norm particular solution, ``null`` (c, d) an
    orthonormal basis of the null space (d = 0 or 1 for the closed form).
    """

    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    ee: FloatArray
    pinv: FloatArray
    null: FloatArray


def _blocks(ee: FloatArray, working: NDArray[np.bool_]) -> tuple[list[_Block],
                                                                 NDArray[np.int64]]:
    """Split ``E_eff`` into independent blocks (connected components rows <-> columns).

    Returns the blocks (rows with at least one working actuator) and the rows no working
    actuator reaches.
    """
    dof, p = ee.shape
    scale = float(np.max(np.abs(ee), initial=0.0))
    nz = (np.abs(ee) > _STRUCT_TOL * scale) & working[None, :] if scale > 0 else (
        np.zeros_like(ee, dtype=bool))
    seen_r = np.zeros(dof, bool)
    blocks: list[_Block] = []
    for r0 in range(dof):
        if seen_r[r0] or not nz[r0].any():
            continue
        rows = np.zeros(dof, bool)
        cols = np.zeros(p, bool)
        rows[r0] = True
        while True:  # grow the component until it closes
            c_new = nz[rows].any(axis=0) | cols
            r_new = nz[:, c_new].any(axis=1) | rows
            if c_new.sum() == cols.sum() and r_new.sum() == rows.sum():
                break
            rows, cols = r_new, c_new
        seen_r |= rows
        ri, ci = np.flatnonzero(rows), np.flatnonzero(cols)
        sub = ee[np.ix_(ri, ci)]
        u, sv, vt = np.linalg.svd(sub)
        rank = int(np.sum(sv > _STRUCT_TOL * max(float(sv[0]), 1e-300)))
        pinv = (vt[:rank].T / sv[:rank]) @ u[:, :rank].T
        blocks.append(_Block(ri.astype(np.int64), ci.astype(np.int64), sub, pinv,
                             np.ascontiguousarray(vt[rank:].T)))
    dead = np.flatnonzero(~seen_r).astype(np.int64)
    return blocks, dead


def _block_minmax_1d(fp: FloatArray, n: FloatArray, lo: FloatArray, hi: FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
    """``min_alpha max_i`` demand of ``F = fp + alpha n`` (K samples), exact.

    The demand of actuator ``i`` is ``max(F_i / hi_i, -F_i / |lo_i|)``: two lines in
    ``alpha`` per actuator, slopes ``n_i / hi_i`` and ``-n_i / |lo_i|`` (the same for
    every sample), intercepts ``fp_i / hi_i``, ``-fp_i / |lo_i|``. The minimum of the
    upper envelope ``max_j (s_j alpha + b_j)`` is, by LP duality (the dual's vertices
    have one multiplier on a flat line or two on lines of opposite slope), the largest of
    ``b_j`` over flat lines and of ``(s_j b_l - s_l b_j) / (s_j - s_l)`` over pairs
    ``s_j > 0 > s_l``, reached at the best pair's crossing ``alpha = (b_l - b_j) /
    (s_j - s_l)``. Returns ``t`` (K,) and that ``alpha`` (K,).
    """
    s = np.concatenate([n / hi, -n / np.abs(lo)])
    b = np.concatenate([fp / hi, -fp / np.abs(lo)], axis=1)  # (K, 2c)
    flat = np.abs(n) <= _STRUCT_TOL * float(np.max(np.abs(n)))
    flat2 = np.concatenate([flat, flat])
    pos = np.flatnonzero((s > 0.0) & ~flat2)
    neg = np.flatnonzero((s < 0.0) & ~flat2)
    jj, ll = np.repeat(pos, neg.size), np.tile(neg, pos.size)
    sj, sl = s[jj], s[ll]
    cross = (b[:, ll] * sj - b[:, jj] * sl) / (sj - sl)  # (K, pairs)
    best = np.argmax(cross, axis=1)
    rows = np.arange(fp.shape[0])
    t = cross[rows, best]
    alpha = (b[rows, ll[best]] - b[rows, jj[best]]) / (sj[best] - sl[best])
    if flat2.any():
        t = np.maximum(t, b[:, flat2].max(axis=1))
    return t, alpha


def minmax_bound(E: FloatArray, efficiency: FloatArray, lo: FloatArray, hi: FloatArray,
                 tau: FloatArray, method: str = "auto") -> tuple[FloatArray, FloatArray]:
    """Per-sample min-max demand: no allocation needs less of its most loaded actuator.

    The LP ``min t`` s.t. ``E_eff F = tau`` (Eq. 9), ``-t |lo_i| <= F_i <= t hi_i``, failed
    actuators (``e_i = 0``) fixed at 0, for every row of ``tau`` (K, 6+n) (N, N m).

    ``E_eff = E diag(e)`` separates into independent blocks (rows and working columns
    connected by nonzero entries, detected from ``E_eff``: for the paper's vehicle the
    horizontal thrusters on X, Y, N, the vertical ones on Z, K, M, one joint per joint
    row). The LP separates with them, ``t = max_b t_b``, and each block is solved by
    the path its null-space dimension ``d`` allows: in closed form for ``d <= 1``
    (:func:`_closed_form_block`), else (or with ``method="highs"``) by scipy's HiGHS per
    sample (the general path; also the closed form's test oracle).

    A block whose ``tau_b`` is out of the range of its working columns (least-squares
    residual above ``1e-9 max(1, |tau_b|)``), or a row no working actuator reaches with
    ``tau != 0`` there, makes the sample infeasible.

    Parameters
    ----------
    E : (6+n, p) array
        Actuator matrix (Eq. 9).
    efficiency : (p,) array
        0 failed, 1 healthy, between: partial (the column is scaled, limits kept).
    lo, hi : (p,) arrays
        Command limits (N, N m), ``lo < 0 < hi`` for the closed form.
    tau : (K, 6+n) array
    method : {"auto", "highs"}
        ``highs`` forces the LP on every block.

    Returns
    -------
    t : (K,) array
        The bound (fraction of the limits; ``inf`` where infeasible).
    demand : (K, p) array
        One optimal allocation's demand per actuator (fraction of the limit on its side;
        the optimum is not unique); NaN rows where infeasible.
    """
    e = np.asarray(efficiency, dtype=np.float64)
    ee = np.asarray(E, dtype=np.float64) * e
    tau = np.atleast_2d(np.asarray(tau, dtype=np.float64))
    K, p = tau.shape[0], ee.shape[1]
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    F = np.zeros((K, p))
    t = np.zeros(K)
    ok = np.ones(K, bool)
    blocks, dead = _blocks(ee, e > 0.0)
    if dead.size:
        ok &= ~np.any(tau[:, dead] != 0.0, axis=1)
    for blk in blocks:
        t_b, f_b, ok_b = _solve_block(blk, lo[blk.cols], hi[blk.cols], tau[:, blk.rows],
                                      method)
        ok &= ok_b
        F[:, blk.cols] = f_b
        t = np.maximum(t, t_b)
    t = np.where(ok, t, np.inf)
    dem = np.where(F >= 0.0, F / hi, F / lo)
    dem[~ok] = np.nan
    return t, dem


def _solve_block(blk: _Block, lo: FloatArray, hi: FloatArray, tau: FloatArray, method: str
                 ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """One block's bound ``t`` (K,), allocation ``F`` (K, c) and feasibility (K,).

    In closed form where it applies (and ``method`` is not ``highs``), else by HiGHS
    (``t = 0``, ``F = 0`` where infeasible; the caller marks the sample).
    """
    if method != "highs" and _closed_form_applies(blk, lo, hi):
        return _closed_form_block(blk, lo, hi, tau)
    t_b, f_b = _highs_block(blk.ee, lo, hi, tau)
    ok = np.isfinite(t_b)
    return np.where(ok, t_b, 0.0), np.where(ok[:, None], f_b, 0.0), ok


def _closed_form_applies(blk: _Block, lo: FloatArray, hi: FloatArray) -> bool:
    """Whether :func:`_closed_form_block` solves the block: ``d <= 1``, ``lo < 0 < hi`` finite."""
    return (blk.null.shape[1] <= 1 and bool(np.all(hi > 0.0)) and bool(np.all(lo < 0.0))
            and bool(np.all(np.isfinite(lo))) and bool(np.all(np.isfinite(hi))))


def _closed_form_block(blk: _Block, lo: FloatArray, hi: FloatArray, tau: FloatArray
                       ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Solve the min-max LP of a block of null-space dimension 0 or 1, every sample.

    - ``d = 0`` (as many independent working actuators as rows; a joint; a bracket or a
      single thruster lost): the allocation is unique, ``F = F_p = E_b^+ tau_b``;
    - ``d = 1`` (healthy thruster groups): ``F = F_p + alpha n`` and the min-max over
      ``alpha`` is a one-dimensional convex piecewise-linear minimisation, solved exactly
      by its breakpoints (:func:`_block_minmax_1d`), vectorised over the samples.

    ``d >= 2``, or a working actuator whose limits do not bracket 0, goes to HiGHS
    (:func:`_closed_form_applies`). Returns the bound ``t`` (K,), the allocation ``F``
    (K, c) and whether ``tau_b`` is in the range of the block (K,).
    """
    fp = tau @ blk.pinv.T  # (K, c) minimum-norm particular solution
    res = np.linalg.norm(fp @ blk.ee.T - tau, axis=1)
    ok = res <= _RANGE_TOL * np.maximum(1.0, np.linalg.norm(tau, axis=1))
    if blk.null.shape[1] == 1:
        n = blk.null[:, 0]
        t_b, alpha = _block_minmax_1d(fp, n, lo, hi)
        return t_b, fp + alpha[:, None] * n[None, :], ok
    return np.max(np.maximum(fp / hi, fp / lo), axis=1), fp, ok


def _highs_block(ee: FloatArray, lo: FloatArray, hi: FloatArray, tau: FloatArray
                 ) -> tuple[FloatArray, FloatArray]:
    """Solve the min-max LP by scipy's HiGHS per sample: ``t`` (inf where infeasible), ``F``."""
    from scipy.optimize import linprog

    dof, p = ee.shape
    a_eq = np.hstack([ee, np.zeros((dof, 1))])
    a_ub = np.vstack([np.hstack([np.eye(p), -hi[:, None]]),
                      np.hstack([-np.eye(p), -np.abs(lo)[:, None]])])
    b_ub = np.zeros(2 * p)
    c = np.zeros(p + 1)
    c[-1] = 1.0
    bounds = [(None, None)] * p + [(0.0, None)]
    t = np.full(tau.shape[0], np.inf)
    F = np.zeros((tau.shape[0], p))
    for k in range(tau.shape[0]):
        r = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=tau[k], bounds=bounds,
                    method="highs")
        if r.status == 0:
            t[k] = r.x[-1]
            F[k] = r.x[:-1]
    return t, F


def demand_fraction(F: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """Effort as a fraction of the limit on its side (1 = at the limit)."""
    return np.asarray(np.where(F >= 0.0, F / hi, F / lo))


def generalized_forces(model: UvmsModel, q: FloatArray, qd: FloatArray,
                       qdd: FloatArray) -> FloatArray:
    """Inverse dynamics along samples ``(K, 6+n)`` of ``q, dq/dt, d2q/dt2``: ``tau`` (K, 6+n).

    ``w = B^-1 qdot`` (Eq. 11), ``wdot = B^-1 (qddot - Bdot w)`` (Eq. 12),
    ``tau = M wdot + xi`` (Eq. 8), in one compiled loop
    (:func:`uvms_planner.kernel.generalized_forces`).
    """
    return np.asarray(kernel.generalized_forces(
        np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(qd, dtype=np.float64),
        np.ascontiguousarray(qdd, dtype=np.float64), model.kernel_arrays()))


def commanded_forces(tau: FloatArray, dt: float, time_constants: FloatArray) -> FloatArray:
    """Return ``tau + T_c dtau/dt`` per row (what a lag-compensating law commands).

    A controller that inverts a first-order actuator lag of time constant ``T_c`` (s, per
    generalized coordinate) asks the actuators for this. The derivative is taken of
    ``tau`` averaged over a centred window of ``T_c``: for smooth content (periods much
    longer than ``T_c``) that is ``dtau/dt``; at a step of ``tau`` (CMP's C1 blends step
    the acceleration) it is the step over ``T_c``, so the lead adds at most the step
    itself (the actuator cannot follow a step faster than its time constant), not the
    step over one sample.
    """
    from scipy.ndimage import uniform_filter1d

    if not np.any(time_constants > 0.0) or tau.shape[0] < 2:
        return tau
    out = np.array(tau, dtype=np.float64, copy=True)
    for tc in np.unique(time_constants[time_constants > 0.0]):
        rows = time_constants == tc
        width = max(1, int(round(tc / dt)))
        smooth = uniform_filter1d(tau[:, rows], size=width, axis=0, mode="nearest")
        out[:, rows] += tc * np.gradient(smooth, dt, axis=0)
    return out


def feasibility(model: UvmsModel, times: FloatArray, q: FloatArray, qd: FloatArray,
                qdd: FloatArray, limit_fraction: float, phases: Sequence[Phase] | None = None,
                ensemble: Sequence[UvmsModel] = (), time_constants: FloatArray | None = None,
                bound: bool = False) -> FeasibilityReport:
    """Evaluate the demand of the samples given (each weighs ``dt`` = their spacing).

    Parameters
    ----------
    phases : phases of availability (default: one phase, all healthy)
    ensemble : further (perturbed) models; the demand is the worst over them and ``model``
    time_constants : (6+n,) first-order lag per row (s) compensated by the controller
    bound : evaluate the min-max bound per sample (:func:`minmax_bound`; closed form,
        a few microseconds per sample, for the paper's vehicle)

    With one OpenBLAS thread (:func:`uvms_planner.blas.single_threaded`: the small
    products of the allocator's rule, the same bits, without the threads' waits).
    """
    with blas.single_threaded():
        return _feasibility(model, times, q, qd, qdd, limit_fraction, phases, ensemble,
                            time_constants, bound)


def _feasibility(model: UvmsModel, times: FloatArray, q: FloatArray, qd: FloatArray,
                 qdd: FloatArray, limit_fraction: float, phases: Sequence[Phase] | None,
                 ensemble: Sequence[UvmsModel], time_constants: FloatArray | None,
                 bound: bool) -> FeasibilityReport:
    """:func:`feasibility` (with whatever BLAS threads are set)."""
    dt = float(times[1] - times[0]) if times.size > 1 else 0.0
    if phases is None:
        phases = [Phase("all healthy", 0.0, float(times[-1]) if times.size else 0.0,
                        np.ones(model.n_actuators))]
    tc = np.zeros(model.dof) if time_constants is None else np.asarray(time_constants)
    E = model.actuator_matrix()
    lo, hi = np.asarray(model.actuator_min), np.asarray(model.actuator_max)
    tau = generalized_forces(model, q, qd, qdd)
    taus = [commanded_forces(tau, dt, tc)] + [
        commanded_forces(generalized_forces(m, q, qd, qdd), dt, tc) for m in ensemble]
    K, p = times.size, model.n_actuators
    F = np.zeros((K, p))
    demand = np.zeros((K, p))
    lp = np.full(K, np.nan)
    reports = []
    t_end = float(times[-1]) if times.size else 0.0
    for ph in phases:
        # [start, end), the phase that reaches the plan's end also holds its last sample;
        # overlapping phases (worst_bracket) take the worst of them per sample
        sel = (times >= ph.start - 1e-9) & ((times < ph.end - 1e-9) | (ph.end >= t_end - 1e-9))
        if not np.any(sel):
            continue
        f0, res = allocate_min_norm(E, ph.efficiency, taus[0][sel])
        F[sel] = f0
        d = demand_fraction(f0, lo, hi)
        for t_m in taus[1:]:
            d = np.maximum(d, demand_fraction(allocate_min_norm(E, ph.efficiency, t_m[sel])[0],
                                              lo, hi))
        d[:, ph.efficiency == 0.0] = 0.0
        demand[sel] = np.maximum(demand[sel], d)
        if bound:
            t_lp, d_lp = minmax_bound(E, ph.efficiency, lo, hi, taus[0][sel])
            lp[sel] = np.fmax(lp[sel], t_lp)
            reach = np.isfinite(t_lp)
            # samples the working actuators cannot produce have no allocation (NaN
            # rows): the demand is over the others, NaN when there are none
            peak_b = float(np.max(t_lp))
            bdem = d_lp[reach].max(axis=0) if reach.any() else np.full(p, np.nan)
        else:
            peak_b, bdem = math.nan, np.full(p, np.nan)
        reports.append(PhaseReport(ph.name, ph.start, ph.end, np.asarray(ph.efficiency),
                                   d.max(axis=0), peak_b, bdem, float(np.max(res))))
    return FeasibilityReport(
        tuple(model.actuator_names), times, tau, F, demand, demand.max(axis=0),
        dt * np.sum(demand > 1.0, axis=0), dt * np.sum(demand > limit_fraction, axis=0),
        float(limit_fraction), tuple(reports), lp)
