"""Figures (optional extra ``plots``: matplotlib): the paper's Fig. 7 and benchmark summaries.

:func:`fig7` draws, for a plan, (a) the camera path in 3D, straight against planned, (b) the
image trajectories of the straight path with the margin box and (c) those of the planned path,
the desired positions marked "+" as in the paper. :func:`bench_figure` draws a benchmark's
success rate and median path ratio per controller.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vsplan.errors import DependencyError
from vsplan.io import atomic_write
from vsplan.plan import Plan

__all__ = ["bench_figure", "fig7", "fig7_figure", "require_matplotlib"]


def require_matplotlib() -> None:
    """Load matplotlib's pyplot with the headless Agg backend, or raise :class:`DependencyError`
    when matplotlib (the extra ``plots``) is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot
    except ImportError:
        raise DependencyError('matplotlib is not installed: pip install -e ".[plots]"') from None


def _pyplot():
    require_matplotlib()
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> None:
    def write(f) -> None:
        fig.savefig(f, format="png", dpi=120)

    atomic_write(path, write)


def fig7(plan: Plan, path: str | Path, *, title: str = "") -> None:
    """Fig. 7 of the paper for ``plan``, written as a PNG to ``path``."""
    plt = _pyplot()
    fig = fig7_figure(plan, title=title)
    _save(fig, path)
    plt.close(fig)


def fig7_figure(plan: Plan, *, title: str = ""):
    """The matplotlib figure of :func:`fig7`: axes (a) camera paths in 3D, (b) and (c) the image
    trajectories of the straight and the planned path (one line per point, "+" at the desired
    image, the image border and the margin box)."""
    plt = _pyplot()
    problem = plan.problem
    cam, s = problem.camera, problem.settings
    sigma = np.linspace(0.0, 1.0, 600)
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    for planned, colour, label in ((False, "0.5", "straight"), (True, "tab:blue", "planned")):
        _, t = plan.poses(sigma, planned)
        ax.plot(*t.T, color=colour, label=label, linewidth=2 if planned else 1.5)
    ax.scatter(*problem.points_w.T, color="k", s=12, label="target")
    ax.scatter(*problem.T_wc_initial.t, color="tab:green", s=30, label="initial")
    ax.scatter(*problem.T_wc_desired.t, color="tab:red", s=30, label="desired")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("(a) camera path")
    ax.legend(loc="upper left", fontsize=8)
    uv_star, _ = cam.project(problem.points_w, problem.T_wc_desired)
    for k, (planned, name) in enumerate(((False, "(b) straight path"), (True, "(c) planned path")), start=2):
        ax = fig.add_subplot(1, 3, k)
        R, t = plan.poses(sigma, planned)
        uv, Z = cam.project_batch(problem.points_w, R, t)
        uv = np.where((Z > 0)[..., None], uv, np.nan)
        for n in range(uv.shape[1]):
            ax.plot(uv[:, n, 0], uv[:, n, 1], linewidth=1.5)
            ax.plot(*uv_star[n], "k+", markersize=10)
        ax.add_patch(plt.Rectangle((0, 0), cam.width, cam.height, fill=False, color="k"))
        ax.add_patch(
            plt.Rectangle(
                (s.margin_u_px, s.margin_v_px), cam.width - 2 * s.margin_u_px, cam.height - 2 * s.margin_v_px,
                fill=False, color="tab:orange", linestyle="--",
            )
        )  # fmt: skip
        pad = 0.15 * max(cam.width, cam.height)
        ax.set_xlim(-pad, cam.width + pad)
        ax.set_ylim(cam.height + pad, -pad)
        ax.set_aspect("equal")
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
        ax.set_title(name)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def bench_figure(summary: dict, path: str | Path) -> None:
    """Success rate and median path ratio per controller of a benchmark summary, as a PNG."""
    plt = _pyplot()
    names = list(summary["controllers"])
    rates = [100 * summary["controllers"][n]["success_rate"] for n in names]
    ratios = [summary["controllers"][n]["median_path_ratio"] or np.nan for n in names]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.bar(names, rates, color="tab:blue")
    a.set_ylim(0, 105)
    a.set_ylabel("success rate [%]")
    a.set_title(f"success ({summary['episodes']} episodes, sensor {summary['sensor']})")
    for x, r in enumerate(rates):
        a.text(x, r + 1, f"{r:.0f} %", ha="center")
    b.bar(names, ratios, color="tab:gray")
    b.axhline(1.0, color="k", linewidth=0.8)
    finite = [r for r in ratios if np.isfinite(r)] or [1.0]
    b.set_ylim(min(0.95, min(finite) - 0.02), max(finite) + 0.03)
    for x, r in enumerate(ratios):
        if np.isfinite(r):
            b.text(x, r + 0.003, f"{r:.3f}", ha="center")
    b.set_ylabel("median camera path / straight line")
    b.set_title("path ratio (episodes that converged)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
