"""The report's loss check counts against the control period, edges included (no graph).

A synthetic bag (``BagWriter``, contract messages) holds ``/clock`` at every period of a
50 Hz grid, one stream at full rate, one at every other period (the median step of that
stream is two periods: without the period its losses were invisible) and one with gaps at
the start, in the middle and at the end. The expected counts are the ones written.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uvms_bringup import metrics as mt
from uvms_bringup import report
from uvms_bringup.bag import BagWriter
from uvms_bringup.rundata import load_run
from uvms_msgs_py import convert, names

RATE_HZ = 50.0
N = 501  # grid instants k = 0 .. 500 (10 s)
T_NS = 20_000_000
ACT = names.actuator_names(3)
HEAD, MIDDLE, TAIL = 3, 5, 7  # ground-truth odometry: k 0..2, 100..104, 494..500 missing
HALF = names.ACTUATORS_COMMAND_TOPIC  # every other period (k even)
FULL = names.ACTUATORS_APPLIED_TOPIC
GAPPY = names.GROUND_TRUTH_ODOMETRY_TOPIC


def _gappy(k: int) -> bool:
    return k < HEAD or 100 <= k < 100 + MIDDLE or k >= N - TAIL


def write_bag(path: Path, metadata: dict[str, str], rate_in_diagnostics: bool) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    effort = np.zeros(len(ACT))
    with BagWriter(path, metadata) as bag:
        for k in range(N):
            t = k / RATE_HZ
            st = convert.time_to_msg(t)
            bag.write(names.CLOCK_TOPIC, convert.clock_to_msg(t))
            bag.write(FULL, convert.actuators_to_msg(ACT, effort, st))
            if k % 2 == 0:
                bag.write(HALF, convert.actuators_to_msg(ACT, effort, st))
            if not _gappy(k):
                bag.write(GAPPY, convert.odometry_to_msg(np.zeros(6), np.zeros(6), st))
            if rate_in_diagnostics and k % 50 == 0:
                status = DiagnosticStatus(name=f'/{names.ALLOCATOR_NODE}', values=[
                    KeyValue(key='control_rate_hz', value=f'{RATE_HZ}')])
                arr = DiagnosticArray(status=[status])
                arr.header.stamp = st
                bag.write(names.DIAGNOSTICS_TOPIC, arr)


@pytest.mark.parametrize('source', ['metadata', 'diagnostics'])
def test_half_rate_and_edge_losses_are_counted_exactly(tmp_path: Path, source: str):
    meta = {'scenario': 'grid'} | ({'control_period_s': '0.02'} if source == 'metadata' else {})
    write_bag(tmp_path / 'bag', meta, rate_in_diagnostics=source == 'diagnostics')
    run = load_run(tmp_path / 'bag')
    assert run.control_period_s == pytest.approx(0.02)
    loss = report.loss_metrics(run)
    check = loss['messages']
    assert check[FULL]['grid_gaps'] == 0, check[FULL]
    assert check[HALF]['grid_gaps'] == (N - 1) // 2, check[HALF]  # the odd k: 250
    assert check[GAPPY]['grid_gaps'] == HEAD + MIDDLE + TAIL, check[GAPPY]
    assert loss['lost_messages'] == (N - 1) // 2 + HEAD + MIDDLE + TAIL
    assert loss['grid_period_s'] == pytest.approx(0.02)


def test_without_a_period_the_median_hides_the_half_rate_stream_and_says_so(tmp_path: Path):
    write_bag(tmp_path / 'bag', {'scenario': 'grid'}, rate_in_diagnostics=False)
    loss = report.loss_metrics(load_run(tmp_path / 'bag'))
    assert loss['grid_period_s'] is None
    assert loss['messages'][HALF]['grid_gaps'] == 0  # what the median step makes of it


def test_grid_gaps_head_middle_tail_closed_form():
    k = np.array([k for k in range(N) if not _gappy(k)], dtype=np.int64)
    g = mt.grid_gaps(k * T_NS, T_NS, start_ns=0, end_ns=(N - 1) * T_NS)
    assert (g.head, g.tail, g.missing) == (HEAD, TAIL, HEAD + MIDDLE + TAIL)
    assert list(g.gap_starts_ns) == [99 * T_NS]
    # without the edges only the middle gap is seen
    assert mt.grid_gaps(k * T_NS, T_NS).missing == MIDDLE
    # a stream at every other period: (N - 1) / 2 missing with the period, 0 by the median
    half = np.arange(0, N, 2, dtype=np.int64) * T_NS
    assert mt.grid_gaps(half, T_NS, 0, (N - 1) * T_NS).missing == (N - 1) // 2
    assert mt.grid_gaps(half).missing == 0
    # a single sample at the end of the run: every earlier instant is missing
    one = mt.grid_gaps([(N - 1) * T_NS], T_NS, 0, (N - 1) * T_NS)
    assert (one.head, one.tail, one.missing) == (N - 1, 0, N - 1)
    # an edge within half a period of the grid instant misses nothing
    assert k[0] == HEAD and mt.grid_gaps(k[:10] * T_NS + 4_000_000, T_NS,
                        start_ns=HEAD * T_NS).head == 0

