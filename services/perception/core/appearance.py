"""Appearance model: the distribution of SIFT inliers of one object surface, given the
camera's distance to the surface and the relative angle (paper Sec. III-A).

Per class c and surface s (face order of ``boxgeom``) the score K is modelled as

    K = max(S, N),  S = 0 with probability pi_c(mu), else S ~ NegBin(mean mu,
                    variance mu (1 + delta_c(d)) + mu^2 / r_c),
    logit pi_c(mu) = z0_c - z1_c log mu     (RANSAC either finds the face or returns 0)
    log mu_{c,s}(d, a, v) = b_{c,s} + f_c(log d) + h_c(a) + log(d) g_c(a) + log v

for a < 90 deg (mu = 0 beyond). d: distance camera -> face centre; a: relative angle between
the face normal and the direction to the camera, acos(cos(yaw) cos(elevation)); v: fraction
of the face inside the image (the fixed-tilt head camera cuts off near objects,
``boxgeom.face_visible_fraction``). f_c is piecewise linear in log d (linear extrapolation),
h_c and g_c piecewise linear in a (g lets the angle falloff steepen with distance), delta_c
piecewise linear in log d (measured var/mean is 1-7 depending on distance). N, the score of a
surface that is not in view (random RANSAC consensus), has an empirical pmf shared by all
classes; with F the CDFs, P(K <= k) = F_S(k) F_N(k). ``eps`` mixes a uniform outlier pmf
into the likelihood (robust orientation updates). ``calibrate`` fits the model from
rendered views and stores it as versioned JSON (``models/README.md``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import special

from .boxgeom import N_FACES

FORMAT = "eis-appearance-model"
FORMAT_VERSION = 1
DEFAULT_MODEL_PATH = Path(__file__).resolve().parent.parent / "models" / "appearance_v1.json"
K_MAX = 400  # scores are clipped here in likelihoods (uniform outlier pmf over 0..K_MAX)


def _interp_lin_extrap(x: np.ndarray, xk: np.ndarray, yk: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation with linear extrapolation at both ends."""
    x = np.asarray(x, dtype=float)
    y = np.interp(x, xk, yk)
    lo_slope = (yk[1] - yk[0]) / (xk[1] - xk[0])
    hi_slope = (yk[-1] - yk[-2]) / (xk[-1] - xk[-2])
    y = np.where(x < xk[0], yk[0] + (x - xk[0]) * lo_slope, y)
    return np.where(x > xk[-1], yk[-1] + (x - xk[-1]) * hi_slope, y)


