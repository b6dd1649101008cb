"""The recorder's capacity: the message rate it records without loss on the stream QoS.

``recorder_node`` runs as its own process (as in a run); this process publishes the
actuator stream (``sensor_msgs/JointState``, 11 actuators, 392 bytes of CDR) with the
contract's ``QOS_STREAM`` (reliable, keep last 10) at a paced rate, one phase per rate
(``PHASE_S`` seconds each), and reads the recorder's ``recorded.<topic>`` count from
``/diagnostics`` once it has settled. A phase is lossless when every message published
in it was recorded. With QOS_STREAM, a publisher whose 10-deep history overflows before
the recorder acknowledges drops samples: the recorder must keep up on its own.
The largest lossless rate is the capacity (on this machine, under its current load).
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any

RATES_HZ = (1000, 2000, 5000, 7500, 10000, 20000)
PHASE_S = 1.5


def _recorded(values: dict[str, str], key: str) -> int:
    return int(values.get(key, '0'))


def run() -> list[dict[str, Any]]:
    from diagnostic_msgs.msg import DiagnosticArray
    import numpy as np
    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from uvms_bringup.domain import lease_domain
    from uvms_msgs_py import convert, names, qos

    lease = lease_domain()
    out = Path(tempfile.mkdtemp(prefix='uvms-bench-recorder-')) / 'bag'
    env = {**os.environ, 'ROS_DOMAIN_ID': str(lease.domain_id),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    proc = subprocess.Popen(
        [sys.executable, '-m', 'uvms_bringup.recorder_node', '--ros-args',
         '-p', f'output_dir:={out}', '-p', 'use_sim_time:=false',
         '-p', 'control_period_s:=0.0001', '-p', f'topics:=[{names.ACTUATORS_APPLIED_TOPIC}]'],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    rows: list[dict[str, Any]] = []
    try:
        node = rclpy.create_node('uvms_bench_recorder', context=ctx)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        latest: dict[str, str] = {}

        def on_diag(msg: DiagnosticArray) -> None:
            for st in msg.status:
                if st.name == '/recorder_node':
                    latest.clear()
                    latest.update({kv.key: kv.value for kv in st.values})

        node.create_subscription(DiagnosticArray, names.DIAGNOSTICS_TOPIC, on_diag,
                                 qos.QOS_DIAGNOSTICS)
        pub = node.create_publisher(JointState, names.ACTUATORS_APPLIED_TOPIC, qos.QOS_STREAM)
        key = f'recorded.{names.ACTUATORS_APPLIED_TOPIC}'
        acts = names.actuator_names(3)

        def spin_for(seconds: float) -> None:
            stop = time.monotonic() + seconds
            while time.monotonic() < stop:
                executor.spin_once(timeout_sec=0.05)

        def settle(target: int, limit_s: float = 30.0) -> int:
            """Spin until the recorded count reaches ``target`` or stops growing (3 s)."""
            history: list[int] = []
            stop = time.monotonic() + limit_s
            while time.monotonic() < stop:
                spin_for(0.5)
                history.append(_recorded(latest, key))
                if history[-1] >= target or (len(history) > 6 and history[-1] == history[-7]):
                    break
            return _recorded(latest, key)

        warm = serialize_message(convert.actuators_to_msg(acts, np.zeros(11),
                                                          convert.time_to_msg(0.0)))
        deadline = time.monotonic() + 60.0
        while _recorded(latest, key) == 0:  # matched on both sides, first sample recorded
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError('recorder_node did not start recording')
            pub.publish(warm)
            spin_for(0.2)
        base = settle(10**9, limit_s=5.0)
        stamp_step = 1
        capacity = 0
        for rate in RATES_HZ:
            n = int(rate * PHASE_S)
            data = [serialize_message(convert.actuators_to_msg(
                acts, np.full(11, float(k)), convert.time_to_msg((stamp_step + k) * 1e-4)))
                for k in range(n)]
            stamp_step += n
            t0 = time.monotonic()
            for k, msg in enumerate(data):
                while time.monotonic() < t0 + k / rate:
                    pass  # paced without sleeping (sleep granularity is coarser)
                pub.publish(msg)
            achieved = n / (time.monotonic() - t0)
            now = settle(base + n)
            recorded = now - base
            base = now
            lost = n - recorded
            if lost == 0 and achieved >= 0.95 * rate:
                capacity = rate
            rows.append({'name': f'recorder, QOS_STREAM at {rate} msg/s: lost', 'value': lost,
                         'unit': 'messages', 'note': f'{recorded} of {n} recorded; '
                                                     f'publisher reached {achieved:.0f} msg/s'})
        rows.insert(0, {'name': 'recorder lossless capacity, QOS_STREAM (largest rate tried '
                                'with 0 lost)', 'value': capacity, 'unit': 'msg/s',
                        'note': f'rates tried {list(RATES_HZ)}, {PHASE_S} s each; one '
                                'JointState topic; the contract streams of a 100 Hz run '
                                'are about 1300 msg/s'})
    finally:
        rclpy.try_shutdown(context=ctx)
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        lease.release()
    return rows


if __name__ == '__main__':
    for row in run():
        print(f"{row['name']}: {row['value']} {row['unit']}  ({row.get('note', '')})")
