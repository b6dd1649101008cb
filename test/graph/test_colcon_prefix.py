"""colcon build into a temporary prefix; resolve every executable as `ros2 run` does
(ament index marker + lib/<pkg>/<exe>), then start one from there and see it on the graph."""

import os
import subprocess

import pytest
import uvms_testing as ut

from uvms_msgs_py import names

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


@pytest.fixture(scope='module')
def temp_install(tmp_path_factory):
    root = tmp_path_factory.mktemp('colcon')
    colcon = ut.REPO / '.venv' / 'bin' / 'colcon'
    cmd = [str(colcon), '--log-base', str(root / 'log'), 'build',
           '--base-paths', str(ut.REPO / 'src'),
           '--build-base', str(root / 'build'), '--install-base', str(root / 'install'),
           '--event-handlers', 'console_direct-']
    # A clean environment: no sourced workspace, so the temp install chains no other.
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH',
                        'CMAKE_PREFIX_PATH')}
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return root / 'install'


def test_every_executable_resolves_from_the_temp_prefix(temp_install, monkeypatch):
    env = ut.setup_bash_env(temp_install)
    prefixes = env['AMENT_PREFIX_PATH'].split(os.pathsep)
    assert all(str(temp_install) in p for p in prefixes), prefixes
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    for pkg, exe in names.EXECUTABLES:
        marker = temp_install / pkg / 'share/ament_index/resource_index/packages' / pkg
        assert marker.is_file(), marker
        path = ut.ros2_run_resolve(pkg, exe)
        assert path == temp_install / pkg / 'lib' / pkg / exe
    config = temp_install / 'uvms_sim' / 'share' / 'uvms_sim' / 'config' / 'sim.yaml'
    assert config.is_file()
    assert (temp_install / 'uvms_model/share/uvms_model/config/uvms.yaml').is_file()


def test_node_from_temp_prefix_joins_the_graph(temp_install, ros_domain, tmp_path, probe,
                                               monkeypatch):
    env = ut.setup_bash_env(temp_install)
    env.update(ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    # The packages a process of that environment imports come from the temp prefix.
    where = subprocess.run(
        [str(ut.REPO / '.venv/bin/python'), '-c',
         'import uvms_sim, uvms_msgs_py; print(uvms_sim.__file__); print(uvms_msgs_py.__file__)'],
        env=env, capture_output=True, text=True, timeout=60, check=True,
    ).stdout.split()
    assert all(w.startswith(str(temp_install)) for w in where), where
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    exe = ut.ros2_run_resolve('uvms_sim', 'sim_node')
    group = ut.ProcessGroup(env, tmp_path)
    try:
        group.start([str(exe)])
        probe.wait_for_node(names.SIM_NODE)
        ut.wait_for(lambda: names.CLOCK_TOPIC in dict(probe.node.get_topic_names_and_types()),
                    what='/clock on the graph', on_timeout=group.report)
    finally:
        group.close()
