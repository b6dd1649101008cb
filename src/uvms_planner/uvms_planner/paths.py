"""Periodic task paths: presets, timed waypoints, Fourier fit (Eq. 1) and the CMP blend.

Paths are given in path-local task coordinates (m, rad) relative to an anchor that the
planner places at the initial end-effector pose (``docs/planner.md``). A path has period
``T = 2L`` (s). The Fourier coefficients of Eq. 1 are fitted numerically (FFT of the
densely sampled path, NOTES.md item 1), so any periodic path works.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from uvms_planner.config import PlannerConfig, TASK_COORDINATES

FloatArray = NDArray[np.float64]
PathFunction = Callable[[FloatArray], FloatArray]

# samples per period of the FFT fit: aliasing of a 1/r^2 spectrum is ~1/N^2 (about 1e-9 m)
FIT_SAMPLES = 1 << 14


def _square_wave_xy(t: FloatArray, half_period: float, kx: float, ky: float) -> FloatArray:
    """Eqs. 26-27: the paper's square (``kx = ky = k``), each side in ``L/2`` (m).

    The third coordinate of the paper's square is ``z = f_z(t) = 0`` (Eq. 28): the caller
    leaves it at zero (:func:`raw_path_function`).
    """
    L = half_period
    tau = np.mod(t, 2.0 * L)
    x = np.select([tau <= L / 2, tau <= L, tau <= 1.5 * L],
                  [4 * tau / L - 1, np.ones_like(tau), 5 - 4 * tau / L], default=-1.0)
    y = np.select([tau <= L / 2, tau <= L, tau <= 1.5 * L],
                  [np.ones_like(tau), 3 - 4 * tau / L, -np.ones_like(tau)],
                  default=4 * tau / L - 7)
    return np.stack([kx * x, ky * y], axis=-1)


def raw_path_function(config: PlannerConfig) -> tuple[PathFunction, FloatArray]:
    """Return the requested (untruncated) path and its corner times (for the CMP polygon).

    Returns
    -------
    f : callable
        ``f(t) -> (N, m)`` values of the task coordinates ``config.path_coordinates``
        (path-local, m and rad) at times ``t`` (s), periodic in ``config.path_period``.
    corners : (K,) array
        Times of the path's vertices in one period (s); empty for a smooth path.
    """
    T = config.path_period
    L = 0.5 * T
    k = config.path_size
    coords = config.path_coordinates
    col = {c: i for i, c in enumerate(coords)}
    preset = config.path_preset

    if preset == "waypoints":
        wp = config.waypoints
        tw = np.asarray(wp["t"], dtype=np.float64)
        tt = np.append(tw, T)
        vals = {c: np.append(np.asarray(wp[c]), wp[c][0]) for c in coords}

        def f_wp(t: FloatArray) -> FloatArray:
            tau = np.mod(np.asarray(t, dtype=np.float64), T)
            return np.stack([np.interp(tau, tt, vals[c]) for c in coords], axis=-1)

        return f_wp, tw.copy()

    def f(t: FloatArray) -> FloatArray:
        t = np.asarray(t, dtype=np.float64)
        pos = np.zeros(t.shape + (6,))
        w = 2.0 * np.pi / T
        if preset == "square":  # Eqs. 26-27, z = 0 (Eq. 28)
            pos[..., 0:2] = _square_wave_xy(t, L, k, k)
        elif preset == "rectangle":
            pos[..., 0:2] = _square_wave_xy(t, L, k, k * config.path_aspect)
        elif preset == "depth_square":
            sq = _square_wave_xy(t, L, k, config.path_depth_amplitude)
            pos[..., 0] = sq[..., 0]
            pos[..., 2] = sq[..., 1]
        elif preset == "circle":
            pos[..., 0] = k * np.cos(w * t)
            pos[..., 1] = k * np.sin(w * t)
        elif preset == "figure_eight":  # lemniscate of Gerono
            pos[..., 0] = k * np.sin(w * t)
            pos[..., 1] = 0.5 * k * config.path_aspect * 2.0 * np.sin(2.0 * w * t)
        else:  # pragma: no cover - validated by the config
            raise ValueError(f"path.preset: unknown {preset!r}")
        return pos[..., [TASK_COORDINATES.index(c) for c in coords]]

    polygonal = preset in ("square", "rectangle", "depth_square")
    corners: FloatArray = np.arange(4, dtype=np.float64) * (L / 2) if polygonal else np.empty(0)
    del col
    return f, corners


@numba.njit(cache=True, nogil=True)
def _gather_harmonics(c: FloatArray, s: FloatArray, out: FloatArray) -> None:
    """``out[j] = [c[r j mod N] | s[r j mod N]]`` for ``r = 1..p1`` (``N = c.size``).

    The index of harmonic ``r`` steps by ``r`` from row to row and wraps at ``N`` (integers:
    no rounding); ``out`` is (N, 2 p1).
    """
    n, p1 = c.shape[0], out.shape[1] // 2
    for r in range(1, p1 + 1):
        m, step = 0, r % n
        for j in range(n):
            out[j, r - 1] = c[m]
            out[j, p1 + r - 1] = s[m]
            m += step
            if m >= n:
                m -= n


@dataclass(frozen=True)
class FourierPath:
    """Truncated Fourier series of a periodic task path (Eq. 1, truncated as Eq. 2).

    Eq. 29 is this series for the case study's square (``r = 1..30``); its split into
    bands (Eqs. 30-31) is :func:`uvms_planner.bands.derive_bands`.

    ``x(t) = a0 + sum_r a_r cos(r pi t / L) + b_r sin(r pi t / L)``, ``r = 1..p1``: the sum
    ``f_1 + ... + f_p1`` of Eq. 2 (``f_1`` carries ``a0``).

    Attributes
    ----------
    period : float
        ``2L`` (s).
    a0 : (m,) array
    a, b : (p1, m) arrays
        Coefficients of harmonic ``r = 1..p1`` (row ``r - 1``).
    """

    period: float
    a0: FloatArray
    a: FloatArray
    b: FloatArray

    @property
    def harmonics(self) -> int:
        """``p1``, the truncation order."""
        return int(self.a.shape[0])

    def frequencies(self) -> FloatArray:
        """Frequencies ``r / 2L`` (Hz) of the harmonics ``r = 1..p1``."""
        return np.arange(1, self.harmonics + 1) / self.period

    def basis(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``cos`` and ``sin`` of every harmonic at ``t`` (N, p1), to reuse in :meth:`evaluate`."""
        cs = self.stacked_basis(t)
        p1 = self.harmonics
        return cs[:, :p1], cs[:, p1:]

    def stacked_basis(self, t: FloatArray) -> FloatArray:
        """``[cos | sin]`` (N, 2 p1) of :meth:`basis`, written in place.

        The same values as stacking the two (numpy's ``cos``/``sin`` of the same phases),
        without the copy: for a plan's lead-in, period and lead-out (about 50 000 rows of
        60 columns) the stacking cost as much as the sines (issue 23, item 4).
        """
        w = np.arange(1, self.harmonics + 1) * 2.0 * np.pi / self.period
        ph = np.outer(np.asarray(t, dtype=np.float64), w)
        p1 = self.harmonics
        cs = np.empty((ph.shape[0], 2 * p1))
        np.cos(ph, out=cs[:, :p1])
        np.sin(ph, out=cs[:, p1:])
        return cs

    def periodic_stacked_basis(self, per: int) -> FloatArray:
        """:meth:`stacked_basis` at the ``per`` uniform phases ``t_j = j 2L / per`` of a period.

        Harmonic ``r`` at sample ``j`` has the phase ``2 pi (r j mod per) / per``: the
        product is reduced in integers and the ``per`` cosines and sines of one table of
        phases serve every harmonic (``per`` evaluations instead of ``per p1``; issue 23,
        item 4). Within a few ``1e-16`` of :meth:`stacked_basis` of the same ``t_j``, and
        closer to the exact values (the direct form rounds ``t_j w_r`` first, an error of
        up to ``1e-16 x 2 pi p1`` rad).
        """
        table = (2.0 * np.pi / per) * np.arange(per, dtype=np.float64)
        cs = np.empty((per, 2 * self.harmonics))
        _gather_harmonics(np.cos(table), np.sin(table), cs)
        return cs

    def derivative_coefficients(self, order: int,
                                mask: Sequence[bool] | NDArray[np.bool_] | None = None
                                ) -> tuple[FloatArray, FloatArray]:
        """Coefficients ``(c_n, s_n)`` (p1, m) of the ``order``-th derivative of the series.

        ``d^n/dt^n (a cos(w t) + b sin(w t)) = c_n cos(w t) + s_n sin(w t)``: a rotation by
        ``n`` quarter turns scaled by ``w^n`` (``w = 2 pi r / 2L``, rad/s), i.e.
        ``(c_n, s_n) = w^n (a, b), w^n (b, -a), w^n (-a, -b), w^n (-b, a)`` for
        ``n mod 4 = 0, 1, 2, 3``. Rows of harmonics outside ``mask`` are zero.
        """
        sel = np.ones(self.harmonics, bool) if mask is None else np.asarray(mask, bool)
        w = np.arange(1, self.harmonics + 1) * 2.0 * np.pi / self.period
        wn = (w ** order)[:, None] * np.asarray(sel, np.float64)[:, None]
        a, b = self.a, self.b
        quarter = order % 4
        if quarter == 0:
            return a * wn, b * wn
        if quarter == 1:
            return b * wn, -a * wn
        if quarter == 2:
            return -a * wn, -b * wn
        return -b * wn, a * wn

    def evaluate_blocks(self, t: FloatArray,
                        blocks: Sequence[tuple[int, Sequence[bool] | NDArray[np.bool_] | None]],
                        basis: tuple[FloatArray, FloatArray] | None = None,
                        stacked: FloatArray | None = None) -> list[FloatArray]:
        """Several derivatives of the series (``a0`` left out) at ``t`` in one product.

        A masked block is a band's share of Eq. 2's sum: Eq. 5's ``f_11``, ``f_22``
        (Eqs. 30-31 for the case study). ``blocks`` lists ``(order, mask)``
        (:meth:`derivative_coefficients`); the result is ``[cos | sin] (N, 2 p1)`` times
        the stacked coefficient blocks, one ``(N, m)`` array per block (C-contiguous).
        ``basis`` is :meth:`basis` of the same ``t``, ``stacked`` its ``[cos | sin]``.
        """
        if stacked is not None:
            cs = stacked
        else:
            cs = self.stacked_basis(t) if basis is None else np.hstack(basis)
        coef = [self.derivative_coefficients(order, mask) for order, mask in blocks]
        out = cs @ np.vstack([np.hstack([k[0] for k in coef]), np.hstack([k[1] for k in coef])])
        m = self.a.shape[1]
        return [np.ascontiguousarray(out[:, i * m:(i + 1) * m]) for i in range(len(blocks))]

    def evaluate(self, t: FloatArray, order: int = 0,
                 mask: Sequence[bool] | NDArray[np.bool_] | None = None,
                 with_mean: bool = True,
                 basis: tuple[FloatArray, FloatArray] | None = None) -> FloatArray:
        """Return the ``order``-th time derivative (0..3) of Eq. 1 (Eq. 29) at times ``t``.

        ``mask`` selects harmonics (``mask[r-1]``); ``with_mean`` adds ``a0`` (order 0);
        ``basis`` is :meth:`basis` of the same ``t``. Returns ``(N, m)``
        (:meth:`evaluate_blocks` with one block).
        """
        out = self.evaluate_blocks(t, [(order, mask)], basis)[0]
        if order == 0 and with_mean:
            out = out + self.a0
        return np.asarray(out, dtype=np.float64)

    def shifted(self, offset: FloatArray) -> FourierPath:
        """Return the same series moved by ``offset`` (added to ``a0``)."""
        return FourierPath(self.period, self.a0 + offset, self.a, self.b)


