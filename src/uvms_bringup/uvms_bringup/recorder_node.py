"""ROS node of the run recorder (``ros2 run uvms_bringup recorder_node``), a managed node.

Lifecycle: ``configure`` validates the parameters (:mod:`uvms_bringup.recorder_parameters`;
a bad one leaves the node unconfigured, the field in the log and on ``/diagnostics``) and
opens the bag (:class:`uvms_bringup.recording.Recording`: the directory is created, every
topic registered); ``activate`` subscribes and records; ``deactivate`` unsubscribes (the
bag stays open, flushed); ``cleanup`` and ``shutdown`` close the bag (the loss check into
its metadata). ``autostart`` (default true) configures and activates at start. SIGINT /
SIGTERM end the node with status 0 in every state, the bag closed.

Raw subscriptions (``raw=True``: the serialized bytes go to the bag undecoded); only
``/diagnostics`` (low rate) is decoded, for the publishers' counts. Stamps: the message's
own sim time (``header.stamp`` / ``Clock.clock``, read from the CDR bytes) where the type
starts with a header or a time, else the recorder's clock at reception (markers). QoS:
streams reliable with a deep reader history (``history_depth``); latched topics transient
local (subscribing at ``activate`` still gets the latest plan); ``/clock`` best effort
unless ``clock_reliable``.
"""

from __future__ import annotations

import sys
import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from uvms_bringup import bag as bagmod
from uvms_bringup.recorder_parameters import (  # noqa: F401 - the config's public home
    CONTRACT_TYPES,
    PARAMETERS,
    RecorderConfig,
    RecorderConfigError,
)
from uvms_bringup.recording import git_revision, GRID_TOPICS, Recording  # noqa: F401
from uvms_msgs_py import diagnostics, names, ros_parameters
from uvms_msgs_py.managed import spin_managed

ROLE = 'records the contract topics of a run into a bag (rosbags, MCAP) for analysis'
DRAIN_MAX = 256  # samples taken directly per callback (see RecorderNode._subscribe)
CONTRACT_QOS: dict[str, str] = {t.name: t.qos for t in names.TOPICS}
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class RecorderNode(LifecycleNode):
    """Records the contract topics into a bag; reports counts and gaps on ``/diagnostics``."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE)
        # ROS refuses a value outside a declared range here (the caller exits with 2)
        self.autostart = bool(ros_parameters.declare(self, PARAMETERS).get('autostart', True))
        self.refusal = ''  # why configure failed
        self.recording: Recording | None = None
        self.config: RecorderConfig | None = None
        self._subs: list[tuple[Any, threading.Event]] = []  # (subscription, live)
        self._flush_timer: Any = None
        self._stopping = False
        self.status = diagnostics.StatusReporter(self, ROLE)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._update_status, clock=self._steady)
        self._update_status()

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters and open the bag (nothing recorded yet)."""
        try:
            self.config = RecorderConfig.from_parameters(
                ros_parameters.values(self, PARAMETERS))
            self.recording = Recording(self.config)
        except (RecorderConfigError, OSError) as exc:
            self.refusal = str(exc)
            self.get_logger().error(f'configure refused: {exc}')
            self._update_status()
            return FAILURE
        self.refusal = ''
        self.get_logger().info(
            f'bag open: {self.config.output_dir} ({len(self.config.topics)} topics)')
        self._update_status()
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Subscribe to every configured topic: recording starts."""
        assert self.config is not None
        self._subs = [self._subscribe(topic) for topic in self.config.topics]
        # The writer flushes on writes; this timer flushes a pending chunk when the topics
        # fall silent (end of a run), so a SIGKILL then loses nothing.
        self._flush_timer = self.create_timer(self.config.flush_period_s, self._flush,
                                              clock=self._steady)
        self.get_logger().info(f'recording into {self.config.output_dir}')
        self._update_status()
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Unsubscribe: recording stops, the bag stays open (flushed)."""
        for sub, live in self._subs:
            live.clear()  # first: the executor may still deliver a sample taken before
            self.destroy_subscription(sub)
        self._subs = []
        if self._flush_timer is not None:
            self.destroy_timer(self._flush_timer)
            self._flush_timer = None
        self._flush()
        self._update_status()
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Close the bag (its loss check into the metadata): back to unconfigured."""
        self.on_deactivate(state)
        self.close()
        self.recording = self.config = None
        self._update_status()
        return SUCCESS

    on_shutdown = on_cleanup  # close the bag, from any state

    # ------------------------------------------------------------------ recording
    def _subscribe(self, topic: str) -> Any:
        assert self.recording is not None and self.config is not None
        msgtype = CONTRACT_TYPES[topic]
        cls = bagmod.message_class(msgtype)
        kind = CONTRACT_QOS[topic]
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.config.history_depth,
            reliability=(ReliabilityPolicy.BEST_EFFORT
                         if kind == 'QOS_CLOCK' and not self.config.clock_reliable
                         else ReliabilityPolicy.RELIABLE),
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if kind == 'QOS_LATCHED'
                        else DurabilityPolicy.VOLATILE),
        )
        rec = self.recording
        stamped = bagmod.stamp_first(msgtype)
        write = rec.writer.write_raw
        clock = self.get_clock()
        stamps = rec.stamps(topic)
        is_diag = topic == names.DIAGNOSTICS_TOPIC
        live = threading.Event()
        live.set()

        def record(data: bytes) -> None:
            stamp = bagmod.cdr_stamp_ns(data) if stamped else None
            if stamp is None:
                stamp = clock.now().nanoseconds
            if stamps is not None:
                stamps.append(stamp)
            write(topic, msgtype, stamp, data)
            if is_diag:
                msg = deserialize_message(data, DiagnosticArray)
                for status in msg.status:
                    rec.take_published((kv.key, kv.value) for kv in status.values)

        def callback(data: bytes) -> None:
            if rec.closed or not live.is_set():  # deactivated: its handle is destroyed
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
        return sub, live

    def _flush(self) -> None:
        if self.recording is not None:
            self.recording.flush()

    def loss_check(self) -> dict[str, dict[str, int]]:
        """Return the loss check of the open bag (empty when unconfigured)."""
        return {} if self.recording is None else self.recording.loss_check()

    def _update_status(self) -> None:
        if self._stopping or not self.context.ok():
            return
        rec = self.recording
        if rec is None or rec.closed:  # unconfigured: why, if refused
            self.status.set(diagnostics.ERROR if self.refusal else diagnostics.OK,
                            f'unconfigured: {self.refusal}'.rstrip(': '), {})
            return
        warn, message, values = rec.status(recording=bool(self._subs))
        self.status.set(diagnostics.WARN if warn else diagnostics.OK, message, values)

    def close(self) -> None:
        """Write the loss check into the metadata and close the bag (idempotent)."""
        rec = self.recording
        if rec is None or rec.closed:
            return
        check = rec.close()
        lines = [f'{t}: {e}' for t, e in check.items()]
        self.get_logger().info(f'bag closed: {rec.config.output_dir}\n  ' + '\n  '.join(lines))


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT or SIGTERM (the bag is closed; exit 0 in every state)."""
    def release(node: RecorderNode) -> None:
        node.close()
        node._stopping = True  # no publish from here on

    spin_managed('recorder_node', lambda _stop: RecorderNode(), release, invalid_exit=2,
                 args=args, out=sys.stdout)


if __name__ == '__main__':
    main()
