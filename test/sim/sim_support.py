"""Helpers of the simulator tests (a module of its own: ``conftest`` is not unique).

A test file imports these by name (``from sim_support import ...``): with two test folders
each holding a ``conftest.py``, ``from conftest import`` finds whichever pytest loaded
last.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from uvms_model import UvmsModel
from uvms_msgs_py.names import flatten_parameters
from uvms_sim import SimConfig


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
