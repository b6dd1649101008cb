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

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
import functools
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
import yaml

from uvms_bringup import bag as bagmod
from uvms_bringup import bag_columns
from uvms_bringup.bag_columns import Block, Stream
from uvms_msgs_py import convert, names

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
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
def _first_of_each_stamp(block: Block) -> tuple[FloatArray, IntArray]:
    """Return a block's distinct stamps, sorted, and where each one's first sample is.

    A sample repeated with the same stamp is kept once: the first in bag order.
    """
    return np.unique(block.t, return_index=True)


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


def _rows(stream: Stream | None, bad: Malformed, fast: Callable[[Stream], Block] | Block,
          decode: Callable[[Any], tuple[Any, ...]]) -> Block:
    """Return the messages of a stream the contract's decoder accepts, in bag order.

    ``fast`` (:mod:`uvms_bringup.bag_columns`: a decoder, or the block it read) reads the
    messages of the stream's fixed layout at once; every other message is decoded by
    rclpy and ``decode`` (the convert function: the values as a tuple), its refusals
    counted in ``bad``. Both give the same values for a message (tested).
    """
    if stream is None or len(stream) == 0:
        return Block.empty()
    try:
        block = fast if isinstance(fast, Block) else fast(stream)
    except _REFUSED:  # not the contract's type (a foreign bag): every message one by one
        block = Block.empty()
    done = np.zeros(len(stream), dtype=bool)
    done[block.index] = True
    rest = [(stream.stamp(k), (k, stream.message(k))) for k in np.flatnonzero(~done).tolist()]
    slow = bad.decoded(stream.topic, rest, lambda km: (km[0], decode(km[1])))
    if not slow:
        return block
    index = np.array([k for _t, (k, _v) in slow], dtype=np.int64)
    t = np.array([t for t, _kv in slow], dtype=np.float64)
    columns = [np.array([v[j] for _t, (_k, v) in slow]) for j in range(len(slow[0][1][1]))]
    if block.index.size:
        index, t = np.concatenate([block.index, index]), np.concatenate([block.t, t])
        columns = [np.concatenate([f, s]) for f, s in zip(block.values, columns, strict=True)]
    order = np.argsort(index, kind='stable')
    return Block(index[order], t[order], tuple(c[order] for c in columns))


def _state_series(streams: tuple[Stream | None, Stream | None, Stream | None],
                  bad: Malformed) -> StateSeries | None:
    odo_s, joint_s, ee_s = streams
    jnames, jfast = (bag_columns.joint_state(joint_s, (0, 1)) if joint_s
                     else ((), Block.empty()))

    def joint_values(msg: Any) -> tuple[FloatArray, FloatArray]:
        _, jp_i, jv_i, _ = convert.joint_state_from_msg(msg, jnames)
        return jp_i, jv_i

    blocks = (_rows(odo_s, bad, bag_columns.odometry,  # as nodes read it
                    lambda m: convert.odometry_from_msg_checked(m)),
              _rows(joint_s, bad, jfast, joint_values),
              _rows(ee_s, bad, bag_columns.pose, convert.ee_pose_from_msg))
    present = [k for k, b in enumerate(blocks) if b.t.size]
    if not present:
        return None
    firsts = [_first_of_each_stamp(b) for b in blocks]
    repeats = max(blocks[k].t.size - firsts[k][0].size for k in present)
    t = functools.reduce(np.intersect1d, [firsts[k][0] for k in present])
    n, nj = t.size, len(jnames)

    def pick(k: int, j: int, shape: tuple[int, ...]) -> FloatArray:
        if k not in present:
            return np.full((n, *shape), np.nan)
        stamps, first = firsts[k]
        return np.array(blocks[k].values[j][first[np.searchsorted(stamps, t)]],
                        dtype=np.float64).reshape(n, *shape)

    return StateSeries(t, pick(0, 0, (6,)), pick(0, 1, (6,)), jnames, pick(1, 0, (nj,)),
                       pick(1, 1, (nj,)), pick(2, 0, (3,)), pick(2, 1, (3, 3)), repeats)


def _actuator_series(stream: Stream | None, bad: Malformed) -> ActuatorSeries | None:
    if stream is None or len(stream) == 0:
        return None
    anames, fast = bag_columns.joint_state(stream, (2,))
    block = _rows(stream, bad, fast, lambda m: (convert.actuators_from_msg(m, anames)[1],))
    if not block.t.size:
        return None
    times, first = _first_of_each_stamp(block)
    effort = block.values[0][first]
    return ActuatorSeries(times, anames, effort.reshape(times.size, len(anames)),
                          block.t.size - times.size)


