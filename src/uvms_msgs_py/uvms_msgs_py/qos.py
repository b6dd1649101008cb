"""QoS profiles of the UVMS contract, as named constants (see ``docs/interfaces.md``).

- :data:`QOS_STREAM`: state, ground truth, setpoint, actuator and wrench streams.
  Reliable, keep last 10, volatile. Everything runs on one host (loopback or shared
  memory), where reliable delivery costs little (measured 0.3-0.6 ms median latency at
  up to 1 kHz), and the recorder and the analysis must not lose samples. A subscriber
  that prefers best effort (e.g. ``qos_profile_sensor_data``) still matches a reliable
  publisher; the reverse would not.
- :data:`QOS_STREAM_WRITER`: the same profile for the stream *publishers*, keep last 1000.
  A reliable keep-last writer overwrites samples its readers have not acknowledged when
  its history is full: with depth 10 a recorder starved of CPU for 0.1 s (the lockstep
  graph at 2x real time on 2 cores, 11 streams) lost up to 100 messages a stream. 1000
  samples (10 s at 100 Hz, about 0.3 MB a stream) absorb that lag; readers keep their own
  depth (the allocator 10: it wants the newest state, the recorder 10000). Depth is not
  part of QoS matching, so every reader of ``QOS_STREAM`` still matches.
- :data:`QOS_LATCHED`: the planned trajectory and the task path. Reliable, transient
  local, keep last 1: published once per plan, and a node that starts later (recorder,
  visualization) still receives the latest plan.
- :data:`QOS_CLOCK`: ``/clock``, as ROS does it (``rclcpp::ClockQoS``, and the
  subscription rclpy's ``TimeSource`` makes): best effort, keep last 1, volatile. A
  stale tick is useless; the newest one wins.
- :data:`QOS_CLOCK_WRITER`: the simulator's ``/clock`` *publisher*: reliable, keep last
  1000. A reliable writer matches every ``/clock`` reader (the nodes' best-effort time
  sources get best effort from it), and a reliable reader (the recorder with
  ``clock_reliable``, as ``uvms run`` starts it) gets every tick: best-effort ``/clock``
  lost 14-15 of 5454 messages in a lockstep run at 5x real time on 2 cores, where the
  recorder's middleware threads were starved of CPU (issue 17).
- :data:`QOS_DIAGNOSTICS`: reliable, keep last 10, volatile (low rate).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

QOS_STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
QOS_STREAM_WRITER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
QOS_LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
QOS_CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
QOS_CLOCK_WRITER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
QOS_DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Profile by the name used in :data:`uvms_msgs_py.names.TOPICS`.
PROFILES: dict[str, QoSProfile] = {
    'QOS_STREAM': QOS_STREAM,
    'QOS_LATCHED': QOS_LATCHED,
    'QOS_CLOCK': QOS_CLOCK,
    'QOS_DIAGNOSTICS': QOS_DIAGNOSTICS,
}