def _angle_weights(a_deg: np.ndarray, knots_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear weights (..., Ka) on the angle knots (clamped at the last knot) and
    the log fade to zero between the last knot and 90 deg."""
    eye = np.eye(len(knots_deg))
    a_c = np.minimum(a_deg, knots_deg[-1])
    w = np.stack([np.interp(a_c, knots_deg, eye[i]) for i in range(len(knots_deg))], axis=-1)
    last = knots_deg[-1]
    fade = np.clip((90.0 - a_deg) / max(90.0 - last, 1e-6), 1e-300, 1.0)
    return w, np.where(a_deg > last, np.log(fade), 0.0)


def _dist_weights(log_d: np.ndarray, knots_m: np.ndarray) -> np.ndarray:
    """Piecewise-linear weights (..., Kd) on log-distance knots, linear extrapolation."""
    eye = np.eye(len(knots_m))
    lk = np.log(knots_m)
    return np.stack([_interp_lin_extrap(log_d, lk, eye[i]) for i in range(len(knots_m))],
                    axis=-1)


@dataclass(frozen=True)
class ClassModel:
    """Fitted parameters of one class (see the module docstring).

    log mu = surface_log_n[s] + f(log d) + h(a) + log(d / 1 m) * h_slope(a) + log v, with f on
    ``dist_knots_m`` and h, h_slope on ``angle_knots_deg`` (the angle falloff steepens with
    distance); the dispersion delta(d) is piecewise linear in log d on ``disp_knots_m``.
    """

    size_m: tuple[float, float, float]
    surface_log_n: np.ndarray  # (6,)
    dist_knots_m: np.ndarray  # (Kd,)
    dist_log_f: np.ndarray  # (Kd,)
    angle_knots_deg: np.ndarray  # (Ka,), last knot < 90
    angle_log_h: np.ndarray  # (Ka,)
    angle_dist_slope: np.ndarray  # (Ka,)
    disp_knots_m: np.ndarray  # (Kv,)
    disp_log_delta: np.ndarray  # (Kv,)
    nb_r: float
    zero_logit: tuple[float, float] = (-30.0, 0.0)  # (z0, z1)

    def p_zero(self, mu: np.ndarray) -> np.ndarray:
        """Probability pi(mu) that the texture component scores 0 (hurdle)."""
        z0, z1 = self.zero_logit
        x = z0 - z1 * np.log(np.maximum(mu, 1e-12))
        return 1.0 / (1.0 + np.exp(-np.clip(x, -50, 50)))

    def log_mean(self, dist_m: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
        """log mu for arrays (..., 6) of distances and angles (-inf where not visible)."""
        log_d = np.log(np.maximum(np.asarray(dist_m, dtype=float), 1e-3))
        a_deg = np.degrees(np.asarray(angle_rad, dtype=float))
        f = _interp_lin_extrap(log_d, np.log(self.dist_knots_m), self.dist_log_f)
        w, fade = _angle_weights(a_deg, self.angle_knots_deg)
        h = w @ self.angle_log_h + log_d * (w @ self.angle_dist_slope) + fade
        out = self.surface_log_n + f + h
        return np.where(a_deg < 90.0, out, -np.inf)

    def nb_shape(self, mu: np.ndarray, dist_m: np.ndarray) -> np.ndarray:
        """NB shape r_eff giving var = mu (1 + delta(d)) + mu^2 / r."""
        log_d = np.log(np.maximum(np.asarray(dist_m, dtype=float), 1e-3))
        delta = np.exp(_interp_lin_extrap(log_d, np.log(self.disp_knots_m),
                                          self.disp_log_delta).clip(-20, 5))
        return np.maximum(1.0 / (delta / np.maximum(mu, 1e-12) + 1.0 / self.nb_r), 1e-6)

    def to_json(self) -> dict:
        return {
            "size_m": list(self.size_m),
            "surface_log_n": self.surface_log_n.tolist(),
            "dist_knots_m": self.dist_knots_m.tolist(),
            "dist_log_f": self.dist_log_f.tolist(),
            "angle_knots_deg": self.angle_knots_deg.tolist(),
            "angle_log_h": self.angle_log_h.tolist(),
            "angle_dist_slope": self.angle_dist_slope.tolist(),
            "disp_knots_m": self.disp_knots_m.tolist(),
            "disp_log_delta": self.disp_log_delta.tolist(),
            "nb_r": self.nb_r,
            "zero_logit": list(self.zero_logit),
        }

    @staticmethod
    def from_json(d: Mapping) -> ClassModel:
        ka = len(d["angle_knots_deg"])
        return ClassModel(
            size_m=tuple(float(v) for v in d["size_m"]),  # type: ignore[arg-type]
            surface_log_n=np.asarray(d["surface_log_n"], float),
            dist_knots_m=np.asarray(d["dist_knots_m"], float),
            dist_log_f=np.asarray(d["dist_log_f"], float),
            angle_knots_deg=np.asarray(d["angle_knots_deg"], float),
            angle_log_h=np.asarray(d["angle_log_h"], float),
            angle_dist_slope=np.asarray(d.get("angle_dist_slope", np.zeros(ka)), float),
            disp_knots_m=np.asarray(d.get("disp_knots_m", [1.0, 2.0]), float),
            disp_log_delta=np.asarray(d.get("disp_log_delta", [-20.0, -20.0]), float),
            nb_r=float(d["nb_r"]),
            zero_logit=tuple(float(v) for v in d.get("zero_logit", (-30.0, 0.0))),  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class CalibratedCamera:
    """The head camera the model was calibrated with (fixed tilt, pinhole, eye offset)."""

    width_px: int
    height_px: int
    hfov_deg: float
    tilt_deg: float
    forward_m: float

    @property
    def fx_px(self) -> float:
        return 0.5 * self.width_px / float(np.tan(np.radians(self.hfov_deg) / 2.0))

    @property
    def cx_px(self) -> float:
        return (self.width_px - 1) / 2.0

    @property
    def cy_px(self) -> float:
        return (self.height_px - 1) / 2.0

    @property
    def tilt_rad(self) -> float:
        return float(np.radians(self.tilt_deg))


@dataclass(frozen=True)
class AppearanceModel:
    """Inlier distributions of every class's surfaces, plus the shared noise pmf."""

    classes: Mapping[str, ClassModel]
    noise_pmf: np.ndarray  # (n,) P(N = k), k = 0..n-1 (tail beyond: 0)
    threshold: int
    eps: float = 1e-3
    meta: Mapping | None = None

    @property
    def camera(self) -> CalibratedCamera | None:
        """The calibration camera from ``meta["camera"]`` (None: faces assumed fully in view)."""
        c = (self.meta or {}).get("camera")
        if not c:
            return None
        return CalibratedCamera(int(c["width_px"]), int(c["height_px"]), float(c["hfov_deg"]),
                                float(c["tilt_deg"]), float(c.get("forward_m", 0.0)))

    # ---- distribution ---------------------------------------------------------------------
    def mean(self, class_name: str, dist_m: np.ndarray, angle_rad: np.ndarray,
             vis_frac: np.ndarray | float = 1.0) -> np.ndarray:
        """Mean mu of the texture component S when it is not 0 (0 for faces out of view; the
        hurdle pi(mu) zeroes it with some probability). Distance, angle and
        visible-fraction arrays broadcast with a last axis of the 6 surfaces."""
        return np.exp(self.classes[class_name].log_mean(dist_m, angle_rad)) * np.clip(
            vis_frac, 0.0, 1.0)

    def _noise_cdf(self, k: np.ndarray) -> np.ndarray:
        cdf = np.cumsum(self.noise_pmf)
        ki = np.asarray(k)
        idx = np.clip(ki, 0, len(cdf) - 1).astype(int)
        return np.where(ki < 0, 0.0, np.where(ki >= len(cdf), 1.0, cdf[idx]))

    def cdf(self, k: np.ndarray | int, class_name: str, dist_m: np.ndarray,
            angle_rad: np.ndarray, vis_frac: np.ndarray | float = 1.0) -> np.ndarray:
        """P(K <= k) for each surface entry of the broadcast arrays."""
        cm = self.classes[class_name]
        mu = self.mean(class_name, dist_m, angle_rad, vis_frac)
        r = cm.nb_shape(mu, dist_m)
        k_arr = np.asarray(k, dtype=float)
        pz = cm.p_zero(mu)
        # NB CDF: P(X <= k) = I_p(r, k + 1) (regularised incomplete beta), 0 for k < 0; only
        # where it is used (a visible face, k >= 0): faces turned away or out of view are
        # half or more of a viewpoint's, and betainc is most of this function's time
        p_nb = r / (r + np.maximum(mu, 1e-12))
        r_b, k_b, p_b, mu_b = np.broadcast_arrays(r, k_arr, p_nb, mu)
        live = (k_b >= 0) & (mu_b > 1e-12)
        f_nb = np.zeros(live.shape)
        f_nb[live] = special.betainc(r_b[live], k_b[live] + 1.0, p_b[live])
        f_s = np.where(mu > 1e-12, pz * (k_arr >= 0) + (1.0 - pz) * f_nb,
                       np.where(k_arr >= 0, 1.0, 0.0))
        return f_s * self._noise_cdf(k_arr)

    def p_at_least(self, k_min: int, class_name: str, dist_m: np.ndarray,
                   angle_rad: np.ndarray, vis_frac: np.ndarray | float = 1.0) -> np.ndarray:
        """P(K >= k_min) per surface."""
        return 1.0 - self.cdf(k_min - 1, class_name, dist_m, angle_rad, vis_frac)

    def log_pmf(self, k: np.ndarray, class_name: str, dist_m: np.ndarray,
                angle_rad: np.ndarray, vis_frac: np.ndarray | float = 1.0) -> np.ndarray:
        """log P(K = k) per surface, with the uniform outlier mixture ``eps``."""
        kk = np.clip(np.asarray(k, dtype=float), 0, K_MAX)
        hi = np.where(kk >= K_MAX, 1.0, self.cdf(kk, class_name, dist_m, angle_rad, vis_frac))
        p = hi - self.cdf(kk - 1, class_name, dist_m, angle_rad, vis_frac)  # K_MAX: the tail
        p = (1.0 - self.eps) * np.maximum(p, 0.0) + self.eps / (K_MAX + 1)
        return np.log(p)

    def sample(self, rng: np.random.Generator, class_name: str, dist_m: np.ndarray,
               angle_rad: np.ndarray, vis_frac: np.ndarray | float = 1.0) -> np.ndarray:
        """Draw scores K = max(S, N) (for tests and simulation-free studies)."""
        cm = self.classes[class_name]
        mu = self.mean(class_name, dist_m, angle_rad, vis_frac)
        r = cm.nb_shape(mu, dist_m)
        s = np.where(mu > 1e-12, rng.negative_binomial(r, r / (r + np.maximum(mu, 1e-12))), 0)
        s = np.where(rng.random(np.shape(mu)) < cm.p_zero(mu), 0, s)
        n = rng.choice(len(self.noise_pmf), size=np.shape(mu), p=self.noise_pmf)
        return np.maximum(s, n).astype(int)

    def noise_log_pmf(self, k: np.ndarray) -> np.ndarray:
        """log P(N = k): the score of a surface of an object that is not this class."""
        kk = np.clip(np.asarray(k, dtype=float), 0, K_MAX)
        p = self._noise_cdf(kk) - self._noise_cdf(kk - 1)
        return np.log((1.0 - self.eps) * p + self.eps / (K_MAX + 1))

    def size_m(self, class_name: str) -> np.ndarray:
        """Box size (x, y, z) of a class."""
        return np.asarray(self.classes[class_name].size_m, dtype=float)

    # ---- file -----------------------------------------------------------------------------
    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "threshold": self.threshold,
            "eps": self.eps,
            "noise_pmf": self.noise_pmf.tolist(),
            "classes": {k: v.to_json() for k, v in self.classes.items()},
            "meta": dict(self.meta or {}),
        }

    @staticmethod
    def from_json(d: Mapping) -> AppearanceModel:
        if d.get("format") != FORMAT:
            raise ValueError(f"not an appearance model file (format {d.get('format')!r})")
        if int(d.get("version", -1)) != FORMAT_VERSION:
            raise ValueError(f"appearance model version {d.get('version')} != {FORMAT_VERSION}")
        return AppearanceModel(
            classes={k: ClassModel.from_json(v) for k, v in d["classes"].items()},
            noise_pmf=np.asarray(d["noise_pmf"], float),
            threshold=int(d["threshold"]),
            eps=float(d.get("eps", 1e-3)),
            meta=d.get("meta", {}),
        )

    def save(self, path: Path | str) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n", encoding="utf-8")

    @staticmethod
    def load(path: Path | str | None = None) -> AppearanceModel:
        """Read a model file (default: the shipped ``models/appearance_v1.json``)."""
        p = Path(path) if path is not None else DEFAULT_MODEL_PATH
        return AppearanceModel.from_json(json.loads(p.read_text(encoding="utf-8")))


