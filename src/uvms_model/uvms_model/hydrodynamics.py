"""Closed-form hydrostatics, inertia and added-mass coefficients of the model's shapes.

Sources
-------
* Lamb, H., *Hydrodynamics*, 6th ed., 1932, Sec. 373: added mass of a prolate spheroid
  (the k-factors ``k1``, ``k2``, ``k'``); for 2:1: 0.210, 0.704, 0.239.
* Newman, J. N., *Marine Hydrodynamics*, 1977, Sec. 4.13 (strip theory for slender bodies)
  and Table 4.2 (section added mass of a circle: ``rho pi r^2``).
* Fossen, T. I., *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2011,
  Sec. 6.3-6.4 (added mass and drag of underwater vehicles).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def spheroid_volume(a: float, b: float) -> float:
    """Volume of a spheroid with semi-axes ``a`` (x) and ``b`` (y, z), m^3."""
    return 4.0 / 3.0 * math.pi * a * b * b


def ellipsoid_inertia(mass: float, a: float, b: float, c: float
                      ) -> tuple[float, float, float, float, float, float]:
    """Principal inertia of a uniform solid ellipsoid about its centre, kg m^2.

    ``Ixx = m (b^2 + c^2) / 5`` and cyclic; returned as ``[Ixx, Iyy, Izz, 0, 0, 0]``.
    """
    return (mass * (b * b + c * c) / 5.0, mass * (a * a + c * c) / 5.0,
            mass * (a * a + b * b) / 5.0, 0.0, 0.0, 0.0)


def cylinder_inertia(mass: float, radius: float, length: float
                     ) -> tuple[float, float, float, float, float, float]:
    """Inertia of a uniform solid cylinder (axis x) about its centre, kg m^2."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return (axial, transverse, transverse, 0.0, 0.0, 0.0)


def lamb_factors(a: float, b: float) -> tuple[float, float, float]:
    """Lamb's added-mass factors ``(k1, k2, k')`` of a prolate spheroid, ``a >= b``.

    With the eccentricity ``e = sqrt(1 - (b/a)^2)`` (Lamb 1932, Sec. 373):

    ``alpha0 = 2 (1 - e^2) / e^3 (ln((1+e)/(1-e)) / 2 - e)``,
    ``beta0 = 1/e^2 - (1 - e^2) / (2 e^3) ln((1+e)/(1-e))``,
    ``k1 = alpha0 / (2 - alpha0)``, ``k2 = beta0 / (2 - beta0)``,
    ``k' = e^4 (beta0 - alpha0) / ((2 - e^2) (2 e^2 - (2 - e^2)(beta0 - alpha0)))``.

    ``k1`` scales the displaced mass in surge, ``k2`` in sway and heave, ``k'`` the
    displaced fluid's transverse moment of inertia in pitch and yaw.
    """
    if not (a > 0.0 and b > 0.0 and a >= b):
        raise ValueError(f"prolate spheroid needs a >= b > 0 (got a={a}, b={b})")
    e = math.sqrt(1.0 - (b / a) ** 2)
    if e < 1e-3:
        return 0.5, 0.5, 0.0  # sphere: the series below loses precision as e -> 0
    log_term = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e * e) / e**3 * (0.5 * log_term - e)
    beta0 = 1.0 / (e * e) - (1.0 - e * e) / (2.0 * e**3) * log_term
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    diff = beta0 - alpha0
    k_rot = e**4 * diff / ((2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * diff))
    return k1, k2, k_rot


def spheroid_added_mass(a: float, b: float, rho: float
                        ) -> tuple[float, float, float, float, float, float]:
    """Diagonal added mass of a prolate spheroid at its centre (Fossen 2011, Eq. 6.44).

    ``[-X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot, -N_rdot] =
    [k1 m, k2 m, k2 m, 0, k' I_y, k' I_y]`` with the displaced mass ``m = rho V`` and
    its moment of inertia ``I_y = m (a^2 + b^2) / 5``; roll added inertia of a body of
    revolution is zero in potential flow. Units kg and kg m^2.
    """
    k1, k2, k_rot = lamb_factors(a, b)
    m = rho * spheroid_volume(a, b)
    iy = m * (a * a + b * b) / 5.0
    return (k1 * m, k2 * m, k2 * m, 0.0, k_rot * iy, k_rot * iy)


def cylinder_strip_added_mass(radius: float, length: float, rho: float,
                              coefficient: float = 1.0) -> FloatArray:
    """Strip-theory added mass of a cylinder along ``x`` from 0 to ``length``, 6x6.

    Each section of the cylinder carries ``m' = C_a rho pi r^2`` (kg/m) in the two
    transverse directions and nothing along the axis or about it (Newman 1977,
    Sec. 4.13). Integrating the fluid kinetic energy
    ``T = 1/2 m' int_0^L [(v + s r)^2 + (w - s q)^2] ds`` gives the matrix at the link
    origin, ordered ``[u, v, w, p, q, r]``, in kg, kg m and kg m^2.
    """
    mp = coefficient * rho * math.pi * radius**2
    m0, m1, m2 = mp * length, mp * length**2 / 2.0, mp * length**3 / 3.0
    added = np.zeros((6, 6))
    added[1, 1] = added[2, 2] = m0
    added[1, 5] = added[5, 1] = m1
    added[2, 4] = added[4, 2] = -m1
    added[4, 4] = added[5, 5] = m2
    return added


def strip_drag_nodes(radius: float, length: float, rho: float, normal_cd: float,
                     axial_cf: float, nodes: int, linear: float = 0.0) -> FloatArray:
    """Gauss-Legendre nodes of the strip drag integral of a cylindrical link.

    Rows ``[s (m), c_normal (N s^2/m^2), c_axial (N s^2/m^2), c_linear (N s/m)]``: the
    force on the strip at ``s`` is ``-c_normal |v_n| v_n`` across the axis (cross-flow
    drag of the section, ``1/2 rho C_D 2 r`` per unit length), ``-c_axial |v_x| v_x``
    along it (skin friction ``1/2 rho C_f 2 pi r`` per unit length) and, optionally,
    ``-c_linear v`` (linear drag ``linear`` per unit length, N s/m^2), each times the
    node weight.
    """
    x, wts = np.polynomial.legendre.leggauss(nodes)
    s = 0.5 * length * (x + 1.0)
    wts = 0.5 * length * wts
    out = np.empty((nodes, 4))
    out[:, 0] = s
    out[:, 1] = 0.5 * rho * normal_cd * 2.0 * radius * wts
    out[:, 2] = 0.5 * rho * axial_cf * 2.0 * math.pi * radius * wts
    out[:, 3] = linear * wts
    return out


def rigid_body_inertia(mass: float, com: tuple[float, float, float],
                       inertia_cg: tuple[float, float, float, float, float, float]
                       ) -> FloatArray:
    """6x6 rigid-body inertia at the body origin, ``[lin; ang]`` (Fossen Eq. 3.44).

    ``M_RB = [[m I, -m S(r_g)], [m S(r_g), I_g - m S(r_g)^2]]``.
    """
    ixx, iyy, izz, ixy, ixz, iyz = inertia_cg
    ig = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    sg = skew(np.asarray(com, dtype=float))
    out = np.zeros((6, 6))
    out[0:3, 0:3] = mass * np.eye(3)
    out[0:3, 3:6] = -mass * sg
    out[3:6, 0:3] = mass * sg
    out[3:6, 3:6] = ig - mass * sg @ sg
    return out


def skew(v: FloatArray) -> FloatArray:
    """Skew-symmetric matrix ``S(v)`` with ``S(v) x = v x x``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
