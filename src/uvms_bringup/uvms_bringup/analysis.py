"""Time series of a recorded run that the report's numbers and figures share (no figures here).

:mod:`uvms_bringup.report` (numbers, table, CLI) and :mod:`uvms_bringup.plots` (figures)
both import this module and never each other at import time. Definitions:
``docs/report.md`` and :mod:`uvms_bringup.metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uvms_bringup import metrics as mt
from uvms_bringup.rundata import EXACT_TASK_PATH_TOPIC, Run, TaskPath
from uvms_msgs_py import names

FloatArray = NDArray[np.float64]


def load_model(path: str | Path | None = None) -> Any:
    """Return the :class:`uvms_model.UvmsModel` of ``path`` (default: the installed config).

    ``path`` as a node's ``model_config`` (:func:`uvms_msgs_py.paths.model_file`): a bare
    name is a model ``uvms_model`` installs, anything else a path.
    """
    from uvms_model import UvmsModel
    from uvms_msgs_py.paths import model_config_path, model_file

    return UvmsModel.from_yaml(model_file(str(path)) if path is not None
                               else model_config_path())


# --- the one reference of a scenario ---------------------------------------------------------
@dataclass(frozen=True)
class Reference:
    """The path a run is scored against.

    ``kind``: ``'exact'`` (the scenario's exact task path, the same for every method) or
    ``'planner'`` (the bag has no exact path: the planner's own target, labelled so).
    """

    path: TaskPath
    kind: str
    note: str


def reference(run: Run) -> Reference | None:
    """Return the scenario's exact task path, else the planner's own path (labelled)."""
    if run.exact_path is not None and run.exact_path.positions.shape[0] > 0:
        return Reference(run.exact_path, 'exact', f'exact task path ({EXACT_TASK_PATH_TOPIC})')
    if run.task_path is not None and run.task_path.positions.shape[0] > 0:
        return Reference(run.task_path, 'planner',
                         f'planner\'s own task path ({names.REFERENCE_TASK_PATH_TOPIC}): the '
                         f'bag has no {EXACT_TASK_PATH_TOPIC}, methods are not on one reference')
    return None


def ee_errors(run: Run) -> dict[str, Any] | None:
    """Return ``t``, time-indexed error ``e``, geometric distance ``d``, ``p_d``, ``reference``.

    Against :func:`reference`: ``e(t) = |p(t) - p_ref(t)|`` with ``p_ref`` linear in time
    between the reference's poses, NaN before its start and its last pose after its end
    (what the allocator holds: a stop, or a re-timed rest that ends before the run, is
    scored to the run's end, not only while its path lasts; issue 23), ``d(t)`` the
    distance to the reference's polyline. Computed once per run (memoised in
    ``run.derived``; the arrays are shared: read them, do not write into them).
    """
    if 'ee_errors' not in run.derived:
        run.derived['ee_errors'] = _ee_errors(run)
    return run.derived['ee_errors']


def _ee_errors(run: Run) -> dict[str, Any] | None:
    """:func:`ee_errors`, computed."""
    gt, ref = run.ground_truth, reference(run)
    if gt is None or ref is None or len(gt) == 0:
        return None
    path = ref.path
    pd, inside = mt.interpolate_path(path.sim_times, path.positions, gt.t, hold_end=True)
    e = np.linalg.norm(gt.ee_position - pd, axis=1)  # NaN outside the path's span
    d = np.full(gt.t.size, np.nan)
    finite = np.all(np.isfinite(gt.ee_position), axis=1)
    d[finite] = mt.distance_to_polyline(gt.ee_position[finite], path.positions)
    return {'t': gt.t, 'e': e, 'd': d, 'p_d': pd, 'scored': inside & finite,
            'reference': ref}


def planner_deviation(run: Run) -> dict[str, FloatArray] | None:
    """Return the planner's own target against the exact path (``None`` without both).

    ``t``: the planner path's sample times inside the exact path's span; ``e``: time-indexed
    distance ``|p_plan(t) - p_exact(t)|``; ``d``: distance of each planner sample to the
    exact path's polyline (Fourier truncation and corner blends show here).
    """
    own, exact = run.task_path, run.exact_path
    if own is None or exact is None or own.positions.shape[0] == 0 \
            or exact.positions.shape[0] == 0:
        return None
    pe, inside = mt.interpolate_path(exact.sim_times, exact.positions, own.sim_times)
    e = np.linalg.norm(own.positions - pe, axis=1)[inside]
    d = mt.distance_to_polyline(own.positions, exact.positions)[inside]
    return {'t': own.sim_times[inside], 'e': e, 'd': d}


# --- power ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class PowerSeries:
    """Per-actuator power at the stamps shared by applied efforts and ground truth.

    Attributes
    ----------
    t : (N,) s
    names : actuator names (model order)
    thruster : (p,) bool, which columns are thrusters
    mechanical : (N, p) W, signed ``F_i (E^T w)_i``
    propulsive : (N, n_thr) W, open actuator-disk power of each thruster
    ducted : (N, n_thr) W, ideal-duct power of each thruster (``metrics.ducted_disk_power``)
    effort_rate : (N,) -, ``sum_i (F_i / F_max,i)^2``
    """

    t: FloatArray
    names: tuple[str, ...]
    thruster: NDArray[np.bool_]
    mechanical: FloatArray
    propulsive: FloatArray
    effort_rate: FloatArray
    ducted: FloatArray | None = None

    @property
    def mechanical_signed(self) -> FloatArray:
        """``sum_i F_i v_i`` (W): net work rate on the system."""
        return np.sum(self.mechanical, axis=1)

    @property
    def mechanical_positive(self) -> FloatArray:
        """``sum_i max(F_i v_i, 0)`` (W): work the actuators put in, braking free."""
        return np.sum(np.maximum(self.mechanical, 0.0), axis=1)

    @property
    def mechanical_absolute(self) -> FloatArray:
        """``sum_i |F_i v_i|`` (W): braking costs as driving (the earlier report's figure)."""
        return np.sum(np.abs(self.mechanical), axis=1)

    @property
    def joint_positive(self) -> FloatArray:
        """``sum_j max(tau_j qdot_j, 0)`` (W): joint motors' positive mechanical power."""
        return np.sum(np.maximum(self.mechanical[:, ~self.thruster], 0.0), axis=1)

    @property
    def thruster_propulsive(self) -> FloatArray:
        """``sum_i P_disk,i`` (W): the thrusters' ideal propulsive power."""
        return np.sum(self.propulsive, axis=1)

    @property
    def paid(self) -> FloatArray:
        """Thruster propulsive plus joint positive power (W): the comparison's power."""
        return self.thruster_propulsive + self.joint_positive


def power_series(run: Run, model: Any) -> PowerSeries | None:
    """Return :class:`PowerSeries` of a run (applied efforts, ground-truth velocities)."""
    gt, ap = run.ground_truth, run.applied
    if gt is None or ap is None or len(gt) == 0 or len(ap) == 0:
        return None
    if any(n not in ap.names for n in model.actuator_names):
        return None
    t, ia, ig = np.intersect1d(ap.t, gt.t, return_indices=True)
    if t.size == 0:
        return None
    order = [ap.names.index(n) for n in model.actuator_names]
    F = ap.effort[ia][:, order]
    E = model.actuator_matrix()
    v = mt.actuator_velocities(E, gt.w[ig])
    nt = int(model.n_thrusters)
    thruster = np.arange(F.shape[1]) < nt
    rho = float(model.config.environment.water_density)
    diam = np.array([th.propeller_diameter for th in model.config.thrusters])
    advance = mt.thruster_advance_speed(F[:, :nt], v[:, :nt])
    prop = mt.actuator_disk_power(F[:, :nt], advance, rho, diam)
    return PowerSeries(t, tuple(model.actuator_names), thruster, F * v, prop,
                       mt.effort_index_rate(F, model.actuator_min, model.actuator_max),
                       mt.ducted_disk_power(F[:, :nt], advance, rho, diam))


# --- attitude ----------------------------------------------------------------------------------
def attitude_errors(run: Run) -> dict[str, Any] | None:
    """Return the reference's and the ground truth's roll and pitch, and their difference.

    The reference is the tracked setpoint (``/uvms/reference/setpoint``) where recorded,
    else the planned joint trajectory (linear in time). ``{'t', 'ref' (N, 2), 'actual'
    (N, 2), 'error' (N, 2) wrapped to [-pi, pi), 'source'}``, rad; NaN outside the
    reference's span.
    """
    gt = run.ground_truth
    if gt is None or len(gt) == 0:
        return None
    if run.setpoint is not None and len(run.setpoint) > 1:
        rt, rq, source = run.setpoint.t, run.setpoint.q[:, 3:5], 'setpoint'
    elif run.plan is not None and run.plan.times.size > 1:
        rt, rq, source = run.plan.start_time + run.plan.times, run.plan.q[:, 3:5], 'plan'
    else:
        return None
    inside = (gt.t >= rt[0] - 1e-9) & (gt.t <= rt[-1] + 1e-9)
    ref = np.full((gt.t.size, 2), np.nan)
    for k in range(2):
        ref[inside, k] = np.interp(gt.t[inside], rt, rq[:, k])
    actual = gt.eta[:, 3:5]
    return {'t': gt.t, 'ref': ref, 'actual': actual, 'error': mt.wrap_angle(actual - ref),
            'source': source}


def plan_attitude_peaks(run: Run) -> tuple[float | None, float | None]:
    """Return the planned trajectory's peak ``|roll|`` and ``|pitch|`` (rad)."""
    if run.plan is None or run.plan.q.shape[0] == 0:
        return None, None
    return (mt.maximum(np.abs(run.plan.q[:, 3])), mt.maximum(np.abs(run.plan.q[:, 4])))


# --- saturation ------------------------------------------------------------------------------
def saturation(run: Run, model: Any, band: float = 0.02) -> dict[str, Any]:
    """Return per actuator peak demand / limit and time shares (see ``docs/report.md``).

    ``{'names', 'peak_demand_ratio', 'share_demand_beyond_limit',
    'share_applied_at_limit', 'demand_recorded', 'band'}`` (arrays in model order; NaN
    where the stream is missing).
    """
    names_ = list(model.actuator_names)

    def columns(series: Any) -> np.ndarray | None:
        if series is None or len(series) == 0 or any(n not in series.names for n in names_):
            return None
        return series.effort[:, [series.names.index(n) for n in names_]]

    demand = columns(run.demand)
    applied = columns(run.applied)
    st = mt.saturation_stats(model.actuator_min, model.actuator_max, demand=demand,
                             applied=applied, band=band)
    return {'names': names_, 'peak_demand_ratio': st.peak_demand_ratio,
            'share_demand_beyond_limit': st.time_demand_beyond,
            'share_applied_at_limit': st.time_applied_at_limit,
            'demand_recorded': demand is not None, 'band': band}


# --- planner feasibility -----------------------------------------------------------------------
_RATIO_LEAVES = ('peak_demand', 'peak_fraction', 'peak_ratio', 'demand', 'ratio')
_TIME_LEAVES = ('time_beyond_limit_s', 'time_beyond_s', 'beyond_limit_s')


def infeasibility(planner: dict[str, Any], actuator_names: Any) -> list[dict[str, Any]]:
    """Return which plan phases need which actuators beyond their limits.

    Reads every ``feasibility.*`` key of the planner's summary, tolerant to their layout:
    ``feasibility.[<phase>.]<actuator>.<leaf>`` with a ratio leaf (``peak_demand``, ...;
    > 1 is beyond the limit) or a time leaf (``time_beyond_limit_s``; > 0), and
    ``feasibility.<phase>.feasible`` = false. Phase ``'plan'`` when the key names none.
    Returns ``[{'phase', 'actuators': {name: peak ratio or None}, 'flagged_infeasible'}]``.
    """
    acts = set(actuator_names)
    phases: dict[str, dict[str, Any]] = {}
    for key, value in planner.items():
        parts = key.split('.')
        if parts[0] != 'feasibility' or len(parts) < 2:
            continue
        body, leaf = parts[1:-1], parts[-1]
        actuator = next((p for p in body if p in acts), None)
        phase = '.'.join(p for p in body if p != actuator) or 'plan'
        entry = phases.setdefault(phase, {'phase': phase, 'actuators': {},
                                          'flagged_infeasible': False})
        if leaf == 'feasible' and actuator is None:
            if str(value).strip().lower() in ('false', '0', '0.0', 'no'):
                entry['flagged_infeasible'] = True
            continue
        if actuator is None or not isinstance(value, float):
            continue
        if leaf in _RATIO_LEAVES and value > 1.0:
            prev = entry['actuators'].get(actuator)
            entry['actuators'][actuator] = max(value, prev or 0.0)
        elif leaf in _TIME_LEAVES and value > 0.0:
            entry['actuators'].setdefault(actuator, None)
    return [e for e in phases.values() if e['actuators'] or e['flagged_infeasible']]


def json_safe(value: Any) -> Any:
    """Return ``value`` as plain JSON data: numpy scalars unwrapped, NaN/inf as ``None``."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
