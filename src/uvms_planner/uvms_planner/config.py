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
from uvms_msgs_py.parameter_spec import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    ParameterSpec,
    Range,
    STRING,
    STRING_ARRAY,
)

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


def _param_value(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    return value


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


def _p(default: Any, name: str, unit: str, rng: Range | None, description: str, *,
       choices: tuple[str, ...] = (), type_: str = '', read_only: bool = False) -> Any:
    """Return a :class:`PlannerConfig` field with its parameter declaration (``metadata['spec']``).

    The one declaration of a planner parameter: its ROS name, unit, range or choices,
    description and read-only flag sit beside the field's default; :data:`PARAMETERS`
    is made from them (the node declares it, :func:`_build` validates with it, the docs
    table is generated from it).
    """
    if not type_:
        type_ = _type_of(default)
    spec = ParameterSpec(name, _param_value(default), type_, unit, rng, description,
                         read_only, choices)
    return field(default=default, metadata={"spec": spec})


def _type_of(value: Any) -> str:
    if isinstance(value, bool):
        return BOOL
    if isinstance(value, int):
        return INTEGER
    if isinstance(value, float):
        return DOUBLE
    if isinstance(value, str):
        return STRING
    return STRING_ARRAY if value and isinstance(value[0], str) else DOUBLE_ARRAY


@dataclass(frozen=True)
class PlannerConfig:
    """Validated planner parameters (all SI; see ``config/planner.yaml`` for each key)."""

    method: str = _p("udmp_partial", "method", "", None,
                     "udmp_partial (Case I), udmp_total (Case II) or cmp (baseline)",
                     choices=METHODS)
    model_config: str = _p("uvms.yaml", "model_config", "", None,
                           "model YAML: bare name in share/uvms_model/config, or a path",
                           read_only=True)
    initial_state_source: str = _p("configured", "initial_state_source", "", None,
                                   "configured (initial_q) or measured (first /uvms/state/*)",
                                   choices=INITIAL_SOURCES)
    initial_q: tuple[float, ...] = _p(DEFAULT_INITIAL_Q, "initial_q", "m, rad", None,
                                      "initial generalized coordinates [x y z roll pitch yaw "
                                      "joints]")
    start_time: float = _p(-1.0, "start_time", "s", Range(-1.0, math.inf),
                           "sim time of the first point of the plan; -1: when it is ready")
    periods: int = _p(3, "periods", "", Range(1, 1000), "number of path periods planned")
    internal_rate_hz: float = _p(1000.0, "internal_rate_hz", "Hz", Range(50.0, 20000.0),
                                 "integration rate of the dense plan")
    output_rate_hz: float = _p(50.0, "output_rate_hz", "Hz", Range(1.0, 1000.0),
                               "rate of the JointTrajectory points")
    harmonics: int = _p(30, "harmonics", "", Range(1, 500), "Fourier truncation order p1")
    path_preset: str = _p("square", "path.preset", "", None,
                          "square, rectangle, circle, figure_eight, depth_square or waypoints",
                          choices=PRESETS)
    path_size: float = _p(1.0, "path.size", "m", Range(0.0, 100.0, lo_open=True),
                          "k: half side / radius")
    path_aspect: float = _p(0.5, "path.aspect", "-", Range(0.0, 10.0, lo_open=True),
                            "rectangle / figure-eight aspect ratio")
    path_depth_amplitude: float = _p(0.5, "path.depth_amplitude", "m", Range(-100.0, 100.0),
                                     "depth_square: z half side")
    path_period: float = _p(24.0, "path.period", "s", Range(0.1, 1.0e5), "path period 2L")
    path_anchor: str = _p("start", "path.anchor", "", None,
                          "start (first point at the initial end effector) or center",
                          choices=ANCHORS)
    path_offset: tuple[float, float, float] = _p(
        (0.0, 0.0, 0.0), "path.offset", "m", None,
        "path centre offset from the initial end effector, anchor center")
    path_coordinates: tuple[str, ...] = _p(("x", "y", "z"), "path.coordinates", "", None,
                                           "task coordinates the path constrains (x y z roll "
                                           "pitch yaw)")
    waypoints: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    subsystems: tuple[Subsystem, ...] = (
        Subsystem("vehicle", ("x", "y", "z", "yaw"), 0.15, 0.7, 2.0e-3),
        Subsystem("arm", ("joints",), 1.5, 0.5, 2.0e-3),
    )
    weight_exponent: float = _p(1.0, "weights.damping_exponent", "-", Range(-4.0, 4.0),
                                "h_i = (2 zeta_i)^e (0: unity weights)")
    rotation_length: float = _p(1.0, "weights.rotation_length", "m", Range(1e-3, 100.0),
                                "length that weighs rotations as speeds: h_rot = h l^2")
    drag_enabled: bool = _p(True, "drag.enabled", "", None,
                            "null-space drag minimization (Sec. 2.4)")
    drag_position_gradient_time: float = _p(0.0, "drag.position_gradient_time", "s",
                                            Range(0.0, 100.0), "weight of dp/dq in grad p")
    drag_gradient_rate_hz: float = _p(200.0, "drag.gradient_rate_hz", "Hz",
                                      Range(0.1, 20000.0),
                                      "drag gradient evaluation rate; at most internal_rate_hz")
    posture_stiffness: float = _p(2.0, "posture.stiffness", "1/s^2", Range(0.0, 1.0e4),
                                  "null-space pull to the initial configuration")
    posture_damping: float = _p(3.0, "posture.damping", "1/s", Range(0.0, 1.0e4),
                                "null-space damping of each band")
    clik_frequency: float = _p(20.0, "clik.frequency", "Hz", Range(0.0, 1.0e4, lo_open=True),
                               "closed-loop inverse kinematics bandwidth")
    exchange_frequency: float = _p(0.05, "clik.band_exchange_frequency", "Hz",
                                   Range(0.0, 1.0e4),
                                   "band-share feedback bandwidth; at most clik.frequency")
    realizability_policy: str = _p("reassign", "realizability.policy", "", None,
                                   "reassign (to the next slower band) or filter (remove)",
                                   choices=POLICIES)
    rank_tolerance: float = _p(1e-3, "realizability.rank_tolerance", "-", Range(1e-12, 0.5),
                               "relative singular-value threshold")
    singularity_damping_threshold: float = _p(
        0.15, "singularity.damping_threshold", "m/rad", Range(0.0, 100.0),
        "singular value below which a band is damped")
    singularity_max_damping: float = _p(0.1, "singularity.max_damping", "m/rad",
                                        Range(0.0, 100.0),
                                        "damping factor lambda at the singularity")
    singularity_avoidance_threshold: float = _p(
        0.8, "singularity.avoidance_threshold", "m/rad", Range(0.0, 100.0),
        "singular value below which the arm is pushed away")
    singularity_avoidance_gain: float = _p(
        5.0, "singularity.avoidance_gain", "rad^2/s^2", Range(0.0, 1.0e4),
        "gain of the singularity-avoidance null-space term")
    singularity_gradient_rate_hz: float = _p(
        200.0, "singularity.gradient_rate_hz", "Hz", Range(0.1, 20000.0),
        "avoidance gradient evaluation rate; at most internal_rate_hz")
    time_scaling: str = _p("auto", "time_scaling.mode", "", None,
                           "none or auto (stretch the period until feasible)",
                           choices=SCALINGS)
    limit_fraction: float = _p(0.8, "time_scaling.limit_fraction", "-",
                               Range(0.0, 1.0, lo_open=True),
                               "allowed fraction of every actuator limit")
    max_scale: float = _p(8.0, "time_scaling.max_scale", "-", Range(1.0, 100.0),
                          "longest period tried, x path.period")
    scale_tolerance: float = _p(0.02, "time_scaling.tolerance", "-", Range(1e-4, 0.5),
                                "relative accuracy of the chosen period")
    scan_step: float = _p(0.05, "time_scaling.scan_step", "-", Range(1e-3, 1.0),
                          "relative step of the period scan; at least time_scaling.tolerance")
    feasibility_rate_hz: float = _p(100.0, "feasibility.rate_hz", "Hz", Range(1.0, 20000.0),
                                    "sample rate of the feasibility report; at most "
                                    "internal_rate_hz")
    fault_times: tuple[float, ...] = _p((), "feasibility.faults.times", "s", None,
                                        "availability schedule: sim time of each change",
                                        type_=DOUBLE_ARRAY)
    fault_actuators: tuple[str, ...] = _p((), "feasibility.faults.actuators", "", None,
                                          "availability schedule: actuator of each change",
                                          type_=STRING_ARRAY)
    fault_efficiencies: tuple[float, ...] = _p(
        (), "feasibility.faults.efficiencies", "-", None,
        "availability schedule: efficiency from then (0..1)", type_=DOUBLE_ARRAY)
    availability: str = _p("scheduled", "feasibility.availability", "", None,
                           "scheduled (the faults above) or worst_bracket",
                           choices=AVAILABILITY)
    ensemble_size: int = _p(3, "feasibility.ensemble.size", "", Range(0, 32),
                            "perturbed models in the demand ensemble")
    ensemble_scale: float = _p(0.1, "feasibility.ensemble.scale", "-", Range(0.0, 0.5),
                               "model error of the ensemble")
    ensemble_seed: int = _p(11, "feasibility.ensemble.seed", "", Range(0, 2 ** 31 - 1),
                            "seed of the first perturbed model")
    thruster_time_constant: float = _p(0.1, "feasibility.lag.thruster_time_constant", "s",
                                       Range(0.0, 10.0),
                                       "thruster lag compensated by the law")
    joint_time_constant: float = _p(0.02, "feasibility.lag.joint_time_constant", "s",
                                    Range(0.0, 10.0),
                                    "joint actuator lag compensated by the law")
    bound_lp: bool = _p(False, "feasibility.bound_lp", "", None,
                        "evaluate the min-max LP bound on the final plan")
    lead_in_periods: float = _p(0.5, "lead.in_periods", "-", Range(0.0, 10.0),
                                "lead-in from rest, in path periods")
    lead_out_periods: float = _p(0.5, "lead.out_periods", "-", Range(0.0, 10.0),
                                 "lead-out to rest, in path periods")
    level_max_angle: float = _p(0.0524, "level.max_roll_pitch", "rad",
                                Range(0.0, math.pi / 2, lo_open=True),
                                "bound on the plan roll and pitch")
    level_policy: str = _p("warn", "level.policy", "", None,
                           "warn or refuse a plan beyond level.max_roll_pitch",
                           choices=LEVEL_POLICIES)
    cmp_blend_fraction: float = _p(0.2, "cmp.blend_fraction", "-",
                                   Range(0.0, 1.0, lo_open=True),
                                   "CMP parabolic blend time / shortest segment")
    cmp_vertices: int = _p(64, "cmp.vertices", "", Range(3, 10000),
                           "CMP polygon vertices of a smooth path")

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


# The declarations of the scalar and plain-array fields, in field order (the dataclass's).
_FIELD_SPECS: dict[str, ParameterSpec] = {
    f.name: f.metadata["spec"] for f in fields(PlannerConfig) if "spec" in f.metadata}
# parameter name <-> dataclass field (scalars and plain arrays)
_FIELD_OF_PARAM: dict[str, str] = {spec.name: name for name, spec in _FIELD_SPECS.items()}
_PARAM_OF_FIELD = {v: k for k, v in _FIELD_OF_PARAM.items()}
# not the core's: rclpy's, and planner_node's fault response (validated by
# uvms_planner.replan.FaultResponseConfig, docs/fault_response.md)
_IGNORED = ("use_sim_time", "qos_overrides.", "fault_response.")
_SUBSYSTEM_KEYS = ("coordinates", "natural_frequency_hz", "damping_ratio", "kappa")
# The declarations of one subsystem's parameters (``subsystems.<name>.<key>``; the name
# and default filled per subsystem by :func:`parameter_specs`), in Subsystem field order.
SUBSYSTEM_SPECS: dict[str, ParameterSpec] = {
    "coordinates": ParameterSpec("subsystems.<name>.coordinates", [], STRING_ARRAY, "", None,
                                 "generalized coordinates of this subsystem (or joints)",
                                 True),
    "natural_frequency_hz": ParameterSpec("subsystems.<name>.natural_frequency_hz", None,
                                          DOUBLE, "Hz", Range(0.0, 1.0e4, lo_open=True),
                                          "natural frequency", False),
    "damping_ratio": ParameterSpec("subsystems.<name>.damping_ratio", None, DOUBLE, "-",
                                   Range(0.0, 100.0, lo_open=True), "damping ratio zeta",
                                   False),
    "kappa": ParameterSpec("subsystems.<name>.kappa", None, DOUBLE, "1/kg",
                           Range(0.0, 1.0e3), "drag null-space gain of its band", False),
}
SUBSYSTEM_NAMES_SPEC = ParameterSpec(
    "subsystems.names", [s.name for s in PlannerConfig().subsystems], STRING_ARRAY, "", None,
    "subsystems from the slowest to the fastest", True)
WAYPOINT_SPECS: tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(f"path.waypoints.{key}", [], DOUBLE_ARRAY, "s" if key == "t" else "m, rad",
                  None, "waypoint times" if key == "t" else "waypoint values", False)
    for key in ("t", *TASK_COORDINATES))


