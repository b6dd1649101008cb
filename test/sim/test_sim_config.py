"""SimConfig: the installed sim.yaml loads, is ROS-parameter compatible, and bad values
are refused with the field's name."""

import math

import pytest
from sim_support import make_config

from uvms_msgs_py import names, paths
from uvms_sim import SimConfig, SimConfigError


def test_installed_yaml_loads_with_the_documented_defaults():
    cfg = SimConfig.from_yaml(paths.package_config_path('uvms_sim', 'sim.yaml'))
    assert cfg.plant_rate_hz == 1000.0 and cfg.steps_per_period == 10
    assert cfg.actuator_names == names.actuator_names(names.PAPER_NUM_JOINTS)
    assert cfg.initial_q == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -1.6, -0.4)
    assert cfg.thrusters.model == 'yoerger' and len(cfg.thrusters.alpha) == 8
    # paper noise: 1.0 mm / 1.0 mm, 0.01 deg / 0.05 deg
    assert cfg.noise.position_mean_m == pytest.approx(1e-3)
    assert cfg.noise.angle_sd_rad == pytest.approx(math.radians(0.05), rel=1e-5)
    assert cfg.timing_mode == 'lockstep' and cfg.fault_report


def test_yaml_is_ros_parameter_compatible(sim_params):
    def check(value, where):
        if isinstance(value, dict):
            for k, v in value.items():
                check(v, f'{where}.{k}')
        elif isinstance(value, list):
            assert value, f'{where}: empty arrays have no ROS type'
            assert len({type(v) for v in value}) == 1, f'{where}: mixed array'
            assert not isinstance(value[0], dict | list), f'{where}: nested array'
        else:
            assert isinstance(value, bool | int | float | str), where

    check(sim_params, 'sim_node')


@pytest.mark.parametrize(('key', 'value', 'match'), [
    ('thrusters.model', 'healey', 'thrusters.model'),
    ('control_rate_hz', 300.0, 'control_rate_hz'),
    ('initial_q', [0.0] * 8, 'initial_q'),
    ('actuator_efficiency', [1.5] + [1.0] * 10, 'actuator_efficiency'),
    ('noise.position_sd_m', -1.0, 'noise.position_sd_m'),
    ('thrusters.yoerger.alpha', [0.1, 0.1], 'thrusters.yoerger.alpha'),
    ('lockstep.resend_interval_s', 5.0, 'lockstep.resend_interval_s'),
    ('timing_mode', 'fast', 'timing_mode'),
    ('plant_rate_hx', 10.0, 'plant_rate_hx'),
    ('current.velocity_ned', [0.1, float('nan'), 0.0], 'current.velocity_ned'),
])
def test_bad_values_name_the_field(sim_params, key, value, match):
    with pytest.raises(SimConfigError, match=match):
        make_config(sim_params, **{key: value})


def test_scalars_broadcast_and_off_disables_reports(sim_params):
    cfg = make_config(sim_params, **{'thrusters.yoerger.alpha': 0.2,
                                     'fault_detection_delay_s': 'off'})
    assert cfg.thrusters.alpha == (0.2,) * 8
    assert not cfg.fault_report


def test_bare_off_reads_as_false_and_still_means_off(sim_params):
    assert not make_config(sim_params, fault_detection_delay_s=False).fault_report
    with pytest.raises(SimConfigError, match='fault_detection_delay_s'):
        make_config(sim_params, fault_detection_delay_s=True)
