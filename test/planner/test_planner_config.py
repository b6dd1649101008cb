"""PlannerConfig: the installed YAML loads, every bad value is refused naming its field."""

import pytest

from uvms_msgs_py import paths
import uvms_planner as up


def test_installed_yaml_loads_with_documented_defaults(base_config):
    assert base_config == up.PlannerConfig()  # the YAML writes the defaults out
    assert base_config.method == "udmp_partial"
    assert [s.name for s in base_config.subsystems] == ["vehicle", "arm"]
    assert base_config.initial_q == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -1.6, -0.4)


def test_every_yaml_value_is_commented():
    text = paths.package_config_path("uvms_planner", "planner.yaml").read_text()
    previous = ""
    for line in text.splitlines():
        s = line.strip()
        if s and not s.startswith("#") and not s.endswith(":"):
            # a value line carries a comment, or a comment line comes right above it
            assert "#" in s or previous.startswith("#"), f"uncommented key: {s}"
        if s:
            previous = s


def test_round_trip_through_parameters(base_config):
    assert up.PlannerConfig.from_parameters(base_config.to_parameters()) == base_config


@pytest.mark.parametrize(("name", "value", "match"), [
    ("method", "udmp", "method: must be one of"),
    ("harmonics", 0, "harmonics: must be in"),
    ("harmonics", 2.5, "harmonics: must be an integer"),
    ("path.preset", "spiral", "path.preset"),
    ("path.period", -1.0, "path.period"),
    ("path.size", float("nan"), "path.size: must be finite"),
    ("realizability.policy", "drop", "realizability.policy"),
    ("time_scaling.mode", "fast", "time_scaling.mode"),
    ("time_scaling.limit_fraction", 1.5, "time_scaling.limit_fraction"),
    ("initial_q", [0.0, 1.0], "initial_q"),
    ("initial_q", [0, 0, 0, 0, 1.5, 0, 1, 1, 1], "initial_q: vehicle pitch"),
    ("subsystems.vehicle.natural_frequency_hz", 0.0, "subsystems.vehicle.natural_frequency"),
    ("subsystems.arm.damping_ratio", -0.1, "subsystems.arm.damping_ratio"),
    ("subsystems.gripper.kappa", 1.0, "subsystems.gripper.kappa: subsystem"),
    ("subsystems.arm.coordinates", ["x", "joints"], "'x' already belongs"),
    ("path.coordinates", ["x", "q"], "path.coordinates"),
    ("path.coordinates", ["x", True], "path.coordinates: must be an array of non-empty str"),
    ("output_rate_hz", 5000.0, "output_rate_hz"),
    ("singularity.max_damping", 0.0, "singularity.max_damping: must be > 0 when"),
    ("singularity.damping_threshold", -0.1, "singularity.damping_threshold: must be >="),
    ("singularity.avoidance_threshold", 0.0, "singularity.avoidance_threshold: must be > 0"),
    ("singularity.gradient_rate_hz", 0.0, "singularity.gradient_rate_hz"),
    ("time_scaling.scan_step", 0.01, "time_scaling.scan_step: must be >= time_scaling.tol"),
    ("no_such_parameter", 1, "no_such_parameter: unknown parameter"),
    ("path.waypoints.t", [0.0, 1.0], "path.waypoints.t: waypoints are used only"),
])
def test_bad_values_are_refused_naming_the_field(base_config, name, value, match):
    params = base_config.to_parameters()
    params[name] = value
    with pytest.raises(up.PlannerConfigError, match=match):
        up.PlannerConfig.from_parameters(params)


def test_subsystems_must_be_sorted_by_frequency(base_config):
    params = base_config.to_parameters()
    params["subsystems.names"] = ["arm", "vehicle"]
    with pytest.raises(up.PlannerConfigError, match="subsystems.names: must list"):
        up.PlannerConfig.from_parameters(params)


def test_waypoints_need_one_value_per_time(base_config):
    params = base_config.to_parameters()
    params.update({"path.preset": "waypoints", "path.waypoints.t": [0.0, 3.0, 6.0],
                   "path.waypoints.x": [0.0, 1.0, 0.0], "path.waypoints.y": [0.0, 1.0],
                   "path.waypoints.z": [0.0, 0.0, 0.0]})
    with pytest.raises(up.PlannerConfigError, match="path.waypoints.y: needs 3 values"):
        up.PlannerConfig.from_parameters(params)
    params["path.waypoints.y"] = [0.0, 1.0, 1.0]
    params["path.waypoints.t"] = [0.0, 6.0, 3.0]
    with pytest.raises(up.PlannerConfigError, match="path.waypoints.t: must start at 0"):
        up.PlannerConfig.from_parameters(params)
