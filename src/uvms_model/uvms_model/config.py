"""Configuration of the vehicle-manipulator model: typed dataclasses and a strict loader.

The YAML file (``config/uvms.yaml``) is a model description, like a URDF: it holds lists
of links and thrusters, which ROS parameters cannot express, so nodes take its path as a
parameter. Loading validates every field; an error names the field by its full path,
e.g. ``uvms_model.arm.links[1].mass: must be > 0 (got -3.0)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT_KEY = "uvms_model"
#: m, default propeller diameter of a thruster (``thrusters[i].propeller_diameter``): the
#: simulator's Yoerger thrust coefficient C_t = 0.0162 N s^2/rad^2 (400 N at 25 rev/s)
#: with K_T = T / (rho n^2 D^4) = 0.4, the bollard K_T of a ducted propeller (Ka 4-70 in
#: duct 19A, Carlton, Marine Propellers and Propulsion, 2012, ch. 6), gives D = 0.20 m.
DEFAULT_PROPELLER_DIAMETER = 0.2


#: Longest message of a configuration error (a value echoed in it is cut).
MAX_MESSAGE_CHARS = 400


class ModelConfigError(ValueError):
    """Raised for an invalid model configuration; the message names the field.

    The message is one line of at most :data:`MAX_MESSAGE_CHARS` characters.
    """

    def __init__(self, message: str) -> None:
        message = " ".join(str(message).split())
        if len(message) > MAX_MESSAGE_CHARS:
            message = message[:MAX_MESSAGE_CHARS - 4] + " ..."
        super().__init__(message)


@dataclass(frozen=True)
class Environment:
    """Physical environment."""

    gravity: float = 9.81  # m/s^2
    water_density: float = 1025.0  # kg/m^3


@dataclass(frozen=True)
class Vehicle:
    """The vehicle (body 0): a prolate-spheroid hull, frame ``base_link_frd`` at its centre.

    Inertia is about the centre of gravity in body axes, ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``
    (kg m^2, products with the sign of the inertia tensor's off-diagonal entries).
    """

    mass: float  # kg
    length: float  # m, hull length (2 a)
    diameter: float  # m, hull diameter (2 b)
    center_of_gravity: tuple[float, float, float]  # m, base_link_frd
    center_of_buoyancy: tuple[float, float, float]  # m, base_link_frd
    inertia: tuple[float, float, float, float, float, float]  # kg m^2 about the CG
    displaced_volume: float  # m^3
    added_mass: tuple[float, float, float, float, float, float]  # diag, kg / kg m^2
    linear_drag: tuple[float, float, float, float, float, float]  # N s/m, N m s/rad
    quadratic_drag: tuple[float, float, float, float, float, float]  # N s^2/m^2, N m s^2/rad^2


@dataclass(frozen=True)
class Joint:
    """A revolute joint: fixed transform from the parent frame, then rotation about ``axis``."""

    name: str
    origin_xyz: tuple[float, float, float]  # m, parent frame
    origin_rpy: tuple[float, float, float]  # rad, fixed-axis roll-pitch-yaw (URDF)
    axis: tuple[float, float, float]  # unit vector, joint frame
    effort_min: float  # N m
    effort_max: float  # N m


@dataclass(frozen=True)
class Link:
    """A cylindrical link along the x axis of its joint frame, from ``s = 0`` to its length."""

    name: str
    joint: Joint
    length: float  # m
    radius: float  # m
    mass: float  # kg
    center_of_gravity: tuple[float, float, float]  # m, link frame
    center_of_buoyancy: tuple[float, float, float]  # m, link frame
    inertia: tuple[float, float, float, float, float, float]  # kg m^2 about the CG
    displaced_volume: float  # m^3
    added_mass_coefficient: float  # -, transverse C_a of the section (strip theory)
    normal_drag_coefficient: float  # -, cross-flow C_D of the section
    axial_drag_coefficient: float  # -, skin-friction C_f on the wetted surface
    linear_drag_coefficient: float  # N s/m^2, optional linear drag per unit length
    quadrature_nodes: int  # Gauss-Legendre nodes of the strip integrals


@dataclass(frozen=True)
class Thruster:
    """A fixed thruster on the vehicle: force ``F d`` at ``position`` (base_link_frd)."""

    name: str
    position: tuple[float, float, float]  # m
    direction: tuple[float, float, float]  # unit
    force_min: float  # N
    force_max: float  # N
    #: m, propeller diameter: only the report's actuator-disk (momentum-theory) power
    #: uses it (docs/report.md); 0.20 m matches the simulator's Yoerger thrust coefficient
    #: with a ducted propeller's bollard K_T of about 0.4 (docs/report.md).
    propeller_diameter: float = DEFAULT_PROPELLER_DIAMETER


@dataclass(frozen=True)
class ModelConfig:
    """The whole vehicle-manipulator description."""

    environment: Environment
    vehicle: Vehicle
    links: tuple[Link, ...]
    end_effector_xyz: tuple[float, float, float]  # m, last link frame
    end_effector_rpy: tuple[float, float, float]  # rad
    thrusters: tuple[Thruster, ...]
    added_mass_enabled: bool = True
    source: str = field(default="<dict>", compare=False)


# --------------------------------------------------------------------------- reading


class _Section:
    """A mapping being read, with its path for error messages and unknown-key checks."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, Mapping):
            raise ModelConfigError(f"{path}: must be a mapping (got {type(data).__name__})")
        self.data = data
        self.path = path
        self.used: set[str] = set()

    def _get(self, key: str, required: bool) -> Any:
        self.used.add(key)
        if key not in self.data or self.data[key] is None:
            if required:
                raise ModelConfigError(f"{self.path}.{key}: missing")
            return None
        return self.data[key]

    def number(self, key: str, *, default: float | None = None, positive: bool = False,
               nonnegative: bool = False) -> float:
        raw = self._get(key, default is None)
        if raw is None:
            assert default is not None
            return float(default)
        where = f"{self.path}.{key}"
        value = _to_float(raw, where)
        if positive and not value > 0.0:
            raise ModelConfigError(f"{where}: must be > 0 (got {value})")
        if nonnegative and not value >= 0.0:
            raise ModelConfigError(f"{where}: must be >= 0 (got {value})")
        return value

    def integer(self, key: str, *, default: int, minimum: int) -> int:
        raw = self._get(key, False)
        where = f"{self.path}.{key}"
        if raw is None:
            return default
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ModelConfigError(f"{where}: must be an integer (got {raw!r})")
        if raw < minimum:
            raise ModelConfigError(f"{where}: must be >= {minimum} (got {raw})")
        return raw

    def vector(self, key: str, size: int, *, default: Sequence[float] | None = None,
               unit: bool = False, nonnegative: bool = False) -> tuple[float, ...]:
        raw = self._get(key, default is None)
        where = f"{self.path}.{key}"
        if raw is None:
            assert default is not None
            return tuple(float(x) for x in default)
        if isinstance(raw, str) or not isinstance(raw, Sequence) or len(raw) != size:
            raise ModelConfigError(f"{where}: must be a list of {size} numbers (got {raw!r})")
        values = tuple(_to_float(x, f"{where}[{i}]") for i, x in enumerate(raw))
        if unit:
            norm = math.sqrt(sum(x * x for x in values))
            if abs(norm - 1.0) > 1e-6:
                raise ModelConfigError(f"{where}: must be a unit vector (norm {norm:.6g})")
            values = tuple(x / norm for x in values)  # exact unit length for the kernels
        if nonnegative and any(x < 0.0 for x in values):
            raise ModelConfigError(f"{where}: entries must be >= 0 (got {list(values)})")
        return values

    def limits(self, key: str) -> tuple[float, float]:
        lo, hi = self.vector(key, 2)
        if not lo < hi:
            raise ModelConfigError(
                f"{self.path}.{key}: min must be < max (got min {lo}, max {hi})")
        if not lo <= 0.0 <= hi:
            # an actuator that cannot be off (zero) is a configuration error
            raise ModelConfigError(
                f"{self.path}.{key}: the range must contain 0 (got min {lo}, max {hi})")
        return lo, hi

    def text(self, key: str, default: str | None = None) -> str:
        raw = self._get(key, default is None)
        if raw is None:
            assert default is not None
            return default
        if not isinstance(raw, str) or not raw:
            raise ModelConfigError(f"{self.path}.{key}: must be a non-empty string")
        return raw

    def flag(self, key: str, default: bool) -> bool:
        raw = self._get(key, False)
        if raw is None:
            return default
        if not isinstance(raw, bool):
            raise ModelConfigError(f"{self.path}.{key}: must be true or false (got {raw!r})")
        return raw

    def section(self, key: str) -> _Section:
        return _Section(self._get(key, True), f"{self.path}.{key}")

    def items(self, key: str) -> list[_Section]:
        raw = self._get(key, True)
        where = f"{self.path}.{key}"
        if isinstance(raw, str) or not isinstance(raw, Sequence) or not raw:
            raise ModelConfigError(f"{where}: must be a non-empty list")
        return [_Section(item, f"{where}[{i}]") for i, item in enumerate(raw)]

    def raw(self, key: str) -> Any:
        return self._get(key, False)

    def done(self) -> None:
        unknown = sorted(set(map(str, self.data)) - self.used)
        if unknown:
            raise ModelConfigError(f"{self.path}.{unknown[0]}: unknown key")


def _to_float(raw: Any, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise ModelConfigError(f"{where}: must be a number (got {raw!r})")
    value = float(raw)
    if not math.isfinite(value):
        raise ModelConfigError(f"{where}: must be finite (got {value})")
    return value


def _check_inertia(values: tuple[float, ...], where: str) -> None:
    """Positive definite, and the triangle inequality on the principal moments."""
    ixx, iyy, izz, ixy, ixz, iyz = values
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    principal = np.linalg.eigvalsh(tensor)  # ascending
    if principal[0] <= 0.0:
        raise ModelConfigError(f"{where}: inertia tensor must be positive definite "
                               f"(principal moments {principal.round(6).tolist()})")
    # a real mass distribution has I1 + I2 >= I3 (tolerance: rounding of thin bodies)
    if principal[0] + principal[1] < principal[2] * (1.0 - 1e-9):
        raise ModelConfigError(f"{where}: principal moments {principal.round(6).tolist()} "
                               "violate the triangle inequality of inertia")


def _check_inside_ellipsoid(point: tuple[float, ...], semi_axes: tuple[float, float, float],
                            where: str) -> None:
    if sum((p / a) ** 2 for p, a in zip(point, semi_axes, strict=True)) > 1.0:
        raise ModelConfigError(f"{where}: must lie inside the hull (got {list(point)})")


def _check_inside_cylinder(point: tuple[float, ...], length: float, radius: float,
                           where: str) -> None:
    if not (0.0 <= point[0] <= length and math.hypot(point[1], point[2]) <= radius):
        raise ModelConfigError(f"{where}: must lie inside the link cylinder "
                               f"(0 <= x <= {length}, radius {radius}; got {list(point)})")


def _read_vehicle(sec: _Section, env: Environment) -> Vehicle:
    from uvms_model import hydrodynamics as hydro

    mass = sec.number("mass", positive=True)
    length = sec.number("length", positive=True)
    diameter = sec.number("diameter", positive=True)
    if diameter > length:
        raise ModelConfigError(f"{sec.path}.diameter: a prolate hull needs diameter <= length")
    a, b = 0.5 * length, 0.5 * diameter
    cg = sec.vector("center_of_gravity", 3, default=(0.0, 0.0, 0.0))
    cb = sec.vector("center_of_buoyancy", 3, default=(0.0, 0.0, 0.0))
    _check_inside_ellipsoid(cg, (a, b, b), f"{sec.path}.center_of_gravity")
    _check_inside_ellipsoid(cb, (a, b, b), f"{sec.path}.center_of_buoyancy")
    inertia = sec.vector("inertia", 6, default=hydro.ellipsoid_inertia(mass, a, b, b))
    _check_inertia(inertia, f"{sec.path}.inertia")
    volume = sec.number("displaced_volume", default=hydro.spheroid_volume(a, b),
                        nonnegative=True)
    raw_added = sec.raw("added_mass")
    added: tuple[float, ...]
    if raw_added is None or raw_added == "lamb":
        added = hydro.spheroid_added_mass(a, b, env.water_density)
    else:
        added = sec.vector("added_mass", 6, nonnegative=True)
    linear = sec.vector("linear_drag", 6, default=(0.0,) * 6, nonnegative=True)
    quadratic = sec.vector("quadratic_drag", 6, default=(0.0,) * 6, nonnegative=True)
    sec.done()
    return Vehicle(mass=mass, length=length, diameter=diameter,
                   center_of_gravity=_v3(cg), center_of_buoyancy=_v3(cb),
                   inertia=as_vec6(inertia), displaced_volume=volume, added_mass=as_vec6(added),
                   linear_drag=as_vec6(linear), quadratic_drag=as_vec6(quadratic))


def _read_link(sec: _Section, index: int, previous: Link | None,
               mount: tuple[float, float, float] | None) -> Link:
    from uvms_model import hydrodynamics as hydro

    name = sec.text("name", f"link_{index + 1}")
    length = sec.number("length", positive=True)
    radius = sec.number("radius", positive=True)
    mass = sec.number("mass", positive=True)
    jsec = sec.section("joint")
    default_origin = (previous.length, 0.0, 0.0) if previous is not None else mount
    origin = jsec.vector("origin_xyz", 3, default=default_origin)
    joint = Joint(
        name=jsec.text("name", f"joint_{index + 1}"),
        origin_xyz=_v3(origin),
        origin_rpy=_v3(jsec.vector("origin_rpy", 3, default=(0.0, 0.0, 0.0))),
        axis=_v3(jsec.vector("axis", 3, unit=True)),
        effort_min=0.0, effort_max=0.0)
    lo, hi = jsec.limits("effort_limits")
    joint = Joint(joint.name, joint.origin_xyz, joint.origin_rpy, joint.axis, lo, hi)
    jsec.done()
    mid = (0.5 * length, 0.0, 0.0)
    cg = sec.vector("center_of_gravity", 3, default=mid)
    cb = sec.vector("center_of_buoyancy", 3, default=mid)
    _check_inside_cylinder(cg, length, radius, f"{sec.path}.center_of_gravity")
    _check_inside_cylinder(cb, length, radius, f"{sec.path}.center_of_buoyancy")
    inertia = sec.vector("inertia", 6, default=hydro.cylinder_inertia(mass, radius, length))
    _check_inertia(inertia, f"{sec.path}.inertia")
    volume = sec.number("displaced_volume", default=math.pi * radius**2 * length,
                        nonnegative=True)
    link = Link(
        name=name, joint=joint, length=length, radius=radius, mass=mass,
        center_of_gravity=_v3(cg), center_of_buoyancy=_v3(cb), inertia=as_vec6(inertia),
        displaced_volume=volume,
        added_mass_coefficient=sec.number("added_mass_coefficient", default=1.0,
                                          nonnegative=True),
        normal_drag_coefficient=sec.number("normal_drag_coefficient", default=0.0,
                                           nonnegative=True),
        axial_drag_coefficient=sec.number("axial_drag_coefficient", default=0.0,
                                          nonnegative=True),
        linear_drag_coefficient=sec.number("linear_drag_coefficient", default=0.0,
                                           nonnegative=True),
        quadrature_nodes=sec.integer("quadrature_nodes", default=6, minimum=1))
    sec.done()
    return link


def _read_thruster(sec: _Section, index: int) -> Thruster:
    name = sec.text("name", f"thruster_{index + 1}")
    position = sec.vector("position", 3)
    direction = sec.vector("direction", 3, unit=True)
    lo, hi = sec.limits("force_limits")
    diameter = sec.number("propeller_diameter", default=DEFAULT_PROPELLER_DIAMETER,
                          positive=True)
    sec.done()
    return Thruster(name, _v3(position), _v3(direction), lo, hi, diameter)


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> ModelConfig:
    """Build and validate a :class:`ModelConfig` from the parsed YAML mapping.

    Raises
    ------
    ModelConfigError
        On any invalid or unknown field; the message starts with the field's path.
    """
    top = _Section(data, "<root>")
    root = top.section(ROOT_KEY)
    root.path = ROOT_KEY
    top.done()
    esec = root.section("environment")
    env = Environment(gravity=esec.number("gravity", positive=True),
                      water_density=esec.number("water_density", positive=True))
    esec.done()
    vehicle = _read_vehicle(root.section("vehicle"), env)
    asec = root.section("arm")
    links: list[Link] = []
    raw_links = asec.raw("links")
    if raw_links is not None and raw_links != []:
        mount_sec = asec.section("mount")
        mount = _v3(mount_sec.vector("origin_xyz", 3))
        mount_sec.done()
        for i, lsec in enumerate(asec.items("links")):
            links.append(_read_link(lsec, i, links[-1] if links else None, mount))
    elif asec.raw("mount") is not None:
        # an empty list is a vehicle without an arm (the end effector rides on the hull)
        raise ModelConfigError(f"{asec.path}.mount: given, but arm.links is empty")
    esec2 = asec.section("end_effector")
    default_ee = (links[-1].length, 0.0, 0.0) if links else (0.0, 0.0, 0.0)
    ee_xyz = esec2.vector("origin_xyz", 3, default=default_ee)
    ee_rpy = esec2.vector("origin_rpy", 3, default=(0.0, 0.0, 0.0))
    esec2.done()
    asec.done()
    thrusters = tuple(_read_thruster(t, i) for i, t in enumerate(root.items("thrusters")))
    added_on = root.flag("added_mass_enabled", True)
    root.done()
    names = [t.name for t in thrusters] + [lk.joint.name for lk in links]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ModelConfigError(f"{ROOT_KEY}: actuator name {dupes[0]!r} is not unique")
    link_names = [lk.name for lk in links]
    dupes = sorted({n for n in link_names if link_names.count(n) > 1} | (
        {"vehicle"} & set(link_names)))
    if dupes:
        raise ModelConfigError(f"{ROOT_KEY}.arm.links: link name {dupes[0]!r} is not unique")
    return ModelConfig(environment=env, vehicle=vehicle, links=tuple(links),
                       end_effector_xyz=_v3(ee_xyz), end_effector_rpy=_v3(ee_rpy),
                       thrusters=thrusters, added_mass_enabled=added_on, source=source)


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe YAML loader that rejects a key given twice in one mapping.

    Plain YAML keeps the last value silently: a second ``mass:`` would win unseen.
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> Any:
        seen: set[Any] = set()
        for key_node, _value in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str) -> Any:
    """Parse YAML as :func:`yaml.safe_load` does, but reject duplicate keys."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass: safe


#: Most values (scalars, list and mapping entries) a YAML file may expand to: a small file
#: of nested aliases (a "billion laughs") expands exponentially.
MAX_YAML_VALUES = 100_000


def _count_values(data: Any, limit: int) -> int:
    """Count the values ``data`` expands to, stopping once past ``limit``."""
    count = 0
    stack = [data]
    while stack and count <= limit:
        item = stack.pop()
        count += 1
        if isinstance(item, Mapping):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, list | tuple):
            stack.extend(item)
    return count


def read_yaml(path: str | Path, error: type[ValueError] = ValueError) -> Any:
    """Read a YAML file; every problem raises one ``error`` line naming the file.

    A missing or unreadable file, a binary (not UTF-8) file, a syntax error
    (``FILE:LINE:COLUMN: not valid YAML: <problem>``), a key given twice in one mapping,
    and a file whose aliases expand to more than :data:`MAX_YAML_VALUES` values.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise error(f"{path}: cannot read: {err.strerror or err}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"{path}: not a text (UTF-8) file (byte {err.start} is "
                    f"0x{raw[err.start]:02x})") from None
    if "\x00" in text:
        raise error(f"{path}: not a text file (it holds NUL bytes)")
    try:
        data = parse_yaml(text)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        what = " ".join(str(err.problem or err.context or "syntax error").split())
        if err.problem and err.context and err.context_mark is not None:
            what += f" ({err.context} at line {err.context_mark.line + 1})"
        raise error(f"{where}: not valid YAML: {what}") from None
    except yaml.YAMLError as err:
        raise error(f"{path}: not valid YAML: {' '.join(str(err).split())}") from None
    except RecursionError:
        raise error(f"{path}: not valid YAML: nested too deeply") from None
    if _count_values(data, MAX_YAML_VALUES) > MAX_YAML_VALUES:
        raise error(f"{path}: expands to more than {MAX_YAML_VALUES} values (nested YAML "
                    "aliases?): refused")
    return data


def load_config(path: str | Path) -> ModelConfig:
    """Read and validate a model YAML file (see ``config/uvms.yaml``)."""
    path = Path(path)
    data = read_yaml(path, ModelConfigError)
    try:
        return config_from_dict(data, source=str(path))
    except ModelConfigError as err:
        raise ModelConfigError(f"{path}: {err}") from None


def _v3(v: Sequence[float] | None) -> tuple[float, float, float]:
    assert v is not None
    return (float(v[0]), float(v[1]), float(v[2]))


def as_vec6(v: Sequence[float]) -> tuple[float, float, float, float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]), float(v[4]), float(v[5]))
