"""A closed-loop episode: render, detect, estimate, control, move, step; logged and timed.

1. Teach by showing: the camera is put at the desired pose, the desired image rendered and its
   markers detected (``uv_star``) and the target's pose estimated; then it is put at the initial
   pose and the same is done there. These two placements set the episode up; from then on the
   camera moves only by the commanded twist, integrated through MuJoCo (:mod:`sim.motion`).
2. The plan (controllers ``planned`` and ``straight``) is made from the two pose estimates
   (the paper's ``*T_0 = *T_o (0T_o)^-1``, expressed in the world through the target's pose),
   and tracked as the time-varying desired features of :mod:`vsplan.servo.trajectory`, which
   end exactly at ``uv_star``. ``ibvs`` servoes straight to ``uv_star``; ``pbvs`` moves the
   camera on the straight line to the desired pose from the pose estimated in each image.
3. Every control step: render the eye image, detect the markers (a missing marker ends the
   episode with status ``feature_lost``), estimate the pose (depths for the interaction matrix),
   compute ``v = -lambda_ L+ (s - s_star(t)) + L+ ds_star/dt`` (no feed-forward for ``ibvs``),
   saturate it, move the camera by it for ``dt`` and step MuJoCo.

The ground-truth projection of the target (``uv_true``) is computed for the log and the checks
only; the controller never sees it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from sim.motion import CameraRig
from sim.render import SceneRenderer
from sim.scene import Scene, build_scene
from sim.sensors import Sensor, make_sensor
from vsplan.errors import SensingError, check_choice
from vsplan.plan import Plan
from vsplan.planner import plan as make_plan
from vsplan.poses import Pose
from vsplan.problem import PlanningProblem
from vsplan.rotations import rotation_angle
from vsplan.scenario import SENSOR_TYPES, Scenario
from vsplan.servo import (
    FeatureTrajectory,
    ibvs_velocity,
    interaction_matrix,
    pbvs_velocity,
    point_interaction,
    saturate,
)

__all__ = ["CONTROLLERS", "EpisodeResult", "StepRecord", "run_episode"]

Array = NDArray[np.float64]

CONTROLLERS = ("planned", "straight", "ibvs", "pbvs")
#: Time allowed after the trajectory's end when servo.max_steps is not given [s].
SETTLE_TIME_S = 15.0
#: The episode has diverged when the feature error exceeds this many times its initial value
#: plus the image diagonal, or the camera is this many times farther from the target than at the start.
DIVERGENCE_FACTOR = 10.0


@dataclass(frozen=True, eq=False)
class StepRecord:
    """One control step: time [s], true camera pose, features [px] (N, 2) and the twist (6,)."""

    t: float
    T_wc: Pose
    uv_detected: Array  # NaN for a missing point
    uv_true: Array
    uv_desired: Array
    velocity: Array


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """The outcome of an episode and everything needed to check or replay it."""

    scenario: Scenario
    controller: str
    status: str  # converged | feature_lost | max_steps | diverged
    message: str
    steps: tuple[StepRecord, ...]
    uv_star: Array  # (N, 2) features detected in the desired image [px]
    plan: Plan | None
    trajectory_duration_s: float
    timings_s: dict[str, float]  # totals: render, detect, control, simulate
    wall_time_s: float
    sensor: str = "render"
    extra: dict = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.status == "converged"


def _teach(sensor: Sensor, rig: CameraRig, T_wc: Pose, what: str) -> tuple[Pose, Array]:
    """Place the camera at ``T_wc``; the pose estimate and the features measured there."""
    rig.place(T_wc)
    detection = sensor.measure({"render": 0.0, "detect": 0.0})
    for k, reason in enumerate(detection.missing):
        if reason is not None:
            raise SensingError(f"{what} image: target point {k} {reason}")
    return sensor.estimate(detection.uv, None)


def run_episode(
    scenario: Scenario,
    controller: str = "planned",
    *,
    sensor: str | None = None,
    on_step: Callable[[StepRecord, NDArray[np.uint8] | None, EpisodeContext], None] | None = None,
) -> EpisodeResult:
    """Run one closed-loop episode of ``scenario`` with ``controller`` (see the module docstring).

    ``sensor`` overrides the scenario's ``[sensor] type``. ``on_step(record, image, context)`` is
    called after every measured step (videos use it); ``image`` is ``None`` for the projection
    sensor.
    """
    controller = check_choice("--controller", controller, CONTROLLERS)
    kind = check_choice("--sensor", sensor or scenario.sensor.type, SENSOR_TYPES)
    wall_start = time.perf_counter()
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = CameraRig(scene, data)
    servo, cam = scenario.servo, scenario.camera
    points_w = scene.points_w
    with SceneRenderer(scene) as renderer:
        eye = make_sensor(kind, scene, renderer, data, rig, scenario.sensor.noise_px, scenario.sensor.seed)
        T_co_star, uv_star = _teach(eye, rig, scenario.T_wc_desired, "desired")
        T_co_0, uv_0 = _teach(eye, rig, scenario.T_wc_initial, "initial")
        plan = trajectory = None
        if controller in ("planned", "straight"):
            problem = PlanningProblem.from_scenario(
                scenario,
                T_wc_initial=scenario.T_wo @ T_co_0.inverse(),
                T_wc_desired=scenario.T_wo @ T_co_star.inverse(),
            )
            plan = make_plan(problem)
            trajectory = FeatureTrajectory.from_plan(
                plan, planned=controller == "planned", camera=cam,
                waypoint_period_s=servo.waypoint_period_s, uv_start=uv_0, uv_end=uv_star,
            )  # fmt: skip
        duration = trajectory.duration if trajectory else 0.0
        max_steps = servo.max_steps or math.ceil((duration + SETTLE_TIME_S) / servo.dt)
        context = EpisodeContext(
            scene, scenario, controller, kind, plan, trajectory, uv_star, max_steps,
            lambda: renderer.outside(data), lambda: renderer.eye(data),
        )  # fmt: skip
        Z_star = T_co_star.transform(scene.points_o)[:, 2]
        distance_0 = float(np.linalg.norm(T_co_0.t))

        timings = {"render": 0.0, "detect": 0.0, "control": 0.0, "simulate": 0.0}
        steps: list[StepRecord] = []
        T_co, error_0 = T_co_0, None
        status, message = "max_steps", f"not converged after {max_steps} steps"
        for k in range(max_steps + 1):
            t = k * servo.dt
            detection = eye.measure(timings)
            T_wc = rig.pose()
            uv_true, _ = cam.project(points_w, T_wc)
            start = time.perf_counter()
            uv_s, duv_s, Z_s = trajectory.at(t) if trajectory is not None else (uv_star, None, Z_star)
            if not detection.all_found:
                lost = next(i for i, m in enumerate(detection.missing) if m is not None)
                status, message = "feature_lost", f"target point {lost} {detection.missing[lost]} at step {k}"
                velocity, uv = np.zeros(6), detection.uv
            else:
                T_co, uv = eye.estimate(detection.uv, T_co)
                error = float(np.linalg.norm(uv - uv_s, axis=1).max())
                error_0 = error if error_0 is None else error_0
                status, message = _status(
                    scenario, uv, uv_star, error, error_0, t >= duration, T_co, distance_0
                )
                velocity = np.zeros(6)
                if status == "running":
                    if controller == "pbvs":
                        raw = pbvs_velocity(T_co_star @ T_co.inverse(), servo.gain)
                    else:
                        raw = _ibvs(scenario, uv, T_co.transform(scene.points_o)[:, 2], uv_s, duv_s, Z_s)
                    velocity = saturate(raw, servo.max_linear_speed, servo.max_angular_speed)
                    if not np.all(np.isfinite(velocity)):
                        status, message, velocity = (
                            "diverged",
                            "the control law gave a non-finite velocity",
                            np.zeros(6),
                        )
            timings["control"] += time.perf_counter() - start
            record = StepRecord(t, T_wc, uv, uv_true, uv_s, velocity)
            steps.append(record)
            if on_step is not None:
                on_step(record, eye.image, context)
            if status != "running":
                break
            start = time.perf_counter()
            rig.move(velocity, servo.dt)
            timings["simulate"] += time.perf_counter() - start
        else:
            status, message = "max_steps", f"not converged after {max_steps} steps"
    return EpisodeResult(
        scenario, controller, status, message, tuple(steps), uv_star, plan, duration, timings,
        time.perf_counter() - wall_start, kind,
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class EpisodeContext:
    """What an ``on_step`` callback may need besides the step: the scene, plan and trajectory."""

    scene: Scene
    scenario: Scenario
    controller: str
    sensor: str
    plan: Plan | None
    trajectory: FeatureTrajectory | None
    uv_star: Array
    max_steps: int
    render_outside: Callable[[], NDArray[np.uint8]]
    render_eye: Callable[[], NDArray[np.uint8]]


def _ibvs(scenario: Scenario, uv: Array, Z: Array, uv_s: Array, duv_s: Array | None, Z_s: Array) -> Array:
    """IBVS twist for features ``uv`` [px] at depths ``Z`` toward ``uv_s`` moving at ``duv_s``."""
    servo, cam = scenario.servo, scenario.camera
    xy, xy_s = cam.xy_from_uv(uv), cam.xy_from_uv(uv_s)
    L = interaction_matrix(servo.interaction, xy, Z, xy_s, Z_s)
    if duv_s is None:
        return ibvs_velocity(xy.ravel(), xy_s.ravel(), L, servo.gain)
    ds = (cam.xy_from_uv(uv_s + duv_s) - xy_s).ravel()
    return ibvs_velocity(xy.ravel(), xy_s.ravel(), L, servo.gain, ds, point_interaction(xy_s, Z_s))


def _status(
    scenario: Scenario,
    uv: Array,
    uv_star: Array,
    error: float,
    error_0: float,
    finished: bool,
    T_co: Pose,
    distance_0: float,
) -> tuple[str, str]:
    """``running``, ``converged`` or ``diverged`` after measuring ``uv`` (tracking error ``error``)."""
    final_error = float(np.linalg.norm(uv - uv_star, axis=1).max())
    if finished and final_error <= scenario.servo.convergence_px:
        return "converged", f"feature error {final_error:.3f} px"
    diagonal = math.hypot(scenario.camera.width, scenario.camera.height)
    if error > DIVERGENCE_FACTOR * error_0 + diagonal:
        return "diverged", f"feature error {error:.1f} px grew beyond {DIVERGENCE_FACTOR:g} x the initial"
    if float(np.linalg.norm(T_co.t)) > DIVERGENCE_FACTOR * distance_0:
        return (
            "diverged",
            f"the camera retreated beyond {DIVERGENCE_FACTOR:g} x its initial distance to the target",
        )
    return "running", ""


def summary(result: EpisodeResult) -> dict:
    """The figures of an episode, as printed by ``vsplan run --json``."""
    s, steps = result.scenario, result.steps
    cam = s.camera
    last = steps[-1]
    detected = np.array([r.uv_detected for r in steps])
    true = np.array([r.uv_true for r in steps])
    with np.errstate(invalid="ignore"):
        m_det = cam.margin(detected)
    positions = np.array([r.T_wc.t for r in steps])
    final_error = np.linalg.norm(last.uv_detected - result.uv_star, axis=1)
    n = len(steps)
    busy = sum(result.timings_s.values())
    return {
        "scenario": s.name,
        "controller": result.controller,
        "sensor": result.sensor,
        "status": result.status,
        "message": result.message,
        "converged": result.converged,
        "steps": n,
        "dt_s": s.servo.dt,
        "final_feature_error_px": float(np.nanmax(final_error)) if np.isfinite(final_error).any() else None,
        "final_position_error_m": float(np.linalg.norm(last.T_wc.t - s.T_wc_desired.t)),
        "final_rotation_error_rad": rotation_angle(last.T_wc.R.T @ s.T_wc_desired.R),
        "min_margin_px": {
            "detected": float(np.nanmin(m_det)) if np.isfinite(m_det).any() else None,
            "true": float(cam.margin(true).min()),
        },
        "margin_px": s.constraints.margin_px,
        "path_length_m": float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()),
        "straight_line_length_m": float(np.linalg.norm(s.T_wc_desired.t - s.T_wc_initial.t)),
        "trajectory_duration_s": result.trajectory_duration_s,
        "wall_time_s": result.wall_time_s,
        "ms_per_step": 1e3 * busy / n,
        "ms_per_step_split": {k: 1e3 * v / n for k, v in result.timings_s.items()},
    }
