"""The harness holds the paused graph until the recorder has every message (no ROS graph)."""

from __future__ import annotations

import itertools

from uvms_bringup import harness
from uvms_msgs_py import names

SIM = ('lockstep: paused at t = 10.0 s', {'published./uvms/state/odometry': '1000',
                                          'published./clock': '1000'})


_DIAGNOSTICS = itertools.count(100)


def rec(odometry: int, clock: int, command: int) -> tuple[str, dict[str, str]]:
    # /diagnostics goes on at 1 Hz of the steady clock while the graph is paused: its
    # count rises in every report and must not hold the drain
    return ('recording', {'recorded./uvms/state/odometry': str(odometry),
                          'recorded./clock': str(clock),
                          'recorded./uvms/actuators/command': str(command),
                          f'recorded.{names.DIAGNOSTICS_TOPIC}': str(next(_DIAGNOSTICS)),
                          'bag': 'x'})


def test_recorder_has_published_compares_every_published_topic():
    assert harness.recorder_has_published(SIM, rec(1000, 1000, 990))
    assert not harness.recorder_has_published(SIM, rec(995, 1000, 990))
    assert not harness.recorder_has_published(SIM, rec(1000, 999, 990))
    assert not harness.recorder_has_published(SIM, None)
    assert not harness.recorder_has_published(None, rec(1000, 1000, 1000))
    assert not harness.recorder_has_published(('running', {}), rec(1000, 1000, 1000))


class FakeGraph:
    """Serves the recorder's successive /diagnostics reports, one per status() call."""

    def __init__(self, reports: list[tuple[str, dict[str, str]]]) -> None:
        self.reports = itertools.chain(reports, itertools.repeat(reports[-1]))
        self.calls = 0

    def status(self, node: str) -> tuple[str, dict[str, str]] | None:
        if node == names.SIM_NODE:
            return SIM
        self.calls += 1
        return next(self.reports)


def test_drain_waits_for_the_published_counts_then_one_steady_report():
    # behind, then caught up on the sim's topics while the allocator's last reply is still
    # arriving (990 -> 1000), then a report with the same counts: only then it returns
    reports = [rec(990, 990, 985), rec(1000, 1000, 990), rec(1000, 1000, 1000),
               rec(1000, 1000, 1000)]
    graph = FakeGraph(reports)
    logs: list[str] = []
    harness._drain_recorder(graph, lambda: None, logs.append, timeout_s=5.0)
    assert logs == []
    assert graph.calls == 4  # not earlier: the third report still changed the counts


def test_drain_gives_up_after_its_timeout_and_says_so():
    graph = FakeGraph([rec(995, 995, 995)])
    logs: list[str] = []
    harness._drain_recorder(graph, lambda: None, logs.append, timeout_s=0.2)
    assert len(logs) == 1 and 'not caught up' in logs[0]