def fit_fourier(f: PathFunction, period: float, harmonics: int,
                samples: int = FIT_SAMPLES) -> FourierPath:
    """Fit Eq. 1 to a periodic path by the FFT of ``samples`` uniform samples per period.

    For the case study's square (Eqs. 26-28) this is Eq. 29, with the coefficients fitted
    rather than the printed closed forms (NOTES.md item 1; the test checks the derived
    ones).
    """
    t: FloatArray = np.arange(samples, dtype=np.float64) * (period / samples)
    x = f(t)
    c = np.fft.rfft(x, axis=0) / samples
    a0 = c[0].real.copy()
    a = 2.0 * c[1:harmonics + 1].real
    b = -2.0 * c[1:harmonics + 1].imag
    return FourierPath(period, a0, np.ascontiguousarray(a), np.ascontiguousarray(b))


def truncation_error(f: PathFunction, series: FourierPath,
                     samples: int = 8192) -> tuple[FloatArray, FloatArray, float, float]:
    """Error of the truncated series against the path over one period.

    Returns per-coordinate peak and RMS (m, rad) and the peak and RMS of the norm.
    """
    t: FloatArray = np.arange(samples, dtype=np.float64) * (series.period / samples)
    e = series.evaluate(t) - f(t)
    norm = np.linalg.norm(e, axis=1)
    return (np.max(np.abs(e), axis=0), np.sqrt(np.mean(e ** 2, axis=0)), float(norm.max()),
            float(np.sqrt(np.mean(norm ** 2))))


