"""Validate every node's parameters before anything starts, in the scenario's words.

:func:`uvms_bringup.params.node_parameters` builds each node's ``ros__parameters`` from a
scenario and its overrides; :func:`check_node_parameters` runs each through the node's
own config class (``PlannerConfig``, ``AllocatorConfig``, ``SimConfig``,
``RecorderConfig``) and the model file through ``uvms_model.load_config``, so an invalid
override (``sim: {integrator: rk5}``) stops ``uvms run`` and the in-process twin before
a process starts. :func:`scenario_field` turns the node's message back into the field the
user wrote: ``initial_q[6]`` becomes ``scenario.initial_joints[0]``,
``sim_node.integrator`` becomes ``scenario.sim.integrator``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
import re
from typing import Any

from uvms_bringup.scenario import Scenario, ScenarioError
from uvms_msgs_py import names
from uvms_msgs_py.names import flatten_parameters

# node parameter -> scenario field, for parameters the scenario sets from its own fields
_FROM_SCENARIO: dict[str, dict[str, str]] = {
    'planner': {
        'method': 'methods', 'model_config': 'model', 'path.period': 'path.period_s',
        'path.size': 'path.size_m', 'path.preset': 'path.preset', 'harmonics': 'path.harmonics',
        'periods': 'duration_periods', 'time_scaling.mode': 'time_scaling',
        'feasibility.faults.times': 'events', 'feasibility.faults.actuators': 'events',
        'feasibility.faults.efficiencies': 'events',
    },
    'allocator': {
        'model_config': 'model', 'control_rate_hz': 'rates.control_hz',
        'allocation': 'allocation', 'model_error.scale': 'model_error.scale',
        'model_error.seed': 'model_error.seed',
    },
    'sim': {
        'model_config': 'model', 'control_rate_hz': 'rates.control_hz',
        'plant_rate_hz': 'rates.plant_hz', 'timing_mode': 'timing',
        'noise.enabled': 'noise.enabled', 'noise.seed': 'noise.seed',
        'fault_report': 'fault_detection_delay_s',
        'fault_detection_delay_s': 'fault_detection_delay_s',
        'lockstep.pause_times_s': 'events', 'realtime.start_paused': 'timing',
    },
    'recorder': {'control_period_s': 'rates.control_hz'},
}
# `<node_key>.<param>[<index>]: <why>` or `<param> <why>` (the recorder's style)
_MESSAGE = re.compile(r'^(?:(?:sim_node|allocator_node|planner_node|recorder_node)\.)?'
                      r'(?P<name>[A-Za-z_][\w.]*)(?P<index>\[\d+\])?(?::\s*|\s+)(?P<why>.*)$',
                      re.DOTALL)


def scenario_field(scenario: Scenario, section: str, name: str, index: str = '') -> str:
    """Return the scenario field that set node parameter ``name`` of ``section``.

    Parameters
    ----------
    scenario : Scenario
        The scenario the parameters came from.
    section : str
        ``planner``, ``allocator``, ``sim`` or ``recorder``.
    name : str
        The node's parameter (dotted), as its config class names it.
    index : str
        ``[i]`` when the message names one entry of an array parameter.
    """
    override = flatten_parameters(scenario.overrides.get(section, {}) or {})
    if name in override:
        return f'scenario.{section}.{name}{index}'
    if name == 'initial_q' and scenario.initial_joints is not None:
        if index:
            i = int(index[1:-1]) - 6
            return f'scenario.initial_joints[{i}]' if i >= 0 else 'scenario.initial_joints'
        return 'scenario.initial_joints'
    if section == 'allocator' and name.startswith('actuator_dynamics.'):
        return f'scenario.sim.{name.removeprefix("actuator_dynamics.")}{index}'
    if section == 'planner' and name.startswith('path.') and name not in _FROM_SCENARIO[
            'planner']:
        return f'scenario.{name}{index}'
    mapped = _FROM_SCENARIO.get(section, {}).get(name)
    if mapped is not None:
        return f'scenario.{mapped}'
    return f'scenario.{section} (node parameter {name}{index})'


def as_scenario_error(scenario: Scenario, section: str, exc: Exception) -> ScenarioError:
    """Return ``exc`` (a node config error) as a :class:`ScenarioError` naming the field."""
    text = ' '.join(str(exc).split())
    match = _MESSAGE.match(text)
    if match is None:
        return ScenarioError(f'scenario.{section}: {text}')
    field = scenario_field(scenario, section, match['name'], match['index'] or '')
    return ScenarioError(f'{field}: {match["why"]}')


def _model(scenario: Scenario) -> Any:
    from uvms_model import load_config
    from uvms_model.config import ModelConfigError
    from uvms_msgs_py import paths

    try:
        return load_config(paths.resolve_config(scenario.model, 'uvms_model'))
    except (paths.ConfigNotFoundError, ModelConfigError, OSError) as exc:
        raise ScenarioError(f'scenario.model: {exc}') from None


def planner_core_parameters(params: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split planner_node's parameters as the node does: ``(core, fault_response.*)``.

    The node's own parameters (``uvms_planner.parameters.NODE_SPECS``: ``autostart``,
    ``idle.*``, ``plan_cache_dir``) and ``use_sim_time`` are not the core's.
    """
    from uvms_planner.parameters import NODE_SPECS
    from uvms_planner.replan import split_parameters

    core, response = split_parameters(params)
    node_only = {'use_sim_time', *(spec.name for spec in NODE_SPECS)}
    return {k: v for k, v in core.items() if k not in node_only}, response


