"""Figures (optional extra ``plots``: matplotlib): the paper's Fig. 7, runs, benchmark summaries.

:func:`fig7` draws, for a plan, (a) the camera path in 3D, straight against planned, (b) the
image trajectories of the straight path with the margin box and (c) those of the planned path,
the desired positions marked "+" as in the paper. :func:`run_figure` draws episode logs
(``vsplan run --log``), overlaid: the image-plane trajectories, the camera path in 3D with
camera frustums, the feature error and the twist against time. :func:`bench_figure` draws a
benchmark's success rate and median path ratio per controller. Points have the colours of
their markers (:func:`vsplan.colors.marker_colors`), as in videos.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vsplan.colors import marker_colors
from vsplan.errors import DependencyError
from vsplan.io import atomic_write, check_suffix
from vsplan.planning.result import Plan

__all__ = [
    "bench_figure",
    "fig7",
    "fig7_figure",
    "require_matplotlib",
    "run_figure",
    "run_figure_axes",
    "run_labels",
]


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


#: The files a figure can be written as, by suffix (the format follows it).
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def _save(fig, path: str | Path) -> None:
    """``fig`` written to ``path`` in the format of its suffix (one of :data:`FIGURE_SUFFIXES`)."""
    kind = check_suffix(path, "figure", FIGURE_SUFFIXES, "the figure's format follows it").suffix.lower()[1:]

    def write(f) -> None:
        fig.savefig(f, format=kind, dpi=120, bbox_inches="tight")  # no label cut off

    atomic_write(path, write)


def fig7(plan: Plan, path: str | Path, *, title: str = "") -> None:
    """Fig. 7 of the paper for ``plan``, written to ``path`` (PNG, PDF or SVG by its suffix)."""
    plt = _pyplot()
    fig = fig7_figure(plan, title=title)
    _save(fig, path)
    plt.close(fig)


def fig7_figure(plan: Plan, *, title: str = ""):
    """The matplotlib figure of :func:`fig7`: axes (a) camera paths in 3D, (b) and (c) the image
    trajectories of the straight and the planned path (one line per point, "+" at the desired
    image, the image border and the margin box)."""
    plt = _pyplot()
    from matplotlib.lines import Line2D

    problem = plan.problem
    cam, s = problem.camera, problem.settings
    colours = marker_colors(len(problem.points_w)) / 255.0
    sigma = np.linspace(0.0, 1.0, 600)
    fig = plt.figure(figsize=(16, 5.6))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    seen = [problem.points_w]
    for planned, colour, label in ((False, "0.5", "straight"), (True, "tab:blue", "planned")):
        _, t = plan.poses(sigma, planned)
        ax.plot(*t.T, color=colour, label=label, linewidth=2 if planned else 1.5)
        seen.append(t)
    ax.scatter(*problem.points_w.T, c=colours, s=25, depthshade=False, label="target points")
    ax.scatter(*problem.T_wc_initial.t, color="tab:green", s=40, label="initial camera")
    ax.scatter(*problem.T_wc_desired.t, color="tab:red", s=40, label="desired camera")
    _equal_3d(ax, np.vstack(seen))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("(a) camera path (equal scales)")
    ax.legend(loc="upper left", fontsize=8)
    uv_star, _ = cam.project(problem.points_w, problem.T_wc_desired)
    tracks = {}
    for planned in (False, True):
        R, t = plan.poses(sigma, planned)
        uv, Z = cam.project_batch(problem.points_w, R, t)
        tracks[planned] = np.where((Z > 0)[..., None], uv, np.nan)
    every = np.vstack(
        [tracks[False].reshape(-1, 2), tracks[True].reshape(-1, 2), [[0, 0], [cam.width, cam.height]]]
    )
    lo, hi = np.nanmin(every, axis=0), np.nanmax(every, axis=0)
    pad = 0.05 * float((hi - lo).max())
    for k, (planned, name) in enumerate(((False, "(b) straight path"), (True, "(c) planned path")), start=2):
        ax = fig.add_subplot(1, 3, k)
        uv = tracks[planned]
        for n, colour in enumerate(colours):
            ax.plot(uv[:, n, 0], uv[:, n, 1], color=colour, linewidth=1.6, label=f"point {n}")
            ax.plot(*uv[0, n], "o", color=colour, mfc="none", ms=7)
        ax.plot(*uv_star.T, "k+", markersize=11, ls="none", label="desired")
        ax.add_patch(plt.Rectangle((0, 0), cam.width, cam.height, fill=False, color="k"))
        ax.add_patch(
            plt.Rectangle(
                (s.margin_u_px, s.margin_v_px), cam.width - 2 * s.margin_u_px, cam.height - 2 * s.margin_v_px,
                fill=False, color="tab:orange", linestyle="--",
            )
        )  # fmt: skip
        ax.set_xlim(lo[0] - pad, hi[0] + pad)  # every curve inside, the same in (b) and (c)
        ax.set_ylim(hi[1] + pad, lo[1] - pad)
        ax.set_aspect("equal")
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
        ax.set_title(name)
    handles = [Line2D([], [], color=c, lw=2, label=f"point {n}") for n, c in enumerate(colours)]
    handles += [
        Line2D([], [], color="k", marker="o", mfc="none", ls="none", label="start"),
        Line2D([], [], color="k", marker="+", ls="none", ms=10, label="desired image"),
        Line2D([], [], color="k", label="image border"),
        Line2D([], [], color="tab:orange", ls="--", label=f"margin ({s.margin_u_px:g} px)"),
    ]
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _equal_3d(ax, points: np.ndarray) -> None:
    """Limits of the 3D axes ``ax`` as a cube around ``points`` (M, 3): equal scales."""
    centre, half = points.mean(axis=0), 0.55 * float(np.ptp(points, axis=0).max())
    ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half))
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


#: The line style of each log of a run figure, in order (then again).
LOG_STYLES = ("-", "--", ":", "-.")
#: Camera frustums drawn along each camera path.
FRUSTUMS = 5


def _steps(log: dict) -> dict[str, np.ndarray]:
    """A log's steps as arrays: ``t`` (S,), ``uv`` (S, N, 2) detected (NaN where not),
    ``uv_desired`` (S, N, 2), ``velocity`` (S, 6), ``position`` (S, 3), ``rotvec`` (S, 3)."""
    steps = log["steps"]
    n = len(log["uv_star"])
    nan = [np.nan, np.nan]
    return {
        "t": np.array([s["t"] for s in steps], dtype=float),
        "uv": np.array(
            [[p if p is not None else nan for p in s["uv_detected"]] for s in steps], float
        ).reshape(-1, n, 2),
        "uv_desired": np.array([s["uv_desired"] for s in steps], dtype=float).reshape(-1, n, 2),
        "velocity": np.array([s["velocity"] for s in steps], dtype=float).reshape(-1, 6),
        "position": np.array([s["camera"]["position"] for s in steps], dtype=float).reshape(-1, 3),
        "rotvec": np.array([s["camera"]["rotvec"] for s in steps], dtype=float).reshape(-1, 3),
    }


def feature_error(log: dict) -> np.ndarray:
    """``|s - s*|`` [px] (S,) of every step: the norm over all points of the detected features
    minus the final desired ones (``uv_star``); NaN where a point was not detected."""
    uv = _steps(log)["uv"]
    return np.linalg.norm((uv - np.asarray(log["uv_star"], float)).reshape(len(uv), -1), axis=1)


def _frustum(camera: dict, position: np.ndarray, rotvec: np.ndarray, depth: float) -> np.ndarray:
    """The 8 segments (8, 2, 3) of a camera's frustum to ``depth`` [m]: centre to the image's
    corners (:meth:`vsplan.camera.Camera.frustum`) and the corners' rectangle."""
    from vsplan.camera import Camera
    from vsplan.poses import Pose
    from vsplan.rotations import exp_so3

    cam = Camera(**{k: camera[k] for k in ("width", "height", "fx", "fy", "cx", "cy", "skew") if k in camera})
    world = cam.frustum(Pose(exp_so3(rotvec), position), depth)
    spokes = [(position, c) for c in world]
    rim = [(world[k], world[(k + 1) % 4]) for k in range(4)]
    return np.array(spokes + rim)


