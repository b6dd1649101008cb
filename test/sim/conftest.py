"""Fixtures of the simulator tests: the installed model and simulator configuration."""

from __future__ import annotations

from typing import Any

import pytest
import yaml

from uvms_model import UvmsModel
from uvms_msgs_py import paths


@pytest.fixture(scope='session')
def model() -> UvmsModel:
    return UvmsModel.from_yaml(paths.model_config_path())


@pytest.fixture(scope='session')
def sim_params() -> dict[str, Any]:
    """The installed ``sim.yaml`` parameters (a fresh dict per call of ``dict(...)``)."""
    path = paths.package_config_path('uvms_sim', 'sim.yaml')
    return yaml.safe_load(path.read_text())['sim_node']['ros__parameters']
