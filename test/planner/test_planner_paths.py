"""Task paths: the Fourier fit against closed forms and against the paths themselves."""

import numpy as np
import pytest

import uvms_planner as up
from uvms_planner.paths import blended_polygon, fit_fourier, raw_path_function, truncation_error


def _cfg(base, **over):
    params = base.to_parameters()
    params.update({k.replace("__", "."): v for k, v in over.items()})
    return up.PlannerConfig.from_parameters(params)


def test_square_fit_matches_the_derived_closed_form(base_config):
    # NOTES.md: a0 = 0; odd r: a_rx = -8k/(r pi)^2, a_ry = +8k/(r pi)^2,
    # b_rx = b_ry = 8k sin(r pi/2)/(r pi)^2; even r vanish (not the printed ones).
    k = 1.0
    f, _ = raw_path_function(base_config)
    s = fit_fourier(f, base_config.path_period, 30)
    r = np.arange(1, 31)
    odd = (r % 2 == 1)
    c = 8 * k / (r * np.pi) ** 2
    np.testing.assert_allclose(s.a0, 0.0, atol=1e-9)
    np.testing.assert_allclose(s.a[:, 0], np.where(odd, -c, 0.0), atol=1e-7)
    np.testing.assert_allclose(s.a[:, 1], np.where(odd, c, 0.0), atol=1e-7)
    np.testing.assert_allclose(s.b[:, 0], c * np.sin(r * np.pi / 2), atol=1e-7)
    np.testing.assert_allclose(s.b[:, 1], c * np.sin(r * np.pi / 2), atol=1e-7)
    np.testing.assert_allclose(s.a[:, 2], 0.0, atol=1e-12)


def test_square_is_a_2_m_square_and_the_printed_coefficients_are_not(base_config):
    f, _ = raw_path_function(_cfg(base_config, path__period=10.0))
    s = fit_fourier(f, 10.0, 30)
    t = np.linspace(0, 10, 4000, endpoint=False)
    x = s.evaluate(t)
    span = x.max(axis=0) - x.min(axis=0)
    np.testing.assert_allclose(span[:2], 2.0, atol=0.03)  # truncation error at corners
    # the printed a0 (a0x = k) would centre the square at x = 1, not 0
    assert abs(x[:, 0].mean()) < 1e-6
    # truncation error: about 13.5 mm per axis at the corners (NOTES.md), 2.9 mm RMS
    peak_c, rms_c, _, _ = truncation_error(f, s)
    assert 0.010 < peak_c[0] < 0.016 and 0.002 < rms_c[0] < 0.004


@pytest.mark.parametrize("preset", ["square", "rectangle", "circle", "figure_eight",
                                    "depth_square"])
def test_fit_reproduces_each_preset(base_config, preset):
    cfg = _cfg(base_config, path__preset=preset, harmonics=60, internal_rate_hz=2000.0)
    f, _ = raw_path_function(cfg)
    s = fit_fourier(f, cfg.path_period, cfg.harmonics)
    _, rms_c, peak, _ = truncation_error(f, s)
    assert peak < 0.012  # corners: 1/r^2 spectrum; smooth presets: exact
    if preset in ("circle", "figure_eight"):
        assert peak < 1e-9


