"""``ros2 launch uvms_bringup uvms.launch.py`` as far as it can be checked without launch.

``launch`` and ``launch_ros`` are on no registry here (TOOLCHAIN.md), so the file is
checked against their jazzy release: it imports only names listed below, calls them only
with keywords their jazzy signatures take, and run against recording stand-ins of those
names it builds the graph it says (every package, executable, parameter file, parameter
and argument it names exists in the install tree; the managed nodes are those
``uvms run`` drives, configured then activated in the bring-up order). The real
``ros2 launch`` was run by hand once (docs/architecture.md, "Launch file").
"""

from __future__ import annotations

import ast
from pathlib import Path
import sys
import types

import pytest
import uvms_testing as ut
import yaml

from uvms_bringup import lifecycle
from uvms_msgs_py import paths
from uvms_msgs_py.names import flatten_parameters

SOURCE = Path(__file__).resolve().parents[2] / 'src' / 'uvms_bringup' / 'launch' / 'uvms.launch.py'

# The names this launch file may import, and the keywords each takes, read from the jazzy
# sources (ros2/launch branch jazzy, launch 3.4.3; ros2/launch_ros branch jazzy,
# launch_ros 0.26.6): the `__all__` of launch/launch/{__init__,actions/__init__,
# substitutions/__init__}.py and launch_ros/launch_ros/{actions,event_handlers,events,
# events/lifecycle,substitutions}/__init__.py, launch_ros/parameter_descriptions.py, and
# the `__init__` signatures of those classes (Node's **kwargs go to ExecuteProcess, which
# takes `output`; OnStateTransition's to EventHandler, which takes `handle_once`).
# `git -C <mirror of ros2/launch_ros> show jazzy:launch_ros/launch_ros/actions/__init__.py`
_NODE_KW = {'executable', 'package', 'name', 'namespace', 'exec_name', 'parameters',
            'remappings', 'ros_arguments', 'arguments', 'output', 'emulate_tty',
            'respawn', 'respawn_delay', 'additional_env', 'cwd', 'env', 'sigterm_timeout',
            'sigkill_timeout', 'on_exit', 'prefix', 'condition'}
JAZZY: dict[str, dict[str, set[str]]] = {
    'launch': {'LaunchDescription': {'deprecated_reason'}},
    'launch.actions': {
        'DeclareLaunchArgument': {'default_value', 'description', 'choices', 'condition'},
        'EmitEvent': {'event', 'condition'},
        'RegisterEventHandler': {'condition'},
        'LogInfo': {'msg', 'condition'},
        'GroupAction': {'actions', 'scoped', 'launch_configurations'},
        'Shutdown': {'reason'}, 'TimerAction': {'period', 'actions', 'cancel_on_shutdown'},
    },
    'launch.substitutions': {'LaunchConfiguration': {'default'}, 'PathJoinSubstitution': set(),
                             'TextSubstitution': {'text'}},
    'launch_ros.actions': {'Node': _NODE_KW, 'LifecycleNode': _NODE_KW,
                           'LifecycleTransition': {'lifecycle_node_names', 'transition_ids'}},
    'launch_ros.event_handlers': {'OnStateTransition': {
        'entities', 'target_lifecycle_node', 'transition', 'start_state', 'goal_state',
        'matcher', 'handle_once'}},
    'launch_ros.events': {'matches_node_name': set()},
    'launch_ros.events.lifecycle': {'ChangeState': {'lifecycle_node_matcher', 'transition_id'},
                                    'StateTransition': {'action', 'msg'}},
    'launch_ros.parameter_descriptions': {'ParameterValue': {'value_type'}},
    'launch_ros.substitutions': {'FindPackageShare': set(), 'FindPackagePrefix': set()},
}


def _imports(tree: ast.Module) -> list[tuple[str, str]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, '') for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            out += [(node.module or '', alias.name) for alias in node.names]
    return out


def test_imports_only_jazzy_launch_names():
    tree = ast.parse(SOURCE.read_text())  # valid Python
    found = _imports(tree)
    assert found
    for module, name in found:
        assert name and name in JAZZY.get(module, {}), f'{module} {name}: not in jazzy launch'


class _Made:
    """A stand-in object: what was made, with which arguments."""

    def __init__(self, kind: str, args: tuple, kwargs: dict) -> None:
        self.kind, self.args, self.kwargs = kind, args, kwargs


def _stand_ins(made: list[_Made]) -> dict[str, types.ModuleType]:
    """Modules whose names record their calls; a keyword jazzy does not take is refused."""
    modules = {}
    for module, members in JAZZY.items():
        mod = types.ModuleType(module)
        for name, keywords in members.items():
            def make(*args, _name=name, _kw=frozenset(keywords), **kwargs):
                unknown = set(kwargs) - _kw
                if unknown:
                    raise TypeError(f'{_name}() takes no {sorted(unknown)} in jazzy')
                if _name == 'matches_node_name':
                    return ('matcher', args[0])
                made.append(_Made(_name, args, kwargs))
                return made[-1]
            setattr(mod, name, make)
        modules[module] = mod
    for parent in ('launch', 'launch_ros'):
        modules.setdefault(parent, types.ModuleType(parent))
    return modules


