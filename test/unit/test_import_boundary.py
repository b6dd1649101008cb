"""The math core stays ROS-free: only node modules and uvms_msgs_py may import ROS.

Rule (checked by an AST scan of every ``.py`` under ``src/<pkg>/<pkg>/``):

- **Node modules** may import anything: files named ``*_node.py``, anything in a
  ``nodes/`` subpackage, the whole of ``uvms_bringup`` (CLI, recorder) and the whole of
  ``uvms_msgs_py`` (the message boundary).
- **Math modules** (everything else: ``uvms_model``, the planner/allocator/simulator
  cores) must not import ``rclpy``, ``rcl_interfaces``, ``rosidl_*``, ``rosbags``, any
  interface package (``*_msgs``, ``*_srvs``, ``*_interfaces``, ``*_actions``), a node
  module, ``uvms_bringup``, or a ROS-side ``uvms_msgs_py`` module. They may import the
  pure ``uvms_msgs_py.names``, ``.frames`` and ``.parameter_spec`` (scanned to stay ROS-free),
  and ``ament_index_python`` (a file-system lookup, no middleware).
"""

import ast
from pathlib import Path

import pytest
import uvms_testing as ut

SRC = ut.REPO / 'src'
PURE_MSGS_MODULES = {'uvms_msgs_py.names', 'uvms_msgs_py.frames', 'uvms_msgs_py.parameter_spec'}


def is_node_module(path: Path) -> bool:
    rel = path.relative_to(SRC)
    package = rel.parts[0]
    return (
        package in {'uvms_bringup', 'uvms_msgs_py'}
        or path.name.endswith('_node.py')
        or 'nodes' in rel.parts[2:-1]
    )


def is_forbidden(module: str) -> bool:
    top = module.split('.')[0]
    if module == 'uvms_msgs_py' or any(
        module == pure or module.startswith(pure + '.') for pure in PURE_MSGS_MODULES
    ):
        return False
    return (
        top in {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'rosbags', 'uvms_bringup',
                'uvms_msgs_py', 'message_filters', 'launch', 'launch_ros'}
        or top.startswith('rosidl')
        or top.endswith(('_msgs', '_srvs', '_interfaces', '_actions'))
        or module.split('.')[-1].endswith('_node')
        or '.nodes' in module
    )


def imported_modules(path: Path) -> list[tuple[int, str]]:
    package = '.'.join(path.relative_to(SRC).parts[1:-1])
    return imports_of(path.read_text(), package, str(path))


def imports_of(source: str, package: str, filename: str = '<src>') -> list[tuple[int, str]]:
    """Return ``(line, module)`` of every import (absolute, relative, importlib) in source."""
    tree = ast.parse(source, filename=filename)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[: len(base) - node.level + 1]
                module = '.'.join([*base, node.module] if node.module else base)
            else:
                module = node.module or ''
            found.append((node.lineno, module))
            # `from pkg import name` may import the submodule pkg.name: check both.
            found += [(node.lineno, f'{module}.{alias.name}') for alias in node.names]
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == 'import_module')
                   or (isinstance(node.func, ast.Name) and node.func.id == '__import__'))):
            found.append((node.lineno, node.args[0].value))
    return found


def python_files() -> list[Path]:
    return sorted(p for p in SRC.glob('*/*/**/*.py') if 'test' not in p.relative_to(SRC).parts)


MATH_FILES = [p for p in python_files() if not is_node_module(p)]
PURE_FILES = [SRC / 'uvms_msgs_py' / 'uvms_msgs_py' / f'{m.split(".")[1]}.py'
              for m in sorted(PURE_MSGS_MODULES)]


@pytest.mark.parametrize('path', MATH_FILES + PURE_FILES,
                         ids=lambda p: str(p.relative_to(SRC)))
def test_math_module_imports_no_ros(path):
    bad = [f'line {ln}: {mod}' for ln, mod in imported_modules(path)
           if is_forbidden(mod)]
    assert not bad, f'{path.relative_to(SRC)} imports ROS-side modules: {bad}'


def test_scan_covers_the_tree():
    files = python_files()
    assert any(p.name == 'sim_node.py' for p in files)
    assert all(p.name != 'sim_node.py' for p in MATH_FILES)
    assert any(p.parts[-3] == 'uvms_planner' for p in MATH_FILES)


@pytest.mark.parametrize(('source', 'forbidden'), [
    ('import rclpy', True),
    ('from rclpy.node import Node', True),
    ('from geometry_msgs.msg import Pose', True),
    ('import std_srvs.srv', True),
    ('from uvms_msgs_py import convert', True),
    ('from uvms_msgs_py import frames', False),
    ('from uvms_msgs_py.names import coordinate_names', False),
    ('from uvms_sim import sim_node', True),
    ('from . import sim_node', True),
    ('from .nodes import planner', True),
    ("importlib.import_module('rclpy')", True),
    ('import numpy as np', False),
    ('from ament_index_python.packages import get_package_share_directory', False),
])
def test_rule_itself(source, forbidden):
    mods = [m for _, m in imports_of(source, 'uvms_planner')]
    assert any(is_forbidden(m) for m in mods) == forbidden, mods


def test_relative_imports_resolve():
    mods = [m for _, m in imports_of('from .sim_node import SimNode', 'uvms_sim')]
    assert 'uvms_sim.sim_node' in mods and is_forbidden('uvms_sim.sim_node')
