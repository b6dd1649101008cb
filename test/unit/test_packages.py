"""The six ament_python packages and the install tree `ros2 run` resolves (no ROS graph)."""

import configparser
import os
import subprocess
import sys

from catkin_pkg.package import parse_package
import pytest
import uvms_testing as ut

from uvms_msgs_py import names, paths

SRC = ut.REPO / 'src'
INSTALL = ut.install_base()


@pytest.mark.parametrize('pkg', ut.PACKAGES)
def test_manifest(pkg):
    manifest = parse_package(SRC / pkg / 'package.xml')
    assert manifest.name == pkg
    assert manifest.package_format == 3
    assert manifest.get_build_type() == 'ament_python'
    assert manifest.exec_depends, f'{pkg} declares no exec_depend'
    assert (SRC / pkg / 'resource' / pkg).is_file()


@pytest.mark.parametrize('pkg', ut.PACKAGES)
def test_setup_cfg_uses_underscore_keys(pkg):
    # The dash spelling (script-dir) breaks `ros2 run` (ros2/ros2cli#730).
    cfg = configparser.ConfigParser()
    cfg.read(SRC / pkg / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{pkg}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{pkg}'


def test_nodes_depend_on_what_they_use():
    for pkg, _ in names.NODE_EXECUTABLES:
        deps = {d.name for d in parse_package(SRC / pkg / 'package.xml').exec_depends}
        assert {'rclpy', 'uvms_msgs_py', 'diagnostic_msgs'} <= deps, pkg


@pytest.mark.parametrize(('pkg', 'exe'), names.EXECUTABLES,
                         ids=[f'{p}/{e}' for p, e in names.EXECUTABLES])
def test_install_tree_resolves_like_ros2_run(pkg, exe):
    path = ut.ros2_run_resolve(pkg, exe)
    assert INSTALL in path.parents
    assert path.parent == INSTALL / pkg / 'lib' / pkg


@pytest.mark.parametrize('pkg', ut.PACKAGES)
def test_packages_are_in_ament_index(pkg):
    assert paths.package_prefix(pkg) == INSTALL / pkg


@pytest.mark.parametrize(('pkg', 'cfg'), [
    ('uvms_planner', 'planner.yaml'), ('uvms_allocator', 'allocator.yaml'),
    ('uvms_sim', 'sim.yaml'), ('uvms_bringup', 'recorder.yaml'),
])
def test_node_config_installed_to_share(pkg, cfg):
    installed = paths.package_config_path(pkg, cfg)
    assert installed == INSTALL / pkg / 'share' / pkg / 'config' / cfg
    assert installed.read_text() == (ut.REPO / 'config' / cfg).read_text()
    assert paths.resolve_config(cfg, pkg) == installed


def test_model_config_installed_and_loadable():
    from uvms_model import UvmsModel

    source = ut.REPO / 'config' / 'uvms.yaml'
    installed = paths.model_config_path()
    assert installed == INSTALL / 'uvms_model' / 'share' / 'uvms_model' / 'config' / 'uvms.yaml'
    assert installed.read_bytes() == source.read_bytes()
    model = UvmsModel.from_yaml(installed)  # what a node started by `ros2 run` loads
    assert (model.dof, model.n_actuators) == (9, 11)


@pytest.mark.parametrize('name', ['uvms.yaml', 'uvms_lateral_arm.yaml'])
def test_one_model_file_rule_for_every_node(name):
    """Issue 25: a bare ``model_config`` means the same model file for the planner, the
    allocator and the tools (installed by ``uvms_model``); before, only the planner found
    ``uvms_lateral_arm.yaml`` (its own share), the allocator refused to configure."""
    from uvms_allocator import allocator_node
    from uvms_bringup import analysis, params
    from uvms_planner import planner_node

    installed = INSTALL / 'uvms_model' / 'share' / 'uvms_model' / 'config' / name
    assert paths.model_file(name) == installed == params.model_path(name)
    assert installed.read_bytes() == (ut.REPO / 'config' / name).read_bytes()
    models = [planner_node.load_model(name), allocator_node.load_model(name),
              analysis.load_model(name)]
    assert len({(m.dof, m.n_actuators, m.actuator_names) for m in models}) == 1


def test_config_errors_are_explicit(tmp_path):
    with pytest.raises(paths.ConfigNotFoundError, match='not in the ament index'):
        paths.package_config_path('no_such_package', 'x.yaml')
    with pytest.raises(paths.ConfigNotFoundError, match='installs no config file'):
        paths.package_config_path('uvms_sim', 'missing.yaml')
    with pytest.raises(paths.ConfigNotFoundError, match='does not exist'):
        paths.resolve_config(str(tmp_path / 'nope.yaml'), 'uvms_sim')
    local = tmp_path / 'mine.yaml'
    local.write_text('x: 1\n')
    assert paths.resolve_config(str(local), 'uvms_sim') == local


def run_cli(*args):
    exe = str(ut.ros2_run_resolve('uvms_bringup', 'uvms'))
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ))


def test_cli_version():
    out = run_cli('--version')
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'uvms 0.1.0'


def test_cli_info_lists_install_paths():
    out = run_cli('info')
    assert out.returncode == 0, out.stderr
    for pkg, exe in names.EXECUTABLES:
        assert str(INSTALL / pkg / 'lib' / pkg / exe) in out.stdout
    assert 'model config:' in out.stdout


def test_cli_info_fails_without_workspace():
    env = {k: v for k, v in os.environ.items() if k != 'AMENT_PREFIX_PATH'}
    exe = str(ut.ros2_run_resolve('uvms_bringup', 'uvms'))
    out = subprocess.run([exe, 'info'], capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 1
    assert 'packages not found' in out.stderr


def test_cli_unknown_verb_is_an_error():
    out = run_cli('fly')
    assert out.returncode == 2 and 'invalid choice' in out.stderr


def test_python_is_the_venv():
    assert sys.prefix != sys.base_prefix  # tests run in the project's .venv