# ---- fitting ------------------------------------------------------------------------------
def fit_noise_pmf(scores: np.ndarray, k_max: int = 40, prior_count: float = 0.5) -> np.ndarray:
    """Empirical pmf of out-of-view surface scores over 0..k_max, smoothed by a small
    Dirichlet prior decaying geometrically (no zero probabilities in the fitted range)."""
    s = np.clip(np.asarray(scores, int), 0, k_max)
    counts = np.bincount(s, minlength=k_max + 1).astype(float)
    prior = prior_count * 0.7 ** np.arange(k_max + 1)
    p = counts + prior
    return p / p.sum()


def fit_class_model(
    scores: np.ndarray,
    surface: np.ndarray,
    dist_m: np.ndarray,
    angle_rad: np.ndarray,
    vis_frac: np.ndarray,
    size_m: tuple[float, float, float],
    noise_pmf: np.ndarray,
    dist_knots_m: np.ndarray,
    angle_knots_deg: np.ndarray,
    disp_knots_m: tuple[float, ...] = (0.8, 1.5, 3.0, 6.0),
    smooth: float = 2.0,
) -> ClassModel:
    """Maximum-likelihood fit of one class's parameters from visible-surface observations.

    scores/surface/dist_m/angle_rad/vis_frac: 1-D arrays, one row per (view, visible surface).
    The likelihood is that of K = max(S, N); ``smooth`` penalises second differences of the
    knot values (and anchors h(0) = 0, f(1 m) = 0, slope(0) = 0) so sparse cells behave.
    """
    k = np.asarray(scores, float)
    s_idx = np.asarray(surface, int)
    ncdf = np.cumsum(noise_pmf)

    def ncdf_at(x: np.ndarray) -> np.ndarray:
        idx = np.clip(x, 0, len(ncdf) - 1).astype(int)
        return np.where(x < 0, 0.0, np.where(x >= len(ncdf), 1.0, ncdf[idx]))

    fn_k, fn_km1 = ncdf_at(k), ncdf_at(k - 1)
    dist_knots_m = np.asarray(dist_knots_m, float)
    angle_knots_deg = np.asarray(angle_knots_deg, float)
    disp_knots_m = np.asarray(disp_knots_m, float)
    logd = np.log(np.maximum(dist_m, 1e-3))
    wd = _dist_weights(logd, dist_knots_m)
    wa, fade = _angle_weights(np.degrees(angle_rad), angle_knots_deg)
    wal = wa * logd[:, None]
    wv = _dist_weights(logd, disp_knots_m)
    offset = fade + np.log(np.clip(vis_frac, 1e-6, 1.0))
    kd, ka, kv = len(dist_knots_m), len(angle_knots_deg), len(disp_knots_m)
    i_ref = int(np.argmin(np.abs(dist_knots_m - 1.0)))
    sizes = [N_FACES, kd, ka, ka, kv, 1, 2]
    cuts = np.cumsum(sizes)[:-1]

    def nll(theta: np.ndarray) -> float:
        b, f, h, hs, lv, lr, z = np.split(theta, cuts)
        log_mu = np.clip(b[s_idx] + wd @ f + wa @ h + wal @ hs + offset, -30, 8)
        mu = np.exp(log_mu)
        delta = np.exp(np.clip(wv @ lv, -20, 5))
        r = 1.0 / (delta / mu + np.exp(-lr[0]))
        p = r / (r + mu)
        pz = special.expit(z[0] - z[1] * log_mu)
        fs_k = pz + (1 - pz) * special.betainc(r, k + 1.0, p)
        fs_km1 = np.where(k >= 1, pz + (1 - pz) * special.betainc(r, np.maximum(k, 1.0), p),
                          0.0)
        pm = fs_k * fn_k - fs_km1 * fn_km1
        val = -np.sum(np.log(np.maximum(pm, 1e-300) * (1 - 1e-3) + 1e-3 / (K_MAX + 1)))
        pen = smooth * (np.sum(np.diff(f, 2) ** 2) + np.sum(np.diff(h, 2) ** 2)
                        + np.sum(np.diff(hs, 2) ** 2) + np.sum(np.diff(lv, 2) ** 2))
        pen += 10.0 * (h[0] ** 2 + f[i_ref] ** 2 + hs[0] ** 2)
        return float(val + pen)

    mean_log = np.log(max(np.mean(k), 1.0))
    theta0 = np.concatenate([
        np.full(N_FACES, mean_log + 1.8 * float(np.mean(logd))),
        -1.8 * np.log(dist_knots_m),
        np.log(np.clip(np.cos(np.radians(angle_knots_deg)), 0.05, 1.0)),
        np.zeros(ka),
        np.zeros(kv),
        [np.log(20.0)],
        [0.0, 1.0],
    ])
    from scipy import optimize  # only fitting needs it (calibration), not a service's start

    res = optimize.minimize(nll, theta0, method="L-BFGS-B",
                            options={"maxiter": 5000, "maxfun": 400000})
    b, f, h, hs, lv, lr, z = np.split(res.x, cuts)
    return ClassModel(tuple(float(v) for v in size_m), b, dist_knots_m, f,  # type: ignore[arg-type]
                      angle_knots_deg, h, hs, disp_knots_m, lv, float(np.exp(lr[0])),
                      (float(z[0]), float(z[1])))
