"""The one declaration of every ``allocator_node`` parameter (no ROS imports).

Each :class:`~uvms_msgs_py.parameter_spec.ParameterSpec` holds a parameter's name, default,
type, unit, range (or choices), description and whether it is read-only. From this table
alone come

- the node's ``declare_parameter`` calls (``allocator_node.AllocatorNode`` through
  ``uvms_msgs_py.ros_parameters.declare``),
- the defaults and the single-field validation of :class:`uvms_allocator.AllocatorConfig`
  (types, ranges, choices; the cross-field rules stay in ``config.py``) and of the node's
  own :class:`uvms_allocator.loop.LoopConfig`,
- the parameter table of ``docs/allocator.md`` (:func:`docs_table`;
  ``test_allocator_parameters.py`` checks that the page holds exactly this table).

``python -m uvms_allocator.parameters`` prints the docs table.
"""

from __future__ import annotations

import math
from typing import Any

from uvms_msgs_py import names, parameter_spec
from uvms_msgs_py.parameter_spec import (  # noqa: F401
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    DOUBLE_OR_ARRAY,
    INTEGER,
    ParameterSpec,
    Range,
    STRING,
    STRING_ARRAY,
)

ALLOCATIONS = ('weighted', 'baseline')
SAFE_OUTPUTS = ('zero_rate', 'zero_command')
BEFORE_PLAN = ('hold', 'wait')
THRUSTER_MODELS = ('yoerger', 'first_order', 'ideal')  # the plant's (uvms_sim)
JOINT_MODELS = ('first_order', 'ideal')
# What the inactive (deactivated) node commands: the core's safe output or all zero.
DEACTIVATE_OUTPUTS = ('safe_output', 'zero')

# Closed-loop poles (rad/s), a triple pole at -omega per coordinate. Vehicle x, y, z,
# roll, pitch, yaw: 2.0 rad/s (the model-based law cancels the modelled dynamics, so the
# vehicle's 0.15 Hz = 0.94 rad/s natural frequency does not bound it; the compensated
# thruster lag and the noise do; 1.0 for x, y, z, yaw tracked CMP to 3.5 cm, 2.0 to
# 2.8 cm: docs/allocator.md "Gains"); joints: 8.0 rad/s, below the arm's 1.5 Hz
# (9.4 rad/s) (paper Sec. 3.1).
DEFAULT_OMEGA = (2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 8.0, 8.0, 8.0)
# Integral gain K0 = 0.1 omega^4: s^4 + K1 s^3 + K2 s^2 + K3 s + K0 stays Hurwitz (with
# the triple-pole K1..K3 the Routh bound is K0 < 8/9 omega^4); real slow poles at
# -0.32 omega and -0.18 omega (no overshoot of the integral mode).
INTEGRAL_FRACTION = 0.1
SEED_MAX = 2**31 - 1  # ROS integer range of a seed

_PAPER_ACTUATORS = list(names.actuator_names(names.PAPER_NUM_JOINTS))
_POSITIVE = Range(0.0, math.inf, lo_open=True)  # entries > 0 (arrays: no ROS range)
_NON_NEGATIVE = Range(0.0, math.inf)
_UNIT = Range(0.0, 1.0, lo_open=True)
_S = ParameterSpec

