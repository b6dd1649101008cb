"""Model configuration: the paper's file loads; every invalid field is named."""

from __future__ import annotations

from collections.abc import Callable
import copy
from pathlib import Path
from typing import Any

from model_support import PAPER_CONFIG
import numpy as np
import pytest
import yaml

from uvms_model import config_from_dict, load_config, ModelConfigError, UvmsModel

Mutation = Callable[[dict[str, Any]], None]


def test_paper_config_loads_with_the_papers_numbers() -> None:
    cfg = load_config(PAPER_CONFIG)
    assert cfg.vehicle.mass == 1073.0
    assert (cfg.vehicle.length, cfg.vehicle.diameter) == (2.0, 1.0)
    assert [lk.length for lk in cfg.links] == [1.0, 1.0, 1.0]
    assert [lk.radius for lk in cfg.links] == [0.10, 0.08, 0.07]
    assert [lk.mass for lk in cfg.links] == [32.0, 21.0, 16.0]
    assert [(lk.joint.effort_min, lk.joint.effort_max) for lk in cfg.links] == [
        (-200.0, 200.0), (-100.0, 100.0), (-50.0, 50.0)]
    assert [t.force_max for t in cfg.thrusters] == [400.0] * 4 + [200.0] * 4
    # thrusters 1 and 5 share a bracket
    assert cfg.thrusters[0].position == cfg.thrusters[4].position


def test_paper_model_names_and_sizes(paper_model: UvmsModel) -> None:
    assert paper_model.dof == 9
    assert paper_model.n_actuators == 11
    assert paper_model.coordinate_names == (
        "x", "y", "z", "roll", "pitch", "yaw", "joint_1", "joint_2", "joint_3")
    assert paper_model.actuator_names == tuple(f"thruster_{i}" for i in range(1, 9)) + (
        "joint_1", "joint_2", "joint_3")
    np.testing.assert_array_equal(paper_model.actuator_max, -paper_model.actuator_min)


def test_actuator_matrix_structure_and_fault_tolerance(paper_model: UvmsModel) -> None:
    e = paper_model.actuator_matrix()
    assert e.shape == (9, 11)
    np.testing.assert_array_equal(e[6:, 8:], np.eye(3))
    np.testing.assert_array_equal(e[6:, :8], 0.0)
    np.testing.assert_array_equal(e[:6, 8:], 0.0)
    thr = e[:6, :8]
    assert np.linalg.matrix_rank(thr) == 6
    # losing any one bracket (thrusters k and k+4) keeps all six vehicle dof actuated
    for k in range(4):
        keep = [i for i in range(8) if i not in (k, k + 4)]
        assert np.linalg.matrix_rank(thr[:, keep]) == 6, f"bracket {k + 1}"
    # column of thruster 1: direction and r x d
    t1 = paper_model.config.thrusters[0]
    np.testing.assert_allclose(thr[0:3, 0], t1.direction)
    np.testing.assert_allclose(thr[3:6, 0], np.cross(t1.position, t1.direction))


def _set(path: str, value: Any) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        node: Any = data
        keys = path.split(".")
        for key in keys[:-1]:
            node = node[int(key)] if key.isdigit() else node[key]
        last = keys[-1]
        if last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value
    return mutate


def _delete(path: str) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        node: Any = data
        keys = path.split(".")
        for key in keys[:-1]:
            node = node[int(key)] if key.isdigit() else node[key]
        del node[keys[-1]]
    return mutate


