"""Every node executable starts from the install tree, reports on /diagnostics, honours
its installed parameter file, and stops cleanly on SIGINT."""

import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rcl_interfaces.srv import GetParameters
from std_srvs.srv import SetBool
import uvms_testing as ut

from uvms_msgs_py import names, paths, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(90)]

CONFIG = {
    'planner_node': ('uvms_planner', 'planner.yaml', True),
    'allocator_node': ('uvms_allocator', 'allocator.yaml', True),
    'sim_node': ('uvms_sim', 'sim.yaml', False),
    'recorder_node': ('uvms_bringup', 'recorder.yaml', True),
}


def latest_status(msgs, node):
    for msg in reversed(msgs):
        for status in msg.status:
            if status.name == f'/{node}':
                return status
    return None


@pytest.mark.parametrize(('pkg', 'exe'), names.NODE_EXECUTABLES,
                         ids=[f'{p}/{e}' for p, e in names.NODE_EXECUTABLES])
def test_node_starts_reports_and_uses_installed_params(processes, probe, pkg, exe):
    cfg_pkg, cfg_file, sim_time = CONFIG[exe]
    params = paths.package_config_path(cfg_pkg, cfg_file)  # share/<pkg>/config, no src
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    proc = processes.start(
        [str(ut.ros2_run_resolve(pkg, exe)), '--ros-args', '--params-file', str(params)]
    )
    probe.wait_for_node(exe)
    status = ut.wait_for(lambda: latest_status(diag, exe), what=f'{exe} status',
                         on_timeout=processes.report)
    detail = (status.message, [(kv.key, kv.value) for kv in status.values])
    if exe == 'planner_node' and status.level == DiagnosticStatus.WARN:
        # the installed planner.yaml plans the paper's literal square, which is infeasible
        # (docs/planner.md): once the plan is done its report warns, by design
        assert 'INFEASIBLE' in status.message, detail
    else:
        assert status.level == DiagnosticStatus.OK, detail
    assert status.message and 'not implemented' not in status.message
    assert any(kv.key == 'role' and kv.value for kv in status.values)

    response = probe.call(GetParameters, f'/{exe}/get_parameters',
                          GetParameters.Request(names=['use_sim_time']))
    assert response.values[0].bool_value is sim_time
    assert proc.alive(), processes.report()
    assert proc.stop() == 0, proc.output()


def test_allocator_fault_report_services(processes, probe):
    processes.start([str(ut.ros2_run_resolve('uvms_allocator', 'allocator_node'))])
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    probe.wait_for_node(names.ALLOCATOR_NODE)
    for actuator in ('thruster_5', 'joint_3'):
        response = probe.call(SetBool, names.allocator_fault_report_service(actuator),
                              SetBool.Request(data=True))
        assert response.success and response.message == f'{actuator} reported faulty'

    def reported():
        status = latest_status(diag, names.ALLOCATOR_NODE)
        values = {kv.key: kv.value for kv in status.values} if status else {}
        return values.get('reported_faults') == 'thruster_5, joint_3'

    ut.wait_for(reported, what='reported faults in diagnostics', on_timeout=processes.report)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize(('pkg', 'exe'), names.NODE_EXECUTABLES,
                         ids=[f'{p}/{e}' for p, e in names.NODE_EXECUTABLES])
def test_signal_during_start_up_exits_cleanly(processes, pkg, exe, sig):
    # 0.4 s after the start the node is still importing rclpy, numba and its kernels
    # (1-3 s here), before its main() installs the stop handlers: the console script's
    # launcher (uvms_msgs_py.launch) must turn the signal into a clean exit too. Where
    # the signal lands later, the node's own handlers must give the same result.
    proc = processes.start([str(ut.ros2_run_resolve(pkg, exe))])
    time.sleep(0.4)
    rc = proc.stop(sig=sig)
    assert rc == 0, proc.output()
    assert 'Traceback' not in proc.output(), proc.output()
