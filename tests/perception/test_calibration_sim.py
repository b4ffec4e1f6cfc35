"""P_recog calibration on held-out rendered viewpoints (not the calibration grid).

Random robot positions (0.8-7.5 m, any azimuth), random object yaws and table heights
(0.5/0.7/0.9 m, not the calibration's 0.45/0.7/0.95) and another noise seed are drawn; to
populate every decile, views are picked stratified by their predicted probability (equal
numbers per decile; conditioning on the prediction does not bias a reliability table). Each
is rendered and scored by the operational pipeline, and the shipped model's predicted
success probability is compared with the observed success, decile by decile.
Run: ``pytest -m slow tests/perception/test_calibration_sim.py -s``.
"""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core.appearance import AppearanceModel
from services.perception.core.recognition import p_recog_at_yaw

PER_DECILE = 60


def reliability_table(pred: np.ndarray, obs: np.ndarray, n_bins: int = 10) -> list[tuple]:
    """(lo, hi, n, mean predicted, observed rate) per populated decile of the prediction."""
    rows = []
    edges = np.linspace(0, 1, n_bins + 1)
    idx = np.clip(np.digitize(pred, edges) - 1, 0, n_bins - 1)
    for b in range(n_bins):
        sel = idx == b
        if sel.any():
            rows.append((edges[b], edges[b + 1], int(sel.sum()), float(pred[sel].mean()),
                         float(obs[sel].mean())))
    return rows


def held_out(per_decile: int, seed: int):
    """Render per_decile random views in each predicted decile; returns predicted
    P(success) and observed success."""
    from services.perception.calibrate import Renderer, random_views
    from sim.scenario import load_scenario
    from sim.textures import face_textures

    scen = load_scenario("paper_fig10")
    sizes = {k: tuple(c.size_m) for k, c in scen.classes.items()}
    model = AppearanceModel.load()
    cam = scen.sensors.camera
    rend = Renderer(sizes, (0.5, 0.7, 0.9), {k: face_textures(k) for k in sizes},
                    {"tilt_deg": cam.tilt_deg})
    rng = np.random.default_rng(seed)

    def predict(v) -> float:
        st = rend.stations[v.station]
        robot_xy = st.centre_m[:2] + v.range_m * np.array([np.cos(v.azimuth_rad),
                                                           np.sin(v.azimuth_rad)])
        p = p_recog_at_yaw(robot_xy[None], st.centre_m[:2], np.array([v.object_yaw_rad]),
                           st.class_name, cam.height_m, float(st.centre_m[2]), model)
        return float(p[0, 0])

    pool = random_views(len(rend.stations), 60 * per_decile, rng)
    p_pool = np.array([predict(v) for v in pool])
    dec = np.clip((p_pool * 10).astype(int), 0, 9)
    chosen = np.concatenate([np.nonzero(dec == b)[0][:per_decile] for b in range(10)])
    pred, obs = [], []
    try:
        for i in chosen:
            rec = rend.measure(pool[i], rng)
            pred.append(p_pool[i])
            obs.append(bool(rec["scores"].max() >= model.threshold))
    finally:
        rend.close()
    return np.array(pred), np.array(obs)


@pytest.mark.slow  # CI's 20-minute budget: run with -m slow
def test_p_recog_is_calibrated_on_held_out_views():
    pred, obs = held_out(PER_DECILE, seed=2024)
    assert len(pred) >= 300
    rows = reliability_table(pred, obs)
    print("\n  decile      n   predicted  observed")
    for lo, hi, n, p, o in rows:
        print(f"  {lo:.1f}-{hi:.1f}  {n:4d}   {p:.3f}      {o:.3f}")
    print(f"  all        {len(pred):4d}   {pred.mean():.3f}      {obs.mean():.3f}")
    for lo, _, n, p, o in rows:
        assert abs(p - o) <= 0.1, (lo, n, p, o)
