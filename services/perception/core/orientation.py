"""8-bin object-yaw belief updated by discrete Bayes from per-surface SIFT scores (Fig. 4).

For each hypothesised bin (averaged over ``n_sub`` yaws inside it, so an object between two
bin centres is handled), the camera pose and the candidate's position give every surface's
distance, relative angle and visible fraction; the appearance model gives the likelihood of
the observed score of each surface, and surfaces are treated as independent:

    L(bin) = mean_{yaw in bin} prod_s P(K_s = k_s | d_s(yaw), a_s(yaw), v_s(yaw))

When a side face was matched well enough (>= ``pose_min_inliers``), its homography also
gives a direct yaw measurement (``facepose``; the pose cue of Fig. 4), with likelihood
(1 - eps) N(yaw_meas; yaw, sigma) + eps / (2 pi), sigma = sigma0 + sigma1 / inliers
(measured errors in the simulator: median 0.2 deg, p90 1.3 deg at 12-30 inliers; the
defaults are deliberately wider). Its mass is integrated exactly over each sub-interval of
a bin, so a bin's likelihood is (1/n) sum_j L_scores(yaw_j) * P_pose(interval j).

The same observation also tests "this candidate is an object of its class" against "it is
something else of that colour" (every surface score from the noise pmf, the yaw measurement
uniform): ``p_target``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp, ndtr

from .appearance import AppearanceModel
from .boxgeom import N_BINS, N_FACES, bin_yaws_rad, face_view_geometry, face_visible_fraction
from .camera import CameraPose, Intrinsics


@dataclass(frozen=True)
class OrientationConfig:
    """Belief update parameters."""

    n_sub: int = 15  # yaw samples (3 deg sub-intervals) per bin
    temper: float = 1.0  # likelihood exponent (< 1 damps over-confident updates)
    floor: float = 1e-4  # minimum bin probability after an update (recoverable belief)
    pose_min_inliers: int = 8  # use a side face's homography yaw from this many inliers
    pose_sigma0_deg: float = 1.0
    pose_sigma1_deg: float = 15.0  # sigma = sigma0 + sigma1 / inliers
    pose_eps: float = 0.05  # outlier weight of the yaw measurement


def surface_geometry(
    pose: CameraPose, intr: Intrinsics, centre_m: np.ndarray, yaw_rad: np.ndarray,
    size_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance, angle and visible fraction of each face for one camera, shape (*Y, 6)."""
    eye = np.asarray(pose.t_map_m, dtype=float).reshape(1, 3)
    dist, ang = face_view_geometry(eye, centre_m, yaw_rad, size_m)
    vis = face_visible_fraction(eye, pose.R_map_cam[None], intr.fx_px, intr.fy_px, intr.cx_px,
                                intr.cy_px, intr.width_px, intr.height_px, centre_m, yaw_rad,
                                size_m)
    return dist[0], ang[0], vis[0]


def yaw_sigma_rad(inliers: int, cfg: OrientationConfig) -> float:
    """Standard deviation of a homography yaw measurement with this many inliers."""
    return float(np.radians(cfg.pose_sigma0_deg + cfg.pose_sigma1_deg / max(inliers, 1)))


def pose_log_mass(yaw_meas_rad: float, sigma_rad: float, n_sub: int, eps: float) -> np.ndarray:
    """(8, n_sub) log of the yaw measurement's likelihood mass over each sub-interval of each
    bin (normal on the wrapped offset, plus a uniform outlier share), relative to uniform."""
    width = 2 * np.pi / (N_BINS * n_sub)
    centres = bin_yaws_rad(n_sub)
    lo = centres - width / 2
    d_lo = (lo - yaw_meas_rad + np.pi) % (2 * np.pi) - np.pi  # wrapped offset of each interval
    m = np.clip(ndtr((d_lo + width) / sigma_rad) - ndtr(d_lo / sigma_rad), 0.0, 1.0)
    # relative to a uniform measurement (mass width / 2 pi per interval)
    return np.log((1 - eps) * m / (width / (2 * np.pi)) + eps)


def bin_log_likelihood(
    scores: np.ndarray, class_name: str, pose: CameraPose, intr: Intrinsics,
    centre_m: np.ndarray, model: AppearanceModel, cfg: OrientationConfig | None = None,
    yaw_meas_rad: float | None = None, yaw_inliers: int = 0,
) -> np.ndarray:
    """log L(bin) for the 8 bins, from one observation's six surface scores and, if given,
    a face-homography yaw measurement (with ``yaw_inliers`` inliers)."""
    c = cfg or OrientationConfig()
    k = np.asarray(scores, dtype=float).reshape(N_FACES)
    yaws = bin_yaws_rad(c.n_sub)  # (8, n_sub)
    dist, ang, vis = surface_geometry(pose, intr, centre_m, yaws, model.size_m(class_name))
    lp = model.log_pmf(k, class_name, dist, ang, vis).sum(axis=-1)  # (8, n_sub)
    if yaw_meas_rad is not None and np.isfinite(yaw_meas_rad):
        lp = lp + pose_log_mass(yaw_meas_rad, yaw_sigma_rad(yaw_inliers, c), c.n_sub,
                                c.pose_eps)
    return logsumexp(lp, axis=-1) - np.log(c.n_sub)


def noise_log_likelihood(scores: np.ndarray, model: AppearanceModel) -> float:
    """log P(scores | the candidate is not an object of this class)."""
    return float(model.noise_log_pmf(np.asarray(scores, dtype=float)).sum())


def bayes_update(likelihood: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """filterpy's ``discrete_bayes.update``, the same operations (prior x likelihood over its
    Python ``sum``): importing filterpy would load ``scipy.stats`` for these two lines."""
    posterior = prior * likelihood
    posterior /= sum(np.asarray(posterior, dtype=float))
    return posterior


def update_belief(
    prior8: np.ndarray, log_lik8: np.ndarray, cfg: OrientationConfig | None = None
) -> np.ndarray:
    """Posterior over the 8 bins (discrete Bayes), floored and renormalised."""
    c = cfg or OrientationConfig()
    ll = c.temper * np.asarray(log_lik8, dtype=float)
    lik = np.exp(ll - np.max(ll))
    post = bayes_update(lik, np.asarray(prior8, dtype=float))
    post = np.maximum(post, c.floor)
    return post / post.sum()


def update_p_target(p_target: float, prior8: np.ndarray, log_lik8: np.ndarray,
                    log_lik_noise: float, cfg: OrientationConfig | None = None) -> float:
    """P(real object | scores) from P(scores | object) = sum_b prior_b L_b vs noise."""
    c = cfg or OrientationConfig()
    prior = np.asarray(prior8, dtype=float)
    l_obj = logsumexp(c.temper * np.asarray(log_lik8, float), b=prior / prior.sum())
    l_no = c.temper * log_lik_noise
    pt = float(np.clip(p_target, 1e-9, 1 - 1e-9))
    log_odds = np.log(pt) - np.log1p(-pt) + l_obj - l_no
    return float(1.0 / (1.0 + np.exp(-np.clip(log_odds, -50, 50))))


__all__ = ["N_BINS", "OrientationConfig", "bin_log_likelihood", "noise_log_likelihood",
           "pose_log_mass", "surface_geometry", "update_belief", "update_p_target",
           "yaw_sigma_rad"]
