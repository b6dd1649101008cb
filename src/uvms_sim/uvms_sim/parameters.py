"""The one declaration of every ``sim_node`` parameter (no ROS imports).

Each :class:`~uvms_msgs_py.parameter_spec.ParameterSpec` holds a parameter's name, default,
type, unit, range (or choices), description and whether it is read-only. From this table
alone come

- the node's ``declare_parameter`` calls (``sim_node.SimNode``: default, type, range,
  description, read-only),
- the single-field validation of :class:`uvms_sim.config.SimConfig` (defaults, types,
  ranges, choices; the cross-field rules stay in ``config.py``),
- the parameter table of ``docs/sim.md`` (:func:`docs_table`; ``test_sim_parameters.py``
  checks that the page holds exactly this table).

``python -m uvms_sim.parameters`` prints the docs table.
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
    DOUBLE_OR_OFF,
    INTEGER,
    ParameterSpec,
    Range,
    STRING,
    STRING_ARRAY,
)

# Choices of the string parameters (the config and the docs read them here).
THRUSTER_MODELS = ('yoerger', 'first_order', 'ideal')
JOINT_MODELS = ('first_order', 'ideal')
INTEGRATORS = ('rk4', 'heun', 'euler')
TIMING_MODES = ('lockstep', 'realtime')
# What the plant does when the controller falls silent (command_timeout.action).
TIMEOUT_ACTIONS = ('hold', 'zero')
MODEL_ERROR_MODES = ('nominal', 'perturbed')

# Paper (Sec. 3): linear quantities mean 1.0 mm, sd 1.0 mm; angular mean 0.01 deg, sd 0.05 deg.
PAPER_LINEAR_MEAN = 1.0e-3  # m
PAPER_LINEAR_SD = 1.0e-3  # m
PAPER_ANGULAR_MEAN = math.radians(0.01)  # rad
PAPER_ANGULAR_SD = math.radians(0.05)  # rad
DEFAULT_ARM_Q = (1.0, -1.6, -0.4)  # rad, clear of singularities on the square (NOTES.md)
SEED_MAX = 2**31 - 1  # ROS integer range of a seed

_PAPER_ACTUATORS = list(names.actuator_names(names.PAPER_NUM_JOINTS))
_POSITIVE = Range(0.0, 1e6, lo_open=True)
_S = ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    _S('model_config', 'uvms.yaml', STRING, '', None,
       "the plant's model file (share/uvms_model/config/ or a path)"),
    _S('actuator_names', _PAPER_ACTUATORS, STRING_ARRAY, '', None,
       'actuators in model order: thrusters (thruster_*) first, then the joints; fault '
       'services per name'),
    _S('plant_rate_hz', 1000.0, DOUBLE, 'Hz', Range(1.0, 1e6),
       'plant integration rate; a whole multiple of control_rate_hz'),
    _S('control_rate_hz', 100.0, DOUBLE, 'Hz', Range(0.1, 1e6),
       "state publication and command hold rate; equal to the allocator's, at most "
       'plant_rate_hz'),
    _S('integrator', 'rk4', STRING, '', None,
       'explicit Runge-Kutta method (heun: 2nd order, euler: 1st, for studies)',
       choices=INTEGRATORS),
    _S('thrusters.model', 'yoerger', STRING, '', None, 'thruster dynamics',
       choices=THRUSTER_MODELS),
    _S('thrusters.yoerger.alpha', 0.064, DOUBLE_OR_ARRAY, '1/rad', _POSITIVE,
       'Yoerger et al. 1990 alpha, one value or one per thruster'),
    _S('thrusters.yoerger.thrust_coefficient', 0.0162, DOUBLE_OR_ARRAY, 'N s^2/rad^2',
       _POSITIVE, 'Yoerger et al. 1990 C_t, one value or one per thruster'),
    _S('thrusters.first_order.time_constant_s', 0.1, DOUBLE_OR_ARRAY, 's', _POSITIVE,
       'first-order thruster time constant, one value or one per thruster; at least the '
       'plant step'),
    _S('joints.model', 'first_order', STRING, '', None,
       'joint actuator dynamics (first_order: a current-controlled motor)',
       choices=JOINT_MODELS),
    _S('joints.time_constant_s', 0.02, DOUBLE_OR_ARRAY, 's', _POSITIVE,
       'joint actuator time constant, one value or one per joint; at least the plant step'),
    _S('noise.enabled', True, BOOL, '', None,
       'add Gaussian sensor noise to the measured state'),
    _S('noise.seed', 0, INTEGER, '', Range(0, SEED_MAX), 'seed of the sensor noise'),
    _S('noise.position_mean_m', PAPER_LINEAR_MEAN, DOUBLE, 'm', Range(-1e3, 1e3),
       'x, y, z noise mean (paper: 1.0 mm)'),
    _S('noise.position_sd_m', PAPER_LINEAR_SD, DOUBLE, 'm', Range(0.0, 1e3),
       'x, y, z noise sd (paper: 1.0 mm)'),
    _S('noise.angle_mean_rad', PAPER_ANGULAR_MEAN, DOUBLE, 'rad', Range(-10.0, 10.0),
       'roll, pitch, yaw and joint angle noise mean (paper: 0.01 deg)'),
    _S('noise.angle_sd_rad', PAPER_ANGULAR_SD, DOUBLE, 'rad', Range(0.0, 10.0),
       'roll, pitch, yaw and joint angle noise sd (paper: 0.05 deg)'),
    _S('noise.linear_velocity_mean_mps', PAPER_LINEAR_MEAN, DOUBLE, 'm/s', Range(-1e3, 1e3),
       'u, v, w noise mean (the paper gives none: its linear number)'),
    _S('noise.linear_velocity_sd_mps', PAPER_LINEAR_SD, DOUBLE, 'm/s', Range(0.0, 1e3),
       'u, v, w noise sd'),
    _S('noise.angular_velocity_mean_radps', PAPER_ANGULAR_MEAN, DOUBLE, 'rad/s',
       Range(-10.0, 10.0), 'p, q, r and joint rate noise mean (its angular number)'),
    _S('noise.angular_velocity_sd_radps', PAPER_ANGULAR_SD, DOUBLE, 'rad/s',
       Range(0.0, 10.0), 'p, q, r and joint rate noise sd'),
    _S('model_error.mode', 'nominal', STRING, '', None,
       'plant model: nominal, or UvmsModel.perturbed(scale, seed)', choices=MODEL_ERROR_MODES),
    _S('model_error.scale', 0.1, DOUBLE, '-', Range(0.0, 0.99),
       'perturbation scale of the plant model'),
    _S('model_error.seed', 1, INTEGER, '', Range(0, SEED_MAX),
       'seed of the model perturbation'),
    _S('current.velocity_ned', [0.0, 0.0, 0.0], DOUBLE_ARRAY, 'm/s', None,
       'constant water current, world_ned'),
    _S('current.amplitude_ned', [0.0, 0.0, 0.0], DOUBLE_ARRAY, 'm/s', None,
       'current amplitude: v_c(t) = velocity + amplitude sin(2 pi t / period)'),
    _S('current.period_s', 600.0, DOUBLE, 's', Range(0.0, 1e9, lo_open=True),
       'period of the current variation'),
    _S('initial_q', [0.0] * 6 + list(DEFAULT_ARM_Q), DOUBLE_ARRAY, 'm, rad', None,
       'initial coordinates, world_ned: vehicle at the origin, level, arm (1.0, -1.6, '
       '-0.4) rad (other arms: zeros beyond the third joint); also the ~/reset state'),
    _S('initial_w', [0.0] * 9, DOUBLE_ARRAY, 'm/s, rad/s', None,
       'initial body velocities (FRD) and joint rates (default: zeros)'),
    _S('actuator_efficiency', [1.0] * 11, DOUBLE_ARRAY, '-', Range(0.0, 1.0),
       'partial faults: thrust fraction per actuator (1 healthy, 0 failed); settable at '
       'run time, validated', read_only=False),
    _S('timing_mode', 'lockstep', STRING, '', None,
       'lockstep (deterministic, as fast as the graph) or realtime', choices=TIMING_MODES),
    _S('realtime_factor', 1.0, DOUBLE, '-', Range(0.0, 1e3, lo_open=True),
       'realtime: sim seconds per wall second'),
    _S('lockstep.timeout_s', 1.0, DOUBLE, 's (wall)', _POSITIVE,
       'lockstep: without a command this long the period runs on command_timeout.action '
       '(a missed deadline)'),
    _S('lockstep.first_command_timeout_s', 600.0, DOUBLE, 's (wall)', _POSITIVE,
       'lockstep: the same for the first command (the controller may still be starting '
       'or compiling); then lockstep.timeout_s'),
    _S('lockstep.resend_interval_s', 0.1, DOUBLE, 's (wall)', _POSITIVE,
       'lockstep: the waiting state is re-published this often; at most lockstep.timeout_s'),
    _S('lockstep.pause_times_s', [], DOUBLE_ARRAY, 's (sim)', Range(0.0, 1e9),
       'lockstep: sim times to pause at until /sim_node/resume (scenario events)'),
    _S('command_timeout.action', 'hold', STRING, '', None,
       'the controller fell silent: hold the last command or zero every actuator',
       choices=TIMEOUT_ACTIONS),
    _S('command_timeout.realtime_s', 0.2, DOUBLE, 's (sim)', _POSITIVE,
       'realtime: without a new command this long command_timeout.action applies'),
    _S('realtime.start_paused', False, BOOL, '', None,
       'realtime: hold sim time at 0 (no state out) until /sim_node/resume'),
    _S('fault_report', True, BOOL, '', None,
       'the health monitor reports faults to the allocator'),
    _S('fault_detection_delay_s', 0.0, DOUBLE_OR_OFF, 's (sim)', Range(0.0, 1e9),
       "health monitor delay (0: the paper's instant knowledge; off: never reported)"),
    _S('fault_flag_below', 0.5, DOUBLE, '-', Range(0.0, 1.0, lo_open=True),
       "efficiency below which the driver's fault flag is raised"),
    _S('marker_rate_hz', 10.0, DOUBLE, 'Hz (sim)', Range(0.0, 1e6),
       'marker rate in sim time (0: off), at most control_rate_hz'),
    _S('autostart', True, BOOL, '', None,
       'configure and activate at start (a managed node: false waits for the lifecycle '
       'transitions)'),
    _S('marker_wall_rate_hz', 10.0, DOUBLE, 'Hz (wall)', Range(0.0, 1e6),
       'markers at most this often in wall time (0: no limit): a display rate, so a '
       'lockstep run at 5x real time does not draw 5x as many'),
)

SPECS: dict[str, ParameterSpec] = {p.name: p for p in PARAMETERS}


def defaults() -> dict[str, Any]:
    """Return ``{name: default}`` of every parameter (lists copied)."""
    return parameter_spec.defaults(PARAMETERS)


def docs_table() -> str:
    """Return the markdown table of every parameter (``docs/sim.md``, Configuration)."""
    return parameter_spec.docs_table(PARAMETERS)


if __name__ == '__main__':
    print(docs_table(), end='')
