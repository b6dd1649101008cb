"""The one declaration of every ``planner_node`` parameter (no ROS imports).

Each :class:`~uvms_msgs_py.parameter_spec.ParameterSpec` holds a parameter's name, default,
type, unit, range (or choices), description and whether it is read-only. They are
written once, beside what they configure:

- the planner core's: the fields of :class:`uvms_planner.config.PlannerConfig`
  (``metadata['spec']``, :func:`uvms_planner.config.parameter_specs`), with one block
  per subsystem and the waypoint arrays;
- the fault response's: :data:`uvms_planner.replan.FAULT_RESPONSE_SPECS`;
- the node's own: :data:`NODE_SPECS` below.

From this table alone come the node's ``declare_parameter`` calls (``planner_node``),
the range and choice checks of ``PlannerConfig.from_parameters`` and
``FaultResponseConfig.validate``, and the parameter table of ``docs/planner.md``
(:func:`docs_table`; ``test/planner/test_planner_parameters.py`` checks that the page
holds exactly this table). ``python -m uvms_planner.parameters`` prints it.
"""

from __future__ import annotations

from collections.abc import Sequence

from uvms_msgs_py import parameter_spec
from uvms_msgs_py.parameter_spec import BOOL, DOUBLE, ParameterSpec, Range, STRING
from uvms_planner.config import parameter_specs
from uvms_planner.replan import FAULT_RESPONSE_SPECS

#: Node-only parameters (not the planner core's).
NODE_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec('idle.after_s', 5.0, DOUBLE, 's', Range(-1.0, 1e6),
                  'with a plan and a measured state, and no replan for this long (wall '
                  'time), the node drops its state subscriptions (the 100 Hz state is then '
                  'not delivered to it: off the control loop); -1: never'),
    ParameterSpec('idle.replan_state_wait_s', 2.0, DOUBLE, 's', Range(-1.0, 1e6),
                  'an idle ~/replan subscribes again and waits this long (wall time) for a '
                  'measured state'),
    ParameterSpec('plan_cache_dir', '', STRING, '', None,
                  'folder of plans the harness computed (uvms_planner.plan_cache): the '
                  "initial plan is taken from it when the key of this configuration matches; "
                  "'': always plan"),
    ParameterSpec('autostart', True, BOOL, '', None,
                  'configure and activate at start (ros2 run); false: wait unconfigured for '
                  'the lifecycle transitions'),
)


def table(sub_names: Sequence[str] | None = None) -> tuple[ParameterSpec, ...]:
    """Return every parameter the node declares (``sub_names``: its subsystems)."""
    return (*parameter_specs(sub_names), *FAULT_RESPONSE_SPECS, *NODE_SPECS)


#: The table with the default subsystems (what the docs list).
PARAMETERS: tuple[ParameterSpec, ...] = table()
SPECS: dict[str, ParameterSpec] = {p.name: p for p in PARAMETERS}


def docs_table() -> str:
    """Return the markdown parameter table of ``docs/planner.md``."""
    return parameter_spec.docs_table(PARAMETERS)


if __name__ == '__main__':
    print(docs_table(), end='')