@pytest.fixture(scope='module')
def launched() -> tuple[types.ModuleType, list[_Made]]:
    """The installed launch file run against the stand-ins: (module, everything made)."""
    installed = (paths.package_prefix('uvms_bringup') / 'share' / 'uvms_bringup' / 'launch'
                 / 'uvms.launch.py')  # where `ros2 launch uvms_bringup uvms.launch.py` looks
    assert installed.is_file(), f'{installed}: not installed (setup.py data_files)'
    assert installed.read_text() == SOURCE.read_text(), 'install/ is stale: make setup'
    made: list[_Made] = []
    saved = {k: sys.modules.get(k) for k in JAZZY} | {k: sys.modules.get(k)
                                                      for k in ('launch', 'launch_ros')}
    sys.modules.update(_stand_ins(made))
    try:
        module = types.ModuleType('uvms_launch')
        exec(compile(installed.read_text(), str(installed), 'exec'), module.__dict__)  # noqa: S102
        module.description = module.generate_launch_description()
    finally:
        for key, value in saved.items():
            if value is None:
                sys.modules.pop(key, None)
            else:
                sys.modules[key] = value
    return module, made


def _of(made, kind):
    return [m for m in made if m.kind == kind]


def test_every_node_executable_and_parameter_file_is_installed(launched):
    module, made = launched
    nodes = _of(made, 'Node') + _of(made, 'LifecycleNode')
    assert sorted(n.kwargs['name'] for n in nodes) == sorted(lifecycle.BRING_UP_ORDER)
    for node in nodes:
        package, name = node.kwargs['package'], node.kwargs['name']
        assert node.kwargs['executable'] == name
        ut.ros2_run_resolve(package, name)  # as `ros2 run` resolves it
        share, _, file = node.kwargs['parameters'][0].args[0]
        assert share.kind == 'FindPackageShare' and share.args == (package,)
        params_file = paths.package_config_path(package, file)
        assert params_file.is_file(), params_file
        declared = flatten_parameters(yaml.safe_load(params_file.read_text())[name][
            'ros__parameters'])
        for key in node.kwargs['parameters'][1]:
            assert key in declared, f'{name}: {key} is not in {params_file}'


def test_arguments_are_declared_and_each_sets_a_parameter(launched):
    module, made = launched
    declared = {a.args[0]: a.kwargs for a in _of(made, 'DeclareLaunchArgument')}
    assert set(declared) == {'timing_mode', 'output_dir', 'method'}
    used = {v.args[0].args[0] for node in _of(made, 'Node') + _of(made, 'LifecycleNode')
            for v in node.kwargs['parameters'][1].values()}
    assert used == set(declared)
    assert declared['timing_mode']['default_value'] == 'realtime'  # real time by default
    from uvms_planner.config import METHODS
    from uvms_sim.parameters import TIMING_MODES

    assert set(declared['timing_mode']['choices']) == set(TIMING_MODES)
    assert set(declared['method']['choices']) == set(METHODS)


def test_managed_nodes_are_configured_then_activated_in_order(launched):
    module, made = launched
    from lifecycle_msgs.msg import Transition

    assert (module.TRANSITION_CONFIGURE, module.TRANSITION_ACTIVATE) == (
        Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE)
    managed = lifecycle.managed()
    assert tuple(module.MANAGED) == managed, 'the launch file and uvms_bringup.lifecycle'
    for node in _of(made, 'LifecycleNode'):
        assert node.kwargs['parameters'][-1] == {'autostart': False}
    assert {n.kwargs['name'] for n in _of(made, 'LifecycleNode')} == set(managed)
    assert not {n.kwargs['name'] for n in _of(made, 'Node')} & set(managed)

    def change(event):
        (_, name), tid = event.kwargs['lifecycle_node_matcher'], event.kwargs['transition_id']
        return name, {Transition.TRANSITION_CONFIGURE: 'configure',
                      Transition.TRANSITION_ACTIVATE: 'activate'}[tid]

    # the chain: the first request, then each handler's (when X reaches Y: request Z)
    entities = module.description.args[0]
    first = [change(e.kwargs['event']) for e in entities if getattr(e, 'kind', '') == 'EmitEvent']
    chain = {}
    for reg in [e for e in entities if getattr(e, 'kind', '') == 'RegisterEventHandler']:
        handler = reg.args[0]
        assert handler.kwargs['handle_once']
        who = handler.kwargs['target_lifecycle_node'].kwargs['name']
        chain[(who, handler.kwargs['goal_state'])] = change(handler.kwargs['entities'][0]
                                                           .kwargs['event'])
    order, step = list(first), first[0]
    while True:
        reached = (step[0], 'inactive' if step[1] == 'configure' else 'active')
        if reached not in chain:
            break
        step = chain.pop(reached)
        order.append(step)
    assert order == [(n, 'configure') for n in managed] + [(n, 'activate') for n in managed]
    assert not chain