def run_labels(logs: Sequence[dict], names: Sequence[str] | None = None) -> list[str]:
    """One label per log, each its own: the controller, and where controllers repeat what tells
    those runs apart: their scenarios, else ``names`` (e.g. the logs' file stems), else their
    order (``planned #2``)."""
    base = [log.get("controller", f"log {k}") for k, log in enumerate(logs)]
    labels = []
    for k, who in enumerate(base):
        same = [j for j, c in enumerate(base) if c == who]
        scenarios = [logs[j].get("scenario") for j in same]
        if len(same) == 1:
            labels.append(who)
        elif None not in scenarios and len(set(scenarios)) == len(same):
            labels.append(f"{who} ({logs[k]['scenario']})")
        elif names is not None and len({names[j] for j in same}) == len(same):
            labels.append(f"{who} ({names[k]})")
        else:
            labels.append(f"{who} #{same.index(k) + 1}")
    return labels


def run_figure_axes(logs: Sequence[dict], *, title: str = "", labels: Sequence[str] | None = None):
    """The matplotlib figure of :func:`run_figure` and its axes ``{"image", "path", "error",
    "linear", "angular"}``; the lines carry labels (``"<who> point k"``, ``"<who> desired point
    k"``, ``"<who>"``, ``"<who> vx"``, ...; ``who`` from ``labels``, default :func:`run_labels`)
    for whoever checks them."""
    plt = _pyplot()
    labels = run_labels(logs) if labels is None else labels
    from matplotlib.gridspec import GridSpec
    from matplotlib.lines import Line2D

    first = logs[0]
    cam = first["camera"]
    colours = marker_colors(len(first["uv_star"])) / 255.0
    fig = plt.figure(figsize=(17, 8.5))
    grid = GridSpec(3, 3, figure=fig, width_ratios=(1.0, 1.0, 1.1))
    ax = {
        "image": fig.add_subplot(grid[:, 0]),
        "path": fig.add_subplot(grid[:, 1], projection="3d"),
        "error": fig.add_subplot(grid[0, 2]),
        "linear": fig.add_subplot(grid[1, 2]),
        "angular": fig.add_subplot(grid[2, 2]),
    }
    extent = [np.asarray(first["target_points_world"], float)]
    for k, log in enumerate(logs):
        style, who = LOG_STYLES[k % len(LOG_STYLES)], labels[k]
        tint = f"C{k % 10}"
        d = _steps(log)
        for n, colour in enumerate(colours):
            ax["image"].plot(
                *d["uv_desired"][:, n].T,
                style,
                color=colour,
                alpha=0.35,
                lw=1,
                label=f"{who} desired point {n}",
            )
            ax["image"].plot(*d["uv"][:, n].T, style, color=colour, lw=1.6, label=f"{who} point {n}")
            ax["image"].plot(*d["uv"][0, n], "o", color=colour, ms=6, mfc="none")
        ax["path"].plot(*d["position"].T, style, color=tint, lw=1.8, label=who)
        depth = 0.12 * max(float(np.ptp(d["position"], axis=0).max()), 0.1)
        for i in np.linspace(0, len(d["t"]) - 1, FRUSTUMS).round().astype(int):
            for a, b in _frustum(cam, d["position"][i], d["rotvec"][i], depth):
                ax["path"].plot(*np.array([a, b]).T, color=tint, lw=0.8, alpha=0.7)
                extent.append(np.array([a, b]))
        extent.append(d["position"])
        ax["error"].semilogy(d["t"], feature_error(log), style, color=tint, label=who)
        for j, name in enumerate(("vx", "vy", "vz", "wx", "wy", "wz")):
            panel = ax["linear"] if j < 3 else ax["angular"]
            panel.plot(d["t"], d["velocity"][:, j], style, color=f"C{j % 3}", lw=1.2, label=f"{who} {name}")
    uv_star = np.asarray(first["uv_star"], float)
    ax["image"].plot(*uv_star.T, "+", color="k", ms=12, mew=1.5, ls="none", label="goal")
    margin = float(first["margin_px"])
    w, h = cam["width"], cam["height"]
    ax["image"].add_patch(plt.Rectangle((0, 0), w, h, fill=False, color="k"))
    ax["image"].add_patch(
        plt.Rectangle(
            (margin, margin), w - 2 * margin, h - 2 * margin, fill=False, color="tab:orange", ls="--"
        )
    )
    pad = 0.06 * max(w, h)
    ax["image"].set_xlim(-pad, w + pad)
    ax["image"].set_ylim(h + pad, -pad)
    ax["image"].set_aspect("equal")
    ax["image"].set(xlabel="u [px]", ylabel="v [px]", title="image plane: detected (thick), desired (thin)")
    handles = [Line2D([], [], color=c, lw=2, label=f"point {n}") for n, c in enumerate(colours)]
    handles += [
        Line2D([], [], color="k", ls=LOG_STYLES[k % 4], label=label) for k, label in enumerate(labels)
    ]
    handles += [
        Line2D([], [], color="k", marker="o", mfc="none", ls="none", label="start"),
        Line2D([], [], color="k", marker="+", ls="none", ms=10, label="goal (desired image)"),
        Line2D([], [], color="tab:orange", ls="--", label=f"margin ({margin:g} px)"),
    ]
    ax["image"].legend(handles=handles, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3)
    points = np.asarray(first["target_points_world"], float)
    ax["path"].scatter(*points.T, c=colours, s=30, depthshade=False)
    _equal_3d(ax["path"], np.vstack([e.reshape(-1, 3) for e in extent]))
    ax["path"].set(
        xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="camera path, frustums, target (equal scales)"
    )
    ax["path"].legend(fontsize=8, loc="upper left")
    ax["error"].set(ylabel="|s - s*| [px]", title="feature error (all points, to the desired image)")
    ax["error"].legend(fontsize=8)
    ax["linear"].set(ylabel="v [m/s]")
    ax["angular"].set(ylabel="w [rad/s]", xlabel="t [s]")
    for name, labels in (("linear", ("vx", "vy", "vz")), ("angular", ("wx", "wy", "wz"))):
        ax[name].axhline(0.0, color="0.6", lw=0.6)
        comps = [Line2D([], [], color=f"C{j}", label=lab) for j, lab in enumerate(labels)]
        ax[name].legend(handles=comps, fontsize=8, ncol=3, loc="upper right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, ax


def run_figure(
    logs: Sequence[dict], path: str | Path, *, title: str = "", labels: Sequence[str] | None = None
) -> None:
    """The episodes of ``logs`` (``vsplan run --log`` documents), overlaid, written to ``path``
    (PNG, PDF or SVG by its suffix); ``labels`` name them (default :func:`run_labels`)."""
    plt = _pyplot()
    fig, _ = run_figure_axes(logs, title=title, labels=labels)
    _save(fig, path)
    plt.close(fig)


def bench_figure(summary: dict, path: str | Path) -> None:
    """Success rate and median path ratio per controller of a benchmark summary, written to
    ``path`` (PNG, PDF or SVG by its suffix)."""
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
