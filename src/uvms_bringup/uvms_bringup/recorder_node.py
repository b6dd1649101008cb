"""ROS node of the run recorder (``ros2 run uvms_bringup recorder_node``).

Records every contract topic (:data:`uvms_msgs_py.names.TOPICS`) into a rosbag2 bag with
MCAP storage (:class:`uvms_bringup.bag.BagWriter`): raw subscriptions (``raw=True``, the
serialized bytes go to the bag undecoded); only ``/diagnostics`` (low rate) is decoded, to
read the publishers' counts for the loss check.

Stamps in the bag: the message's own sim time (``header.stamp`` / ``Clock.clock``, read
from the CDR bytes at a fixed offset) for every type that starts with a header or a time;
the recorder's clock (sim time, ``use_sim_time``) at reception for the others
(``visualization_msgs/MarkerArray``).

QoS: streams reliable with a deep reader history (``history_depth``), so a slow callback
never makes the middleware drop a sample; latched topics transient local; ``/clock`` best
effort as its publisher (``/clock`` gaps are reported, not counted as losses: a best-effort
keep-last-1 topic may drop ticks by design).

Loss check (diagnostics, 1 Hz and at the end, also written into the bag's ``custom_data``):
``recorded.<topic>`` (messages written), ``published.<topic>`` (the last count a publisher
reported on ``/diagnostics`` under that key), ``grid_gaps.<topic>`` (missing control periods
in the stamps of the control-grid streams, :func:`uvms_bringup.metrics.grid_gaps`).
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass
import datetime
import os
import subprocess
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from uvms_bringup import bag as bagmod
from uvms_bringup.metrics import grid_gaps
from uvms_msgs_py import diagnostics, names
from uvms_msgs_py.env import apply_ros_env_defaults

ROLE = 'records the contract topics of a run into a bag (rosbags, MCAP) for analysis'
#: Streams published once per control period: their stamps must be on the control grid.
GRID_TOPICS: frozenset[str] = frozenset(
    t.name for t in names.TOPICS
    if t.qos == 'QOS_STREAM' and t.name != names.VISUALIZATION_MARKERS_TOPIC
)
DRAIN_MAX = 256  # samples taken directly per callback (see RecorderNode._subscribe)
CONTRACT_TYPES: dict[str, str] = {t.name: t.type for t in names.TOPICS}
CONTRACT_QOS: dict[str, str] = {t.name: t.qos for t in names.TOPICS}


class RecorderConfigError(ValueError):
    """Invalid recorder configuration (the message names the field)."""


@dataclass(frozen=True)
class RecorderConfig:
    """Validated parameters of the recorder (see ``config/recorder.yaml``)."""

    output_dir: str
    topics: tuple[str, ...]
    metadata: dict[str, str]
    flush_period_s: float
    history_depth: int
    control_period_s: float
    clock_reliable: bool = False

    @classmethod
    def from_parameters(cls, params: dict[str, Any]) -> RecorderConfig:
        """Build from parameter values; ``RecorderConfigError`` names a bad field."""
        out = str(params.get('output_dir', '')).strip()
        if not out:
            stamp = datetime.datetime.now(datetime.UTC).strftime('%Y%m%d_%H%M%S')
            out = os.path.join('runs', f'record_{stamp}')
        if os.path.exists(out):
            raise RecorderConfigError(f'output_dir: {out} exists already (a bag is never '
                                      'overwritten)')
        topics = tuple(params.get('topics') or ()) or tuple(CONTRACT_TYPES)
        unknown = [t for t in topics if t not in CONTRACT_TYPES]
        if unknown:
            raise RecorderConfigError(f'topics: {unknown} are not contract topics '
                                      f'(uvms_msgs_py.names.TOPICS)')
        if len(set(topics)) != len(topics):
            raise RecorderConfigError(f'topics: duplicates in {list(topics)}')
        flush = float(params.get('flush_period_s', 1.0))
        if not 0.01 <= flush <= 60.0:
            raise RecorderConfigError(f'flush_period_s must be in [0.01, 60] s, got {flush}')
        depth = int(params.get('history_depth', 10000))
        if not 1 <= depth <= 1_000_000:
            raise RecorderConfigError(f'history_depth must be in [1, 1e6], got {depth}')
        period = float(params.get('control_period_s', 0.0))
        if not 0.0 <= period <= 10.0:
            raise RecorderConfigError(f'control_period_s must be in [0, 10] s, got {period}')
        meta = {k: str(v) for k, v in (params.get('metadata') or {}).items()}
        clock_reliable = params.get('clock_reliable', False)
        if not isinstance(clock_reliable, bool):
            raise RecorderConfigError(f'clock_reliable must be true or false, got '
                                      f'{clock_reliable!r}')
        return cls(out, topics, meta, flush, depth, period, clock_reliable)


def git_revision(cwd: str | None = None) -> str:
    """Return ``git describe --always --dirty`` of ``cwd``, or ``'unknown'``."""
    try:
        out = subprocess.run(['git', 'describe', '--always', '--dirty', '--abbrev=40'],
                             cwd=cwd, capture_output=True, text=True, timeout=5, check=True)
        return out.stdout.strip() or 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


class RecorderNode(Node):
    """Records the contract topics into a bag; reports counts and gaps on ``/diagnostics``."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE)
        self.config = RecorderConfig.from_parameters(self._declare())
        self.status = diagnostics.StatusReporter(self, ROLE)
        meta = dict(self.config.metadata)
        if not meta.get('git_revision'):
            meta['git_revision'] = git_revision()
        meta['stamps'] = ('header.stamp (sim time of the message) where the type starts with '
                          'a header or time, else the recorder sim clock at reception')
        self.writer = bagmod.BagWriter(self.config.output_dir, meta,
                                       flush_period_s=self.config.flush_period_s)
        self._stamps: dict[str, array[int]] = {}
        self._published: dict[str, int] = {}
        self._wall_start = time.monotonic()
        self._subs = [self._subscribe(topic) for topic in self.config.topics]
        self._closed = False
        self.get_logger().info(
            f'recording {len(self.config.topics)} topics into {self.config.output_dir}')
        self._update_status()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._status_timer = self.create_timer(1.0, self._update_status, clock=steady)
        # The writer flushes on writes; this timer flushes a pending chunk when the topics
        # fall silent (end of a run), so a SIGKILL then loses nothing.
        self._flush_timer = self.create_timer(self.config.flush_period_s, self._flush,
                                              clock=steady)

    # -- parameters
    def _declare(self) -> dict[str, Any]:
        ro = {'read_only': True}
        p: dict[str, Any] = {}
        p['output_dir'] = self.declare_parameter('output_dir', '', ParameterDescriptor(
            description='bag directory to create (must not exist); empty: '
                        'runs/record_<UTC time> in the working directory', **ro)).value
        p['topics'] = self.declare_parameter('topics', [''], ParameterDescriptor(
            description='contract topics to record; empty list or [""]: all of '
                        'uvms_msgs_py.names.TOPICS', **ro)).value
        p['topics'] = [t for t in p['topics'] if t]
        p['flush_period_s'] = self.declare_parameter('flush_period_s', 1.0, ParameterDescriptor(
            description='wall-clock period (s) of closing and flushing an MCAP chunk: the '
                        'most a SIGKILL can lose',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=60.0)],
            **ro)).value
        p['history_depth'] = self.declare_parameter('history_depth', 10000, ParameterDescriptor(
            description='reader history depth (messages) of every subscription: deep, so '
                        'the middleware keeps samples while a callback runs late',
            integer_range=[IntegerRange(from_value=1, to_value=1_000_000)], **ro)).value
        p['control_period_s'] = self.declare_parameter(
            'control_period_s', 0.0, ParameterDescriptor(
                description='control period (s) of the grid-continuity check; 0: inferred '
                            'from the stamps (median positive step)',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0)],
                **ro)).value
        p['clock_reliable'] = self.declare_parameter(
            'clock_reliable', False, ParameterDescriptor(
                description='subscribe to /clock reliable: every tick of a reliable /clock '
                            'publisher (uvms sim_node; uvms run sets it); false: best '
                            'effort, which matches any /clock publisher (ROS convention) '
                            'and counts its losses', **ro)).value
        meta: dict[str, Any] = {}
        for key, default, text in (
            ('scenario', '', 'scenario name (stored in the bag custom_data)'),
            ('method', '', 'planner method (udmp_partial, udmp_total, cmp)'),
            ('seed', '', 'noise seed of the run'),
            ('git_revision', '', 'git revision of the project; empty: git describe of cwd'),
            ('events', '', 'scenario timeline as JSON, e.g. [{"at": 6.0, '
                           '"inject_fault": "thruster_1"}]'),
        ):
            meta[key] = self.declare_parameter(
                f'metadata.{key}', default,
                ParameterDescriptor(description=text, dynamic_typing=True, **ro)).value
        p['metadata'] = {k: v for k, v in meta.items() if v != ''}
        return p

    # -- recording
    def _subscribe(self, topic: str) -> Any:
        msgtype = CONTRACT_TYPES[topic]
        cls = bagmod.message_class(msgtype)
        self.writer.add_topic(topic, msgtype)
        kind = CONTRACT_QOS[topic]
        depth = self.config.history_depth
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=depth,
            reliability=(ReliabilityPolicy.BEST_EFFORT
                         if kind == 'QOS_CLOCK' and not self.config.clock_reliable
                         else ReliabilityPolicy.RELIABLE),
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if kind == 'QOS_LATCHED'
                        else DurabilityPolicy.VOLATILE),
        )
        stamped = bagmod.stamp_first(msgtype)
        write = self.writer.write_raw
        clock = self.get_clock()
        stamps: array[int] | None = None
        if topic in GRID_TOPICS and stamped:
            stamps = self._stamps.setdefault(topic, array('q'))
        is_diag = topic == names.DIAGNOSTICS_TOPIC

        def record(data: bytes) -> None:
            stamp = bagmod.cdr_stamp_ns(data) if stamped else None
            if stamp is None:
                stamp = clock.now().nanoseconds
            if stamps is not None:
                stamps.append(stamp)
            write(topic, msgtype, stamp, data)
            if is_diag:
                self._read_published(data)

        def callback(data: bytes) -> None:
            if self._closed:
                return
            record(data)
            # Drain the backlog here: rclpy's executor rebuilds its wait set (15
            # subscriptions with their QoS event handlers) for every message it
            # dispatches, about 1-4 ms each on this machine; taking the queued samples of
            # this subscription directly costs a few microseconds each. Bounded, so the
            # other topics and the timers still get their turn.
            for _ in range(DRAIN_MAX):
                with sub.handle:
                    taken = sub.handle.take_message(cls, True)
                if taken is None:
                    break
                record(taken[0])

        sub = self.create_subscription(cls, topic, callback, qos, raw=True)
        return sub

    def _read_published(self, data: bytes) -> None:
        msg = deserialize_message(data, DiagnosticArray)
        for status in msg.status:
            for kv in status.values:
                if kv.key.startswith('published.'):
                    try:
                        self._published[kv.key[len('published.'):]] = int(float(kv.value))
                    except ValueError:
                        continue

    def _flush(self) -> None:
        if not self._closed:
            self.writer.flush()

    # -- loss check and status
    def loss_check(self) -> dict[str, dict[str, int]]:
        """Return ``{topic: {recorded, published?, grid_gaps?, repeats?, outliers?}}`` now."""
        out: dict[str, dict[str, int]] = {}
        period_ns = round(self.config.control_period_s * 1e9) or None
        for topic in self.config.topics:
            entry = {'recorded': self.writer.counts.get(topic, 0)}
            if topic in self._published:
                entry['published'] = self._published[topic]
            if topic in self._stamps and len(self._stamps[topic]) > 1:
                gaps = grid_gaps(self._stamps[topic], period_ns)
                entry['grid_gaps'] = gaps.missing
                entry['repeats'] = gaps.repeats
                if gaps.outliers:  # stamps far out of sequence, recorded as they came
                    entry['outliers'] = gaps.outliers
            out[topic] = entry
        return out

    def _update_status(self) -> None:
        if self._closed:
            return
        check = self.loss_check()
        values: dict[str, object] = {'bag': self.config.output_dir, 'recording': 'yes'}
        problems = []
        for topic, entry in check.items():
            for key, value in entry.items():
                values[f'{key}.{topic}'] = value
            if entry.get('published', 0) > entry['recorded']:
                problems.append(f'{topic}: {entry["published"] - entry["recorded"]} behind')
            if entry.get('grid_gaps', 0) and topic != names.CLOCK_TOPIC:
                problems.append(f'{topic}: {entry["grid_gaps"]} grid gaps')
            if entry.get('outliers', 0):
                problems.append(f'{topic}: {entry["outliers"]} stamps out of sequence')
        # Streams no publisher reports a count for: their loss check is the grid alone.
        values['no_published_count'] = ', '.join(
            t for t, e in check.items() if t in GRID_TOPICS and 'published' not in e
            and e['recorded'] > 0) or '-'
        if problems:
            # A count snapshot can lag by a message in flight; grid gaps are real losses.
            self.status.set(diagnostics.WARN, 'recording; ' + '; '.join(problems), values)
        else:
            self.status.set(diagnostics.OK, 'recording', values)

    def close(self) -> None:
        """Write the loss check into the metadata and close the bag (idempotent)."""
        if self._closed:
            return
        self._closed = True
        check = self.loss_check()
        self.writer.update_metadata({
            'recorder.loss_check': check,
            'recorder.wall_time_s': round(time.monotonic() - self._wall_start, 6),
        })
        self.writer.close()
        lines = [f'{t}: {e}' for t, e in check.items()]
        self.get_logger().info(f'bag closed: {self.config.output_dir}\n  ' + '\n  '.join(lines))


def main(args: list[str] | None = None) -> None:
    """Run the node until shutdown (Ctrl-C, SIGINT/SIGTERM: the bag is closed, exit 0)."""
    from uvms_msgs_py.shutdown import make_executor, StopSignal

    apply_ros_env_defaults()
    stop = StopSignal()
    stop.init(args)
    node = None
    executor = make_executor()  # the EventsExecutor (uvms_msgs_py.shutdown)
    try:
        node = RecorderNode()
        executor.add_node(node)
        stop.spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RecorderConfigError as exc:
        print(f'recorder_node: invalid configuration: {exc}', flush=True)
        raise SystemExit(2) from None
    finally:
        # Signals during the close would leave a half-written summary: ignore them now.
        stop.ignore()
        if node is not None:
            node.close()
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
