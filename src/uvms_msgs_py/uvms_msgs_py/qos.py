"""QoS profiles of the UVMS contract, as named constants (see ``docs/interfaces.md``).

- :data:`QOS_STREAM`: state, ground truth, setpoint, actuator and wrench streams.
  Reliable, keep last 10, volatile. Everything runs on one host (loopback or shared
  memory), where reliable delivery costs little (measured 0.3-0.6 ms median latency at
  up to 1 kHz), and the recorder and the analysis must not lose samples. A subscriber
  that prefers best effort (e.g. ``qos_profile_sensor_data``) still matches a reliable
  publisher; the reverse would not.
- :data:`QOS_LATCHED`: the planned trajectory and the task path. Reliable, transient
  local, keep last 1: published once per plan, and a node that starts later (recorder,
  visualization) still receives the latest plan.
- :data:`QOS_CLOCK`: ``/clock``, as ROS does it (``rclcpp::ClockQoS``, and the
  subscription rclpy's ``TimeSource`` makes): best effort, keep last 1, volatile. A
  stale tick is useless; the newest one wins.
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
