"""The executor every node spins (``uvms_msgs_py.shutdown.make_executor``).

The ``EventsExecutor`` is rclpy's experimental one: before the nodes use it, what they
need from it is checked here, each against what the test itself published or called:
timers on the steady clock and on sim time (driven by a ``/clock`` the test publishes),
a service with a client's done callback, the parameter services (set through
``SetParameters``, read back), raw subscriptions (the recorder's), and a ``spin_once``
that returns when nothing happens (the stop flag is checked between calls). The same
checks run on the ``SingleThreadedExecutor`` fallback. Each node's clean exit on SIGINT
and SIGTERM with it is in ``test_nodes.py`` and below.
"""

from __future__ import annotations

import signal
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue, SetParametersResult
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
import uvms_testing as ut

from uvms_msgs_py import names, qos
from uvms_msgs_py.shutdown import executor_kind, EXECUTOR_VAR, make_executor


def test_executor_kind_reads_the_variable(monkeypatch):
    monkeypatch.delenv(EXECUTOR_VAR, raising=False)
    assert executor_kind() == 'events'
    monkeypatch.setenv(EXECUTOR_VAR, ' Single ')
    assert executor_kind() == 'single'
    monkeypatch.setenv(EXECUTOR_VAR, 'multi')
    with pytest.raises(ValueError, match=EXECUTOR_VAR):
        executor_kind()


@pytest.mark.timeout(60)
@pytest.mark.parametrize('kind', ['events', 'single'])
def test_executor_runs_what_the_nodes_need(ros_domain, monkeypatch, kind):
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    monkeypatch.setenv(EXECUTOR_VAR, kind)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    server = rclpy.create_node('uvms_exec_server', context=context)
    user = rclpy.create_node('uvms_exec_user', context=context, parameter_overrides=[
        Parameter('use_sim_time', value=True)])
    executor = make_executor(context=context)
    is_events = not isinstance(executor, SingleThreadedExecutor)
    assert is_events == (kind == 'events')
    counts = {'steady': 0, 'sim': 0, 'served': 0, 'answered': 0}
    raw: list[bytes] = []
    steady = Clock(clock_type=ClockType.STEADY_TIME)

    def bump(key):
        counts[key] += 1

    server.create_timer(0.01, lambda: bump('steady'), clock=steady)
    user.create_timer(0.1, lambda: bump('sim'))  # sim time: fires only as /clock advances
    clock_pub = server.create_publisher(ClockMsg, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    sim_ns = [0]

    def tick():  # 10 ms of sim time per 1 ms of wall time
        sim_ns[0] += 10_000_000
        clock_pub.publish(ClockMsg(clock=Time(sec=sim_ns[0] // 10**9,
                                              nanosec=sim_ns[0] % 10**9)))

    server.create_timer(0.001, tick, clock=steady)

    def serve(_req, resp):
        bump('served')
        resp.success = True
        return resp

    server.create_service(Trigger, '~/check', serve)
    server.declare_parameter('gain', 1.0)
    server.add_on_set_parameters_callback(lambda ps: SetParametersResult(successful=True))
    client = user.create_client(Trigger, '/uvms_exec_server/check')
    params = user.create_client(SetParameters, '/uvms_exec_server/set_parameters')
    user.create_subscription(JointState, '/uvms_exec_raw', raw.append, qos.QOS_STREAM,
                             raw=True)
    pub = server.create_publisher(JointState, '/uvms_exec_raw', qos.QOS_STREAM)
    futures = []

    def call():
        if client.service_is_ready():
            f = client.call_async(Trigger.Request())
            f.add_done_callback(lambda _f: bump('answered'))
        if params.service_is_ready() and not futures:
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.5)
            futures.append(params.call_async(SetParameters.Request(
                parameters=[ParameterMsg(name='gain', value=value)])))
        pub.publish(JointState(name=['joint_1'], position=[0.5]))

    user.create_timer(0.05, call, clock=steady)
    executor.add_node(server)
    executor.add_node(user)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:
            executor.spin_once(timeout_sec=0.05)
            if (counts['sim'] >= 5 and counts['answered'] >= 5 and len(raw) >= 5
                    and futures and futures[0].done()):
                break
        assert counts['steady'] >= 10, counts
        assert counts['sim'] >= 5 and user.get_clock().now().nanoseconds > 0, counts
        assert counts['answered'] >= 5 and counts['served'] >= counts['answered'], counts
        assert futures and futures[0].done() and futures[0].result().results[0].successful
        assert server.get_parameter('gain').value == 2.5
        assert raw and all(isinstance(b, bytes) for b in raw)
        # nothing ready: spin_once returns after its timeout, so the stop flag is read
        executor.remove_node(user)
        executor.remove_node(server)
        t1 = time.monotonic()
        executor.spin_once(timeout_sec=0.05)
        assert time.monotonic() - t1 < 5.0
    finally:
        executor.shutdown()
        server.destroy_node()
        user.destroy_node()
        context.try_shutdown()


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize(('pkg', 'exe'), names.NODE_EXECUTABLES,
                         ids=[f'{p}/{e}' for p, e in names.NODE_EXECUTABLES])
def test_running_node_stops_cleanly(processes, probe, pkg, exe, sig):
    """A node up and reporting (spinning its executor) exits 0 with no traceback."""
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    proc = processes.start([str(ut.ros2_run_resolve(pkg, exe))])
    probe.wait_for_node(exe)
    ut.wait_for(lambda: any(s.name == f'/{exe}' for m in list(diag) for s in m.status),
                what=f'{exe} on /diagnostics', on_timeout=processes.report)
    assert proc.alive(), processes.report()
    rc = proc.stop(sig=sig)
    assert rc == 0, proc.output()
    assert 'Traceback' not in proc.output(), proc.output()
