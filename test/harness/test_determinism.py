"""Same scenario, same seed: the in-process twin writes the same messages.

Two in-process runs of the smoke scenario (noise on, a fault, a partial fault and a
restore) must record the same messages on every topic but ``/diagnostics`` (whose
statuses carry wall-clock figures such as the real-time factor), compared in canonical
CDR: each message decoded and encoded again by rosbags (``uvms_bringup.bag_compare``).
The raw bytes themselves are NOT reproducible: rclpy's serializer leaves the alignment
padding of CDR (e.g. between the ``name`` strings and the ``float64[]`` arrays of a
JointState) uninitialized, so two identical messages can differ in those bytes (found by
this test). The graph's own
determinism (two lockstep runs of ``sim_node``) is tested in ``test/sim``, and graph =
in-process in ``test_harness_graph.py``.
"""

from __future__ import annotations

from pathlib import Path
import subprocess

import pytest
import uvms_testing as ut

from uvms_bringup.bag_compare import canonical_messages
from uvms_msgs_py import names

pytestmark = [pytest.mark.slow]

SMOKE = ut.REPO / 'config' / 'scenarios' / 'smoke.yaml'


def _run(out: Path) -> Path:
    env = ut.setup_bash_env(ut.install_base())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    proc = subprocess.run(['uvms', 'run', str(SMOKE), '--in-process', '--out', str(out),
                           '--no-progress'], env=env, capture_output=True, text=True,
                          timeout=400)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out / 'smoke' / 'udmp_partial' / 'bag'


@pytest.mark.timeout(600)
def test_same_seed_gives_identical_in_process_bags(tmp_path: Path):
    first = canonical_messages(_run(tmp_path / 'a'))
    second = canonical_messages(_run(tmp_path / 'b'))
    topics = set(first) - {names.DIAGNOSTICS_TOPIC}
    assert topics == set(second) - {names.DIAGNOSTICS_TOPIC}
    for topic in (names.ACTUATORS_COMMAND_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC,
                  names.STATE_ODOMETRY_TOPIC):
        assert topic in topics and len(first[topic]) > 100
    for topic in sorted(topics):
        assert first[topic] == second[topic], f'{topic} differs between the two runs'
