"""Automatic georeferencing: a robust 2D fit of the trajectory to the time-matched GPS fixes.

Replaces the thesis's hand-tuned gamma. Each fix is compared with where the antenna was: the
pose at (fix time - latency), moved by the antenna's lever arm. The rotation gamma and the
offset come from a RANSAC search over pairs of fixes, refined by Huber-weighted least squares
(Kabsch/Umeyama with weights). The latency is estimated by a line search unless it is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pyproj import Transformer

from ..errors import InputError
from ..model import Georeference, GpsFixes, Trajectory

HUBER_M = 1.5
RANSAC_INLIER_M = 6.0
RANSAC_TRIALS = 300


@dataclass(frozen=True, eq=False)
class Alignment:
    georef: Georeference
    residuals_m: np.ndarray   # per used fix, metres (east/north distance after the fit)
    used: np.ndarray          # indices into the fixes that were used (quality gate)
    inliers: np.ndarray       # of `used`, those the fit kept
    latency_s: float


def weighted_similarity(a: np.ndarray, b: np.ndarray, w: np.ndarray, with_scale: bool = False
                        ) -> tuple[np.ndarray, np.ndarray, float]:
    """R, t, s minimising sum w |s R a + t - b|^2 (weighted Kabsch; Umeyama's scale when asked)."""
    sw = w.sum()
    ca, cb = (w[:, None] * a).sum(0) / sw, (w[:, None] * b).sum(0) / sw
    m = ((b - cb) * w[:, None]).T @ (a - ca)
    u, sv, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = u @ np.diag([1.0, d]) @ vt
    s = 1.0
    if with_scale:
        var_a = float((w * ((a - ca) ** 2).sum(1)).sum())
        s = float((sv[0] + d * sv[1]) / var_a) if var_a > 0 else 1.0
    return r, cb - s * r @ ca, s


def _weighted_rigid(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r, t, _ = weighted_similarity(a, b, w)
    return r, t


def _fit(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, rot: np.ndarray | None = None
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Robust rigid fit b ~ R a + t; with `rot` given, only the translation is fitted."""
    n = len(a)

    def solve(a_: np.ndarray, b_: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if rot is None:
            return _weighted_rigid(a_, b_, w)
        return rot, ((b_ - a_ @ rot.T) * w[:, None]).sum(0) / w.sum()

    best_inl, best = None, -1
    if n >= 2:
        for _ in range(RANSAC_TRIALS):
            i, j = rng.choice(n, 2, replace=False)
            if rot is None and np.linalg.norm(a[i] - a[j]) < 3.0:
                continue
            r, t = solve(a[[i, j]], b[[i, j]], np.ones(2))
            inl = np.linalg.norm(a @ r.T + t - b, axis=1) < RANSAC_INLIER_M
            if inl.sum() > best:
                best, best_inl = int(inl.sum()), inl
    inl = best_inl if best_inl is not None else np.ones(n, bool)
    w = inl.astype(float)
    for _ in range(20):  # IRLS with Huber weights on the RANSAC inliers
        r, t = solve(a, b, np.maximum(w, 1e-9))
        res = np.linalg.norm(a @ r.T + t - b, axis=1)
        w = np.where(inl, np.where(res <= HUBER_M, 1.0, HUBER_M / np.maximum(res, 1e-9)), 0.0)
    cost = float(np.sum(np.where(res[inl] <= HUBER_M, 0.5 * res[inl] ** 2, HUBER_M * (res[inl] - 0.5 * HUBER_M))))
    return r, t, inl, cost


def fixes_on_plane(gps: GpsFixes, used: np.ndarray) -> tuple[Georeference, np.ndarray]:
    """The tangent plane at the first used fix, and the used fixes on it (east, north)."""
    probe = Georeference(float(gps.lat_deg[used[0]]), float(gps.lon_deg[used[0]]))
    e, n = Transformer.from_crs("EPSG:4326", probe.projected_crs, always_xy=True).transform(gps.lon_deg[used], gps.lat_deg[used])
    return probe, np.column_stack([e, n])


def usable_fixes(trajectory: Trajectory, gps: GpsFixes, min_quality: int = 1) -> np.ndarray:
    """Indices of the fixes of at least `min_quality` taken while the trajectory runs."""
    if not len(trajectory) or not len(gps):
        return np.zeros(0, np.int64)
    return np.flatnonzero((gps.quality >= min_quality) & (gps.stamp_ns >= trajectory.stamp_ns[0])
                          & (gps.stamp_ns <= trajectory.stamp_ns[-1]))


def align_to_gps(trajectory: Trajectory, gps: GpsFixes, lever_arm_m: np.ndarray, min_quality: int = 1,
                 latency_s: float | None = None, seed: int = 0, bias_sigma_m: float = 1.5,
                 bias_tau_s: float = 90.0, gamma_deg: float | None = None) -> Alignment:
    """`gamma_deg`: a rotation the user knows (from an orthophoto, a compass): then only the offset is fitted."""
    used = usable_fixes(trajectory, gps, min_quality)
    if len(used) < 3:
        raise InputError(f"automatic georeference: {len(used)} usable GPS fixes during the drive (need 3 or more); "
                         "set georef.gamma_deg and the offsets by hand")
    probe, en = fixes_on_plane(gps, used)
    lat0, lon0 = probe.origin_lat_deg, probe.origin_lon_deg

    def antenna(lat_s: float) -> np.ndarray:
        pos, rpy = trajectory.interpolate(gps.stamp_ns[used] - int(round(lat_s * 1e9)))
        c, s = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
        return pos[:, :2] + np.column_stack([c * lever_arm_m[0] - s * lever_arm_m[1], s * lever_arm_m[0] + c * lever_arm_m[1]])

    rng = np.random.default_rng(seed)
    rot = None
    if gamma_deg is not None:
        c, s_ = np.cos(np.deg2rad(gamma_deg)), np.sin(np.deg2rad(gamma_deg))
        rot = np.array([[c, -s_], [s_, c]])
    if latency_s is None:
        candidates = np.arange(0.0, 1.0001, 0.02)
        costs = [_fit(antenna(c), en, np.random.default_rng(seed), rot)[3] for c in candidates]
        latency_s = float(candidates[int(np.argmin(costs))])
    a = antenna(latency_s)
    r, t, inl, _ = _fit(a, en, rng, rot)
    res = np.linalg.norm(a @ r.T + t - en, axis=1)
    gamma = float(gamma_deg) if gamma_deg is not None else float(np.rad2deg(np.arctan2(r[1, 0], r[0, 0])))
    rmse = float(np.sqrt(np.mean(res[inl] ** 2)))
    t_s = (gps.stamp_ns[used] - gps.stamp_ns[used[0]]) * 1e-9
    sigma_gamma, sigma_pos = fit_uncertainty(a[inl], (a @ r.T + t - en)[inl], t_s[inl], bias_sigma_m, bias_tau_s)
    g = Georeference(lat0, lon0, gamma, float(t[0]), float(t[1]), 1.0,
                     f"automatic: robust fit to {int(inl.sum())} of {len(used)} GPS fixes, latency {latency_s:.2f} s "
                     f"(gamma +/- {sigma_gamma:.2f} deg, position +/- {sigma_pos:.2f} m)", rmse,
                     gamma_sigma_deg=sigma_gamma, position_sigma_m=sigma_pos)
    return Alignment(g, res, used, np.flatnonzero(inl), latency_s)


def fit_uncertainty(a: np.ndarray, residuals: np.ndarray, t_s: np.ndarray, bias_sigma_m: float, bias_tau_s: float,
                    trials: int = 64, seed: int = 0) -> tuple[float, float]:
    """1-sigma of gamma (deg) and of where the survey's centre lands (m), by a parametric bootstrap.

    A receiver's error is mostly a slowly wandering bias (Gauss-Markov, sigma and tau of the
    receiver) plus white noise. The bias common to the whole drive cannot be seen in the
    residuals (the fit absorbs it), so least squares' sigma / sqrt(N) would promise centimetres
    that are not there. Instead, the fit is repeated on the same fix times and places with errors
    drawn from that model (the white part measured from the residuals' first differences), and
    the spread of the answers is the uncertainty.
    """
    n = len(a)
    if n < 4:
        return float("nan"), float("nan")
    white = float(np.sqrt(np.mean(np.diff(residuals, axis=0) ** 2) / 2))
    rng = np.random.default_rng(seed)
    c = a - a.mean(axis=0)
    decay = np.exp(-np.diff(t_s, prepend=t_s[0]) / max(bias_tau_s, 1e-6))
    # All trials at once: the Gauss-Markov recursion steps through time, vectorised over trials.
    bias = np.empty((n, trials, 2))
    b = rng.normal(0.0, bias_sigma_m, (trials, 2))
    kicks = rng.normal(0.0, bias_sigma_m, (n, trials, 2)) * np.sqrt(1 - decay ** 2)[:, None, None]
    for k in range(n):
        b = decay[k] * b + kicks[k]
        bias[k] = b
    e = bias + rng.normal(0.0, white, (n, trials, 2))
    gammas, shifts = [], []
    for j in range(trials):
        r, t, _ = weighted_similarity(c, c + e[:, j], np.ones(n))
        gammas.append(np.arctan2(r[1, 0], r[0, 0]))
        shifts.append(t)
    return float(np.rad2deg(np.std(gammas))), float(np.sqrt(np.mean(np.sum(np.square(shifts), axis=1))))


def gps_residuals(trajectory: Trajectory, gps: GpsFixes, lever_arm_m: np.ndarray, georef: Georeference,
                  latency_s: float = 0.0) -> np.ndarray:
    """Distance (m) from each fix to where the georeferenced trajectory puts the antenna; NaN outside the drive."""
    out = np.full(len(gps), np.nan)
    if len(trajectory) < 2 or len(gps) == 0:
        return out
    t = gps.stamp_ns - int(round(latency_s * 1e9))
    inside = (t >= trajectory.stamp_ns[0]) & (t <= trajectory.stamp_ns[-1])
    if not inside.any():
        return out
    pos, rpy = trajectory.interpolate(t[inside])
    c, s = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
    ant = pos[:, :2] + np.column_stack([c * lever_arm_m[0] - s * lever_arm_m[1], s * lever_arm_m[0] + c * lever_arm_m[1]])
    from .georef import local_to_projected

    predicted = local_to_projected(ant, georef)
    e, n = Transformer.from_crs("EPSG:4326", georef.projected_crs, always_xy=True).transform(
        gps.lon_deg[inside], gps.lat_deg[inside])
    out[inside] = np.hypot(predicted[:, 0] - e, predicted[:, 1] - n)
    return out
