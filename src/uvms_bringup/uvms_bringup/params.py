"""Scenario -> node parameters, and the cores built from those parameters.

:func:`node_parameters` writes the ``ros__parameters`` of every node for one scenario and
planner method: the harness dumps them into params files, the in-process run builds its
cores from the same dicts (:func:`build_planner`, :func:`build_allocator`,
:func:`build_plant`, each as its node does it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import json
import math
from pathlib import Path
from typing import Any, Protocol

import yaml

from uvms_bringup import validate
from uvms_bringup.lifecycle import LIFECYCLE_NODES
from uvms_bringup.scenario import deep_merge, Scenario, ScenarioError
from uvms_msgs_py import names, paths
from uvms_msgs_py.names import flatten_parameters

# Scenario `path:` keys with a name of their own; every other key goes to the planner's
# `path.<key>` parameter unchanged (preset geometry, anchor, offset, waypoints...).
_PATH_KEYS = {'period_s': 'path.period', 'harmonics': 'harmonics', 'preset': 'path.preset'}


# Nested mappings -> dotted parameter names, as ROS reads a params file.
_flatten = flatten_parameters


model_path = paths.model_file  # a model file: a path, or a name uvms_model installs


def model_actuators_for(scenario_file: Path) -> tuple[str, ...] | None:
    """Actuator names of the model a scenario file names (None if it cannot be read)."""
    from uvms_model import load_config

    try:
        data = yaml.safe_load(Path(scenario_file).read_text())
        model = data['scenario'].get('model', 'uvms.yaml')
        cfg = load_config(model_path(model))
    except Exception:  # noqa: BLE001 - the scenario validator reports the real problem
        return None
    return tuple([t.name for t in cfg.thrusters] + [lk.joint.name for lk in cfg.links])


def availability_schedule(scenario: Scenario) -> dict[str, list[Any]]:
    """Return the plant's actuator availability over time (``feasibility.faults.*``).

    From the scenario's plant events (``inject_fault``, ``restore``, ``efficiency``), the
    plant's effective efficiency after each (0 while failed, else the last
    ``efficiency`` value), as ``cores.apply_event`` and sim_node apply them. The
    allocator-side ``report_*`` events do not change what the plant can do.
    """
    failed: set[str] = set()
    eff: dict[str, float] = {}
    times: list[float] = []
    acts: list[str] = []
    values: list[float] = []
    for e in scenario.events:
        if e.kind not in ('inject_fault', 'restore', 'efficiency'):
            continue
        if e.kind == 'inject_fault':
            failed.add(e.actuator)
        elif e.kind == 'restore':
            failed.discard(e.actuator)
        else:
            eff[e.actuator] = e.value
        times.append(float(e.at))
        acts.append(e.actuator)
        values.append(0.0 if e.actuator in failed else eff.get(e.actuator, 1.0))
    return {'feasibility.faults.times': times, 'feasibility.faults.actuators': acts,
            'feasibility.faults.efficiencies': values}


def planner_parameters(scenario: Scenario, method: str,
                       response: str = 'none') -> dict[str, Any]:
    """``ros__parameters`` of planner_node (flat, dotted).

    ``time_scaling: auto_common`` is planned here as ``auto`` (each method's shortest
    feasible period); :func:`node_parameters` then fixes the common period. The
    availability schedule is given only with ``fault_foresight: scheduled``;
    ``fault_response.mode`` is ``response`` (the run's variant).
    """
    mode = 'auto' if scenario.time_scaling == 'auto_common' else scenario.time_scaling
    p: dict[str, Any] = {
        'use_sim_time': True,
        'method': method,
        'model_config': scenario.model,
        'initial_state_source': 'configured',
        'start_time': 0.0,
        'periods': max(1, math.ceil(scenario.duration_periods - 1e-9)),
        'time_scaling.mode': mode,
        'feasibility.bound_lp': True,  # the LP bound in the run's plan report
        'fault_response.mode': response,
    }
    schedule = availability_schedule(scenario) if scenario.fault_foresight == 'scheduled' \
        else {'feasibility.faults.times': []}
    if schedule['feasibility.faults.times']:  # rcl's params files refuse empty arrays
        p.update(schedule)
    for key, value in scenario.path.items():
        if key == 'size_m':
            p['path.size'] = float(value) / 2.0  # side 2k -> k (Eqs. 26-27)
        elif key in _PATH_KEYS:
            p[_PATH_KEYS[key]] = value
        elif isinstance(value, Mapping):
            p.update(_flatten(value, f'path.{key}.'))
        else:
            p[f'path.{key}'] = value
    if scenario.initial_joints is not None:
        p['initial_q'] = [0.0] * 6 + list(scenario.initial_joints)
    return p


# The simulator's actuator-dynamics parameters the allocator compensates: a scenario's
# sim override of one of these is passed to the allocator as well (docs/allocator.md).
_SIM_ACTUATOR_KEYS = ('thrusters.model', 'thrusters.yoerger.alpha',
                      'thrusters.yoerger.thrust_coefficient',
                      'thrusters.first_order.time_constant_s', 'joints.model',
                      'joints.time_constant_s')


#: lockstep with a fault response: how long (s, wall) the allocator holds the first state
#: of a new availability for the planner's answer, and the simulator's wait for a command
#: then (docs/planner.md, "Fault response": the lockstep rule)
AWAIT_PLAN_S = 5.0
AWAIT_LOCKSTEP_TIMEOUT_S = 8.0
#: lockstep: the allocator's state watchdog (s, steady clock), beyond any pause of a run
LOCKSTEP_STATE_TIMEOUT_S = 60.0


def allocator_parameters(scenario: Scenario, response: str = 'none') -> dict[str, Any]:
    """``ros__parameters`` of allocator_node.

    The controller knows the plant's actuator dynamics: a scenario that overrides them
    for the simulator (``overrides: sim: {thrusters: ...}``) overrides them here too
    (``actuator_dynamics.*``; one number becomes a one-element list).
    """
    p: dict[str, Any] = {
        'use_sim_time': True,
        'model_config': scenario.model,
        'control_rate_hz': scenario.control_rate_hz,
        'allocation': {'fault_saturation': 'weighted', 'baseline': 'baseline'}[
            scenario.allocation],
        'model_error.scale': scenario.model_error_scale,
        'model_error.seed': scenario.model_error_seed,
    }
    if response == 'replan' and scenario.timing == 'lockstep':
        p['fault_response.await_plan_s'] = AWAIT_PLAN_S
    if scenario.timing == 'lockstep':
        # In lockstep the plant does not move without the allocator's answer: the
        # simulator's lockstep watchdog and the harness's supervision judge liveness, and
        # the allocator's steady-clock watchdog would only answer the pauses (events, the
        # final drain) with a safe output at a stamp already answered (issue 24's
        # zero_rate holds the effort, not the last command: two contents for one stamp).
        p['state_timeout'] = LOCKSTEP_STATE_TIMEOUT_S
    sim = _flatten(scenario.overrides.get('sim', {}) or {})
    for key in _SIM_ACTUATOR_KEYS:
        if key in sim:
            value = sim[key]
            if not key.endswith('model') and not isinstance(value, list | tuple):
                value = [value]
            p[f'actuator_dynamics.{key}'] = value
    return p


def sim_parameters(scenario: Scenario, pause_times: list[float],
                   response: str = 'none') -> dict[str, Any]:
    """``ros__parameters`` of sim_node."""
    p: dict[str, Any] = {
        'use_sim_time': False,
        'model_config': scenario.model,
        'control_rate_hz': scenario.control_rate_hz,
        'plant_rate_hz': scenario.plant_rate_hz,
        'timing_mode': scenario.timing,
        'noise.enabled': scenario.noise_enabled,
        'noise.seed': scenario.noise_seed,
        'model_error.mode': 'nominal',  # the plant is the truth; the controller's model errs
        'lockstep.pause_times_s': [float(t) for t in pause_times],
        # real time: the clock starts when the harness resumes it, the allocator holding
        # the plan (planning takes seconds; the plan's t = 0 is the run's)
        'realtime.start_paused': scenario.timing == 'realtime',
        'fault_report': scenario.fault_detection_delay_s is not None,
        'fault_detection_delay_s': float(scenario.fault_detection_delay_s or 0.0),
    }
    if response == 'replan' and scenario.timing == 'lockstep':
        p['lockstep.timeout_s'] = AWAIT_LOCKSTEP_TIMEOUT_S
    if scenario.initial_joints is not None:
        p['initial_q'] = [0.0] * 6 + list(scenario.initial_joints)
    return p


def recorder_parameters(scenario: Scenario, method: str, run_dir: Path,
                        revision: str) -> dict[str, Any]:
    """``ros__parameters`` of recorder_node."""
    return {
        'use_sim_time': True,
        'output_dir': str(run_dir / 'bag'),
        'control_period_s': scenario.control_period_s,
        'clock_reliable': True,  # sim_node's /clock writer is reliable: every tick recorded
        'metadata.scenario': scenario.name,
        'metadata.method': method,
        'metadata.seed': str(scenario.noise_seed),
        'metadata.git_revision': revision,
        'metadata.events': json.dumps([e.to_dict() for e in scenario.events]),
    }


def run_metadata(scenario: Scenario, method: str, revision: str) -> dict[str, Any]:
    """Return the custom metadata of a run's bag (scenario, method, seed, revision, timeline)."""
    return {
        'scenario': scenario.name,
        'method': method,
        'seed': scenario.noise_seed,
        'git_revision': revision,
        'events': json.dumps([e.to_dict() for e in scenario.events]),
        'timing': scenario.timing,
        'allocation': scenario.allocation,
        'model_error_scale': scenario.model_error_scale,
    }


def run_variants(scenario: Scenario, methods: Sequence[str],
                 responses: Sequence[str] | None = None) -> list[tuple[str, str, str]]:
    """``(run name, method, fault response)`` of every run of ``methods``.

    One run per method and ``fault_response`` entry (only those in ``responses`` when
    given); with more than one entry the runs without a response are named
    ``<method>_no_response`` (also when ``responses`` selects only them).
    """
    out = []
    for method in methods:
        for response in scenario.fault_response:
            if responses is not None and response not in responses:
                continue
            name = method if (len(scenario.fault_response) == 1 or response == 'replan') \
                else f'{method}_no_response'
            out.append((name, method, response))
    return out


def node_parameters(scenario: Scenario, method: str, run_dir: Path,
                    revision: str, response: str | None = None) -> dict[str, dict[str, Any]]:
    """``ros__parameters`` of every node for one run; scenario overrides applied last.

    The plan is computed here once (the planner core, as planner_node will compute it)
    to validate the planner parameters before any node starts and to know the run's end
    (with ``time_scaling: auto`` the period is the planner's choice).
    """
    response = scenario.fault_response[0] if response is None else response
    planner = _planner_with_overrides(scenario, method, response)
    # Every node's parameters through its own config class before anything is planned
    # or started (the pause times are the run's end's only dependence on the plan).
    validate.check_node_parameters(scenario, _nodes(
        scenario, method, run_dir, revision, planner, sorted({0.0, *scenario.event_times()}),
        response))
    if scenario.time_scaling == 'auto_common':
        planner['time_scaling.mode'] = 'none'
        planner['path.period'] = common_period(scenario)
    planned = (_RECHECKED.pop(json.dumps(planner, sort_keys=True, default=str), None)
               or _plan(scenario, planner))
    plan = planned[0]
    end = run_end(plan, scenario.duration_periods) + scenario.extra_time_s
    end = round(end * scenario.control_rate_hz) / scenario.control_rate_hz
    late = [e for e in scenario.events if e.at > end + 1e-9]
    if late:
        raise ScenarioError(f'scenario.events: {late[0].describe()} is after the run ends '
                            f'at t = {end:.3f} s')
    out = _nodes(scenario, method, run_dir, revision, planner,
                 sorted({0.0, *scenario.event_times(), end}), response)
    if len(scenario.fault_response) > 1 and response == 'none':  # the run's name and label
        out[names.RECORDER_NODE]['metadata.method'] = f'{method}_no_response'
    # Not a node's parameters: what the run needs besides (never written to a params file).
    out['_run'] = {'end_time_s': end, 'planned': planned}
    return out


def _nodes(scenario: Scenario, method: str, run_dir: Path, revision: str,
           planner: dict[str, Any], stops: list[float], response: str = 'none'
           ) -> dict[str, Any]:
    del method
    out = {
        names.PLANNER_NODE: planner,
        names.ALLOCATOR_NODE: deep_merge(allocator_parameters(scenario, response),
                                         _flatten(scenario.overrides.get('allocator', {}))),
        names.SIM_NODE: deep_merge(sim_parameters(scenario, stops, response),
                                   _flatten(scenario.overrides.get('sim', {}))),
        names.RECORDER_NODE: deep_merge(recorder_parameters(scenario, planner['method'],
                                                            run_dir, revision),
                                        _flatten(scenario.overrides.get('recorder', {}))),
    }
    for node in LIFECYCLE_NODES:  # the harness drives their lifecycle (uvms_bringup.lifecycle)
        out[node] = {**out[node], 'autostart': False}
    return out


def _plan(scenario: Scenario, planner: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """:func:`build_planner`, a planner config error naming the scenario's field."""
    from uvms_planner import PlannerConfigError

    try:
        return build_planner(planner)
    except PlannerConfigError as exc:
        raise validate.as_scenario_error(scenario, 'planner', exc) from None


def _planner_with_overrides(scenario: Scenario, method: str,
                            response: str = 'none') -> dict[str, Any]:
    return deep_merge(planner_parameters(scenario, method, response),
                      _flatten(scenario.overrides.get('planner', {})))


_COMMON_CACHE: dict[str, float] = {}
_COMMON_PERIOD: dict[str, float] = {}
# The plans of the common-period re-check, as each method's run plans them: taken (once)
# by node_parameters instead of planning the same parameters again.
_RECHECKED: dict[str, tuple[Any, Any, Any]] = {}
COMMON_RECHECK_STEPS = 10  # longer candidates tried when a method fails at the common period


def common_period(scenario: Scenario) -> float:
    """``time_scaling: auto_common``: the longest of the methods' ``auto`` periods (s), re-checked.

    Every method of the scenario (not only the ones run) is planned with ``auto``, so a
    run of one method gets the same period as a run of all; memoized per process on the
    planner parameters. The demand is not monotonic in the period, so the longest period
    is then planned for every method as its run will plan it (``mode: none``, the LP
    bound) and checked feasible; where one is not, the period is lengthened by
    ``time_scaling.tolerance`` steps (at most :data:`COMMON_RECHECK_STEPS`) until every
    method is; if none is found the longest ``auto`` period stays (and the run says its
    plan is infeasible).
    """
    periods = []
    keys = []
    tolerance = 0.0
    for m in scenario.methods:
        params = _planner_with_overrides(scenario, m)
        params['feasibility.bound_lp'] = False  # only the period is needed here
        key = json.dumps(params, sort_keys=True, default=str)
        keys.append(key)
        if key not in _COMMON_CACHE:
            _COMMON_CACHE[key] = _plan_period(_plan(scenario, params)[0])
        periods.append(_COMMON_CACHE[key])
        tolerance = max(tolerance, float(planner_config(params).scale_tolerance))
    common = float(max(periods))
    set_key = json.dumps(keys)
    if set_key not in _COMMON_PERIOD:
        _COMMON_PERIOD[set_key] = _recheck_common(scenario, common, tolerance)
    return _COMMON_PERIOD[set_key]


def _common_run_parameters(scenario: Scenario, method: str, period: float) -> dict[str, Any]:
    planner = _planner_with_overrides(scenario, method)
    planner['time_scaling.mode'] = 'none'
    planner['path.period'] = period
    return planner


def _recheck_common(scenario: Scenario, period: float, tolerance: float) -> float:
    """Return the first of ``period (1 + tolerance)^i`` at which every method is feasible."""
    for i in range(COMMON_RECHECK_STEPS + 1):
        candidate = period * (1.0 + tolerance) ** i
        planned = {}
        for m in scenario.methods:
            params = _common_run_parameters(scenario, m, candidate)
            planned[json.dumps(params, sort_keys=True, default=str)] = _plan(scenario, params)
        if all(p[0].feasibility.feasible for p in planned.values()):
            _RECHECKED.clear()  # at most one scenario's plans held (tens of MB each)
            _RECHECKED.update(planned)
            return candidate
    return period


def run_end(plan: Any, duration_periods: float) -> float:
    """Sim time at which a run of ``duration_periods`` periods ends (s).

    The run covers the lead-in, ``duration_periods`` periods and, when they are all the
    plan's periods, the lead-out: a whole run ends at the plan's end, at rest.
    """
    period = _plan_period(plan)
    lead_in = float(getattr(plan, 'lead_in', 0.0))
    planned = float(plan.config.periods) if hasattr(plan, 'config') else math.inf
    if duration_periods >= planned - 1e-9:
        return float(plan.start_time + plan.duration)
    return float(plan.start_time + lead_in + duration_periods * period)


def end_time(scenario: Scenario, node_params: Mapping[str, Any]) -> float:
    """Sim time at which the run ends (s)."""
    del scenario
    return float(node_params['_run']['end_time_s'])


def actuator_order(node_params: Mapping[str, Any]) -> tuple[str, ...]:
    """Actuator order of the efficiency parameter arrays (the model's)."""
    from uvms_model import load_config

    cfg = load_config(model_path(node_params[names.SIM_NODE].get('model_config', 'uvms.yaml')))
    return tuple([t.name for t in cfg.thrusters] + [lk.joint.name for lk in cfg.links])


def _plan_period(plan: Any) -> float:
    period = getattr(plan, 'period', None)
    if period is None:
        raise ScenarioError('the planner did not report its period')
    return float(period)


def finish_bag_metadata(bag_dir: Path, wall_time_s: float, sim_time_s: float,
                        extra: Mapping[str, object] | None = None) -> None:
    """Add the harness's timing (and ``extra``) to the bag's ``custom_data``."""
    from uvms_bringup import bag

    if not (bag_dir / 'metadata.yaml').is_file():
        return
    values: dict[str, object] = {
        'wall_time_s': f'{wall_time_s:.6f}', 'sim_time_s': f'{sim_time_s:.6f}',
        'real_time_factor': f'{sim_time_s / wall_time_s:.6f}' if wall_time_s > 0 else 'nan'}
    values.update(extra or {})
    bag.update_metadata(bag_dir, values)


# --- cores, built as the nodes build them ---------------------------------------------------
class PlanCache(Protocol):
    """Where :func:`build_planner` keeps its results (``uvms campaign``: a folder).

    ``key`` identifies the planner parameters (:func:`plan_key`); ``get`` returns ``None``
    for a plan it does not hold.
    """

    def get(self, key: str) -> tuple[Any, Any, Any] | None: ...

    def put(self, key: str, planned: tuple[Any, Any, Any]) -> None: ...


_PLAN_CACHE: PlanCache | None = None


def use_plan_cache(cache: PlanCache | None) -> None:
    """Make :func:`build_planner` look plans up in ``cache`` in this process (None: off).

    For processes that plan the same parameters many times (the cells of a campaign
    differ in seeds, which the plan does not depend on). The planner is deterministic,
    so a cached plan is the plan the parameters give.
    """
    global _PLAN_CACHE
    _PLAN_CACHE = cache


def plan_key(params: Mapping[str, Any]) -> str:
    """Hash of what a plan depends on: the planner parameters and the model file's bytes."""
    import hashlib

    # the fault response does not change the plan (planner_node answers faults with it)
    text = json.dumps({k: v for k, v in params.items() if k != 'use_sim_time'
                       and not k.startswith('fault_response.')},
                      sort_keys=True, default=str)
    digest = hashlib.sha256(text.encode())
    try:
        digest.update(model_path(str(params.get('model_config', 'uvms.yaml'))).read_bytes())
    except (OSError, paths.ConfigNotFoundError):
        digest.update(b'no model file')
    return digest.hexdigest()


def build_planner(params: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """Return ``(plan, trajectory_msg, task_path_msg)`` as planner_node computes them.

    Looked up in (and added to) the cache of :func:`use_plan_cache` when one is set.
    """
    cache = _PLAN_CACHE
    if cache is None:
        return _build_planner(params)
    key = plan_key(params)
    planned = cache.get(key)
    if planned is None:
        planned = _build_planner(params)
        cache.put(key, planned)
    return planned


def planner_config(params: Mapping[str, Any]) -> Any:
    """Return the ``PlannerConfig`` planner_node builds from these ``ros__parameters``."""
    import uvms_planner

    values = uvms_planner.PlannerConfig().to_parameters()
    values.update(validate.planner_core_parameters(params)[0])
    return uvms_planner.PlannerConfig.from_parameters(values)


def store_plan(folder: Path, params: Mapping[str, Any], plan: Any) -> dict[str, Any]:
    """Store ``plan`` for planner_node; return its parameters naming the folder.

    One plan per run: the node started with the returned parameters takes ``plan`` from
    ``folder`` (:mod:`uvms_planner.plan_cache`, keyed by its own configuration and the
    model file) instead of planning again. A plan that depends on the run (measured
    initial state, ``start_time: -1``) is not stored and the parameters are unchanged.
    """
    from uvms_planner import plan_cache

    config = planner_config(params)
    if not plan_cache.cacheable(config):
        return dict(params)
    key = plan_cache.plan_key(config, model_path(config.model_config).read_bytes())
    plan_cache.store(folder, key, plan)
    return {**params, 'plan_cache_dir': str(folder)}


def _build_planner(params: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    import uvms_planner
    from uvms_planner import planner_node
    config = planner_config(params)
    model = planner_node.load_model(config.model_config)
    plan = uvms_planner.plan(model, config)
    trajectory, path = planner_node.plan_messages(plan, model)
    return plan, trajectory, path


def build_allocator(params: Mapping[str, Any]) -> tuple[Any, Any]:
    """Return ``(allocator, controller_model)`` as allocator_node builds them.

    The node declares every ``AllocatorConfig`` parameter with its default and takes the
    params file's values over them; so does this.
    """
    from uvms_allocator import Allocator, AllocatorConfig
    from uvms_model import UvmsModel

    values = AllocatorConfig().parameters()
    values['actuator_names'] = list(names.actuator_names(names.PAPER_NUM_JOINTS))
    values.update(validate.allocator_core_parameters(params))  # the node's own left out
    config = AllocatorConfig.from_parameters(values)
    model = UvmsModel.from_yaml(model_path(config.model_config))
    allocator = Allocator(model, config)
    return allocator, allocator.model


def build_plant(params: Mapping[str, Any]) -> tuple[Any, Any]:
    """Return ``(plant, plant_model)`` as sim_node builds them (declared defaults first)."""
    from uvms_model import UvmsModel
    from uvms_sim import Plant, SimConfig
    from uvms_sim.plant import plant_model
    from uvms_sim.sim_node import PARAMETERS

    values: dict[str, Any] = {entry[0]: entry[1] for entry in PARAMETERS}
    values.update(params)
    config = SimConfig.from_parameters(values)
    model = plant_model(UvmsModel.from_yaml(model_path(config.model_config)), config)
    return Plant(model, config), model
