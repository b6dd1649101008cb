"""A run's bag as named numpy arrays, in the model's convention (NED/FRD), for analysis.

Example::

    from uvms_bringup.rundata import load_run
    run = load_run('runs/demo/paper_square/udmp_partial')
    run.ground_truth.t             # (N,) s, sim time
    run.ground_truth.ee_position   # (N, 3) m, end effector in world_ned
    run.ground_truth.q             # (N, 6+n) x, y, z (world_ned, m), roll, pitch, yaw, joints
    run.ground_truth.w             # (N, 6+n) u, v, w, p, q, r (base_link_frd), joint rates
    run.command.effort             # (N, p) N / N m, columns run.command.names
    run.applied.effort             # what the plant produced
    run.setpoint.q                 # (N, 6+n) tracked setpoint
    run.plan.times, run.plan.q     # the latched joint trajectory (last one received)
    run.task_path.positions        # (M, 3) m, requested end-effector path, world_ned
    run.exact_path                 # the scenario's exact task path (None in older bags)
    run.demand.effort              # allocation demand before clipping (None in older bags)
    run.diagnostics.latest('/planner_node')   # {key: value} of its last status
    run.metadata['scenario'], run.events      # custom_data, parsed timeline

Messages are decoded with ``rclpy.serialization`` (robust to any bag rclpy wrote, also
with empty arrays) and converted with :mod:`uvms_msgs_py.convert` (ENU/FLU in the
messages back to NED/FRD). Times are the messages' header stamps (sim time) where the type
has one, else the bag's stamp. A sample repeated with the same stamp (the lockstep
simulator re-publishes a state it got no command for) is kept once (the first), and the
number dropped is in ``repeats``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
import yaml

from uvms_bringup import bag as bagmod
from uvms_msgs_py import convert, names

FloatArray = NDArray[np.float64]
_NS = 1e-9
#: The scenario's exact task path (the square itself at the plan's path phase; planner,
#: latched ``nav_msgs/Path``): the one reference every method is scored against.
EXACT_TASK_PATH_TOPIC = getattr(names, 'REFERENCE_EXACT_TASK_PATH_TOPIC',
                                '/uvms/reference/exact_task_path')
#: The allocation's demand before clipping (allocator, ``sensor_msgs/JointState`` effort).
ACTUATORS_DEMAND_TOPIC = getattr(names, 'ACTUATORS_DEMAND_TOPIC', '/uvms/actuators/demand')
#: Topics read beyond the contract's list (bags of older versions lack them).
EXTRA_TOPICS = (EXACT_TASK_PATH_TOPIC, ACTUATORS_DEMAND_TOPIC)


@dataclass(frozen=True)
class StateSeries:
    """Vehicle, arm and end-effector state on one time axis (``/uvms/state/*`` or ground truth).

    Attributes
    ----------
    t : ndarray (N,)
        Sim time (s): stamps present in every recorded topic of the three.
    eta, nu : ndarray (N, 6)
        ``[x, y, z, roll, pitch, yaw]`` (``world_ned``, m; ZYX rad) and
        ``[u, v, w, p, q, r]`` (``base_link_frd``, m/s, rad/s).
    joint_position, joint_velocity : ndarray (N, n)
        Joint angles (rad) and rates (rad/s), columns ``joint_names``.
    ee_position : ndarray (N, 3)
        End-effector origin in ``world_ned`` (m).
    ee_rotation : ndarray (N, 3, 3)
        ``R_ned_ee``.
    """

    t: FloatArray
    eta: FloatArray
    nu: FloatArray
    joint_names: tuple[str, ...]
    joint_position: FloatArray
    joint_velocity: FloatArray
    ee_position: FloatArray
    ee_rotation: FloatArray
    repeats: int = 0

    @property
    def q(self) -> FloatArray:
        """Generalized coordinates ``(N, 6+n)``."""
        return np.hstack([self.eta, self.joint_position])

    @property
    def w(self) -> FloatArray:
        """Quasi-velocities ``(N, 6+n)`` (body FRD, joint rates)."""
        return np.hstack([self.nu, self.joint_velocity])

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class ActuatorSeries:
    """A named effort stream (command or applied): ``effort (N, p)`` N / N m."""

    t: FloatArray
    names: tuple[str, ...]
    effort: FloatArray
    repeats: int = 0

    def column(self, name: str) -> FloatArray:
        """Return the effort of one actuator (N,)."""
        return self.effort[:, self.names.index(name)]

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class SetpointSeries:
    """Tracked setpoints: ``q, qd, qdd (N, 6+n)`` over ``names`` (model convention)."""

    t: FloatArray
    names: tuple[str, ...]
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    repeats: int = 0

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class WrenchSeries:
    """Commanded body wrench ``tau (N, 6)``: ``[X, Y, Z, K, M, N]`` in FRD (N, N m)."""

    t: FloatArray
    tau: FloatArray
    repeats: int = 0

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class Trajectory:
    """A planned joint trajectory: point ``i`` is for sim time ``start_time + times[i]``."""

    start_time: float
    times: FloatArray
    names: tuple[str, ...]
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


@dataclass(frozen=True)
class TaskPath:
    """The requested end-effector path: pose ``i`` is for sim time ``start_time + times[i]``."""

    start_time: float
    times: FloatArray
    positions: FloatArray
    rotations: FloatArray

    @property
    def sim_times(self) -> FloatArray:
        """Absolute sim times of the poses (s)."""
        return self.start_time + self.times


@dataclass(frozen=True)
class DiagnosticRecord:
    """One ``DiagnosticStatus`` as stored (``t``: array header stamp, s)."""

    t: float
    name: str
    level: int
    message: str
    values: dict[str, str]


@dataclass
class Diagnostics:
    """Every recorded ``DiagnosticStatus``, in bag order."""

    records: list[DiagnosticRecord] = field(default_factory=list)

    def nodes(self) -> list[str]:
        """Names of the reporting nodes."""
        return sorted({r.name for r in self.records})

    def of(self, node: str) -> list[DiagnosticRecord]:
        """Return the records of one node (``'/planner_node'`` or ``'planner_node'``)."""
        want = node if node.startswith('/') else '/' + node
        return [r for r in self.records if r.name == want or r.name == node]

    def latest(self, node: str) -> dict[str, str]:
        """Key-values of the node's last status (empty if it never reported)."""
        recs = self.of(node)
        return dict(recs[-1].values) if recs else {}

    def latest_values(self) -> dict[str, dict[str, str]]:
        """``{node: key-values of its last status}``."""
        out: dict[str, dict[str, str]] = {}
        for r in self.records:
            out[r.name] = dict(r.values)
        return out

    def __len__(self) -> int:
        return len(self.records)


@dataclass
class Run:
    """A recorded run (see the module docstring for an example)."""

    path: Path
    info: bagmod.BagInfo
    metadata: dict[str, str]
    events: list[dict[str, Any]]
    ground_truth: StateSeries | None
    state: StateSeries | None
    command: ActuatorSeries | None
    applied: ActuatorSeries | None
    setpoint: SetpointSeries | None
    wrench: WrenchSeries | None
    plan: Trajectory | None
    plans: list[Trajectory]
    task_path: TaskPath | None
    task_paths: list[TaskPath]
    clock: FloatArray
    diagnostics: Diagnostics
    stamps: dict[str, FloatArray]  # every stored message's time per topic (s), with repeats
    exact_path: TaskPath | None = None  # the scenario's exact task path (None: old bag)
    demand: ActuatorSeries | None = None  # allocation demand before clipping (None: old bag)
    malformed: Malformed = field(default_factory=lambda: Malformed())  # skipped messages
    # What the analysis derives from the run and reuses (``analysis.ee_errors``): computed
    # once per run, whoever asks first (metrics, fault-free comparison, figures).
    derived: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def control_period_s(self) -> float | None:
        """The control period (s), the grid of the per-period streams; None if unknown.

        The bag's ``control_period_s`` metadata (``uvms run`` writes it), else the
        allocator's ``control_rate_hz`` on ``/diagnostics``.
        """
        for value, invert in ((self.metadata.get('control_period_s'), False),
                              (self.diagnostics.latest_values().get(
                                  '/' + names.ALLOCATOR_NODE, {}).get('control_rate_hz'),
                               True)):
            try:
                x = float(value) if value is not None else float('nan')
            except ValueError:
                continue
            if x > 0 and np.isfinite(x):
                return 1.0 / x if invert else x
        return None

    @property
    def label(self) -> str:
        """``scenario/method`` from the metadata, else the bag's directory name."""
        parts = [self.metadata.get(k, '') for k in ('scenario', 'method')]
        return '/'.join(p for p in parts if p) or self.path.name


# --- decoding ------------------------------------------------------------------------------
def _stamp(msg: Any, fallback_ns: int) -> float:
    stamp = getattr(getattr(msg, 'header', None), 'stamp', None)
    if stamp is None:
        return fallback_ns * _NS
    return convert.time_from_msg(stamp)


def _dedupe(pairs: list[tuple[float, Any]]) -> tuple[list[float], list[Any], int]:
    """Sort by time, keep the first sample of each stamp; return times, values, repeats."""
    seen: dict[float, Any] = {}
    for t, v in pairs:
        seen.setdefault(t, v)
    times = sorted(seen)
    return times, [seen[t] for t in times], len(pairs) - len(times)


# A message the recorder stored but the contract's decoder refuses (wrong lengths, names,
# a non-finite or zero quaternion, ...): skipped and counted, never fatal to a report.
_REFUSED = (ValueError, KeyError, TypeError, IndexError, AttributeError)


class Malformed:
    """Messages of a bag that could not be decoded: a count and the first reason per topic."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self.reasons: dict[str, str] = {}

    def decoded(self, topic: str, pairs: list[tuple[float, Any]],
                decode: Any) -> list[tuple[float, Any]]:
        """``[(t, decode(msg))]`` of the messages ``decode`` accepts; the rest counted."""
        out = []
        for t, msg in pairs:
            try:
                out.append((t, decode(msg)))
            except _REFUSED as exc:
                self.counts[topic] = self.counts.get(topic, 0) + 1
                self.reasons.setdefault(topic, f't = {t:.3f} s: {type(exc).__name__}: {exc}')
        return out


def _common_names(pairs: list[tuple[float, Any]], attr: str) -> tuple[str, ...]:
    """Return the name list most messages of a stream carry (one bad message cannot set it)."""
    if not pairs:
        return ()
    counts = Counter(tuple(getattr(m, attr)) for _, m in pairs)
    return counts.most_common(1)[0][0]


def _state_series(
    odo: list[tuple[float, Any]], joints: list[tuple[float, Any]], ee: list[tuple[float, Any]],
    topics: tuple[str, str, str], bad: Malformed,
) -> StateSeries | None:
    jnames = _common_names(joints, 'name')

    def joint_values(msg: Any) -> tuple[FloatArray, FloatArray]:
        _, jp_i, jv_i, _ = convert.joint_state_from_msg(msg, jnames)
        return jp_i, jv_i

    odo = bad.decoded(topics[0], odo, convert.odometry_from_msg_checked)  # as nodes read it
    joints = bad.decoded(topics[1], joints, joint_values)
    ee = bad.decoded(topics[2], ee, convert.ee_pose_from_msg)
    present = [s for s in (odo, joints, ee) if s]
    if not present:
        return None
    repeats = max(_dedupe(s)[2] for s in present)
    maps = [dict(reversed(s)) for s in (odo, joints, ee)]  # first sample of each stamp wins
    common = set.intersection(*(set(m) for m, s in zip(maps, (odo, joints, ee), strict=True)
                                if s))
    t = np.array(sorted(common), dtype=np.float64)
    n = t.size
    nj = len(jnames)
    eta = np.full((n, 6), np.nan)
    nu = np.full((n, 6), np.nan)
    jp = np.full((n, nj), np.nan)
    jv = np.full((n, nj), np.nan)
    ep = np.full((n, 3), np.nan)
    er = np.full((n, 3, 3), np.nan)
    for i, ti in enumerate(t.tolist()):
        if odo:
            eta[i], nu[i] = maps[0][ti]
        if joints:
            jp[i], jv[i] = maps[1][ti]
        if ee:
            ep[i], er[i] = maps[2][ti]
    return StateSeries(t, eta, nu, jnames, jp, jv, ep, er, repeats)


def _actuator_series(topic: str, pairs: list[tuple[float, Any]], bad: Malformed
                     ) -> ActuatorSeries | None:
    anames = _common_names(pairs, 'name')
    pairs = bad.decoded(topic, pairs, lambda m: convert.actuators_from_msg(m, anames)[1])
    if not pairs:
        return None
    times, efforts, repeats = _dedupe(pairs)
    effort = np.array(efforts)
    return ActuatorSeries(np.array(times), anames, effort.reshape(len(times), len(anames)),
                          repeats)


def _setpoint_series(topic: str, pairs: list[tuple[float, Any]], bad: Malformed
                     ) -> SetpointSeries | None:
    snames = _common_names(pairs, 'joint_names')

    def values(msg: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
        names_i, _, q, qd, qdd = convert.setpoint_from_msg(msg)
        if tuple(names_i) != snames:
            raise ValueError(f'names {names_i} are not the stream\'s {list(snames)}')
        return q, qd, qdd

    pairs = bad.decoded(topic, pairs, values)
    if not pairs:
        return None
    times, rows, repeats = _dedupe(pairs)
    k = len(snames)
    q = np.array([r[0] for r in rows]).reshape(-1, k)
    qd = np.array([r[1] for r in rows]).reshape(-1, k)
    qdd = np.array([r[2] for r in rows]).reshape(-1, k)
    return SetpointSeries(np.array(times), snames, q, qd, qdd, repeats)


def _trajectory(msg: Any) -> Trajectory:
    tnames, times, q, qd, qdd = convert.trajectory_from_msg(msg)
    return Trajectory(convert.time_from_msg(msg.header.stamp), times, tuple(tnames), q, qd, qdd)


def _task_path(msg: Any) -> TaskPath:
    times, positions, rotations = convert.path_from_msg(msg)
    return TaskPath(convert.time_from_msg(msg.header.stamp), times, positions, rotations)


def parse_events(text: str | None) -> list[dict[str, Any]]:
    """Parse the ``events`` custom-data entry (JSON or YAML list of mappings), sorted by ``at``."""
    if not text:
        return []
    try:
        value = json.loads(text)
    except ValueError:
        value = yaml.safe_load(text)
    if isinstance(value, dict):
        value = value.get('events', [value])
    if not isinstance(value, list):
        return []
    events = [dict(e) for e in value if isinstance(e, dict)]
    return sorted(events, key=lambda e: float(e.get('at', e.get('t', 0.0)) or 0.0))


_STATE_TOPICS = {
    'ground_truth': (names.GROUND_TRUTH_ODOMETRY_TOPIC, names.GROUND_TRUTH_JOINTS_TOPIC,
                     names.GROUND_TRUTH_END_EFFECTOR_TOPIC),
    'state': (names.STATE_ODOMETRY_TOPIC, names.STATE_JOINTS_TOPIC,
              names.STATE_END_EFFECTOR_TOPIC),
}


def _decode(path: Path, wanted: set[str]
            ) -> tuple[dict[str, list[tuple[float, Any]]], dict[str, list[float]]]:
    """Return the decoded ``(stamp s, message)`` of the ``wanted`` topics, every stamp (s)."""
    from rclpy.serialization import deserialize_message

    per_topic: dict[str, list[tuple[float, Any]]] = {}
    stamps: dict[str, list[float]] = {}
    classes: dict[str, Any] = {}
    for raw in bagmod.iter_raw(path):
        stamps.setdefault(raw.topic, []).append(raw.stamp_ns * _NS)
        if raw.topic not in wanted:
            continue
        cls = classes.get(raw.msgtype)
        if cls is None:
            try:
                cls = classes[raw.msgtype] = bagmod.message_class(raw.msgtype)
            except (ImportError, AttributeError, ValueError):
                continue  # a foreign type this environment cannot decode
        msg = deserialize_message(raw.data, cls)
        per_topic.setdefault(raw.topic, []).append((_stamp(msg, raw.stamp_ns), msg))
    return per_topic, stamps


def _wrench_series(pairs: list[tuple[float, Any]]) -> WrenchSeries | None:
    if not pairs:
        return None
    wt, wm, wrep = _dedupe(pairs)
    return WrenchSeries(np.array(wt), np.array(wm), wrep)


def _diagnostics(pairs: list[tuple[float, Any]]) -> Diagnostics:
    diag = Diagnostics()
    for t, records in pairs:
        for st in records:
            level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, 'little')
            diag.records.append(DiagnosticRecord(
                t, st.name, level, st.message, {kv.key: kv.value for kv in st.values}))
    return diag


def load_run(path: str | Path, topics: Iterable[str] | None = None) -> Run:
    """Read a run's bag into :class:`Run` (complete bags and bags of a killed recorder).

    Parameters
    ----------
    path : str or Path
        Bag directory.
    topics : iterable of str, optional
        Decode only these topics (default: every contract topic except the markers).
    """
    path = Path(path)
    info = bagmod.bag_info(path)
    wanted = (set(topics) if topics is not None
              else ({t.name for t in names.TOPICS} | set(EXTRA_TOPICS))
              - {names.VISUALIZATION_MARKERS_TOPIC})
    per_topic, stamps = _decode(path, wanted)
    def get(topic: str) -> list[tuple[float, Any]]:
        return per_topic.get(topic, [])

    bad = Malformed()
    series = {key: _state_series(*(get(t) for t in tops), tops, bad)
              for key, tops in _STATE_TOPICS.items()}
    plans = [v for _, v in bad.decoded(names.REFERENCE_TRAJECTORY_TOPIC,
                                       get(names.REFERENCE_TRAJECTORY_TOPIC), _trajectory)]
    paths = [v for _, v in bad.decoded(names.REFERENCE_TASK_PATH_TOPIC,
                                       get(names.REFERENCE_TASK_PATH_TOPIC), _task_path)]
    exact = [v for _, v in bad.decoded(EXACT_TASK_PATH_TOPIC, get(EXACT_TASK_PATH_TOPIC),
                                       _task_path)]
    wrench = _wrench_series(bad.decoded(names.WRENCH_TOPIC, get(names.WRENCH_TOPIC),
                                        convert.wrench_from_msg))
    clock = np.array(sorted(v for _, v in bad.decoded(names.CLOCK_TOPIC, get(names.CLOCK_TOPIC),
                                                       convert.clock_from_msg)))
    diag = _diagnostics(bad.decoded(names.DIAGNOSTICS_TOPIC, get(names.DIAGNOSTICS_TOPIC),
                                    lambda m: list(m.status)))
    metadata = dict(info.custom_data)
    return Run(
        path=path,
        info=info,
        metadata=metadata,
        events=parse_events(metadata.get('events')),
        ground_truth=series['ground_truth'],
        state=series['state'],
        command=_actuator_series(names.ACTUATORS_COMMAND_TOPIC,
                                 get(names.ACTUATORS_COMMAND_TOPIC), bad),
        applied=_actuator_series(names.ACTUATORS_APPLIED_TOPIC,
                                 get(names.ACTUATORS_APPLIED_TOPIC), bad),
        setpoint=_setpoint_series(names.REFERENCE_SETPOINT_TOPIC,
                                  get(names.REFERENCE_SETPOINT_TOPIC), bad),
        wrench=wrench,
        plan=plans[-1] if plans else None,
        plans=plans,
        task_path=paths[-1] if paths else None,
        task_paths=paths,
        clock=clock,
        diagnostics=diag,
        stamps={k: np.array(v) for k, v in stamps.items()},
        exact_path=exact[-1] if exact else None,
        demand=_actuator_series(ACTUATORS_DEMAND_TOPIC, get(ACTUATORS_DEMAND_TOPIC), bad),
        malformed=bad,
    )


def load_runs(paths: Sequence[str | Path]) -> list[Run]:
    """Load several bags."""
    return [load_run(p) for p in paths]
