"""A 2D pose graph over keyframes, solved by robust sparse least squares (scipy).

Nodes are keyframe poses (x, y, theta); with GPS, three more unknowns place the local frame on
the tangent plane (gamma, east, north), so fixes pull on the shape of the drive and not only on
its placement. Edges are relative poses (scan matching between consecutive keyframes, wheel
odometry, loop closures), each with its own sigmas. Every residual is whitened and goes through
a soft-L1 loss, so a wrong loop closure or a GPS multipath jump costs linearly, not squared.
scipy's least_squares with a sparse Jacobian pattern is the solver: a factor-graph library
(g2o, GTSAM) would be faster on big graphs but neither ships wheels for this platform's Python
(see the env package list), and a campus graph has a few thousand nodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Edge:
    """Pose j seen from pose i: (dx, dy, dtheta) in i's frame, with standard deviations."""

    i: int
    j: int
    d: tuple[float, float, float]
    sigma: tuple[float, float, float]
    kind: str  # "match", "odometry", "loop"


@dataclass(frozen=True)
class GpsPriors:
    """Fixes on the tangent plane, each tied to the antenna between keyframes k and k+1."""

    k: np.ndarray          # (M,) keyframe index before the fix
    frac: np.ndarray       # (M,) where between k and k+1, in [0, 1]
    en_m: np.ndarray       # (M, 2) east, north of the fix
    sigma_m: float
    lever_arm_m: np.ndarray  # antenna in base_link (x, y)


@dataclass(frozen=True)
class GraphResult:
    poses: np.ndarray        # (K, 3)
    frame: np.ndarray | None  # (gamma rad, east, north) of the local frame, with GPS
    edge_cost: np.ndarray    # per edge, whitened residual norm after the fit
    gps_residual_m: np.ndarray
    edges: list[Edge]         # those kept (loop closures past the gate are dropped)


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose(s) b in the frame of pose(s) a."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap(b[..., 2] - a[..., 2])], axis=-1)


def compose(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([a[..., 0] + c * d[..., 0] - s * d[..., 1], a[..., 1] + s * d[..., 0] + c * d[..., 1],
                     a[..., 2] + d[..., 2]], axis=-1)


def antenna_track(poses: np.ndarray, g: GpsPriors) -> np.ndarray:
    a, b = poses[g.k], poses[np.minimum(g.k + 1, len(poses) - 1)]
    f = g.frac[:, None]
    xy = a[:, :2] * (1 - f) + b[:, :2] * f
    th = a[:, 2] + wrap(b[:, 2] - a[:, 2]) * g.frac
    c, s = np.cos(th), np.sin(th)
    lx, ly = g.lever_arm_m[0], g.lever_arm_m[1]
    return xy + np.column_stack([c * lx - s * ly, s * lx + c * ly])


def initial_frame(poses: np.ndarray, g: GpsPriors) -> np.ndarray:
    """Least-squares rotation and offset of the antenna track onto the fixes (Kabsch)."""
    a = antenna_track(poses, g)
    ca, cb = a.mean(axis=0), g.en_m.mean(axis=0)
    h = (a - ca).T @ (g.en_m - cb)
    gamma = np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = np.cos(gamma), np.sin(gamma)
    t = cb - np.array([[c, -s], [s, c]]) @ ca
    return np.array([gamma, t[0], t[1]])


def gate_loops(poses0: np.ndarray, edges: list[Edge], xy_per_m: float = 0.05, rad_per_m: float = 0.01) -> list[Edge]:
    """Drop loop closures that disagree with the chain by more than its drift could explain.

    A robust loss alone does not do it: soft-L1 still pulls with constant force (a 3 m wrong
    closure bent a test square by 0.6 m), and a redescending loss (Cauchy) also ignores a right
    closure that starts 50 sigma away. Drift grows with the path between the two poses.
    """
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses0[:, :2], axis=0).T))])
    kept = []
    for e in edges:
        if e.kind != "loop":
            kept.append(e)
            continue
        between = abs(path[e.j] - path[e.i])
        diff = relative(poses0[e.i], poses0[e.j]) - np.asarray(e.d)
        if np.hypot(diff[0], diff[1]) <= 0.3 + xy_per_m * between and abs(wrap(diff[2])) <= 0.1 + rad_per_m * between:
            kept.append(e)
    return kept


