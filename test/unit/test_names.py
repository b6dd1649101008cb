"""The contract table: names, types, QoS, and docs/interfaces.md in step with it."""

import importlib

import pytest
import uvms_testing as ut

from uvms_msgs_py import names, qos

DOC = ut.REPO / 'docs' / 'interfaces.md'


def test_coordinate_and_actuator_names():
    assert names.coordinate_names(3) == (
        'x', 'y', 'z', 'roll', 'pitch', 'yaw', 'joint_1', 'joint_2', 'joint_3')
    assert names.velocity_names(2) == ('u', 'v', 'w', 'p', 'q', 'r', 'joint_1_rate',
                                       'joint_2_rate')
    an = names.actuator_names(3)
    assert an[:8] == tuple(f'thruster_{i}' for i in range(1, 9))
    assert an[8:] == ('joint_1', 'joint_2', 'joint_3')
    assert len(an) == 11  # the paper's p = 11
    assert names.coordinate_names(0) == names.VEHICLE_COORDINATE_NAMES
    with pytest.raises(ValueError, match='n_joints'):
        names.joint_names(-1)


def test_service_names():
    assert names.sim_fault_inject_service('thruster_1') == '/uvms/sim/faults/thruster_1/inject'
    assert (names.allocator_fault_report_service('joint_2')
            == '/uvms/allocator/faults/joint_2/report')
    for bad in ['', 'thruster 1', '1thruster', 'a/b']:
        with pytest.raises(ValueError, match='actuator name'):
            names.sim_fault_inject_service(bad)


def _interface_class(type_name: str):
    pkg, kind, cls = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), cls)


@pytest.mark.parametrize('topic', names.TOPICS, ids=lambda t: t.name)
def test_topic_types_and_qos_exist(topic):
    assert topic.name.startswith('/')
    assert _interface_class(topic.type) is not None
    assert topic.qos in qos.PROFILES


def test_topic_names_unique():
    all_names = [t.name for t in names.TOPICS]
    assert len(all_names) == len(set(all_names))


@pytest.mark.parametrize('service', names.SERVICES, ids=lambda s: s.pattern)
def test_service_types_exist(service):
    assert _interface_class(service.type) is not None


def test_latched_and_clock_profiles():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    by_name = {t.name: t for t in names.TOPICS}
    assert by_name[names.REFERENCE_TRAJECTORY_TOPIC].qos == 'QOS_LATCHED'
    assert by_name[names.REFERENCE_TASK_PATH_TOPIC].qos == 'QOS_LATCHED'
    assert qos.QOS_LATCHED.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.QOS_CLOCK.reliability == ReliabilityPolicy.BEST_EFFORT


def test_docs_list_the_whole_contract():
    text = DOC.read_text()
    for topic in names.TOPICS:
        row = next((ln for ln in text.splitlines() if ln.startswith(f'| `{topic.name}` |')), None)
        assert row is not None, f'{topic.name} has no table row in {DOC}'
        assert topic.type in row, f'{topic.name}: type {topic.type} not in its doc row'
        assert topic.qos in row, f'{topic.name}: QoS {topic.qos} not in its doc row'
    for service in names.SERVICES:
        assert f'`{service.pattern}`' in text, f'{service.pattern} missing from {DOC}'
    for token in ['thruster_1', 'thruster_8', 'joint_1', names.WORLD_NED_FRAME,
                  names.BASE_FRD_FRAME, names.WORLD_FRAME, names.BASE_FRAME]:
        assert token in text

