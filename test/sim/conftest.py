"""Fixtures of the simulator tests: the installed model and simulator configuration."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
import yaml

from uvms_model import UvmsModel
from uvms_msgs_py import paths
from uvms_msgs_py.names import flatten_parameters
from uvms_sim import SimConfig


@pytest.fixture(scope='session')
def model() -> UvmsModel:
    return UvmsModel.from_yaml(paths.model_config_path())


@pytest.fixture(scope='session')
def sim_params() -> dict[str, Any]:
    """The installed ``sim.yaml`` parameters (a fresh dict per call of ``dict(...)``)."""
    path = paths.package_config_path('uvms_sim', 'sim.yaml')
    return yaml.safe_load(path.read_text())['sim_node']['ros__parameters']


def make_config(params: dict[str, Any], **overrides: Any) -> SimConfig:
    """Config from the installed parameters with dotted-name overrides."""
    merged = flatten_parameters(params)
    merged.update(overrides)
    return SimConfig.from_parameters(merged)


def neutral(model: UvmsModel, rho: float = 1025.0, links: bool = True,
            cg_at_cb: bool = False) -> UvmsModel:
    """The model made exactly neutrally buoyant body by body (optionally without the arm)."""
    cfg = model.config
    veh = dataclasses.replace(cfg.vehicle, displaced_volume=cfg.vehicle.mass / rho)
    if cg_at_cb:
        veh = dataclasses.replace(veh, center_of_gravity=veh.center_of_buoyancy)
    lks = tuple(dataclasses.replace(lk, displaced_volume=lk.mass / rho)
                for lk in cfg.links) if links else ()
    return UvmsModel(dataclasses.replace(cfg, vehicle=veh, links=lks))