def parameter_specs(sub_names: Sequence[str] | None = None) -> tuple[ParameterSpec, ...]:
    """Return the declaration of every planner-core parameter (:meth:`to_parameters`'s keys).

    ``sub_names``: the subsystems declared (default: the default ones); a subsystem
    without a default has no default value (``None``: declared by type only).
    """
    base = PlannerConfig()
    defaults = {s.name: s for s in base.subsystems}
    names = [s.name for s in base.subsystems] if sub_names is None else list(sub_names)
    out = [*_FIELD_SPECS.values(), SUBSYSTEM_NAMES_SPEC._replace(default=names)]
    for n in names:
        d = defaults.get(n)
        for key, spec in SUBSYSTEM_SPECS.items():
            value = _param_value(getattr(d, key)) if d is not None else spec.default
            out.append(spec._replace(name=f"subsystems.{n}.{key}", default=value))
    return (*out, *WAYPOINT_SPECS)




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


def _sort(params: dict[str, Any], base: PlannerConfig) -> tuple[
        dict[str, Any], tuple[str, ...], dict[str, dict[str, Any]], dict[str, tuple[float, ...]]]:
    """Sort flat parameters into field values, subsystems and waypoints (unknown: refused)."""
    kw: dict[str, Any] = {}
    sub_names: tuple[str, ...] = tuple(s.name for s in base.subsystems)
    if "subsystems.names" in params:
        sub_names = _strings("subsystems.names", params.pop("subsystems.names"))
        if not sub_names:
            raise _fail("subsystems.names", "must name at least one subsystem", [])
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
    return kw, sub_names, sub_values, waypoints


