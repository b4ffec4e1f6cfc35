"""Appearance model: a proper distribution, a faithful file round trip, a consistent fit."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core.appearance import (
    AppearanceModel,
    ClassModel,
    fit_class_model,
    fit_noise_pmf,
)

D_KNOTS = np.array([0.6, 0.9, 1.25, 1.75, 2.5, 3.5, 5.0, 7.0])
A_KNOTS = np.array([0.0, 15.0, 30.0, 45.0, 60.0, 75.0])


def toy_model() -> AppearanceModel:
    """A hand-made model in the measured range (FACTS.md: ~N1 d^-1.8 g(angle))."""
    cm = ClassModel(
        size_m=(0.4, 0.4, 0.4),
        surface_log_n=np.log([110.0, 90.0, 130.0, 100.0, 60.0, 100.0]),
        dist_knots_m=D_KNOTS,
        dist_log_f=-1.8 * np.log(D_KNOTS),
        angle_knots_deg=A_KNOTS,
        angle_log_h=np.log([1.0, 0.92, 0.75, 0.45, 0.18, 0.05]),
        angle_dist_slope=np.array([0.0, 0.0, -0.1, -0.2, -0.4, -0.6]),
        disp_knots_m=np.array([0.8, 1.5, 3.0, 6.0]),
        disp_log_delta=np.log([2.0, 1.0, 0.5, 0.5]),
        nb_r=20.0,
        zero_logit=(8.0, 4.5),
    )
    noise = fit_noise_pmf(np.r_[np.zeros(950, int), np.full(30, 4), np.full(20, 6)])
    return AppearanceModel({"A": cm}, noise, threshold=12)


def test_pmf_is_a_distribution_and_cdf_monotone():
    m = toy_model()
    k = np.arange(0, 401)
    for d, a in [(0.8, 0.1), (2.0, 0.5), (4.0, 1.2), (3.0, 1.6)]:
        pmf = np.exp(m.log_pmf(k[:, None], "A", np.full((1, 6), d), np.full((1, 6), a)))
        np.testing.assert_allclose(pmf.sum(axis=0), 1.0, atol=2e-3)
        cdf = m.cdf(k[:, None], "A", np.full((1, 6), d), np.full((1, 6), a))
        assert np.all(np.diff(cdf, axis=0) >= -1e-12)
    # out of view: only the noise
    np.testing.assert_allclose(m.cdf(11, "A", np.ones(6), np.full(6, np.radians(95.0))),
                               np.cumsum(m.noise_pmf)[11])
    # farther or more oblique -> less likely to reach the threshold (every surface)
    p = m.p_at_least(12, "A", np.array([1.0, 2.0, 3.0, 4.0])[:, None], np.zeros(6))
    assert np.all(np.diff(p, axis=0) < 0)
    p = m.p_at_least(12, "A", np.full(6, 2.0), np.radians([0, 20, 40, 60, 80])[:, None])
    assert np.all(np.diff(p, axis=0) < 0)


def test_sample_matches_cdf():
    m = toy_model()
    rng = np.random.default_rng(8)
    x = m.sample(rng, "A", np.full((20000, 6), 2.5), np.full((20000, 6), 0.3), 0.8)
    p = m.p_at_least(12, "A", np.full(6, 2.5), np.full(6, 0.3), 0.8)
    assert np.all(np.abs(np.mean(x >= 12, axis=0) - p) < 0.015)


def test_json_round_trip(tmp_path):
    m = toy_model()
    f = tmp_path / "m.json"
    m.save(f)
    m2 = AppearanceModel.load(f)
    d, a = np.array([0.7, 1.9, 4.4])[:, None], np.radians([5.0, 33.0, 70.0])[:, None]
    np.testing.assert_allclose(m2.cdf(11, "A", d, a), m.cdf(11, "A", d, a))
    assert m2.threshold == 12


def test_bad_model_files_rejected(tmp_path):
    f = tmp_path / "x.json"
    f.write_text('{"format": "something-else"}')
    with pytest.raises(ValueError):
        AppearanceModel.load(f)
    d = toy_model().to_json()
    d["version"] = 999
    with pytest.raises(ValueError):
        AppearanceModel.from_json(d)


def test_fit_recovers_a_known_model():
    """Draw scores from the toy model on a calibration-like grid, refit, compare P(K >= 12)."""
    truth = toy_model()
    rng = np.random.default_rng(9)
    n = 2500
    surf = rng.integers(0, 6, n)
    dist = rng.uniform(0.7, 5.5, n)
    ang = np.radians(rng.uniform(0, 85, n))
    vis = np.clip(rng.uniform(0.3, 1.6, n), 0, 1)
    s_idx = np.arange(6)[None] == surf[:, None]
    dd, aa, vv = (np.where(s_idx, x[:, None], 0.0) for x in (dist, ang, vis))
    draw = truth.sample(rng, "A", np.where(s_idx, dd, 1.0), np.where(s_idx, aa, 3.0), vv)
    scores = draw[np.arange(n), surf]
    cm = fit_class_model(scores, surf, dist, ang, vis, (0.4, 0.4, 0.4), truth.noise_pmf,
                         D_KNOTS, A_KNOTS)
    fitted = AppearanceModel({"A": cm}, truth.noise_pmf, 12)
    grid_d, grid_a = np.meshgrid([1.0, 2.0, 3.0, 4.0, 5.0], np.radians([0, 20, 40, 60]))
    errs = []
    for s in range(6):
        dd = np.zeros(grid_d.shape + (6,)) + 1.0
        aa = np.full(grid_d.shape + (6,), 3.0)
        dd[..., s], aa[..., s] = grid_d, grid_a
        p_t = truth.p_at_least(12, "A", dd, aa)[..., s]
        p_f = fitted.p_at_least(12, "A", dd, aa)[..., s]
        errs.append(np.abs(p_t - p_f))
    errs = np.array(errs)
    assert errs.mean() < 0.03 and errs.max() < 0.15, (errs.mean(), errs.max())
    assert abs(cm.zero_logit[0] / cm.zero_logit[1] - 8.0 / 4.5) < 0.3  # pi = 1/2 at same mu


def test_cdf_evaluates_the_beta_function_only_where_it_is_used():
    """The cdf equals its formula with betainc over every entry: faces out of view (mu = 0),
    k < 0, NaN and broadcast k arrays included."""
    from scipy import special

    m = toy_model()
    cm = m.classes["A"]
    rng = np.random.default_rng(21)
    d = rng.uniform(0.3, 8.0, (7, 6))
    a = rng.uniform(0.0, np.radians(120.0), (7, 6))
    a[0, 0] = np.nan
    vis = rng.choice([0.0, 0.3, 1.0], (7, 6))
    for k in (-1, 0, 11, np.arange(-2, 30)[:, None, None]):
        mu = m.mean("A", d, a, vis)
        r = cm.nb_shape(mu, d)
        k_arr = np.asarray(k, dtype=float)
        pz = cm.p_zero(mu)
        f_nb = np.where(k_arr >= 0, special.betainc(r, np.maximum(k_arr, 0.0) + 1.0,
                                                    r / (r + np.maximum(mu, 1e-12))), 0.0)
        want = np.where(mu > 1e-12, pz * (k_arr >= 0) + (1.0 - pz) * f_nb,
                        np.where(k_arr >= 0, 1.0, 0.0)) * m._noise_cdf(k_arr)
        np.testing.assert_array_equal(m.cdf(k, "A", d, a, vis), want)
