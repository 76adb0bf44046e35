"""The interface every controller implements, and what it is given.

A controller is built once per episode from a :class:`ControlSetup` (what is known before the
loop: the scenario, the controller's camera model, the taught desired features and pose) and
called once per control period with a :class:`ControlInput` (what was measured); it returns the
camera twist ``v`` (6,) [m/s, rad/s] in the camera frame (conventions of :mod:`vsplan.servo`),
which the loop saturates (``servo.max_linear_speed``, ``max_angular_speed``) and sends.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.errors import SolverError
from vsplan.poses import Pose
from vsplan.qp.dense import DenseQP, QPData
from vsplan.servo.interaction import image_velocity_t
from vsplan.settings.margins import Margins
from vsplan.settings.records import Scenario, ServoSettings

__all__ = [
    "ControlInput",
    "ControlSetup",
    "Controller",
    "ControllerSpec",
    "border_rate_rows",
    "margin_distances",
    "model_vertices",
    "online_margins",
    "reachable",
    "robust_rate_rows",
    "soft_rows",
    "solve_with_cuts",
    "speed_limits",
    "visibility_rows",
]


Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ControlSetup:
    """What a controller knows before the loop starts: its models, the taught view and the
    settings it needs (not the whole scenario; :meth:`from_scenario` makes it from one).

    ``camera``: the controller's model (the scenario's, or off by ``faults.calibration_error``);
    ``uv_star`` (N, 2) [px]: the features detected in the desired image; ``T_co_star``: the
    target's pose estimated there; ``servo``: the ``[servo]`` table (gain, period, speed limits);
    ``margins``: the image margins (:mod:`vsplan.settings.margins`; ``cbf`` and ``vpc`` keep the
    online ones); ``points_o`` (N, 3) [m]: the target's points in its own frame;
    ``marker_radius_m`` [m]: the markers' radius about them (0 for points);
    ``calibration_uncertainty``, ``depth_uncertainty``: the stated relative uncertainties of the
    intrinsics and the depths; ``noise_px`` [px]: the detector's pixel noise (one standard
    deviation); ``depth_error``: the fault ``faults.depth_error`` (the controller's depths off
    by this fraction); ``settings``: the controller's own table (its ``ControllerSpec.settings``), if it
    has one."""

    camera: Camera
    uv_star: Array
    T_co_star: Pose
    servo: ServoSettings
    margins: Margins
    points_o: Array
    marker_radius_m: float = 0.0
    calibration_uncertainty: float = 0.0
    depth_uncertainty: float = 0.0
    noise_px: float = 0.0
    depth_error: float = 0.0
    settings: Any = None

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, camera: Camera, uv_star: Array, T_co_star: Pose, settings: Any = None
    ) -> ControlSetup:
        """The setup of an episode of ``scenario`` (the controller's ``camera`` model, the taught
        ``uv_star`` and ``T_co_star``, the controller's own ``settings``)."""
        c, noise_px = scenario.constraints, scenario.sensor.noise_px
        return cls(
            camera, uv_star, T_co_star, scenario.servo, Margins.of(c, noise_px), scenario.target_points,
            scenario.marker_radius_m, c.calibration_uncertainty, c.depth_uncertainty, noise_px,
            scenario.faults.depth_error, settings,
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class ControlInput:
    """What a controller is given every control period.

    ``uv`` (N, 2) [px] are the measured features (filtered by the observer for the controllers
    that use one), ``Z`` (N,) [m] their depths from the pose estimate ``T_co`` (with
    ``faults.depth_error``); ``uv_s``, ``duv_s`` [px/s] (``None``: at rest) and ``Z_s`` are the
    desired features now: the trajectory's for the plan-tracking controllers, ``uv_star`` for the
    others."""

    t: float
    uv: Array
    Z: Array
    T_co: Pose
    uv_s: Array
    duv_s: Array | None
    Z_s: Array


class Controller(Protocol):
    """One control law behind the loop's single call."""

    def velocity(self, inp: ControlInput) -> Array:
        """The twist (6,) [m/s, rad/s] for this period, before the loop's saturation."""
        ...

    def stats(self) -> dict[str, float | int]:
        """Figures of the episode for its summary (empty when there are none)."""
        ...


@dataclass(frozen=True)
class ControllerSpec:
    """A controller's description, registered under the entry points ``vsplan.controllers``
    (:mod:`vsplan.controllers.registry`): its class and what the episode prepares for it.

    ``plan``: the trajectory it tracks (``"visibility"``: the paper's plan with the margins of
    the stated uncertainties, replanned in the loop with ``[planner] replan_period_s``;
    ``"straight"``: the uncorrected straight line; ``None``: it servoes to the taught features).
    ``observer``: it sees the features through :class:`vsplan.servo.FeatureObserver`.
    ``settings``: the frozen dataclass of its scenario table, named after the controller (every
    field with a default; read by :func:`vsplan.settings.fields.read_settings`), given to it as
    :attr:`ControlSetup.settings`; ``None`` for none (the built-ins' ``[cbf]`` and ``[vpc]`` are
    the scenario's own tables, read with the others)."""

    make: Callable[[ControlSetup], Controller]
    plan: str | None
    observer: bool
    description: str
    settings: type | None = None


def visibility_rows(camera: Camera, margin_u_px: float, margin_v_px: float) -> tuple[Array, Array]:
    """The field of view as rows on pixels: ``A (4, 2)``, ``b (4,)`` with ``A uv <= b`` exactly
    when ``uv`` is at least the margins [px] inside the image (left, right, top, bottom)."""
    A = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    b = np.array([-margin_u_px, camera.width - margin_u_px, -margin_v_px, camera.height - margin_v_px])
    return A, b


def speed_limits(setup: ControlSetup) -> Array:
    """The speed box (6,): ``max_linear_speed`` on each of ``v`` [m/s], ``max_angular_speed``
    on each of ``w`` [rad/s]."""
    servo = setup.servo
    return np.array([servo.max_linear_speed] * 3 + [servo.max_angular_speed] * 3)


def margin_distances(A: Array, b: Array, uv: Array) -> Array:
    """``h = b - A uv`` (..., N * 4) [px]: how far each feature ``uv`` (..., N, 2) is inside the
    margin of each border (rows of :func:`visibility_rows`), point by point."""
    return (b - uv @ A.T).reshape(*uv.shape[:-2], -1)


def online_margins(setup: ControlSetup, margin_px: float | None) -> tuple[float, float]:
    """The margins [px] (u, v) an online controller keeps: ``margin_px`` if its table sets one,
    else the online margins (:class:`vsplan.settings.margins.Margins`)."""
    return setup.margins.online_or(margin_px)


def soft_rows(G: Array, h: Array) -> tuple[Array, Array]:
    """The rows ``G x <= h`` (k, n) made soft with one shared slack ``delta >= 0``: each row
    scaled to a unit normal and relaxed by ``delta``, ``G_i x / |G_i| - delta <= h_i / |G_i|``;
    returns ``G`` (k, n + 1) and ``h`` (k,). ``delta`` is then in the units of ``x`` (the least
    distance by which every row is moved), the rows are well scaled for the solver, and a
    linear cost ``rho delta`` (an exact penalty) leaves ``delta = 0`` whenever the hard rows
    can be met and ``rho`` exceeds the sum of their multipliers."""
    norms = np.maximum(np.linalg.norm(G, axis=1), 1e-12)
    return np.hstack([G / norms[:, None], -np.ones((len(G), 1))]), h / norms


def model_vertices(setup: ControlSetup) -> tuple[Array, Array]:
    """The models of the image motion the stated uncertainties allow, as the vertices of their
    box: ``scale`` (V, 4), the true ``fx, fy, cx, cy`` over the controller's (each its own
    factor ``1 / (1 +- calibration_uncertainty)``, as :mod:`vsplan.planning.uncertainty`), and
    ``depth`` (D,), the true depths over the controller's (``1 / (1 +- depth_uncertainty)``):
    V D models; one, the controller's own, without uncertainty."""
    calibration, depth = setup.calibration_uncertainty, setup.depth_uncertainty
    if calibration == 0.0 and depth == 0.0:
        return np.ones((1, 4)), np.ones(1)
    k = np.array(list(itertools.product((-1.0, 1.0), repeat=4)))
    return 1.0 / (1.0 + calibration * k), 1.0 / (1.0 + depth * np.array([-1.0, 1.0]))


def border_rate_rows(camera: Camera, models: tuple[Array, Array], A: Array, uv: Array, Z: Array) -> Array:
    """How fast each measured feature ``uv`` (N, 2) [px] at the controller's depths ``Z`` (N,)
    approaches each border, per unit of camera twist, under every model of
    :func:`model_vertices` (``models``) of the controller's ``camera``: rows (V D N 4, 6)
    [px/s per (m/s, rad/s)], ordered (depth, K, point, border), ``A`` (4, 2) the border normals
    of :func:`visibility_rows` (``A uv_dot``). The rate is linear in the twist and, over the
    small box of the uncertainties, nearly affine in the model, so a bound on the rate that
    holds at every vertex holds for every model in the box."""
    scale, depth = models
    n, D = len(uv), len(depth)
    twists = np.tile(np.eye(6), (D, 1))  # (6 D, 6): the unit twists, once per depth
    u = np.broadcast_to(uv[:, :1], (n, 6 * D))
    v_px = np.broadcast_to(uv[:, 1:], (n, 6 * D))
    Zd = Z[:, None] * np.repeat(depth, 6)[None, :]  # (N, 6 D)
    du, dv = image_velocity_t(camera, u, v_px, Zd, twists, scale)  # (V, N, 6 D) each
    rows = A[:, 0, None, None, None] * du + A[:, 1, None, None, None] * dv  # (4, V, N, 6 D)
    rows = rows.reshape(4, len(scale), n, D, 6)
    return rows.transpose(3, 1, 2, 0, 4).reshape(-1, 6)


def reachable(rows: Array, rhs: Array, limits: Array) -> NDArray[np.bool_]:
    """Which rows ``rows x <= rhs`` some ``x`` in the box ``|x_j| <= limits_j`` violates:
    ``sum_j |rows_j| limits_j > rhs``. The others hold for every twist the box allows and are
    left out of the QP (most borders are far from most features)."""
    return np.abs(rows) @ limits > rhs


def robust_rate_rows(
    camera: Camera,
    models: tuple[Array, Array],
    A: Array,
    b: Array,
    uv: Array,
    Z: Array,
    limits: Array,
    gain: float,
) -> tuple[Array, Array, Array]:
    """The conditions ``rate_m v <= gain h`` of every point, border and model of the
    uncertainty: the border rates of :func:`border_rate_rows` (V D 4N, 6) [px/s per unit twist]
    against ``gain`` [1/s] times the distances ``h`` of :func:`margin_distances` [px], but for the
    rows no twist within the box ``limits`` (6,) can violate (:func:`reachable`); returns the rows
    kept, their right-hand sides and their (point, border) index. ``cbf``'s barrier is
    ``gain = alpha``; ``vpc``'s first predicted step, ``tau rate v <= h``, is ``gain = 1 / tau``."""
    rows = border_rate_rows(camera, models, A, uv, Z)
    h = margin_distances(A, b, uv)
    copies = len(rows) // len(h)
    rhs = np.tile(gain * h, copies)
    keep = reachable(rows, rhs, limits)
    return rows[keep], rhs[keep], np.tile(np.arange(len(h)), copies)[keep]  # fmt: skip


#: A soft row (unit normal) violated by more than this [m/s] at an answer is added as a cut.
CUT_TOL = 1e-9
#: Rounds of cuts before giving up (each adds at least one row; 2-3 are typical).
MAX_CUT_ROUNDS = 30


def most_violated(
    G: Array, h: Array, x: Array, group: Array, exclude: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """The row of each group (the same point and border under different models) that ``x``
    violates most, among those violated by more than :data:`CUT_TOL` and not in ``exclude``."""
    violation = G @ x - h
    candidates = np.flatnonzero((violation > CUT_TOL) & ~exclude)
    chosen = np.zeros(len(h), dtype=bool)
    if candidates.size:
        order = candidates[np.argsort(violation[candidates])]  # the largest last: it wins
        best = np.full(int(group.max()) + 1, -1)
        best[group[order]] = order
        chosen[best[best >= 0]] = True
    return chosen


def solve_with_cuts(
    solver: DenseQP,
    qp_of: Callable[[Array, Array], QPData],
    G: Array,
    h: Array,
    group: Array,
    x0: Array,
) -> Array:
    """The optimum over all soft rows ``G x <= h`` (k, n), solved with only the rows that bind:
    starting from those ``x0`` violates most (one per group), solve, add the rows the answer
    violates most, until it violates none (then it is the optimum of the whole problem: the
    left-out rows are met, and leaving out met rows does not move an optimum). ``qp_of(G_s,
    h_s)`` is the QP with the selected rows. Rows under nearby models are nearly parallel, and
    all of them at once made ProxQP take tens of milliseconds on 7 variables."""
    selected = most_violated(G, h, x0, group, np.zeros(len(h), dtype=bool))
    x = x0
    for _ in range(MAX_CUT_ROUNDS):
        x = solver.solve(qp_of(G[selected], h[selected]), x0=x, z0=solver.z)
        new = most_violated(G, h, x, group, selected)
        if not new.any():
            return x
        selected |= new
    raise SolverError(f"no answer met every robust row after {MAX_CUT_ROUNDS} rounds of cuts")
