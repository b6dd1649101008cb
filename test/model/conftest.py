"""Fixtures of the model tests: the paper's configuration and variants built from it."""

from __future__ import annotations

from typing import Any

from model_support import neutral_dict, PAPER_CONFIG
import pytest
import yaml

from uvms_model import config_from_dict, UvmsModel


@pytest.fixture(scope="session")
def paper_dict() -> dict[str, Any]:
    """The parsed paper configuration (a fresh deep copy per use via ``copy``)."""
    return yaml.safe_load(PAPER_CONFIG.read_text())


@pytest.fixture(scope="session")
def paper_model() -> UvmsModel:
    return UvmsModel.from_yaml(PAPER_CONFIG)


@pytest.fixture(scope="session")
def neutral_model(paper_dict: dict[str, Any]) -> UvmsModel:
    return UvmsModel(config_from_dict(neutral_dict(paper_dict)))
