"""The message's points, resampled as the allocator does (quintic Hermite), give the plan."""

import numpy as np

from uvms_planner import quintic_hermite


def test_quintic_hermite_reproduces_a_quintic_exactly():
    rng = np.random.default_rng(4)
    c = rng.normal(size=6)
    p = np.polynomial.Polynomial(c)
    knots = np.array([0.0, 0.4, 1.1, 2.0])
    d = [p.deriv(k) for k in range(4)]
    P, V, A = (d[k](knots)[:, None] for k in range(3))
    t = np.linspace(0, 2, 77)
    out = quintic_hermite(knots, P, V, A, t)
    for k in range(4):
        np.testing.assert_allclose(out[k][:, 0], d[k](t), rtol=1e-9, atol=1e-9)


def test_resampled_points_reproduce_the_dense_plan(plans, paper_model):
    plan = plans()
    times, q, qd, qdd = plan.trajectory_points()
    assert times[0] == 0.0 and times[-1] == plan.duration
    assert np.allclose(np.diff(times), 1.0 / plan.output_rate_hz)
    # the allocator's view: quintic Hermite through the message's points
    tq, _, _, _ = quintic_hermite(times, q, qd, qdd, plan.times)
    err_q = np.abs(tq - plan.q).max()
    ee_err = max(np.linalg.norm(paper_model.end_effector_pose(tq[i])[0]
                                - paper_model.end_effector_pose(plan.q[i])[0])
                 for i in range(0, plan.times.size, 7))
    assert err_q < 1e-4
    assert ee_err < 1e-4  # far below 1 mm (measured ~1e-6 m at 50 Hz, docs/planner.md)


def test_sample_is_consistent_with_the_dense_arrays(plans):
    plan = plans()
    t = plan.times[1234]
    q, qd, qdd, qddd = plan.sample(t)
    np.testing.assert_allclose(q, plan.q[1234], atol=1e-12)
    np.testing.assert_allclose(qd, plan.qd[1234], atol=1e-12)
    np.testing.assert_allclose(qdd, plan.qdd[1234], atol=1e-12)
    # inside one knot interval the quintic is smooth: its derivatives agree
    k0 = 3000
    tt = np.linspace(plan.times[k0] + 1e-6, plan.times[k0 + 1] - 1e-6, 401)
    _, v, a, _ = plan.sample(tt)
    h = tt[1] - tt[0]
    np.testing.assert_allclose(np.gradient(v, h, axis=0)[2:-2], a[2:-2],
                               rtol=1e-4, atol=1e-9)
    # the jerk is the derivative of the acceleration on the scale of the plan (10 ms)
    tw = np.arange(3.0, 4.0, 0.001)
    _, _, a, j = plan.sample(tw)
    da = (a[10:] - a[:-10]) / 0.010
    jm = 0.5 * (j[10:] + j[:-10])
    scale = np.abs(j).max()
    assert np.abs(da - jm).max() < 0.05 * scale
