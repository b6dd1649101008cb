"""Onboard fault response benchmark: a re-plan of a 40 s remainder (issue 23).

Plans the paper's square at Case I's healthy feasible period (21.6 s, two periods, 1 kHz
internal rate, lead-in 0.15, lead-out 0.5 period: a 57 s plan), then times
:func:`uvms_planner.replan.respond` to the loss of thrusters 1 and 5 (the bracket) 40 s
before the end, i.e. a re-plan of a 40 s remainder (a re-timing),
and to the loss of 1, 5 and 2 (beyond redundancy: a stop). Minimum of repeats (other load
only adds time); the decision and the number of continuations evaluated are noted.
Target (issue 23): <= 0.3 s wall for the 40 s remainder.
"""

from __future__ import annotations

import time
from typing import Any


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
    return out


if __name__ == '__main__':
    for row in run():
        print(row)
