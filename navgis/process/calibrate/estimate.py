"""A robust maximum-a-posteriori fit of a few rig parameters, with honest uncertainties.

Written here rather than with scipy's least_squares: its covariance assumes independent residuals,
and laser returns are not (neighbouring returns of one scan share the same surface and the same
pose error), so a figure from it would be 10-30x too confident. This fit is Gauss-Newton with
Huber weights; each cue's noise comes from its own residuals (MAD), and the covariance is the
cluster-robust sandwich over blocks of residuals that may share errors (about a second of scans).
The prior keeps what the survey cannot see where the rig put it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

HUBER_K = 3.0     # in robust sigmas: only outliers are down-weighted (at 1.345, whole blocks that share an
                  # error were, and the sandwich then claimed 30 % too little: measured in test_calibrate)
MIN_BLOCKS = 15
MIN_RESIDUALS = 100


@dataclass(frozen=True)
class Parameter:
    """One estimated rig parameter, in its display unit (degrees, metres, seconds...)."""

    name: str
    unit: str
    prior: float
    value: float
    prior_sigma: float
    sigma: float
    tolerance: float     # what a calibration must reach to be of use (the report's bar)
    note: str = ""

    @property
    def observable(self) -> bool:
        """The survey pins it to within its tolerance at 3 sigma: the value is the survey's, not the
        prior's. Three, not two: the cues' models are not exact (a planar trajectory does not know the
        car's pitch on a ramp), and over 30 simulated surveys 2 sigma called biased values observable."""
        return bool(np.isfinite(self.sigma) and 3.0 * self.sigma <= self.tolerance)

    @property
    def change(self) -> float:
        return self.value - self.prior

    def row(self) -> dict:
        return {"name": self.name, "unit": self.unit, "prior": self.prior, "value": self.value,
                "sigma": self.sigma, "prior_sigma": self.prior_sigma, "tolerance": self.tolerance,
                "observable": self.observable, "note": self.note}


@dataclass(frozen=True)
class Fit:
    x: np.ndarray          # the change from the prior, in solver units
    cov: np.ndarray
    sigma_data: tuple[float, ...]   # each cue's robust residual sigma
    counts: tuple[int, ...]         # residuals per cue with weight


def huber_weights(z: np.ndarray) -> np.ndarray:
    a = np.abs(z)
    return np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-12))


def robust_sigma(r: np.ndarray, floor: float) -> float:
    if len(r) == 0:
        return np.inf
    return max(1.4826 * float(np.median(np.abs(r - np.median(r)))), floor)


def fit_map(cues: Callable[[np.ndarray], list[np.ndarray]], blocks: list[np.ndarray], prior_sigma: np.ndarray,
            floors: tuple[float, ...], iterations: int = 6, steps: np.ndarray | None = None,
            start: np.ndarray | None = None, min_residuals: int = MIN_RESIDUALS,
            shared: tuple[float, ...] | None = None) -> Fit:
    """The change x from the prior minimising robust data cost + |x / prior_sigma|^2, from `start`.

    `cues(x)` gives each cue's residuals (metres, any sign); `blocks[c]` labels each residual of cue
    c with the group it may share errors with; `floors` bound each cue's sigma from below (its noise).
    """
    n = len(prior_sigma)
    # A cue seen in a handful of places is not evidence of a rig error (a sandwich over few blocks
    # is far too confident): it takes part only with enough independent blocks.
    usable = [len(np.unique(b)) >= MIN_BLOCKS and len(b) >= min_residuals for b in blocks]
    inner = cues
    cues = lambda x: [r if u else r[:0] for r, u in zip(inner(x), usable)]  # noqa: E731
    blocks = [b if u else b[:0] for b, u in zip(blocks, usable)]
    x = np.zeros(n) if start is None else np.asarray(start, dtype=np.float64).copy()
    steps = np.asarray(steps if steps is not None else prior_sigma * 1e-3, dtype=np.float64)
    info_prior = np.diag(1.0 / prior_sigma ** 2)
    for _ in range(iterations):
        res = cues(x)
        sig = [robust_sigma(r, f) for r, f in zip(res, floors)]
        jac = _jacobians(cues, x, steps, res)
        h = info_prior.copy()
        g = x / prior_sigma ** 2
        for r, j, s in zip(res, jac, sig):
            if len(r) == 0:
                continue
            w = huber_weights(r / s) / s ** 2
            h += j.T @ (w[:, None] * j)
            g += j.T @ (w * r)
        dx = -np.linalg.solve(h, g)
        # A step of at most one prior sigma per parameter: the cues are linearised about x, and a long
        # step along a direction they barely see (pitch against height on level ground) is not theirs.
        dx *= min(1.0, 1.0 / max(float(np.max(np.abs(dx) / prior_sigma)), 1e-12))
        x = x + dx
        if np.all(np.abs(dx) < steps):
            break
    res = cues(x)
    sig = [robust_sigma(r, f) for r, f in zip(res, floors)]
    jac = _jacobians(cues, x, steps, res)
    h = info_prior.copy()
    meat = info_prior.copy()
    counts = []
    for c, (r, j, s, b) in enumerate(zip(res, jac, sig, blocks)):
        if len(r) == 0:
            counts.append(0)
            continue
        w = huber_weights(r / s) / s ** 2
        h += j.T @ (w[:, None] * j)
        # Cluster-robust meat: the scores summed per block, so errors shared within a block count once.
        score = j * (w * r)[:, None]
        _, inv = np.unique(b, return_inverse=True)
        per_block = np.zeros((inv.max() + 1, n))
        np.add.at(per_block, inv, score)
        g = len(per_block)
        meat += per_block.T @ per_block * (g / max(g - 1, 1))   # CR1: the small-sample correction
        if shared is not None and shared[c]:
            lever = np.zeros((g, n))
            np.add.at(lever, inv, j * w[:, None])
            meat += lever.T @ lever * shared[c] ** 2
        counts.append(int(len(r)))
    h_inv = np.linalg.inv(h)
    cov = h_inv @ meat @ h_inv
    return Fit(x, cov, tuple(sig), tuple(counts))


def _jacobians(cues: Callable[[np.ndarray], list[np.ndarray]], x: np.ndarray, steps: np.ndarray,
               res: list[np.ndarray]) -> list[np.ndarray]:
    """Central differences, per cue (the residual sets are fixed between calls: same length)."""
    cols: list[list[np.ndarray]] = [[] for _ in res]
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = steps[k]
        plus, minus = cues(x + e), cues(x - e)
        for c in range(len(res)):
            cols[c].append((plus[c] - minus[c]) / (2 * steps[k]))
    return [np.column_stack(c) if len(r) else np.zeros((0, len(x))) for c, r in zip(cols, res)]