def test_fit_reproduces_a_path_outside_the_presets(base_config):
    cfg = _cfg(base_config, path__preset="waypoints", path__period=12.0,
               path__waypoints__t=[0.0, 4.0, 8.0], path__waypoints__x=[0.0, 1.0, 0.0],
               path__waypoints__y=[0.0, 0.5, 1.0], path__waypoints__z=[0.0, -0.3, 0.0],
               harmonics=40, internal_rate_hz=1000.0)
    f, corners = raw_path_function(cfg)
    np.testing.assert_allclose(f(np.array([4.0, 8.0, 12.0])),
                               [[1.0, 0.5, -0.3], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    s = fit_fourier(f, 12.0, 40)
    _, _, peak, rms = truncation_error(f, s)
    assert peak < 0.02 and rms < 0.004
    # least squares on the same basis gives the same coefficients (independent fit)
    t = np.linspace(0, 12, 3000, endpoint=False)
    w = 2 * np.pi * np.arange(1, 41) / 12.0
    basis = np.hstack([np.ones((t.size, 1)), np.cos(np.outer(t, w)), np.sin(np.outer(t, w))])
    coef, *_ = np.linalg.lstsq(basis, f(t), rcond=None)
    np.testing.assert_allclose(coef[1:41], s.a, atol=2e-4)
    np.testing.assert_allclose(coef[41:], s.b, atol=2e-4)


def test_series_derivatives_match_finite_differences(base_config):
    f, _ = raw_path_function(_cfg(base_config, path__period=10.0))
    s = fit_fourier(f, 10.0, 30)
    t = np.linspace(0.3, 9.7, 50)
    h = 1e-5
    for order in (1, 2, 3):
        fd = (s.evaluate(t + h, order - 1) - s.evaluate(t - h, order - 1)) / (2 * h)
        np.testing.assert_allclose(s.evaluate(t, order), fd, rtol=1e-5,
                                   atol=1e-6 * np.abs(fd).max())


def test_cmp_polygon_blends_are_parabolic_and_continuous(base_config):
    cfg = _cfg(base_config, path__period=10.0)  # the paper's period (installed: 24 s)
    f, corners = raw_path_function(cfg)
    poly = blended_polygon(f, cfg, corners)
    assert poly.blend == pytest.approx(0.2 * 2.5)
    t = np.linspace(0, 10, 20001)
    x, v, a = poly.evaluate(t, 0), poly.evaluate(t, 1), poly.evaluate(t, 2)
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(x, dt, axis=0)[1:-1], v[1:-1], atol=2e-3)
    assert np.max(np.abs(np.diff(x, axis=0))) < 1e-3  # continuous position
    assert np.max(np.abs(np.diff(v, axis=0))) < 2e-3  # continuous velocity
    # corner (t=2.5): velocity turns from +x to -y at 0.8 m/s over t_b = 0.5 s
    i = np.argmin(np.abs(t - 2.5))
    np.testing.assert_allclose(a[i, :2], [-0.8 / 0.5, -0.8 / 0.5], atol=1e-9)
    # straight parts are the square's sides: the corner is cut by |dv| t_b / 8
    np.testing.assert_allclose(x[i, :2], [1 - 0.8 * 0.5 / 8, 1 - 0.8 * 0.5 / 8], atol=1e-9)
    mid = np.argmin(np.abs(t - 1.25))
    np.testing.assert_allclose(x[mid, :2], f(np.array([1.25]))[0, :2], atol=1e-12)


def _harmonic_sum(series, t, order, mask):
    """Oracle: sum of d^n/dt^n (a cos wt + b sin wt) = w^n (a cos + b sin)(wt + n pi/2)."""
    out = np.zeros((t.size, series.a.shape[1]))
    for r in range(1, series.harmonics + 1):
        if not mask[r - 1]:
            continue
        w = 2.0 * np.pi * r / series.period
        ph = w * t + order * np.pi / 2
        out += w ** order * (np.cos(ph)[:, None] * series.a[r - 1]
                             + np.sin(ph)[:, None] * series.b[r - 1])
    return out


def test_band_shares_in_one_product_equal_the_harmonic_sums(base_config):
    cfg = _cfg(base_config, **{"path.preset": "figure_eight"})
    f, _ = raw_path_function(cfg)
    series = fit_fourier(f, cfg.path_period, cfg.harmonics).shifted(np.array([0.3, -0.2, 0.1]))
    t = np.linspace(0.0, 2 * cfg.path_period, 777)
    r = np.arange(1, 31)
    masks = [r <= 2, (r > 2) & (r <= 9), r > 9]
    blocks = [(o, None) for o in range(4)] + [(o, mk) for o in (1, 2, 3) for mk in masks]
    out = series.evaluate_blocks(t, blocks)
    for (order, mask), got in zip(blocks, out, strict=True):
        ref = _harmonic_sum(series, t, order, np.ones(30, bool) if mask is None else mask)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()))
    # the band shares add up to the whole series; evaluate() adds a0 to the position
    for o in (1, 2, 3):
        np.testing.assert_allclose(sum(out[4 + 3 * (o - 1) + j] for j in range(3)), out[o],
                                   atol=1e-12 * np.abs(out[o]).max())
    np.testing.assert_allclose(series.evaluate(t), out[0] + series.a0, atol=1e-15)
