"""Test configuration: the suite runs against the colcon install tree, never src/.

``make test`` sources ``install/setup.bash`` before pytest. When pytest is started
without it (``.venv/bin/pytest``), this file adopts that environment itself. Either way
the session then checks that every workspace package imports from ``install/``.
"""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import sys

import pytest
import uvms_testing as ut

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

_INSTALL = ut.install_base()


def _adopt_install_env() -> None:
    if not (_INSTALL / 'setup.bash').is_file():
        raise pytest.UsageError(f'{_INSTALL} is not built: run `make setup` (or `make test`)')
    if str(_INSTALL) in os.environ.get('AMENT_PREFIX_PATH', ''):
        return
    env = ut.setup_bash_env(_INSTALL, base_env=dict(os.environ))
    for var in ('AMENT_PREFIX_PATH', 'PYTHONPATH', 'COLCON_PREFIX_PATH', 'PATH'):
        if var in env:
            os.environ[var] = env[var]
    for entry in reversed(env.get('PYTHONPATH', '').split(os.pathsep)):
        if entry and entry not in sys.path:
            sys.path.insert(0, entry)


_adopt_install_env()


def pytest_report_header(config: pytest.Config) -> str:
    return f'uvms install tree: {_INSTALL}'


def pytest_sessionstart(session: pytest.Session) -> None:
    import importlib

    src = (ut.REPO / 'src').resolve()
    for pkg in ut.PACKAGES:
        mod = importlib.import_module(pkg)
        where = Path(mod.__file__ or '').resolve()
        if src in where.parents or _INSTALL not in where.parents:
            raise pytest.UsageError(f'{pkg} imports from {where}, not from {_INSTALL}')


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test alone (also exported to child processes)."""
    with ut.isolated_domain() as lease:
        previous = os.environ.get('ROS_DOMAIN_ID')
        os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
        try:
            yield lease.domain_id
        finally:
            if previous is None:
                os.environ.pop('ROS_DOMAIN_ID', None)
            else:
                os.environ['ROS_DOMAIN_ID'] = previous


@pytest.fixture
def processes(ros_domain: int, tmp_path: Path) -> Iterator[ut.ProcessGroup]:
    """Start node processes in this test's domain; all of them are killed afterwards."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(ros_domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    group = ut.ProcessGroup(env, tmp_path)
    try:
        yield group
    finally:
        group.close()


@pytest.fixture
def probe(ros_domain: int) -> Iterator[ut.GraphProbe]:
    """A test-side node (private context) in this test's domain."""
    node = ut.GraphProbe(ros_domain)
    try:
        yield node
    finally:
        node.close()

