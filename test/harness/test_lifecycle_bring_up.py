"""uvms_bringup.lifecycle.bring_up against a scripted service peer (no ROS graph): the
standard lifecycle requests in the bring-up order (all configured, then all activated),
and a refused configure failing with the node's name and the reason from its status."""

from __future__ import annotations

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
import pytest

from uvms_bringup import lifecycle
from uvms_msgs_py import names


class Peer:
    """Answers GetState / ChangeState like rclpy's lifecycle nodes; records the requests."""

    def __init__(self, refuse: dict[str, str] | None = None, lose: set[str] = frozenset()
                 ) -> None:
        self.lose = set(lose)  # nodes whose first ChangeState answer is lost
        self.state = dict.fromkeys(lifecycle.BRING_UP_ORDER, 'unconfigured')
        self.refuse = refuse or {}
        self.requests: list[tuple[str, str]] = []
        self.statuses: dict[str, tuple[str, dict[str, str]]] = {}

    def call(self, srv_type, name, request, timeout_s, check, resend_s=None):
        node, service = name.strip('/').split('/')
        check()
        if srv_type is GetState:
            assert service == 'get_state'
            return GetState.Response(current_state=State(label=self.state[node]))
        assert srv_type is ChangeState and service == 'change_state'
        label = {Transition.TRANSITION_CONFIGURE: 'configure',
                 Transition.TRANSITION_ACTIVATE: 'activate'}[request.transition.id]
        self.requests.append((node, label))
        if label == 'configure' and node in self.refuse:
            self.statuses[node] = (f'unconfigured: {self.refuse[node]}', {})
            return ChangeState.Response(success=False)
        self.state[node] = 'inactive' if label == 'configure' else 'active'
        if node in self.lose:  # done, but the answer never arrives
            self.lose.discard(node)
            raise lifecycle.NoAnswerError(f'no answer from {name}')
        return ChangeState.Response(success=True)

    def status(self, node):
        return self.statuses.get(node)


def test_configures_every_node_in_order_then_activates_in_order():
    peer = Peer()
    order = lifecycle.BRING_UP_ORDER
    lifecycle.bring_up(peer, order, lambda: None, log=lambda _m: None)
    assert peer.requests == [(n, 'configure') for n in order] + [(n, 'activate') for n in order]
    assert set(peer.state.values()) == {'active'}


def test_the_bring_up_order_and_the_managed_nodes():
    assert lifecycle.BRING_UP_ORDER == (names.SIM_NODE, names.PLANNER_NODE,
                                        names.ALLOCATOR_NODE, names.RECORDER_NODE)
    managed = lifecycle.managed()
    assert set(managed) == lifecycle.LIFECYCLE_NODES
    assert list(managed) == sorted(managed, key=lifecycle.BRING_UP_ORDER.index)


def test_a_refused_configure_names_the_node_and_why_and_activates_nothing():
    why = 'recorder_node.output_dir: runs/x exists already (a bag is never overwritten)'
    peer = Peer(refuse={names.RECORDER_NODE: why})
    with pytest.raises(lifecycle.LifecycleError) as err:
        lifecycle.bring_up(peer, lifecycle.BRING_UP_ORDER, lambda: None)
    assert str(err.value) == f'node {names.RECORDER_NODE} refused configure: {why}'
    assert not [r for r in peer.requests if r[1] == 'activate']


def test_a_node_not_started_unconfigured_is_refused():
    peer = Peer()
    peer.state[names.SIM_NODE] = 'active'  # autostart was left on
    with pytest.raises(lifecycle.LifecycleError, match='sim_node is active, not unconfigured'):
        lifecycle.bring_up(peer, (names.SIM_NODE,), lambda: None)


def test_a_lost_answer_is_resolved_by_the_state_without_repeating_the_transition():
    peer = Peer(lose={names.SIM_NODE})
    lifecycle.bring_up(peer, lifecycle.BRING_UP_ORDER, lambda: None, log=lambda _m: None)
    assert peer.requests.count((names.SIM_NODE, 'configure')) == 1
    assert set(peer.state.values()) == {'active'}