INVALID = [
    ("negative vehicle mass", _set("uvms_model.vehicle.mass", -5.0),
     r"uvms_model\.vehicle\.mass: must be > 0"),
    ("negative link mass", _set("uvms_model.arm.links.1.mass", -3.0),
     r"uvms_model\.arm\.links\[1\]\.mass: must be > 0"),
    ("zero-length link", _set("uvms_model.arm.links.0.length", 0.0),
     r"uvms_model\.arm\.links\[0\]\.length: must be > 0"),
    ("thruster direction not unit", _set("uvms_model.thrusters.2.direction", [1.0, 1.0, 0.0]),
     r"uvms_model\.thrusters\[2\]\.direction: must be a unit vector"),
    ("thruster limits min > max", _set("uvms_model.thrusters.0.force_limits", [400.0, -400.0]),
     r"uvms_model\.thrusters\[0\]\.force_limits: min must be < max"),
    ("joint limits min > max", _set("uvms_model.arm.links.2.joint.effort_limits", [50, -50]),
     r"uvms_model\.arm\.links\[2\]\.joint\.effort_limits: min must be < max"),
    ("unknown key at the top", _set("uvms_model.colour", "yellow"),
     r"uvms_model\.colour: unknown key"),
    ("unknown key in a link", _set("uvms_model.arm.links.0.lenght", 1.0),
     r"uvms_model\.arm\.links\[0\]\.lenght: unknown key"),
    ("unknown key in a joint", _set("uvms_model.arm.links.0.joint.limit", 1.0),
     r"uvms_model\.arm\.links\[0\]\.joint\.limit: unknown key"),
    ("missing thruster position", _delete("uvms_model.thrusters.3.position"),
     r"uvms_model\.thrusters\[3\]\.position: missing"),
    ("joint axis zero", _set("uvms_model.arm.links.0.joint.axis", [0.0, 0.0, 0.0]),
     r"uvms_model\.arm\.links\[0\]\.joint\.axis: must be a unit vector"),
    ("vector of wrong size", _set("uvms_model.vehicle.quadratic_drag", [1.0, 2.0]),
     r"uvms_model\.vehicle\.quadratic_drag: must be a list of 6 numbers"),
    ("text where a number goes", _set("uvms_model.environment.water_density", "salty"),
     r"uvms_model\.environment\.water_density: must be a number"),
    ("non-finite number", _set("uvms_model.vehicle.length", float("nan")),
     r"uvms_model\.vehicle\.length: must be finite"),
    ("negative drag", _set("uvms_model.arm.links.0.normal_drag_coefficient", -1.0),
     r"normal_drag_coefficient: must be >= 0"),
    ("non-physical inertia", _set("uvms_model.vehicle.inertia", [1, 1, 5, 0, 0, 0]),
     r"uvms_model\.vehicle\.inertia: principal moments \[1\.0, 1\.0, 5\.0\] violate"),
    ("duplicate actuator name", _set("uvms_model.thrusters.1.name", "thruster_1"),
     r"actuator name 'thruster_1' is not unique"),
    ("oblate hull", _set("uvms_model.vehicle.diameter", 3.0),
     r"uvms_model\.vehicle\.diameter: a prolate hull"),
    ("quadrature nodes zero", _set("uvms_model.arm.links.0.quadrature_nodes", 0),
     r"quadrature_nodes: must be >= 1"),
    # diagonal 100/100/100 passes the diagonal test; principal moments 10/100/190 do not
    ("inertia products break the triangle inequality",
     _set("uvms_model.vehicle.inertia", [100, 100, 100, 90, 0, 0]),
     r"uvms_model\.vehicle\.inertia: principal moments .* triangle inequality"),
    ("inertia not positive definite", _set("uvms_model.arm.links.0.inertia", [1, 1, 1, 2, 0, 0]),
     r"uvms_model\.arm\.links\[0\]\.inertia: inertia tensor must be positive definite"),
    ("hull CG outside the hull", _set("uvms_model.vehicle.center_of_gravity", [10.0, 0, 0]),
     r"uvms_model\.vehicle\.center_of_gravity: must lie inside the hull"),
    ("hull CB outside the hull", _set("uvms_model.vehicle.center_of_buoyancy", [0, 0, 0.6]),
     r"uvms_model\.vehicle\.center_of_buoyancy: must lie inside the hull"),
    ("link CB outside the link", _set("uvms_model.arm.links.1.center_of_buoyancy", [1.2, 0, 0]),
     r"uvms_model\.arm\.links\[1\]\.center_of_buoyancy: must lie inside the link"),
    ("effort limits exclude zero", _set("uvms_model.arm.links.0.joint.effort_limits", [10, 20]),
     r"effort_limits: the range must contain 0"),
    ("duplicate link name", _set("uvms_model.arm.links.2.name", "link_1"),
     r"uvms_model\.arm\.links: link name 'link_1' is not unique"),
    ("mount without links", _set("uvms_model.arm.links", []),
     r"uvms_model\.arm\.mount: given, but arm\.links is empty"),
]


@pytest.mark.parametrize(("case", "mutate", "message"), INVALID, ids=[c[0] for c in INVALID])
def test_invalid_config_names_the_field(paper_dict: dict[str, Any], case: str,
                                        mutate: Mutation, message: str) -> None:
    data = copy.deepcopy(paper_dict)
    mutate(data)
    with pytest.raises(ModelConfigError, match=message):
        config_from_dict(data)


