"""Frequency bands and inverse weights from the subsystems' bandwidths (Sec. 2.1).

Subsystems are sorted from the slowest to the fastest natural frequency ``f_i``.
Harmonic ``r`` of the path (frequency ``r / 2L``) belongs to band ``k``, the band of the
slowest subsystem fast enough for it: ``f_(k-1) < r / 2L <= f_k``; harmonics faster than
every subsystem go to the fastest band, the mean ``a0`` to the slowest. With the paper's
numbers (0.15 Hz, 1.5 Hz, ``2L = 10 s``) band 0 is ``r = 1`` and band 1 is ``r = 2..30``
(``r1 = 1``, Sec. 3.1: the split of Eqs. 30-31, ``f_j1`` with ``a0`` and ``r = 1``,
``f_j2`` with ``r = 2..30``, is :func:`derive_bands` with these numbers).

Inverse weights (NOTES.md item 5: zeros go into ``W^-1``): band ``k`` of Case I
(``udmp_partial``) lets subsystems ``k..s-1`` move, Case II (``udmp_total``) only
subsystem ``k``; CMP has one band in which every subsystem moves with unit weight.
Coordinates in no subsystem never move. Weights ``h_i = (2 zeta_i)^e`` (``e`` =
``weights.damping_exponent``, ``e = 0`` gives the paper's unity weights).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uvms_planner.config import PlannerConfig, Subsystem

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class SubsystemError(ValueError):
    """Subsystem coordinates that the model does not have (names the parameter)."""


@dataclass(frozen=True)
class BandSplit:
    """The band split of one plan.

    Attributes
    ----------
    names : tuple of str
        Band names (the subsystem heading each band; ``all`` for CMP).
    band_of_harmonic : (p1,) int array
        Band index of harmonic ``r = 1..p1`` (row ``r - 1``).
    inverse_weights : (nb, 6+n) array
        Diagonal of ``W_j^-1`` per band (0 freezes a coordinate in that band).
    kappa : (nb,) array
        Drag null-space gain of each band (1/kg).
    weights : (6+n,) array
        ``h_i`` per coordinate (0 where no subsystem owns it).
    """

    names: tuple[str, ...]
    band_of_harmonic: IntArray
    inverse_weights: FloatArray
    kappa: FloatArray
    weights: FloatArray

    @property
    def n_bands(self) -> int:
        """Number of bands."""
        return len(self.names)

    def harmonics_of(self, band: int) -> list[int]:
        """Harmonic orders ``r`` in ``band``."""
        return [int(r) + 1 for r in np.flatnonzero(self.band_of_harmonic == band)]

    def mask(self, band: int) -> NDArray[np.bool_]:
        """Mask over harmonics ``r = 1..p1`` of ``band``."""
        return np.asarray(self.band_of_harmonic == band)


def coordinate_indices(sub: Subsystem, coordinate_names: tuple[str, ...]) -> list[int]:
    """Return the indices of a subsystem's coordinates in ``q`` (``joints`` = every joint)."""
    out: list[int] = []
    for c in sub.coordinates:
        if c == "joints":
            out.extend(range(6, len(coordinate_names)))
        elif c in coordinate_names:
            out.append(coordinate_names.index(c))
        else:
            raise SubsystemError(f"subsystems.{sub.name}.coordinates: the model has no "
                                 f"coordinate {c!r} (has {', '.join(coordinate_names)})")
    if len(set(out)) != len(out):
        raise SubsystemError(f"subsystems.{sub.name}.coordinates: a coordinate is repeated")
    return out


def damping_weight(zeta: float, exponent: float) -> float:
    """``h = f(zeta) = (2 zeta)^e``: motion of better-damped subsystems costs more.

    In the weighted least-norm solution the cost is ``sum h_i qdot_i^2``; for a unit-mass
    second-order subsystem the damping force is ``2 zeta omega qdot``, so at a given
    frequency ``h ~ zeta`` (``e = 1``) weighs each coordinate by the power its damping
    dissipates. ``zeta = 0.5`` gives 1 for any ``e``.
    """
    return float((2.0 * zeta) ** exponent)


def rotation_length_factors(dof: int, rotation_length: float) -> FloatArray:
    """Per-coordinate factor of the weights that puts them in one unit (m^2/s^2).

    The weighted norm ``sum h_i qdot_i^2`` adds the translations ``x, y, z`` (m/s) to the
    rotations (roll, pitch, yaw and the revolute joints, rad/s). Weighing a rotation by
    ``l^2`` (``l = weights.rotation_length``, m) makes its term ``h (l qdot)^2``: the
    speed of a point at distance ``l`` from the axis, so every term is a squared speed.
    ``l = 1 m`` gives the unit weights of the paper.
    """
    factors = np.full(dof, rotation_length ** 2)
    factors[:3] = 1.0  # x, y, z (base_link translation, m)
    return factors


def derive_bands(config: PlannerConfig, coordinate_names: tuple[str, ...],
                 period: float) -> BandSplit:
    """Band split (Eqs. 30-31), inverse weights of ``config.method`` at period ``period`` (s)."""
    subs = config.subsystems
    dof = len(coordinate_names)
    idx = [coordinate_indices(s, coordinate_names) for s in subs]
    seen: dict[int, str] = {}
    for s, ii in zip(subs, idx, strict=True):
        for i in ii:
            if i in seen:
                raise SubsystemError(f"subsystems.{s.name}.coordinates: "
                                     f"{coordinate_names[i]!r} is also in {seen[i]!r}")
            seen[i] = s.name
    length2 = rotation_length_factors(dof, config.rotation_length)
    h = np.zeros(dof)
    for s, ii in zip(subs, idx, strict=True):
        h[ii] = damping_weight(s.damping_ratio, config.weight_exponent) * length2[ii]
    p1 = config.harmonics
    freqs = np.arange(1, p1 + 1) / period
    if config.method == "cmp":
        winv = np.zeros((1, dof))
        for ii in idx:
            winv[0, ii] = 1.0 / length2[ii]
        return BandSplit(("all",), np.zeros(p1, np.int64), winv, np.zeros(1),
                         np.where(winv[0] > 0, 1.0, 0.0))
    nat = np.array([s.natural_frequency_hz for s in subs])
    band = np.empty(p1, np.int64)
    for r, fr in enumerate(freqs):
        faster = np.flatnonzero(nat >= fr * (1.0 - 1e-12))
        band[r] = faster[0] if faster.size else len(subs) - 1
    winv = np.zeros((len(subs), dof))
    for k in range(len(subs)):
        allowed = range(k, len(subs)) if config.method == "udmp_partial" else (k,)
        for j in allowed:
            winv[k, idx[j]] = 1.0 / h[idx[j]]
    return BandSplit(tuple(s.name for s in subs), band, winv,
                     np.array([s.kappa for s in subs]), h)