@dataclass(frozen=True)
class BlendedPolygon:
    """CMP reference: straight segments with parabolic blends (LSPB through via points).

    Vertices ``P_i`` at times ``t_i`` (closed, periodic); around each vertex the velocity
    changes linearly from the incoming to the outgoing segment velocity over the blend
    time ``t_b`` (Craig, *Introduction to Robotics*, Sec. 7.3), which equals the
    piecewise-linear path averaged over a window ``t_b``: it cuts each corner by
    ``|dv| t_b / 8``.
    """

    period: float
    times: FloatArray  # (K,) s
    vertices: FloatArray  # (K, m)
    blend: float  # s

    def evaluate(self, t: FloatArray, order: int = 0) -> FloatArray:
        """Position (0), velocity (1), acceleration (2) or jerk (3, zero a.e.) at ``t``."""
        T = self.period
        tv = np.append(self.times, T)
        pv = np.vstack([self.vertices, self.vertices[:1]])
        vel = np.diff(pv, axis=0) / np.diff(tv)[:, None]  # segment i: [t_i, t_i+1]
        tau = np.mod(np.asarray(t, dtype=np.float64), T)
        seg = np.clip(np.searchsorted(tv, tau, side="right") - 1, 0, len(self.times) - 1)
        if order == 0:
            out = pv[seg] + vel[seg] * (tau - tv[seg])[:, None]
        elif order == 1:
            out = vel[seg].copy()
        else:
            out = np.zeros((tau.size, self.vertices.shape[1]))
        hb = 0.5 * self.blend
        k = len(self.times)
        for i in range(k):  # blend around vertex i (incoming seg i-1, outgoing seg i)
            dv = vel[i] - vel[i - 1]
            d = tau - self.times[i]
            d = np.where(d > T / 2, d - T, np.where(d < -T / 2, d + T, d))
            inside = np.abs(d) < hb
            if not np.any(inside):
                continue
            s = d[inside] + hb  # time into the blend, 0..t_b
            if order == 0:
                # blended minus linear: (dv/2tb) s^2 - dv (s - hb)^+ ; within blend
                lin_excess = np.where(d[inside] > 0, d[inside], 0.0)
                out[inside] += dv * (s ** 2 / (2 * self.blend) - lin_excess)[:, None]
            elif order == 1:
                out[inside] = vel[i - 1] + dv * (s / self.blend)[:, None]
            elif order == 2:
                out[inside] = dv / self.blend
        return out


def blended_polygon(f: PathFunction, config: PlannerConfig,
                    corners: FloatArray) -> BlendedPolygon:
    """Return the CMP polygon: the corners, or ``cmp.vertices`` samples of a smooth path."""
    T = config.path_period
    times: FloatArray = corners if corners.size >= 2 else np.arange(
        config.cmp_vertices, dtype=np.float64) * (T / config.cmp_vertices)
    vertices = f(times)
    seg = np.diff(np.append(times, T))
    return BlendedPolygon(T, times.astype(np.float64), vertices,
                          float(config.cmp_blend_fraction * seg.min()))
