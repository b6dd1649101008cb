"""Planner configuration: a frozen dataclass built from ROS-compatible parameters.

Parameters are flat, dotted names with scalar or homogeneous-array values (what a ROS 2
parameter can hold), exactly as ``config/planner.yaml`` writes them under
``planner_node: ros__parameters:``. :meth:`PlannerConfig.from_parameters` validates all
of them once; every error names the field (``PlannerConfigError``, a ``ValueError``).
Per-subsystem parameters are keyed by the names in ``subsystems.names``
(``subsystems.<name>.natural_frequency_hz`` ...). See ``docs/planner.md``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
import math
from pathlib import Path
from typing import Any

import yaml

from uvms_msgs_py.names import flatten_parameters

NODE_KEY = "planner_node"
METHODS = ("udmp_partial", "udmp_total", "cmp")
PRESETS = ("square", "rectangle", "circle", "figure_eight", "depth_square", "waypoints")
TASK_COORDINATES = ("x", "y", "z", "roll", "pitch", "yaw")
VEHICLE_COORDINATES = ("x", "y", "z", "roll", "pitch", "yaw")
ANCHORS = ("start", "center")
POLICIES = ("reassign", "filter")
SCALINGS = ("none", "auto")
AVAILABILITY = ("scheduled", "worst_bracket")
LEVEL_POLICIES = ("warn", "refuse")
INITIAL_SOURCES = ("configured", "measured")
# NOTES.md: a bent arm keeps clear of the straight-arm singularity on the square.
DEFAULT_INITIAL_Q = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -1.6, -0.4)


class PlannerConfigError(ValueError):
    """An invalid planner parameter; the message starts with the parameter's name."""


@dataclass(frozen=True)
class Subsystem:
    """A group of generalized coordinates with one bandwidth (Sec. 2.1).

    Attributes
    ----------
    name : str
        Subsystem name (``vehicle``, ``arm``, ...).
    coordinates : tuple of str
        Generalized-coordinate names (``x .. yaw``, ``joint_i``) or ``joints`` (all joints).
    natural_frequency_hz : float
        Natural frequency ``omega_i / 2 pi`` (Hz) that sets the band split.
    damping_ratio : float
        ``zeta_i`` (-), enters the weights ``h_i = f(zeta_i)``.
    kappa : float
        Drag null-space gain ``kappa_i`` of the band this subsystem heads (1/kg, Sec. 2.4).
    """

    name: str
    coordinates: tuple[str, ...]
    natural_frequency_hz: float
    damping_ratio: float
    kappa: float