def _declared(spec: ParameterSpec, value: Any, hi: float | None = None) -> Any:
    """Validate one scalar against its declaration (type, range or choices).

    ``hi``: a tighter, cross-field upper bound (another field's value).
    """
    rng = spec.range
    if spec.type == DOUBLE:
        assert rng is not None
        return _real(spec.name, value, rng.lo, rng.hi if hi is None else min(hi, rng.hi),
                     lo_open=rng.lo_open)
    if spec.type == INTEGER:
        assert rng is not None
        return _int(spec.name, value, int(rng.lo), int(rng.hi))
    if spec.type == BOOL:
        return _bool(spec.name, value)
    return _choice(spec.name, value, spec.choices)


# Cross-field upper bounds: field -> the field whose value bounds it.
_BOUNDED_BY = {"drag_gradient_rate_hz": "internal_rate_hz",
               "exchange_frequency": "clik_frequency",
               "singularity_gradient_rate_hz": "internal_rate_hz",
               "feasibility_rate_hz": "internal_rate_hz"}


def _build(params: dict[str, Any]) -> PlannerConfig:
    """Validate every field in declaration order; the first error names its field."""
    base = PlannerConfig()
    kw, sub_names, sub_values, waypoints = _sort(params, base)
    out: dict[str, Any] = {}
    for f in fields(PlannerConfig):
        value = kw.get(f.name, getattr(base, f.name))
        if f.name in ("fault_actuators", "fault_efficiencies", "waypoints"):
            continue  # with fault_times / path_coordinates
        if f.name == "subsystems":
            out["subsystems"] = _subsystems(sub_names, sub_values, base)
        elif f.name == "fault_times":
            _faults(kw, base, out)
        elif f.name in _SPECIAL:
            out[f.name] = _SPECIAL[f.name](value)
            if f.name == "path_coordinates":
                out["waypoints"] = _waypoints(waypoints, out)
        else:
            bound = _BOUNDED_BY.get(f.name)
            out[f.name] = _declared(_FIELD_SPECS[f.name], value,
                                    out[bound] if bound else None)
        _cross_check(f.name, out)
    return PlannerConfig(**out)


