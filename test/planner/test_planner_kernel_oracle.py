"""The allocation-free planner kernel against the kernel it replaced, bit for bit (issue 23).

``planner_kernel_before`` (test/support) is ``kernel.py`` before the step stopped
allocating (issue 23, item 4: planning speed): the same operations in the same order,
each into a new array. The rewrite must integrate the same plan to the last bit, in
every branch of the band chain: reassign and filter, singular-value damping, the
singularity avoidance, the drag gradient with its position term, CMP's single band,
UDMP Case II, the lateral arm's rank loss and a plan of two periods.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import planner_kernel_before as before
import pytest

import uvms_planner as up
from uvms_planner import kernel

CASES: dict[str, dict[str, Any]] = {
    "reassign": {},
    "filter": {"realizability.policy": "filter"},
    "damped": {"singularity.damping_threshold": 0.9, "singularity.max_damping": 0.3},
    "position_gradient": {"drag.position_gradient_time": 2.0},
    "cmp": {"method": "cmp"},
    "udmp_total": {"method": "udmp_total"},
    "two_periods": {"periods": 2},
    "lateral": {"model": "lateral"},
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_integrate_is_bit_for_bit_the_allocating_kernel(case, paper_model, lateral_model,
                                                        base_config, monkeypatch):
    over = dict(CASES[case])
    model = lateral_model if over.pop("model", "paper") == "lateral" else paper_model
    params = base_config.to_parameters()
    params.update({"time_scaling.mode": "none", "path.period": 6.0, "periods": 1,
                   "feasibility.bound_lp": False, "feasibility.ensemble.size": 0})
    if model is lateral_model:
        params["initial_q"] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.3, -1.6]
    params.update(over)
    calls: list[tuple[Any, ...]] = []
    real = kernel.integrate

    def spy(*args: Any) -> Any:
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(kernel, "integrate", spy)
    up.plan_once(model, up.PlannerConfig.from_parameters(params))
    assert len(calls) == 1
    new = real(*calls[0])
    old = before.integrate(*calls[0])
    assert len(new) == len(old) == 14
    for i, (a, b) in enumerate(zip(new, old, strict=True)):
        assert a.shape == b.shape and a.dtype == b.dtype, i
        # the same bits (array_equal would take -0.0 for 0.0)
        assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), (
            f"output {i} differs: max {np.max(np.abs(a - b)):.3g}")
    sigma = new[10]
    if case == "damped":  # the branch the case is for was taken
        assert np.any(new[11] > 0.0)
    assert np.all(np.isfinite(sigma))
