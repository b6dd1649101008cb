"""Fixtures of the model tests: the paper's configuration and variants built from it."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from uvms_model import config_from_dict, UvmsModel

REPO = Path(__file__).resolve().parents[2]
PAPER_CONFIG = REPO / "config" / "uvms.yaml"


@pytest.fixture(scope="session")
def paper_dict() -> dict[str, Any]:
    """The parsed paper configuration (a fresh deep copy per use via ``copy``)."""
    return yaml.safe_load(PAPER_CONFIG.read_text())


@pytest.fixture(scope="session")
def paper_model() -> UvmsModel:
    return UvmsModel.from_yaml(PAPER_CONFIG)


def neutral_dict(base: dict[str, Any], rho: float = 1025.0) -> dict[str, Any]:
    """The paper's system made exactly neutrally buoyant body by body (V = m / rho)."""
    data = copy.deepcopy(base)
    root = data["uvms_model"]
    root["vehicle"]["displaced_volume"] = root["vehicle"]["mass"] / rho
    for link in root["arm"]["links"]:
        link["displaced_volume"] = link["mass"] / rho
    return data


@pytest.fixture(scope="session")
def neutral_model(paper_dict: dict[str, Any]) -> UvmsModel:
    return UvmsModel(config_from_dict(neutral_dict(paper_dict)))


def random_state(model: UvmsModel, rng: np.random.Generator, speed: float = 0.5
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration (pitch well inside +-90 deg) and quasi-velocity."""
    q = np.empty(model.dof)
    q[0:3] = rng.uniform(-5.0, 5.0, 3)
    q[3] = rng.uniform(-np.pi, np.pi)
    q[4] = rng.uniform(-1.2, 1.2)
    q[5] = rng.uniform(-np.pi, np.pi)
    q[6:] = rng.uniform(-np.pi, np.pi, model.n_joints)
    w = rng.uniform(-speed, speed, model.dof)
    return q, w
