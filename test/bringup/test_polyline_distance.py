"""``metrics.distance_to_polyline``: the distance to a polyline, against exact arithmetic.

Oracle: per point and segment the projection clipped to the segment, in rational
arithmetic (``fractions``), the least squared distance over the segments. The chunk
pruning of the compiled kernel must not change a single value: every chunk size gives
the same bits as evaluating every segment.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from uvms_bringup import metrics as mt


def exact_distance(p: np.ndarray, vertices: np.ndarray) -> float:
    best = None
    P = [Fraction(x) for x in p]
    for a_, b_ in zip(vertices[:-1], vertices[1:], strict=True):
        A = [Fraction(x) for x in a_]
        D = [Fraction(b) - a for a, b in zip(A, b_, strict=True)]
        X = [x - a for x, a in zip(P, A, strict=True)]
        dd = sum(d * d for d in D)
        s = min(max(sum(x * d for x, d in zip(X, D, strict=True)) / dd, 0), 1) if dd else 0
        r2 = sum((x - s * d) ** 2 for x, d in zip(X, D, strict=True))
        best = r2 if best is None or r2 < best else best
    return float(best) ** 0.5


def polylines():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 4.0, 161)
    side = np.clip(t[:, None] - np.arange(4)[None], 0.0, 1.0)
    square = np.stack([side[:, 0] - side[:, 2], 0.05 + 0 * t, side[:, 1] - side[:, 3]], 1)
    walk = np.cumsum(rng.normal(scale=0.02, size=(150, 3)), axis=0)
    walk[40:43] = walk[40]  # zero-length segments
    yield square, rng
    yield walk, rng


def test_distances_are_the_exact_ones():
    for vertices, rng in polylines():
        lo, hi = vertices.min(0) - 0.2, vertices.max(0) + 0.2
        points = np.concatenate([rng.uniform(lo, hi, size=(40, 3)), vertices[::17] + 1e-9])
        got = mt.distance_to_polyline(points, vertices)
        want = np.array([exact_distance(p, vertices) for p in points])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_pruning_changes_no_value():
    for vertices, rng in polylines():
        points = np.ascontiguousarray(rng.uniform(-1.5, 1.5, size=(300, 3)))
        every = mt._polyline_distances(points, vertices, 10**9)  # one chunk: all segments
        for chunk in (1, 3, 7, 32, 100):
            got = mt._polyline_distances(points, vertices, chunk)
            assert got.tobytes() == every.tobytes(), chunk


def test_nan_points_and_vertices_give_nan_and_one_vertex_a_point_distance():
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    points = np.array([[0.5, 0.5, 0.0], [np.nan, 0.0, 0.0]])
    got = mt.distance_to_polyline(points, vertices)
    assert got[0] == 0.5 and np.isnan(got[1])
    bad = vertices.copy()
    bad[2, 1] = np.nan
    assert np.isnan(mt.distance_to_polyline(points[:1], bad)[0])
    assert mt.distance_to_polyline([[3.0, 4.0, 0.0]], [[0.0, 0.0, 0.0]])[0] == 5.0