@dataclass(frozen=True)
class PlannerConfig:
    """Validated planner parameters (all SI; see ``config/planner.yaml`` for each key)."""

    method: str = "udmp_partial"
    model_config: str = "uvms.yaml"
    initial_state_source: str = "configured"
    initial_q: tuple[float, ...] = DEFAULT_INITIAL_Q
    start_time: float = -1.0
    periods: int = 3
    internal_rate_hz: float = 1000.0
    output_rate_hz: float = 50.0
    harmonics: int = 30
    path_preset: str = "square"
    path_size: float = 1.0
    path_aspect: float = 0.5
    path_depth_amplitude: float = 0.5
    path_period: float = 24.0
    path_anchor: str = "start"
    path_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    path_coordinates: tuple[str, ...] = ("x", "y", "z")
    waypoints: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    subsystems: tuple[Subsystem, ...] = (
        Subsystem("vehicle", ("x", "y", "z", "yaw"), 0.15, 0.7, 2.0e-3),
        Subsystem("arm", ("joints",), 1.5, 0.5, 2.0e-3),
    )
    weight_exponent: float = 1.0
    rotation_length: float = 1.0
    drag_enabled: bool = True
    drag_position_gradient_time: float = 0.0
    drag_gradient_rate_hz: float = 200.0
    posture_stiffness: float = 2.0
    posture_damping: float = 3.0
    clik_frequency: float = 20.0
    exchange_frequency: float = 0.05
    realizability_policy: str = "reassign"
    rank_tolerance: float = 1e-3
    singularity_damping_threshold: float = 0.15
    singularity_max_damping: float = 0.1
    singularity_avoidance_threshold: float = 0.8
    singularity_avoidance_gain: float = 5.0
    singularity_gradient_rate_hz: float = 200.0
    time_scaling: str = "auto"
    limit_fraction: float = 0.8
    max_scale: float = 8.0
    scale_tolerance: float = 0.02
    scan_step: float = 0.05
    feasibility_rate_hz: float = 100.0
    fault_times: tuple[float, ...] = ()
    fault_actuators: tuple[str, ...] = ()
    fault_efficiencies: tuple[float, ...] = ()
    availability: str = "scheduled"
    ensemble_size: int = 3
    ensemble_scale: float = 0.1
    ensemble_seed: int = 11
    thruster_time_constant: float = 0.1
    joint_time_constant: float = 0.02
    bound_lp: bool = False
    lead_in_periods: float = 0.5
    lead_out_periods: float = 0.5
    level_max_angle: float = 0.0524
    level_policy: str = "warn"
    cmp_blend_fraction: float = 0.2
    cmp_vertices: int = 64

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> PlannerConfig:
        """Build and validate a config from flat dotted parameter names.

        Unknown names are refused (a typo must not silently keep a default); ``use_sim_time``
        and other rclpy-owned names are ignored.
        """
        return _build(dict(params))

    @classmethod
    def from_yaml(cls, path: str | Path) -> PlannerConfig:
        """Load ``planner_node: ros__parameters:`` of a YAML file (nested maps are flattened)."""
        text = Path(path).read_text()
        data = yaml.safe_load(text) or {}
        try:
            params = data[NODE_KEY]["ros__parameters"]
        except (KeyError, TypeError) as exc:
            raise PlannerConfigError(f"{path}: no {NODE_KEY}: ros__parameters: mapping") from exc
        return cls.from_parameters(flatten(params))

    def to_parameters(self) -> dict[str, Any]:
        """Return the flat parameters that :meth:`from_parameters` turns into this config."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name in ("subsystems", "waypoints"):
                continue
            out[_PARAM_OF_FIELD[f.name]] = _param_value(getattr(self, f.name))
        out["subsystems.names"] = [s.name for s in self.subsystems]
        for s in self.subsystems:
            out[f"subsystems.{s.name}.coordinates"] = list(s.coordinates)
            out[f"subsystems.{s.name}.natural_frequency_hz"] = s.natural_frequency_hz
            out[f"subsystems.{s.name}.damping_ratio"] = s.damping_ratio
            out[f"subsystems.{s.name}.kappa"] = s.kappa
        for key in ("t", *TASK_COORDINATES):
            out[f"path.waypoints.{key}"] = list(self.waypoints.get(key, ()))
        return out

    def with_period(self, period: float) -> PlannerConfig:
        """Return the same config with another path period ``2L`` (s) (time scaling)."""
        return replace(self, path_period=float(period))

    @property
    def half_period(self) -> float:
        """``L`` of Eq. 1 (s): the series frequencies are ``r / 2L``."""
        return 0.5 * self.path_period


# Nested mappings -> dotted parameter names, as ROS reads a params file.
flatten = flatten_parameters


# parameter name <-> dataclass field (scalars and plain arrays)
_FIELD_OF_PARAM: dict[str, str] = {
    "method": "method",
    "model_config": "model_config",
    "initial_state_source": "initial_state_source",
    "initial_q": "initial_q",
    "start_time": "start_time",
    "periods": "periods",
    "internal_rate_hz": "internal_rate_hz",
    "output_rate_hz": "output_rate_hz",
    "harmonics": "harmonics",
    "path.preset": "path_preset",
    "path.size": "path_size",
    "path.aspect": "path_aspect",
    "path.depth_amplitude": "path_depth_amplitude",
    "path.period": "path_period",
    "path.anchor": "path_anchor",
    "path.offset": "path_offset",
    "path.coordinates": "path_coordinates",
    "weights.damping_exponent": "weight_exponent",
    "weights.rotation_length": "rotation_length",
    "drag.enabled": "drag_enabled",
    "drag.position_gradient_time": "drag_position_gradient_time",
    "drag.gradient_rate_hz": "drag_gradient_rate_hz",
    "posture.stiffness": "posture_stiffness",
    "posture.damping": "posture_damping",
    "clik.frequency": "clik_frequency",
    "clik.band_exchange_frequency": "exchange_frequency",
    "realizability.policy": "realizability_policy",
    "realizability.rank_tolerance": "rank_tolerance",
    "singularity.damping_threshold": "singularity_damping_threshold",
    "singularity.max_damping": "singularity_max_damping",
    "singularity.avoidance_threshold": "singularity_avoidance_threshold",
    "singularity.avoidance_gain": "singularity_avoidance_gain",
    "singularity.gradient_rate_hz": "singularity_gradient_rate_hz",
    "time_scaling.mode": "time_scaling",
    "time_scaling.limit_fraction": "limit_fraction",
    "time_scaling.max_scale": "max_scale",
    "time_scaling.tolerance": "scale_tolerance",
    "time_scaling.scan_step": "scan_step",
    "feasibility.rate_hz": "feasibility_rate_hz",
    "feasibility.faults.times": "fault_times",
    "feasibility.faults.actuators": "fault_actuators",
    "feasibility.faults.efficiencies": "fault_efficiencies",
    "feasibility.availability": "availability",
    "feasibility.ensemble.size": "ensemble_size",
    "feasibility.ensemble.scale": "ensemble_scale",
    "feasibility.ensemble.seed": "ensemble_seed",
    "feasibility.lag.thruster_time_constant": "thruster_time_constant",
    "feasibility.lag.joint_time_constant": "joint_time_constant",
    "feasibility.bound_lp": "bound_lp",
    "lead.in_periods": "lead_in_periods",
    "lead.out_periods": "lead_out_periods",
    "level.max_roll_pitch": "level_max_angle",
    "level.policy": "level_policy",
    "cmp.blend_fraction": "cmp_blend_fraction",
    "cmp.vertices": "cmp_vertices",
}
_PARAM_OF_FIELD = {v: k for k, v in _FIELD_OF_PARAM.items()}
# not the core's: rclpy's, and planner_node's fault response (validated by
# uvms_planner.replan.FaultResponseConfig, docs/fault_response.md)
_IGNORED = ("use_sim_time", "qos_overrides.", "fault_response.")
_SUBSYSTEM_KEYS = ("coordinates", "natural_frequency_hz", "damping_ratio", "kappa")


def _param_value(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    return value


def _fail(name: str, why: str, value: Any) -> PlannerConfigError:
    return PlannerConfigError(f"{name}: {why} (got {value!r})")


def _real(name: str, value: Any, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(name, "must be a number", value)
    x = float(value)
    if not math.isfinite(x):
        raise _fail(name, "must be finite", value)
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise _fail(name, f"must be {'>' if lo_open else '>='} {lo}", value)
    if hi is not None and x > hi:
        raise _fail(name, f"must be <= {hi}", value)
    return x


def _int(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(name, "must be an integer", value)
    if not lo <= value <= hi:
        raise _fail(name, f"must be in [{lo}, {hi}]", value)
    return int(value)


def _choice(name: str, value: Any, options: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in options:
        raise _fail(name, f"must be one of {', '.join(options)}", value)
    return value


def _reals(name: str, value: Any, size: int | None = None) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise _fail(name, "must be an array of numbers", value)
    out = tuple(_real(f"{name}[{i}]", v) for i, v in enumerate(value))
    if size is not None and len(out) != size:
        raise _fail(name, f"must have {size} entries", value)
    return out


def _strings(name: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise _fail(name, "must be an array of strings", value)
    if not all(isinstance(v, str) and v for v in value):
        raise _fail(name, "must be an array of non-empty strings", value)
    if len(set(value)) != len(value):
        raise _fail(name, "must not repeat an entry", value)
    return tuple(value)


def _build(params: dict[str, Any]) -> PlannerConfig:
    base = PlannerConfig()
    kw: dict[str, Any] = {}
    sub_names: tuple[str, ...] = tuple(s.name for s in base.subsystems)
    if "subsystems.names" in params:
        sub_names = _strings("subsystems.names", params.pop("subsystems.names"))
        if not sub_names:
            raise _fail("subsystems.names", "must name at least one subsystem", [])
    defaults = {s.name: s for s in base.subsystems}
    sub_values: dict[str, dict[str, Any]] = {n: {} for n in sub_names}
    waypoints: dict[str, tuple[float, ...]] = {}
    for name, value in params.items():
        if name.startswith(_IGNORED):
            continue
        if name in _FIELD_OF_PARAM:
            kw[_FIELD_OF_PARAM[name]] = value
        elif name.startswith("path.waypoints."):
            key = name[len("path.waypoints."):]
            if key not in ("t", *TASK_COORDINATES):
                raise _fail(name, "unknown waypoint array (t, x, y, z, roll, pitch, yaw)", value)
            arr = _reals(name, value)
            if arr:
                waypoints[key] = arr
        elif name.startswith("subsystems."):
            parts = name.split(".")
            if len(parts) != 3 or parts[2] not in _SUBSYSTEM_KEYS:
                raise _fail(name, f"unknown subsystem parameter ({', '.join(_SUBSYSTEM_KEYS)})",
                            value)
            if parts[1] not in sub_values:
                raise _fail(name, f"subsystem {parts[1]!r} is not in subsystems.names", value)
            sub_values[parts[1]][parts[2]] = value
        else:
            raise _fail(name, "unknown parameter", value)

    out: dict[str, Any] = {}
    out["method"] = _choice("method", kw.get("method", base.method), METHODS)
    mc = kw.get("model_config", base.model_config)
    if not isinstance(mc, str) or not mc:
        raise _fail("model_config", "must be a non-empty file name or path", mc)
    out["model_config"] = mc
    out["initial_state_source"] = _choice(
        "initial_state_source", kw.get("initial_state_source", base.initial_state_source),
        INITIAL_SOURCES)
    iq = _reals("initial_q", kw.get("initial_q", base.initial_q))
    if len(iq) < 6:
        raise _fail("initial_q", "needs 6 vehicle coordinates and one angle per joint", iq)
    if abs(iq[4]) > math.radians(80.0):
        raise _fail("initial_q", "vehicle pitch must stay within +-80 deg (Euler singularity)",
                    iq)
    out["initial_q"] = iq
    out["start_time"] = _real("start_time", kw.get("start_time", base.start_time), -1.0)
    out["periods"] = _int("periods", kw.get("periods", base.periods), 1, 1000)
    out["internal_rate_hz"] = _real("internal_rate_hz",
                                    kw.get("internal_rate_hz", base.internal_rate_hz), 50.0,
                                    20000.0)
    out["output_rate_hz"] = _real("output_rate_hz", kw.get("output_rate_hz",
                                                           base.output_rate_hz), 1.0, 1000.0)
    if out["output_rate_hz"] > out["internal_rate_hz"]:
        raise _fail("output_rate_hz", "must not exceed internal_rate_hz", out["output_rate_hz"])
    out["harmonics"] = _int("harmonics", kw.get("harmonics", base.harmonics), 1, 500)
    out["path_preset"] = _choice("path.preset", kw.get("path_preset", base.path_preset),
                                 PRESETS)
    out["path_size"] = _real("path.size", kw.get("path_size", base.path_size), 0.0, 100.0,
                             lo_open=True)
    out["path_aspect"] = _real("path.aspect", kw.get("path_aspect", base.path_aspect), 0.0,
                               10.0, lo_open=True)
    out["path_depth_amplitude"] = _real(
        "path.depth_amplitude", kw.get("path_depth_amplitude", base.path_depth_amplitude),
        -100.0, 100.0)
    out["path_period"] = _real("path.period", kw.get("path_period", base.path_period), 0.1,
                               1.0e5)
    nyquist = out["harmonics"] / out["path_period"]
    if out["internal_rate_hz"] < 20.0 * nyquist:
        raise _fail("internal_rate_hz", f"must be >= 20 x the highest harmonic frequency "
                    f"({20.0 * nyquist:g} Hz)", out["internal_rate_hz"])
    out["path_anchor"] = _choice("path.anchor", kw.get("path_anchor", base.path_anchor),
                                 ANCHORS)
    out["path_offset"] = _reals("path.offset", kw.get("path_offset", base.path_offset), 3)
    coords = _strings("path.coordinates", kw.get("path_coordinates", base.path_coordinates))
    if not coords:
        raise _fail("path.coordinates", "must name at least one task coordinate", coords)
    for c in coords:
        if c not in TASK_COORDINATES:
            raise _fail("path.coordinates", f"entries must be in {', '.join(TASK_COORDINATES)}",
                        coords)
    out["path_coordinates"] = tuple(c for c in TASK_COORDINATES if c in coords)
    if out["path_preset"] == "waypoints":
        _check_waypoints(waypoints, out["path_coordinates"], out["path_period"])
    elif waypoints:
        raise _fail("path.waypoints.t", "waypoints are used only with path.preset: waypoints",
                    waypoints.get("t"))
    out["waypoints"] = waypoints

    subs = []
    seen: dict[str, str] = {}
    for n in sub_names:
        vals = sub_values[n]
        d = defaults.get(n)
        for key in _SUBSYSTEM_KEYS:
            if key not in vals and d is None:
                raise _fail(f"subsystems.{n}.{key}", "missing (no default for this subsystem)",
                            None)
        cs = _strings(f"subsystems.{n}.coordinates",
                      vals.get("coordinates", d.coordinates if d else ()))
        if not cs:
            raise _fail(f"subsystems.{n}.coordinates", "must name at least one coordinate", cs)
        for c in cs:
            if c in seen:
                raise _fail(f"subsystems.{n}.coordinates",
                            f"{c!r} already belongs to subsystem {seen[c]!r}", cs)
            seen[c] = n
        subs.append(Subsystem(
            n, cs,
            _real(f"subsystems.{n}.natural_frequency_hz",
                  vals.get("natural_frequency_hz", d.natural_frequency_hz if d else None),
                  0.0, 1.0e4, lo_open=True),
            _real(f"subsystems.{n}.damping_ratio",
                  vals.get("damping_ratio", d.damping_ratio if d else None), 0.0, 100.0,
                  lo_open=True),
            _real(f"subsystems.{n}.kappa", vals.get("kappa", d.kappa if d else None), 0.0,
                  1.0e3)))
    freqs = [s.natural_frequency_hz for s in subs]
    if sorted(freqs) != freqs or len(set(freqs)) != len(freqs):
        raise _fail("subsystems.names", "must list the subsystems from the slowest to the "
                    "fastest natural frequency, all different", [s.name for s in subs])
    out["subsystems"] = tuple(subs)
    out["weight_exponent"] = _real("weights.damping_exponent",
                                   kw.get("weight_exponent", base.weight_exponent), -4.0, 4.0)
    out["rotation_length"] = _real("weights.rotation_length",
                                   kw.get("rotation_length", base.rotation_length), 1e-3, 100.0)
    de = kw.get("drag_enabled", base.drag_enabled)
    if not isinstance(de, bool):
        raise _fail("drag.enabled", "must be true or false", de)
    out["drag_enabled"] = de
    out["drag_position_gradient_time"] = _real(
        "drag.position_gradient_time",
        kw.get("drag_position_gradient_time", base.drag_position_gradient_time), 0.0, 100.0)
    out["drag_gradient_rate_hz"] = _real(
        "drag.gradient_rate_hz", kw.get("drag_gradient_rate_hz", base.drag_gradient_rate_hz),
        0.1, out["internal_rate_hz"])
    out["posture_stiffness"] = _real("posture.stiffness",
                                     kw.get("posture_stiffness", base.posture_stiffness), 0.0,
                                     1.0e4)
    out["posture_damping"] = _real("posture.damping",
                                   kw.get("posture_damping", base.posture_damping), 0.0, 1.0e4)
    out["clik_frequency"] = _real("clik.frequency", kw.get("clik_frequency",
                                                           base.clik_frequency), 0.0, 1.0e4,
                                  lo_open=True)
    if out["clik_frequency"] * 2.0 * math.pi > out["internal_rate_hz"] * 2.0:
        raise _fail("clik.frequency", "too high for internal_rate_hz (omega dt must be < 2)",
                    out["clik_frequency"])
    out["exchange_frequency"] = _real(
        "clik.band_exchange_frequency", kw.get("exchange_frequency", base.exchange_frequency),
        0.0, out["clik_frequency"])
    out["realizability_policy"] = _choice(
        "realizability.policy", kw.get("realizability_policy", base.realizability_policy),
        POLICIES)
    out["rank_tolerance"] = _real("realizability.rank_tolerance",
                                  kw.get("rank_tolerance", base.rank_tolerance), 1e-12, 0.5)
    out["singularity_damping_threshold"] = _real(
        "singularity.damping_threshold",
        kw.get("singularity_damping_threshold", base.singularity_damping_threshold), 0.0, 100.0)
    out["singularity_max_damping"] = _real(
        "singularity.max_damping",
        kw.get("singularity_max_damping", base.singularity_max_damping), 0.0, 100.0)
    if out["singularity_damping_threshold"] > 0.0 and out["singularity_max_damping"] == 0.0:
        raise _fail("singularity.max_damping", "must be > 0 when singularity.damping_threshold "
                    "is > 0 (set the threshold to 0 to switch damping off)", 0.0)
    out["singularity_avoidance_threshold"] = _real(
        "singularity.avoidance_threshold",
        kw.get("singularity_avoidance_threshold", base.singularity_avoidance_threshold), 0.0,
        100.0)
    out["singularity_avoidance_gain"] = _real(
        "singularity.avoidance_gain",
        kw.get("singularity_avoidance_gain", base.singularity_avoidance_gain), 0.0, 1.0e4)
    if out["singularity_avoidance_gain"] > 0.0 and out["singularity_avoidance_threshold"] == 0.0:
        raise _fail("singularity.avoidance_threshold", "must be > 0 when "
                    "singularity.avoidance_gain is > 0", 0.0)
    out["singularity_gradient_rate_hz"] = _real(
        "singularity.gradient_rate_hz",
        kw.get("singularity_gradient_rate_hz", base.singularity_gradient_rate_hz), 0.1,
        out["internal_rate_hz"])
    out["time_scaling"] = _choice("time_scaling.mode",
                                  kw.get("time_scaling", base.time_scaling), SCALINGS)
    out["limit_fraction"] = _real("time_scaling.limit_fraction",
                                  kw.get("limit_fraction", base.limit_fraction), 0.0, 1.0,
                                  lo_open=True)
    out["max_scale"] = _real("time_scaling.max_scale", kw.get("max_scale", base.max_scale),
                             1.0, 100.0)
    out["scale_tolerance"] = _real("time_scaling.tolerance",
                                   kw.get("scale_tolerance", base.scale_tolerance), 1e-4, 0.5)
    out["scan_step"] = _real("time_scaling.scan_step", kw.get("scan_step", base.scan_step),
                             1e-3, 1.0)
    if out["scan_step"] < out["scale_tolerance"]:
        raise _fail("time_scaling.scan_step", "must be >= time_scaling.tolerance (the scan "
                    "is refined by bisection down to the tolerance)", out["scan_step"])
    out["feasibility_rate_hz"] = _real(
        "feasibility.rate_hz", kw.get("feasibility_rate_hz", base.feasibility_rate_hz), 1.0,
        out["internal_rate_hz"])
    _faults(kw, base, out)
    out["availability"] = _choice("feasibility.availability",
                                  kw.get("availability", base.availability), AVAILABILITY)
    out["ensemble_size"] = _int("feasibility.ensemble.size",
                                kw.get("ensemble_size", base.ensemble_size), 0, 32)
    out["ensemble_scale"] = _real("feasibility.ensemble.scale",
                                  kw.get("ensemble_scale", base.ensemble_scale), 0.0, 0.5)
    out["ensemble_seed"] = _int("feasibility.ensemble.seed",
                                kw.get("ensemble_seed", base.ensemble_seed), 0, 2 ** 31 - 1)
    out["thruster_time_constant"] = _real(
        "feasibility.lag.thruster_time_constant",
        kw.get("thruster_time_constant", base.thruster_time_constant), 0.0, 10.0)
    out["joint_time_constant"] = _real(
        "feasibility.lag.joint_time_constant",
        kw.get("joint_time_constant", base.joint_time_constant), 0.0, 10.0)
    out["bound_lp"] = _bool("feasibility.bound_lp", kw.get("bound_lp", base.bound_lp))
    out["lead_in_periods"] = _real("lead.in_periods",
                                   kw.get("lead_in_periods", base.lead_in_periods), 0.0, 10.0)
    out["lead_out_periods"] = _real("lead.out_periods",
                                    kw.get("lead_out_periods", base.lead_out_periods), 0.0,
                                    10.0)
    out["level_max_angle"] = _real("level.max_roll_pitch",
                                   kw.get("level_max_angle", base.level_max_angle), 0.0,
                                   math.pi / 2, lo_open=True)
    out["level_policy"] = _choice("level.policy", kw.get("level_policy", base.level_policy),
                                  LEVEL_POLICIES)
    out["cmp_blend_fraction"] = _real(
        "cmp.blend_fraction", kw.get("cmp_blend_fraction", base.cmp_blend_fraction), 0.0, 1.0,
        lo_open=True)
    out["cmp_vertices"] = _int("cmp.vertices", kw.get("cmp_vertices", base.cmp_vertices), 3,
                               10000)
    return PlannerConfig(**out)


def _bool(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise _fail(name, "must be true or false", value)
    return value


def _faults(kw: dict[str, Any], base: PlannerConfig, out: dict[str, Any]) -> None:
    """Validate the availability schedule: parallel arrays (sim time, actuator, efficiency)."""
    times = _reals("feasibility.faults.times", kw.get("fault_times", base.fault_times))
    acts = kw.get("fault_actuators", base.fault_actuators)
    if isinstance(acts, str | bytes) or not isinstance(acts, Sequence) or not all(
            isinstance(a, str) and a for a in acts):
        raise _fail("feasibility.faults.actuators", "must be an array of actuator names", acts)
    effs = _reals("feasibility.faults.efficiencies",
                  kw.get("fault_efficiencies", base.fault_efficiencies))
    if not len(times) == len(acts) == len(effs):
        raise _fail("feasibility.faults.actuators", f"feasibility.faults.times, .actuators "
                    f"and .efficiencies must have the same length (got {len(times)}, "
                    f"{len(acts)}, {len(effs)})", acts)
    for i, (t, e) in enumerate(zip(times, effs, strict=True)):
        if t < 0.0:
            raise _fail(f"feasibility.faults.times[{i}]", "must be >= 0 (sim time, s)", t)
        if not 0.0 <= e <= 1.0:
            raise _fail(f"feasibility.faults.efficiencies[{i}]", "must be in [0, 1]", e)
    out["fault_times"], out["fault_actuators"], out["fault_efficiencies"] = (
        times, tuple(acts), effs)


def _check_waypoints(wp: Mapping[str, tuple[float, ...]], coords: Sequence[str],
                     period: float) -> None:
    t = wp.get("t")
    if not t or len(t) < 2:
        raise _fail("path.waypoints.t", "needs at least 2 waypoint times", t)
    if t[0] != 0.0 or any(b <= a for a, b in zip(t, t[1:], strict=False)) or t[-1] >= period:
        raise _fail("path.waypoints.t", f"must start at 0, increase strictly and stay below "
                    f"path.period ({period:g} s); the path closes back to the first point", t)
    for c in coords:
        arr = wp.get(c)
        if arr is None or len(arr) != len(t):
            raise _fail(f"path.waypoints.{c}", f"needs {len(t)} values (one per waypoint time, "
                        "for every entry of path.coordinates)", arr)
    for c in wp:
        if c != "t" and c not in coords:
            raise _fail(f"path.waypoints.{c}", "given but not in path.coordinates", wp[c])