def allocator_core_parameters(params: Mapping[str, Any]) -> dict[str, Any]:
    """Return allocator_node's parameters that ``AllocatorConfig`` takes (as the node does).

    The node's own (``uvms_allocator.parameters.NODE_KEYS``: ``autostart``,
    ``deactivate_output``, ``fault_response.await_plan_s``) and ``use_sim_time`` are not.
    """
    from uvms_allocator.parameters import NODE_KEYS

    return {k: v for k, v in params.items() if k != 'use_sim_time' and k not in NODE_KEYS
            and not k.startswith('fault_response.')}


def _planner(params: Mapping[str, Any]) -> None:
    import uvms_planner
    from uvms_planner.replan import FaultResponseConfig

    core, response = planner_core_parameters(params)
    values = uvms_planner.PlannerConfig().to_parameters()
    values.update(core)
    uvms_planner.PlannerConfig.from_parameters(values)
    FaultResponseConfig.from_parameters(response)


def _allocator(params: Mapping[str, Any]) -> None:
    from uvms_allocator import AllocatorConfig

    values = AllocatorConfig().parameters()
    values['actuator_names'] = list(names.actuator_names(names.PAPER_NUM_JOINTS))
    values.update(allocator_core_parameters(params))
    AllocatorConfig.from_parameters(values)


def _sim(params: Mapping[str, Any]) -> None:
    from uvms_sim import SimConfig
    from uvms_sim.sim_node import PARAMETERS

    values: dict[str, Any] = {entry[0]: entry[1] for entry in PARAMETERS}
    values.update(params)
    SimConfig.from_parameters(values)


def _recorder(params: Mapping[str, Any]) -> None:
    from uvms_bringup.recorder_parameters import RecorderConfig

    flat = dict(params)
    # The run directory's old bag is removed just before the run: not an error here.
    if isinstance(flat.get('output_dir', 'bag'), str):
        flat['output_dir'] = str(Path(str(flat.get('output_dir', 'bag'))) / '.not-yet-created')
    RecorderConfig.from_parameters(flat)  # types, ranges, unknown keys: the node's table


def check_node_parameters(scenario: Scenario, node_params: Mapping[str, Any]) -> None:
    """Validate the model file and every node's parameters with the node's config class.

    Raises :class:`ScenarioError` naming the scenario's field; starts nothing, plans
    nothing (cheap: run it before planning).
    """
    model = _model(scenario)
    if scenario.initial_joints is not None and len(scenario.initial_joints) != len(
            model.links):
        raise ScenarioError(
            f'scenario.initial_joints: needs {len(model.links)} joint angles (one per joint '
            f'of the model {scenario.model}), got {len(scenario.initial_joints)}')
    checks: tuple[tuple[str, str, Callable[[Mapping[str, Any]], None]], ...] = (
        ('planner', names.PLANNER_NODE, _planner),
        ('allocator', names.ALLOCATOR_NODE, _allocator),
        ('sim', names.SIM_NODE, _sim),
        ('recorder', names.RECORDER_NODE, _recorder),
    )
    for section, node, check in checks:
        try:
            check(node_params[node])
        except (ValueError, TypeError) as exc:  # each node's ...ConfigError is a ValueError
            raise as_scenario_error(scenario, section, exc) from None
