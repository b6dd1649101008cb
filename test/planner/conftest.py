"""Shared fixtures of the planner tests: the installed model files and cached plans.

Plans are expensive (about 1 s each on a loaded 2-core host), so every configuration is
planned once per session (``plans``) and shared by the tests that read it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from uvms_model import UvmsModel
from uvms_msgs_py import paths
import uvms_planner as up


@pytest.fixture(scope="session")
def paper_model() -> UvmsModel:
    return UvmsModel.from_yaml(paths.model_config_path())


@pytest.fixture(scope="session")
def lateral_model() -> UvmsModel:
    return UvmsModel.from_yaml(paths.model_file("uvms_lateral_arm.yaml"))


@pytest.fixture(scope="session")
def base_config() -> up.PlannerConfig:
    return up.PlannerConfig.from_yaml(paths.package_config_path("uvms_planner", "planner.yaml"))


# Compile (or load from numba's cache) the planner kernel at collection time: a first
# compile takes 1-3 minutes on a loaded host, longer than the per-test timeout, and
# collection is not under pytest-timeout. With the cache warm this costs about 1 s.
up.warm_up(UvmsModel.from_yaml(paths.model_config_path()))

LATERAL_Q0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.3, -1.6]


@pytest.fixture(scope="session")
def plans(paper_model, lateral_model, base_config) -> Callable[..., up.Plan]:
    cache: dict[tuple[str, tuple[tuple[str, Any], ...]], up.Plan] = {}

    def get(model: str = "paper", **over: Any) -> up.Plan:
        key = (model, tuple(sorted(over.items())))
        if key not in cache:
            params = base_config.to_parameters()
            # the tests plan at the configured period, without the (slow) LP bound, the
            # ensemble or the lag lead, unless a test asks for them
            params.update({"time_scaling.mode": "none", "path.period": 10.0,
                           "feasibility.bound_lp": False,
                           "feasibility.ensemble.size": 0,
                           "feasibility.lag.thruster_time_constant": 0.0,
                           "feasibility.lag.joint_time_constant": 0.0})
            if model == "lateral":
                params["initial_q"] = LATERAL_Q0
            params.update({k.replace("__", "."): v for k, v in over.items()})
            cfg = up.PlannerConfig.from_parameters(params)
            cache[key] = up.plan(paper_model if model == "paper" else lateral_model, cfg)
        return cache[key]

    return get
