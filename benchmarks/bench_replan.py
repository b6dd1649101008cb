"""Onboard fault response benchmark: a re-plan of a 40 s remainder (issue 23).

Plans the paper's square at Case I's healthy feasible period (21.6 s, two periods, 1 kHz
internal rate, lead-in 0.15, lead-out 0.5 period: a 57 s plan), then times
:func:`uvms_planner.replan.respond` to the loss of thrusters 1 and 5 (the bracket) 40 s
before the end, i.e. a re-plan of a 40 s remainder (a re-timing),
and to the loss of 1, 5 and 2 (beyond redundancy: a stop). Minimum of repeats (other load
only adds time); the decision and the number of continuations evaluated are noted.
Target (issue 23): <= 0.3 s wall for the 40 s remainder. The re-timing is timed again
with the continuation resampled in numpy as before :mod:`uvms_planner.resample`
(``replan_before`` in test/support, the tests' oracle: the same continuation bit for bit),
alternated with the compiled one (A/B).
"""

from __future__ import annotations

from pathlib import Path
import sys
import time
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def run() -> list[dict[str, Any]]:
    import numpy as np

    from uvms_model import UvmsModel
    from uvms_msgs_py.paths import model_config_path
    import uvms_planner as up
    from uvms_planner import replan

    model = UvmsModel.from_yaml(model_config_path())
    up.warm_up(model)
    params = up.PlannerConfig().to_parameters()
    params.update({'time_scaling.mode': 'none', 'path.period': 21.6, 'periods': 2,
                   'lead.in_periods': 0.15, 'feasibility.bound_lp': False})
    plan = up.plan(model, up.PlannerConfig.from_parameters(params))
    out = []
    for label, lost in (('bracket (1, 5)', (0, 4)), ('beyond redundancy (1, 5, 2)', (0, 4, 1))):
        e = np.ones(model.n_actuators)
        e[list(lost)] = 0.0
        t_report = plan.start_time + plan.duration - 40.0
        replan.respond(model, plan, e, t_report, replan.FaultResponseConfig())  # untimed
        best, decision = float('inf'), None
        for _ in range(3):
            t0 = time.perf_counter()
            _, decision = replan.respond(model, plan, e, t_report,
                                         replan.FaultResponseConfig())
            best = min(best, time.perf_counter() - t0)
        assert decision is not None
        out.append({'name': f'replan: 40 s remainder, {label}', 'value': best, 'unit': 's',
                    'note': f'{decision.action}, rate {decision.rate:.3f}, '
                            f'{decision.trials} continuations checked '
                            f'(plan {plan.duration:.1f} s at {plan.config.internal_rate_hz:g} '
                            'Hz; target <= 0.3 s)'})
    out.append(_ab_warp(model, plan))
    return out


def _ab_warp(model: Any, plan: Any) -> dict[str, Any]:
    """The bracket re-timing with the numpy resampling (before), alternated with the compiled."""
    import numpy as np

    from uvms_planner import replan

    if str(REPO / 'test' / 'support') not in sys.path:
        sys.path.insert(0, str(REPO / 'test' / 'support'))
    import replan_before

    e = np.ones(model.n_actuators)
    e[[0, 4]] = 0.0
    t_report = plan.start_time + plan.duration - 40.0
    current = replan.warped_plan
    best = {'before': float('inf'), 'after': float('inf')}
    try:
        for _ in range(3):
            for which, fn in (('before', replan_before.warped_plan), ('after', current)):
                replan.warped_plan = fn
                t0 = time.perf_counter()
                replan.respond(model, plan, e, t_report, replan.FaultResponseConfig())
                best[which] = min(best[which], time.perf_counter() - t0)
    finally:
        replan.warped_plan = current
    return {'name': 'A/B: replan, 40 s remainder, bracket, numpy resampling (before)',
            'value': best['before'], 'unit': 's',
            'note': f'min of 3; alternated with the compiled resampling: {best["after"]:.3f} s'}


if __name__ == '__main__':
    for row in run():
        print(row)