def _model_config(mc: Any) -> str:
    if not isinstance(mc, str) or not mc:
        raise _fail("model_config", "must be a non-empty file name or path", mc)
    return mc


def _initial_q(value: Any) -> tuple[float, ...]:
    iq = _reals("initial_q", value)
    if len(iq) < 6:
        raise _fail("initial_q", "needs 6 vehicle coordinates and one angle per joint", iq)
    if abs(iq[4]) > math.radians(80.0):
        raise _fail("initial_q", "vehicle pitch must stay within +-80 deg (Euler singularity)",
                    iq)
    return iq


def _path_coordinates(value: Any) -> tuple[str, ...]:
    coords = _strings("path.coordinates", value)
    if not coords:
        raise _fail("path.coordinates", "must name at least one task coordinate", coords)
    for c in coords:
        if c not in TASK_COORDINATES:
            raise _fail("path.coordinates", f"entries must be in {', '.join(TASK_COORDINATES)}",
                        coords)
    return tuple(c for c in TASK_COORDINATES if c in coords)


_SPECIAL = {"model_config": _model_config, "initial_q": _initial_q,
            "path_offset": lambda v: _reals("path.offset", v, 3),
            "path_coordinates": _path_coordinates}


def _waypoints(waypoints: dict[str, tuple[float, ...]], out: dict[str, Any]
               ) -> dict[str, tuple[float, ...]]:
    if out["path_preset"] == "waypoints":
        _check_waypoints(waypoints, out["path_coordinates"], out["path_period"])
    elif waypoints:
        raise _fail("path.waypoints.t", "waypoints are used only with path.preset: waypoints",
                    waypoints.get("t"))
    return waypoints


