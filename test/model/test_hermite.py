"""uvms_model.hermite: the one quintic Hermite (planner's numpy entry, allocator's kernel).

Oracles: numpy's polynomials (a quintic spline through the values and derivatives of a
quintic is that quintic, on every segment), the end conditions written out, and the
plain-numpy :func:`quintic_eval` for its compiled twin (bit for bit).
"""

import numba
import numpy as np

from uvms_model.hermite import (
    quintic_coefficients,
    quintic_eval,
    quintic_eval_jit,
    quintic_hermite,
)


def _quintic(rng: np.random.Generator, d: int) -> list[np.polynomial.Polynomial]:
    return [np.polynomial.Polynomial(rng.normal(size=6)) for _ in range(d)]


def test_spline_through_a_quintic_is_that_quintic():
    rng = np.random.default_rng(4)
    polys = _quintic(rng, 3)
    knots = np.array([0.0, 0.4, 1.1, 2.0, 2.05])
    P, V, A = (np.stack([p.deriv(k)(knots) for p in polys], axis=-1) for k in range(3))
    t = np.concatenate([np.linspace(0.0, 2.05, 301), knots])
    out = quintic_hermite(knots, P, V, A, t)
    for k in range(4):
        ref = np.stack([p.deriv(k)(t) for p in polys], axis=-1)
        np.testing.assert_allclose(out[k], ref, rtol=1e-9, atol=1e-8)
    # clamped outside the knots; the shape follows t
    before = quintic_hermite(knots, P, V, A, [-1.0, 3.0])
    np.testing.assert_allclose(before[0][0], P[0], atol=1e-12)
    np.testing.assert_allclose(before[0][1], P[-1], atol=1e-9)
    assert quintic_hermite(knots, P, V, A, 0.7)[0].shape == (3,)


def test_segment_matches_its_end_values():
    rng = np.random.default_rng(5)
    for h in (1e-3, 0.02, 1.7):
        p0, v0, a0, p1, v1, a1 = rng.normal(size=(6, 4))
        c = quintic_coefficients(h, p0, v0, a0, p1, v1, a1)
        assert c.shape == (6, 4)
        np.testing.assert_array_equal(np.stack(quintic_eval(c, 0.0)[:3]), [p0, v0, a0])
        for got, want in zip(quintic_eval(c, h)[:3], (p1, v1, a1), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 / h ** 2)


def test_compiled_eval_is_bit_for_bit_the_numpy_one():
    @numba.njit
    def eval_all(c, s):
        out = np.empty((s.size, 4, c.shape[2]))
        for i in range(s.size):
            q, qd, qdd, qddd = quintic_eval_jit(c[i], s[i])
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = q, qd, qdd, qddd
        return out

    rng = np.random.default_rng(6)
    c = rng.normal(size=(500, 6, 9)) * np.logspace(0, 8, 6)[None, :, None]
    s = rng.uniform(0.0, 0.02, 500)
    got = eval_all(c, s)
    ref = np.stack(quintic_eval(c.transpose(1, 0, 2), s[:, None]), axis=1)
    np.testing.assert_array_equal(got.view(np.int64), ref.view(np.int64))
