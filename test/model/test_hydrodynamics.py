"""Hydrodynamic coefficients against published values and independent integrals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from uvms_model import hydrodynamics as hydro


def test_lamb_factors_of_the_2_to_1_spheroid_match_lamb_table() -> None:
    # Lamb (1932) Sec. 373 for a/b = 2: k1 = 0.210, k2 = 0.704, k' = 0.239 (3 digits).
    k1, k2, kr = hydro.lamb_factors(1.0, 0.5)
    assert k1 == pytest.approx(0.210, abs=5e-4)
    assert k2 == pytest.approx(0.704, abs=5e-4)
    assert kr == pytest.approx(0.239, abs=5e-4)


@pytest.mark.parametrize("ratio", [1.2, 2.0, 4.0, 8.0])
def test_lamb_factors_match_the_defining_integrals(ratio: float) -> None:
    # Independent oracle: alpha0, beta0 as the ellipsoidal integrals (Lamb Sec. 114)
    #   alpha0 = a b^2 int_0^inf dl / ((a^2 + l)^(3/2) (b^2 + l))
    #   beta0  = a b^2 int_0^inf dl / ((a^2 + l)^(1/2) (b^2 + l)^2)
    a, b = 1.0, 1.0 / ratio
    alpha0 = a * b * b * integrate.quad(
        lambda lam: 1.0 / ((a * a + lam) ** 1.5 * (b * b + lam)), 0, np.inf)[0]
    beta0 = a * b * b * integrate.quad(
        lambda lam: 1.0 / ((a * a + lam) ** 0.5 * (b * b + lam) ** 2), 0, np.inf)[0]
    k1, k2, kr = hydro.lamb_factors(a, b)
    assert k1 == pytest.approx(alpha0 / (2 - alpha0), rel=1e-8)
    assert k2 == pytest.approx(beta0 / (2 - beta0), rel=1e-8)
    # k' by another route: the rotational added inertia of a general ellipsoid (Lamb
    # Sec. 115) about y, with c = b, divided by the displaced fluid's inertia
    # (m/5)(a^2 + b^2):  lambda_55 = (m/5) (c^2 - a^2)^2 (alpha0 - gamma0)
    #                    / (2 (c^2 - a^2) + (c^2 + a^2)(gamma0 - alpha0)),  gamma0 = beta0
    lam55 = (b * b - a * a) ** 2 * (alpha0 - beta0) / (
        2 * (b * b - a * a) + (b * b + a * a) * (beta0 - alpha0))
    assert kr == pytest.approx(lam55 / (a * a + b * b), rel=1e-7)


def test_lamb_factors_tend_to_the_sphere_and_the_slender_body() -> None:
    # near a sphere through the general formula (e = 0.014, not the e < 1e-3 branch)
    k1, k2, kr = hydro.lamb_factors(1.0, 0.9999)
    assert (k1, k2, kr) == pytest.approx((0.5, 0.5, 0.0), abs=1e-4)
    # the branch for e -> 0 continues it
    assert hydro.lamb_factors(1.0, 1.0 - 1e-9) == pytest.approx((0.5, 0.5, 0.0), abs=1e-6)
    # slender limit: no axial added mass, transverse and rotational factors -> 1
    k1, k2, kr = hydro.lamb_factors(1.0, 1e-3)
    assert k1 < 1e-4 and k2 > 0.999 and kr > 0.99


def test_lamb_factors_reject_oblate_input() -> None:
    with pytest.raises(ValueError, match="a >= b"):
        hydro.lamb_factors(0.5, 1.0)


def test_paper_hull_added_mass_values() -> None:
    a, b, rho = 1.0, 0.5, 1025.0
    added = hydro.spheroid_added_mass(a, b, rho)
    m = rho * 4.0 / 3.0 * math.pi * a * b * b
    assert added[0] == pytest.approx(0.2100 * m, rel=1e-3)
    assert added[1] == added[2] == pytest.approx(0.7042 * m, rel=1e-3)
    assert added[3] == 0.0
    assert added[4] == added[5] == pytest.approx(0.2394 * m * (a * a + b * b) / 5, rel=1e-3)


def test_strip_added_mass_is_the_hessian_of_the_fluid_kinetic_energy() -> None:
    # T(v) = 1/2 m' int_0^L |v_normal(s)|^2 ds, integrated numerically; M_A = d2T/dv2.
    radius, length, rho, ca = 0.08, 1.0, 1025.0, 1.0
    mp = ca * rho * math.pi * radius**2

    def energy(v: np.ndarray) -> float:
        def integrand(s: float) -> float:
            point = v[0:3] + np.cross(v[3:6], [s, 0.0, 0.0])
            return point[1] ** 2 + point[2] ** 2
        return 0.5 * mp * integrate.quad(integrand, 0.0, length)[0]

    hessian = np.empty((6, 6))
    eye = np.eye(6)
    for i in range(6):
        for j in range(6):
            # T is quadratic: the polarization identity gives the Hessian exactly
            hessian[i, j] = energy(eye[i] + eye[j]) - energy(eye[i]) - energy(eye[j])
    np.testing.assert_allclose(hydro.cylinder_strip_added_mass(radius, length, rho, ca),
                               hessian, atol=1e-9)


def test_strip_drag_nodes_integrate_polynomials_exactly() -> None:
    nodes = hydro.strip_drag_nodes(0.1, 1.5, 1025.0, 1.0, 0.0, 6, linear=3.0)
    assert nodes.shape == (6, 4)
    assert nodes[:, 3].sum() == pytest.approx(3.0 * 1.5, rel=1e-12)
    assert np.all(nodes[:, 2] == 0.0)
    per_length = 0.5 * 1025.0 * 1.0 * 0.2  # 1/2 rho C_D d
    assert nodes[:, 1].sum() == pytest.approx(per_length * 1.5, rel=1e-12)
    assert (nodes[:, 1] * nodes[:, 0] ** 3).sum() == pytest.approx(
        per_length * 1.5**4 / 4, rel=1e-12)
    assert np.all((nodes[:, 0] > 0) & (nodes[:, 0] < 1.5))


def test_rigid_body_inertia_matches_parallel_axis_theorem() -> None:
    mass, com = 3.0, (0.2, -0.1, 0.4)
    inertia = hydro.rigid_body_inertia(mass, com, (1.0, 2.0, 2.5, 0.1, 0.0, -0.2))
    r = np.array(com)
    ig = np.array([[1.0, 0.1, 0.0], [0.1, 2.0, -0.2], [0.0, -0.2, 2.5]])
    expected = ig + mass * (r @ r * np.eye(3) - np.outer(r, r))
    np.testing.assert_allclose(inertia[3:6, 3:6], expected, atol=1e-12)
    np.testing.assert_allclose(inertia, inertia.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(inertia) > 0)