def test_load_config_prefixes_the_file(tmp_path: Path, paper_dict: dict[str, Any]) -> None:
    data = copy.deepcopy(paper_dict)
    data["uvms_model"]["vehicle"]["mass"] = 0.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ModelConfigError, match=r"bad\.yaml: uvms_model\.vehicle\.mass"):
        load_config(bad)
    with pytest.raises(ModelConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("uvms_model: [unclosed")
    with pytest.raises(ModelConfigError, match="not valid YAML"):
        load_config(broken)


def test_any_number_of_links(paper_dict: dict[str, Any]) -> None:
    data = copy.deepcopy(paper_dict)
    links = data["uvms_model"]["arm"]["links"]
    extra = copy.deepcopy(links[2])
    extra["name"], extra["joint"]["name"] = "link_4", "joint_4"
    extra["joint"]["axis"] = [0.0, 0.0, 1.0]
    links.append(extra)
    model = UvmsModel(config_from_dict(data))
    assert model.dof == 10 and model.n_actuators == 12
    q = np.zeros(10)
    assert np.linalg.eigvalsh(model.mass_matrix(q)).min() > 0
    # and a vehicle without an arm
    data["uvms_model"]["arm"] = {"links": [], "end_effector": {}}
    auv = UvmsModel(config_from_dict(data))
    assert auv.dof == 6 and auv.n_actuators == 8


def test_perturbed_model_is_bounded_and_reproducible(paper_model: UvmsModel) -> None:
    a = paper_model.perturbed(0.1, seed=4)
    b = paper_model.perturbed(0.1, seed=4)
    c = paper_model.perturbed(0.1, seed=5)
    assert a.config == b.config and a.config != c.config
    base, pert = paper_model.config, a.config
    ratio = pert.vehicle.mass / base.vehicle.mass
    assert 0.9 <= ratio <= 1.1 and ratio != 1.0
    # preserve_trim: buoyancy moves with the mass, so the trim is kept
    assert pert.vehicle.displaced_volume / base.vehicle.displaced_volume == pytest.approx(ratio)
    for lk0, lk1 in zip(base.links, pert.links, strict=True):
        for attr in ("mass", "added_mass_coefficient", "normal_drag_coefficient"):
            r = getattr(lk1, attr) / getattr(lk0, attr)
            assert 0.9 <= r <= 1.1
        assert lk1.length == lk0.length and lk1.joint == lk0.joint
    assert pert.thrusters == base.thrusters
    free = paper_model.perturbed(0.1, seed=4, preserve_trim=False).config
    assert free.vehicle.displaced_volume != pytest.approx(
        base.vehicle.displaced_volume * free.vehicle.mass / base.vehicle.mass)
    q = np.concatenate((np.zeros(6), [0.3, 0.2, 0.1]))
    assert not np.allclose(a.mass_matrix(q), paper_model.mass_matrix(q))
    with pytest.raises(ValueError, match="scale"):
        paper_model.perturbed(1.5)


def test_paper_model_names_follow_the_interface_contract(paper_model: UvmsModel) -> None:
    # uvms_msgs_py.names is the contract the nodes publish with (docs/interfaces.md)
    from uvms_msgs_py import names

    n = paper_model.n_joints
    assert paper_model.coordinate_names == names.coordinate_names(n)
    assert paper_model.velocity_names == names.velocity_names(n)
    assert paper_model.actuator_names == names.actuator_names(n)


def test_duplicate_yaml_keys_are_refused(tmp_path: Path) -> None:
    text = PAPER_CONFIG.read_text().replace(
        "    mass: 1073.0            # kg, paper Sec. 3.2\n",
        "    mass: 1073.0            # kg, paper Sec. 3.2\n    mass: 10.0\n", 1)
    assert "mass: 10.0" in text
    bad = tmp_path / "dupe.yaml"
    bad.write_text(text)
    with pytest.raises(ModelConfigError, match="key 'mass' given twice"):
        load_config(bad)


def test_nearly_unit_axis_is_normalized(paper_dict: dict[str, Any]) -> None:
    data = copy.deepcopy(paper_dict)
    data["uvms_model"]["arm"]["links"][0]["joint"]["axis"] = [0.0, 1.0 + 5e-7, 0.0]
    cfg = config_from_dict(data)
    assert cfg.links[0].joint.axis == (0.0, 1.0, 0.0)