# (config attribute, declaration) of every parameter of the core (AllocatorConfig).
_CORE: tuple[tuple[str, ParameterSpec], ...] = (
    ('model_config', _S('model_config', 'uvms.yaml', STRING, '', None,
                        'model file: a bare name is looked up in share/uvms_model/config')),
    ('actuator_names', _S('actuator_names', _PAPER_ACTUATORS, STRING_ARRAY, '', None,
                          'actuators (thruster_1..8, joint_1..n); must match the model')),
    ('control_rate_hz', _S('control_rate_hz', 100.0, DOUBLE, 'Hz', Range(10.0, 2000.0),
                           'control rate: states are answered at this rate (sim time); '
                           'the sampled error dynamics must be stable with the gains')),
    ('allocation', _S('allocation', 'weighted', STRING, '', None,
                      'weighted (fault-saturation, priority layer) or baseline (pinv + clip)',
                      choices=ALLOCATIONS)),
    ('k1', _S('gains.k1', [3.0 * w for w in DEFAULT_OMEGA], DOUBLE_ARRAY, '1/s', None,
              'acceleration-error gain K1 per coordinate (Hurwitz with k2, k3, k0)')),
    ('k2', _S('gains.k2', [3.0 * w * w for w in DEFAULT_OMEGA], DOUBLE_ARRAY, '1/s^2', None,
              'velocity-error gain K2 per coordinate')),
    ('k3', _S('gains.k3', [w ** 3 for w in DEFAULT_OMEGA], DOUBLE_ARRAY, '1/s^3', None,
              'position-error gain K3 per coordinate')),
    ('saturation_c', _S('saturation.c', [1.0] * 11, DOUBLE_ARRAY, 'N, N m', _POSITIVE,
                        'C_i of Eq. 18 per actuator')),
    ('position_error_limit', _S('error_limits.position',
                                [0.5, 0.5, 0.5, 0.3, 0.3, 0.5, 0.5, 0.5, 0.5], DOUBLE_ARRAY,
                                'm, rad', _POSITIVE,
                                'nested saturation of the position error')),
    ('velocity_error_limit', _S('error_limits.velocity',
                                [0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 1.0, 1.0, 1.0], DOUBLE_ARRAY,
                                'm/s, rad/s', _POSITIVE,
                                'nested saturation of the catch-up velocity')),
    ('k0', _S('gains.k0', [INTEGRAL_FRACTION * w ** 4 for w in DEFAULT_OMEGA], DOUBLE_ARRAY,
              '1/s^4', _NON_NEGATIVE, 'integral gain K0 per coordinate, 0: none; quartic '
              'Hurwitz')),
    ('integral_max_bias', _S('integral.max_bias', [0.1, 0.1, 0.1, 0.2, 0.2, 0.1, 2.0, 2.0,
                                                   2.0], DOUBLE_ARRAY, 'm/s^2, rad/s^2',
                             _POSITIVE, 'largest acceleration bias the integral cancels')),
    ('arm_assist', _S('arm_assist', [0.0, 0.0, 0.0], DOUBLE_ARRAY, 'N m', _NON_NEGATIVE,
                      'how far each joint may leave its own torque to help roll/pitch')),
    ('rank_tolerance', _S('rank_tolerance', 1e-6, DOUBLE, '-', _UNIT,
                          'relative eigenvalue below which a direction is damped and lost')),
    ('regularization', _S('regularization', 1e-6, DOUBLE, '-', _UNIT,
                          'relative weight of the thrust change in the priority allocation')),
    ('blend_time', _S('blend_time', 1.0, DOUBLE, 's', Range(0.0, 60.0),
                      'shortest blend into a plan that does not start at the held state')),
    ('blend_tolerance', _S('blend_tolerance', 0.02, DOUBLE, 'm, rad; m/s, rad/s',
                           Range(0.0, 10.0, lo_open=True),
                           'a plan starting within this of the held reference is not '
                           'blended')),
    # a quarter of what all actuators give per coordinate at the rest pose (docs)
    ('blend_acceleration', _S('blend_acceleration', [0.3, 0.15, 0.15, 0.8, 0.6, 0.45, 2.0,
                                                     4.0, 8.0], DOUBLE_ARRAY,
                              'm/s^2, rad/s^2', _POSITIVE,
                              'peak acceleration of a blend per coordinate')),
    ('safe_output', _S('safe_output', 'zero_rate', STRING, '', None,
                       'zero_rate (hold the effort reached) or zero_command (all zero)',
                       choices=SAFE_OUTPUTS)),
    ('before_plan', _S('before_plan', 'hold', STRING, '', None,
                       'before the first plan: hold (regulate the first measured state at '
                       'rest, gravity/buoyancy compensated) or wait (command nothing)',
                       choices=BEFORE_PLAN)),
    ('max_state_age', _S('max_state_age', 0.1, DOUBLE, 's', Range(0.0, 60.0, lo_open=True),
                         'a state older than this is refused')),
    ('future_tolerance', _S('future_tolerance', 0.25, DOUBLE, 's',
                            Range(0.0, 60.0, lo_open=True),
                            'a state stamped more than this after the node clock is '
                            'refused')),
    ('state_timeout', _S('state_timeout', 0.5, DOUBLE, 's (steady)',
                         Range(0.0, 60.0, lo_open=True),
                         'watchdog: no valid state for this long gives the safe output')),
    ('min_efficiency', _S('min_efficiency', 1e-3, DOUBLE, '-', Range(0.0, 0.5, lo_open=True),
                          'a reported efficiency below this counts as failed (command 0)')),
    ('compensate_actuators', _S('actuator_dynamics.compensate', True, BOOL, '', None,
                                'predict and invert the actuator dynamics')),
    ('max_lead', _S('actuator_dynamics.max_lead', 0.5, DOUBLE, '-',
                    Range(0.0, 2.0, lo_open=True),
                    'largest |command - aimed effort|, fraction of the half range')),
    ('lead_filter_s', _S('actuator_dynamics.lead_filter_s', 0.15, DOUBLE, 's',
                         Range(0.0, 10.0), 'low-pass time constant of the effort rate whose '
                         'lead the command carries; 0: one-period inverse')),
    ('reference_box_s', _S('reference_box_s', 0.04, DOUBLE, 's', Range(0.0, 1.0),
                           'width of the centred box filter of the plan the law tracks '
                           '(bounds the feedforward jerk of an acceleration step); 0: off')),
    # The fastest output change the actuator models reach within the limits F (issue 24
    # item 1, docs/allocator.md "Command-rate limit"): Yoerger 4 alpha F^1.5 / sqrt(C_t)
    # (400 / 200 N), first order 2 F / tau (200 / 100 / 50 N m, tau 0.02 s).
    ('thruster_command_rate', _S('actuator_dynamics.thrusters.command_rate',
                                 [16090.0] * 4 + [5689.0] * 4,
                                 DOUBLE_OR_ARRAY, 'N/s', _POSITIVE,
                                 'thruster command-rate limit, one or per thruster')),
    ('joint_command_rate', _S('actuator_dynamics.joints.command_rate',
                              [20000.0, 10000.0, 5000.0],
                              DOUBLE_OR_ARRAY, 'N m/s', _POSITIVE,
                              'joint command-rate limit, one or per joint')),
    ('thruster_model', _S('actuator_dynamics.thrusters.model', 'yoerger', STRING, '', None,
                          "thruster dynamics (the plant's, config/sim.yaml)",
                          choices=THRUSTER_MODELS)),
    ('thruster_alpha', _S('actuator_dynamics.thrusters.yoerger.alpha', [0.064],
                          DOUBLE_OR_ARRAY, '1/rad', _POSITIVE,
                          'Yoerger et al. 1990 alpha, one or per thruster')),
    ('thruster_coefficient', _S('actuator_dynamics.thrusters.yoerger.thrust_coefficient',
                                [0.0162], DOUBLE_OR_ARRAY, 'N s^2/rad^2', _POSITIVE,
                                'Yoerger C_t, one or per thruster')),
    ('thruster_time_constant', _S('actuator_dynamics.thrusters.first_order.time_constant_s',
                                  [0.1], DOUBLE_OR_ARRAY, 's', _POSITIVE,
                                  'thruster time constant, one or per thruster')),
    ('joint_model', _S('actuator_dynamics.joints.model', 'first_order', STRING, '', None,
                       'joint actuator dynamics', choices=JOINT_MODELS)),
    ('joint_time_constant', _S('actuator_dynamics.joints.time_constant_s', [0.02],
                               DOUBLE_OR_ARRAY, 's', _POSITIVE,
                               'joint actuator time constant, one or per joint')),
    ('reported_efficiency', _S('reported_efficiency', [1.0] * 11, DOUBLE_ARRAY, '-',
                               Range(0.0, 1.0), 'reported efficiency per actuator: 1 healthy, '
                               '0 failed, partial in between (live)', read_only=False)),
    ('model_error_scale', _S('model_error.scale', 0.0, DOUBLE, '-', Range(0.0, 0.99),
                             "controller's model = model.perturbed(scale, seed) if > 0")),
    ('model_error_seed', _S('model_error.seed', 0, INTEGER, '', Range(0, SEED_MAX),
                            'seed of the model error')),
)

