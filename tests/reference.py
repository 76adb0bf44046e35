"""Independent reference computations for the tests (no code shared with vsplan)."""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np


@cache
def _subsets(m: int) -> tuple[np.ndarray, ...]:
    return tuple(np.array(list(itertools.combinations(range(m), k))) for k in (1, 2, 3))


def exact_projection(
    G: np.ndarray, h: np.ndarray, t_hat: np.ndarray, tol: float = 1e-10
) -> np.ndarray | None:
    """``argmin ||t - t_hat||  s.t.  G t <= h`` in 3 variables by enumerating active sets.

    The solution is the projection of ``t_hat`` onto the affine hull of its active face, which
    is given by at most 3 linearly independent rows; so it is the nearest feasible point among the
    projections onto every set of 1, 2 or 3 rows (and ``t_hat`` itself). ``None`` if infeasible.
    """
    candidates = [t_hat[None, :]]
    for S in _subsets(len(h)):
        A, b = G[S], h[S]
        AAt = A @ A.transpose(0, 2, 1)
        ok = np.abs(np.linalg.det(AAt)) > 1e-12
        A, b, AAt = A[ok], b[ok], AAt[ok]
        lam = np.linalg.solve(AAt, (A @ t_hat - b)[..., None])[..., 0]
        candidates.append(t_hat - np.einsum("kij,ki->kj", A, lam))
    C = np.concatenate(candidates)
    feasible = np.all(C @ G.T - h <= tol, axis=1)
    if not feasible.any():
        return None
    C = C[feasible]
    return C[np.argmin(np.linalg.norm(C - t_hat, axis=1))]


def rotation_about(axis, angle: float) -> np.ndarray:
    """Rotation matrix by the textbook Rodrigues formula, for a unit ``axis``."""
    x, y, z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    c, s = np.cos(angle), np.sin(angle)
    C = 1 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def expm(A: np.ndarray, terms: int = 40) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series."""
    k = max(0, int(np.ceil(np.log2(max(np.linalg.norm(A, 1), 1e-300)))) + 1)
    B = A / 2.0**k
    out, term = np.eye(len(A)), np.eye(len(A))
    for n in range(1, terms):
        term = term @ B / n
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def naive_segment_violations(
    problem, sig, t_wp, tol_px: float = 0.02, px_per_sample: float = 0.25, count_points=None
) -> np.ndarray:
    """The planner's dense check the plain way, for comparison: every row of every point at every
    sample, poses from matrix exponentials (the straight path's rotation ``R_* exp((1 - s) w0)``),
    samples so that no point of the target (or of ``count_points``) moves more than
    ``px_per_sample`` (at least 4)."""
    from vsplan.constraints import stack_residuals
    from vsplan.rotations import exp_so3

    st, cam, M = problem.straight, problem.camera, problem.points_w

    def poses(s):
        R = st.T_wc_desired.R @ exp_so3((1.0 - s)[:, None] * st.P0[3:])
        t = np.stack([np.interp(s, sig, t_wp[:, j]) for j in range(3)], axis=-1)
        return R, t

    R_wp, _ = poses(sig)
    uv, _ = cam.project_batch(M if count_points is None else count_points, R_wp, t_wp)
    motion = np.linalg.norm(np.diff(uv, axis=0), axis=-1).max(axis=-1)
    n = np.clip(np.ceil(motion / px_per_sample), 4, 10_000).astype(int)
    out = []
    res_wp = stack_residuals(problem.constraints(sig), R_wp, t_wp)
    for j in range(len(sig) - 1):
        lam = np.arange(1, n[j] + 1) / (n[j] + 1)
        s = sig[j] + lam * (sig[j + 1] - sig[j])
        R, t = poses(s)
        allowed = np.maximum(0.0, (1.0 - lam)[:, None] * res_wp[j] + lam[:, None] * res_wp[j + 1])
        res = stack_residuals(problem.constraints(s), R, t)
        _, Z = cam.project_batch(M, R, t)
        tol = tol_px * np.maximum(Z.min(axis=1), 0.0) / max(cam.fx, cam.fy)
        excess = (res - allowed).max(axis=1) - tol
        if excess.max() > 0.0:
            out.append(s[np.argmax(excess)])
    return np.array(out)