def _cross_check(name: str, out: dict[str, Any]) -> None:
    """Check the rules between fields, right after the later field of each."""
    if name == "output_rate_hz" and out["output_rate_hz"] > out["internal_rate_hz"]:
        raise _fail("output_rate_hz", "must not exceed internal_rate_hz", out["output_rate_hz"])
    if name == "path_period":
        nyquist = out["harmonics"] / out["path_period"]
        if out["internal_rate_hz"] < 20.0 * nyquist:
            raise _fail("internal_rate_hz", f"must be >= 20 x the highest harmonic frequency "
                        f"({20.0 * nyquist:g} Hz)", out["internal_rate_hz"])
    if name == "clik_frequency" and \
            out["clik_frequency"] * 2.0 * math.pi > out["internal_rate_hz"] * 2.0:
        raise _fail("clik.frequency", "too high for internal_rate_hz (omega dt must be < 2)",
                    out["clik_frequency"])
    if name == "singularity_max_damping" and out["singularity_damping_threshold"] > 0.0 \
            and out["singularity_max_damping"] == 0.0:
        raise _fail("singularity.max_damping", "must be > 0 when singularity.damping_threshold "
                    "is > 0 (set the threshold to 0 to switch damping off)", 0.0)
    if name == "singularity_avoidance_gain" and out["singularity_avoidance_gain"] > 0.0 \
            and out["singularity_avoidance_threshold"] == 0.0:
        raise _fail("singularity.avoidance_threshold", "must be > 0 when "
                    "singularity.avoidance_gain is > 0", 0.0)
    if name == "scan_step" and out["scan_step"] < out["scale_tolerance"]:
        raise _fail("time_scaling.scan_step", "must be >= time_scaling.tolerance (the scan "
                    "is refined by bisection down to the tolerance)", out["scan_step"])


def _subsystems(sub_names: tuple[str, ...], sub_values: dict[str, dict[str, Any]],
                base: PlannerConfig) -> tuple[Subsystem, ...]:
    defaults = {s.name: s for s in base.subsystems}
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
        reals = [_declared(spec._replace(name=f"subsystems.{n}.{key}"),
                           vals.get(key, getattr(d, key) if d else None))
                 for key, spec in SUBSYSTEM_SPECS.items() if key != "coordinates"]
        subs.append(Subsystem(n, cs, *reals))
    freqs = [s.natural_frequency_hz for s in subs]
    if sorted(freqs) != freqs or len(set(freqs)) != len(freqs):
        raise _fail("subsystems.names", "must list the subsystems from the slowest to the "
                    "fastest natural frequency, all different", [s.name for s in subs])
    return tuple(subs)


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