#: The node's own parameters (not the core's: :class:`uvms_allocator.loop.LoopConfig`).
NODE: tuple[ParameterSpec, ...] = (
    _S('fault_response.await_plan_s', 0.0, DOUBLE, 's (wall)', Range(0.0, 60.0),
       "lockstep with the planner's fault response: the first state of a new availability "
       f'is answered only once a new plan arrived on {names.REFERENCE_TRAJECTORY_TOPIC}, '
       'or after this long (then with the plan held); 0: never wait (real time)'),
    _S('deactivate_output', 'zero', STRING, '', None,
       'what the deactivated (inactive) node commands: all zero (thrusters off, the '
       "operator's stop), or the core's safe output (safe_output rule: zero_rate holds the "
       'effort, which drives the vehicle on)', choices=DEACTIVATE_OUTPUTS),
    _S('autostart', True, BOOL, '', None,
       'configure and activate at start (a managed node: false waits for the lifecycle '
       'transitions)'),
)

PARAMETERS: tuple[ParameterSpec, ...] = tuple(s for _, s in _CORE) + NODE
SPECS: dict[str, ParameterSpec] = {p.name: p for p in PARAMETERS}
#: parameter name (ROS, dotted) -> AllocatorConfig attribute
ATTRIBUTES: dict[str, str] = {s.name: attr for attr, s in _CORE}
NODE_KEYS = frozenset(s.name for s in NODE)


def defaults() -> dict[str, Any]:
    """Return ``{name: default}`` of every parameter (lists copied)."""
    return parameter_spec.defaults(PARAMETERS)


def default_of(attr: str) -> Any:
    """Return the declared default of config attribute ``attr`` (lists as tuples)."""
    for a, spec in _CORE:
        if a == attr:
            return tuple(spec.default) if isinstance(spec.default, list) else spec.default
    raise KeyError(attr)


def docs_table() -> str:
    """Return the markdown table of every parameter (``docs/allocator.md``, Configuration)."""
    return parameter_spec.docs_table(PARAMETERS)


if __name__ == '__main__':
    print(docs_table(), end='')