def gauss_newton(poses0: np.ndarray, edges: list[Edge], iterations: int = 15, f_scale: float = 1.0) -> GraphResult:
    """Relative-pose edges only: iteratively reweighted Gauss-Newton with analytic Jacobians and a
    sparse Cholesky-like solve (scipy's splu), the same soft-L1 loss as the general path.

    scipy's least_squares spends its time in LSMR iterations on this structure (2.3 s for the
    plaza's 490 keyframes); the normal equations of a pose chain are banded plus a few loops and
    factorise in milliseconds.
    """
    from scipy.sparse import coo_matrix, identity
    from scipy.sparse.linalg import splu

    k = len(poses0)
    ei = np.array([e.i for e in edges], dtype=np.int64)
    ej = np.array([e.j for e in edges], dtype=np.int64)
    ed = np.array([e.d for e in edges], dtype=np.float64)
    w_sigma = 1.0 / np.array([e.sigma for e in edges], dtype=np.float64)
    poses = poses0.astype(np.float64).copy()
    m = len(edges)
    rows = np.broadcast_to((3 * np.arange(m))[:, None, None] + np.arange(3)[None, :, None], (m, 3, 6))
    for _ in range(iterations):
        a, b = poses[ei], poses[ej]
        c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
        dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
        r = np.column_stack([c * dx + s * dy - ed[:, 0], -s * dx + c * dy - ed[:, 1], wrap(b[:, 2] - a[:, 2] - ed[:, 2])])
        z = r * w_sigma
        w = 1.0 / np.sqrt(1.0 + (z / f_scale) ** 2)  # soft-L1: rho'(z^2), residuals past f_scale sigmas cost linearly
        # d r / d (xi_i, xi_j), per edge: 3 x 6
        jac = np.zeros((m, 3, 6))
        jac[:, 0, 0], jac[:, 0, 1], jac[:, 0, 2] = -c, -s, -s * dx + c * dy
        jac[:, 1, 0], jac[:, 1, 1], jac[:, 1, 2] = s, -c, -c * dx - s * dy
        jac[:, 2, 2] = -1.0
        jac[:, 0, 3], jac[:, 0, 4] = c, s
        jac[:, 1, 3], jac[:, 1, 4] = -s, c
        jac[:, 2, 5] = 1.0
        jac *= (w_sigma * np.sqrt(w))[:, :, None]
        zw = z * np.sqrt(w)
        cols = np.concatenate([3 * ei[:, None] + np.arange(3), 3 * ej[:, None] + np.arange(3)], axis=1)  # m x 6
        cols = np.broadcast_to(cols[:, None, :], (m, 3, 6))
        J = coo_matrix((jac.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * m, 3 * k)).tocsc()
        J = J[:, 3:]  # node 0 is the frame's anchor
        delta = splu((J.T @ J).tocsc() + 1e-9 * identity(3 * k - 3, format="csc")).solve(-(J.T @ zw.ravel()))
        poses[1:] += delta.reshape(-1, 3)
        if np.abs(delta).max() < 1e-6:
            break
    a, b = poses[ei], poses[ej]
    r = relative(a, b) - ed
    r[:, 2] = wrap(r[:, 2])
    return GraphResult(poses, None, np.linalg.norm(r * w_sigma, axis=1), np.zeros(0), edges)


def optimise(poses0: np.ndarray, edges: list[Edge], gps: GpsPriors | None = None, max_nfev: int = 50,
             loss: str = "soft_l1") -> GraphResult:
    """Keyframe poses that best agree with all edges (and fixes); node 0 stays where it is.

    Loop closures outside the chain's drift are dropped first (gate_loops); `edge_cost` and the
    returned edges are those kept.
    """
    edges = gate_loops(poses0, edges)
    if gps is None and loss == "soft_l1" and edges:
        return gauss_newton(poses0, edges)
    # imported here: scipy.optimize takes 0.4 s to import, and most surveys never need it
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    k = len(poses0)
    ei = np.array([e.i for e in edges], dtype=np.int64)
    ej = np.array([e.j for e in edges], dtype=np.int64)
    ed = np.array([e.d for e in edges], dtype=np.float64).reshape(-1, 3)
    inv_sigma = 1.0 / np.array([e.sigma for e in edges], dtype=np.float64).reshape(-1, 3)
    n_gps = 0 if gps is None else len(gps.k)
    n_par = 3 * k + (3 if gps is not None else 0)
    anchor = poses0[0].copy()

    def unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        return p[:3 * k].reshape(k, 3), (p[3 * k:] if gps is not None else None)

    def residuals(p: np.ndarray) -> np.ndarray:
        poses, frame = unpack(p)
        r_edges = relative(poses[ei], poses[ej]) - ed
        r_edges[:, 2] = wrap(r_edges[:, 2])
        out = [(r_edges * inv_sigma).ravel(), (poses[0] - anchor) * 1e3]
        if gps is not None:
            c, s = np.cos(frame[0]), np.sin(frame[0])
            a = antenna_track(poses, gps)
            pred = np.column_stack([c * a[:, 0] - s * a[:, 1] + frame[1], s * a[:, 0] + c * a[:, 1] + frame[2]])
            out.append(((pred - gps.en_m) / gps.sigma_m).ravel())
        return np.concatenate(out)

    n_res = 3 * len(edges) + 3 + 2 * n_gps
    pattern = lil_matrix((n_res, n_par), dtype=np.int8)
    for m in range(len(edges)):
        for node in (ei[m], ej[m]):
            pattern[3 * m:3 * m + 3, 3 * node:3 * node + 3] = 1
    pattern[3 * len(edges):3 * len(edges) + 3, 0:3] = 1
    if gps is not None:
        base = 3 * len(edges) + 3
        for m in range(n_gps):
            for node in (gps.k[m], min(gps.k[m] + 1, k - 1)):
                pattern[base + 2 * m:base + 2 * m + 2, 3 * node:3 * node + 3] = 1
            pattern[base + 2 * m:base + 2 * m + 2, 3 * k:3 * k + 3] = 1
    x0 = poses0.ravel().copy()
    if gps is not None:
        x0 = np.concatenate([x0, initial_frame(poses0, gps)])
    sol = least_squares(residuals, x0, jac_sparsity=pattern.tocsr(), method="trf", loss=loss, f_scale=1.0,
                        x_scale="jac", max_nfev=max_nfev)
    poses, frame = unpack(sol.x)
    r = residuals(sol.x)
    edge_cost = np.linalg.norm(r[:3 * len(edges)].reshape(-1, 3), axis=1) if edges else np.zeros(0)
    gres = np.linalg.norm(r[3 * len(edges) + 3:].reshape(-1, 2), axis=1) * gps.sigma_m if gps is not None else np.zeros(0)
    return GraphResult(poses.copy(), None if frame is None else frame.copy(), edge_cost, gres, edges)