def _setpoint_series(stream: Stream | None, bad: Malformed) -> SetpointSeries | None:
    if stream is None or len(stream) == 0:
        return None
    snames, fast = bag_columns.setpoint(stream)

    def values(msg: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
        names_i, _, q, qd, qdd = convert.setpoint_from_msg(msg)
        if tuple(names_i) != snames:
            raise ValueError(f'names {names_i} are not the stream\'s {list(snames)}')
        return q, qd, qdd

    block = _rows(stream, bad, fast, values)
    if not block.t.size:
        return None
    times, first = _first_of_each_stamp(block)
    k = len(snames)
    q, qd, qdd = (block.values[j][first].reshape(-1, k) for j in range(3))
    return SetpointSeries(times, snames, q, qd, qdd, block.t.size - times.size)


def _trajectory(msg: Any) -> Trajectory:
    tnames, times, q, qd, qdd = convert.trajectory_from_msg(msg)
    return Trajectory(convert.time_from_msg(msg.header.stamp), times, tuple(tnames), q, qd, qdd)


def _plans(stream: Stream | None, bad: Malformed) -> list[Trajectory]:
    """Return every plan of a stream in bag order (:func:`bag_columns.trajectory` first)."""
    out: list[Trajectory] = []
    for k in range(len(stream) if stream is not None else 0):
        assert stream is not None
        fast = None if k in stream.other_types else bag_columns.trajectory(stream.data[k])
        if fast is not None:
            start, tnames, times, q, qd, qdd = fast
            out.append(Trajectory(start, times, tuple(tnames), q, qd, qdd))
            continue
        out += [v for _, v in bad.decoded(stream.topic, [(stream.stamp(k), stream.message(k))],
                                          _trajectory)]
    return out


def _task_path(msg: Any) -> TaskPath:
    times, positions, rotations = convert.path_from_msg(msg)
    return TaskPath(convert.time_from_msg(msg.header.stamp), times, positions, rotations)


def _task_paths(stream: Stream | None, bad: Malformed) -> list[TaskPath]:
    """Return every path of a stream in bag order.

    Read as columns where it has the contract's layout (:func:`bag_columns.path`), else
    by rclpy and :func:`_task_path` (refusals counted in ``bad``).
    """
    out: list[TaskPath] = []
    for k in range(len(stream) if stream is not None else 0):
        assert stream is not None
        fast = None if k in stream.other_types else bag_columns.path(stream.data[k])
        if fast is not None:
            out.append(TaskPath(*fast))
            continue
        out += [v for _, v in bad.decoded(stream.topic, [(stream.stamp(k), stream.message(k))],
                                          _task_path)]
    return out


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


def _decode(messages: Iterable[bagmod.RawMessage], wanted: set[str]
            ) -> tuple[dict[str, Stream], dict[str, list[int]]]:
    """Return the stored messages of the ``wanted`` topics and every message's stamp (ns)."""
    streams: dict[str, Stream] = {}
    stamps: dict[str, list[int]] = {}
    classes: dict[str, Any] = {}
    for raw in messages:
        stamps.setdefault(raw.topic, []).append(raw.stamp_ns)
        if raw.topic not in wanted:
            continue
        cls = classes.get(raw.msgtype)
        if cls is None:
            try:
                cls = classes[raw.msgtype] = bagmod.message_class(raw.msgtype)
            except (ImportError, AttributeError, ValueError):
                continue  # a foreign type this environment cannot decode
        stream = streams.get(raw.topic)
        if stream is None:
            stream = streams[raw.topic] = Stream(raw.topic, raw.msgtype, cls)
        stream.append(raw.stamp_ns, raw.data, cls)
    return streams, stamps


def _wrench_series(block: Block) -> WrenchSeries | None:
    if not block.t.size:
        return None
    times, first = _first_of_each_stamp(block)
    return WrenchSeries(times, block.values[0][first].reshape(-1, 6), block.t.size - times.size)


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
    wanted = (set(topics) if topics is not None
              else ({t.name for t in names.TOPICS} | set(EXTRA_TOPICS))
              - {names.VISUALIZATION_MARKERS_TOPIC})
    with bagmod.open_bag(path) as (info, messages):
        streams, stamps = _decode(messages, wanted)

    def decoded(topic: str, decode: Callable[[Any], Any]) -> list[tuple[float, Any]]:
        stream = streams.get(topic)  # the few messages of the latched topics, one by one
        return bad.decoded(topic, stream.pairs() if stream else [], decode)

    bad = Malformed()
    series = {key: _state_series((streams.get(tops[0]), streams.get(tops[1]),
                                  streams.get(tops[2])), bad)
              for key, tops in _STATE_TOPICS.items()}
    plans = _plans(streams.get(names.REFERENCE_TRAJECTORY_TOPIC), bad)
    paths = _task_paths(streams.get(names.REFERENCE_TASK_PATH_TOPIC), bad)
    exact = _task_paths(streams.get(EXACT_TASK_PATH_TOPIC), bad)
    wrench = _wrench_series(_rows(streams.get(names.WRENCH_TOPIC), bad, bag_columns.wrench,
                                  lambda m: (convert.wrench_from_msg(m),)))
    clock = _rows(streams.get(names.CLOCK_TOPIC), bad, bag_columns.clock,
                  lambda m: (convert.clock_from_msg(m),))
    diag = _diagnostics(decoded(names.DIAGNOSTICS_TOPIC, lambda m: list(m.status)))
    metadata = dict(info.custom_data)
    return Run(
        path=path,
        info=info,
        metadata=metadata,
        events=parse_events(metadata.get('events')),
        ground_truth=series['ground_truth'],
        state=series['state'],
        command=_actuator_series(streams.get(names.ACTUATORS_COMMAND_TOPIC), bad),
        applied=_actuator_series(streams.get(names.ACTUATORS_APPLIED_TOPIC), bad),
        setpoint=_setpoint_series(streams.get(names.REFERENCE_SETPOINT_TOPIC), bad),
        wrench=wrench,
        plan=plans[-1] if plans else None,
        plans=plans,
        task_path=paths[-1] if paths else None,
        task_paths=paths,
        clock=np.sort(clock.values[0]) if clock.t.size else np.array([]),
        diagnostics=diag,
        stamps={k: np.array(v, dtype=np.int64) * _NS for k, v in stamps.items()},
        exact_path=exact[-1] if exact else None,
        demand=_actuator_series(streams.get(ACTUATORS_DEMAND_TOPIC), bad),
        malformed=bad,
    )


def load_runs(paths: Sequence[str | Path]) -> list[Run]:
    """Load several bags."""
    return [load_run(p) for p in paths]
