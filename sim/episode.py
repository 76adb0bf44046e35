"""A closed-loop episode: render, detect, estimate, control, move, step; logged and timed.

1. Teach by showing: the camera is put at the desired pose, the desired image rendered and its
   markers detected (``uv_star``) and the target's pose estimated; then it is put at the initial
   pose and the same is done there. These two placements set the episode up; from then on the
   camera moves only by the commanded twist, integrated through MuJoCo by the rig (:mod:`vsplan_sim.rigs`).
2. The plan (controllers ``planned`` and ``straight``) is made from the two pose estimates
   (the paper's ``*T_0 = *T_o (0T_o)^-1``, expressed in the world through the target's pose),
   and tracked as the time-varying desired features of :mod:`vsplan.planning.trajectory`, which
   end exactly at ``uv_star``; ``planned`` keeps the margins that the stated uncertainties call
   for (:mod:`vsplan.planning.uncertainty`) and, with ``[planner] replan_period_s``, plans again every
   period from the current pose estimate and image, in the time that remains. ``ibvs`` servoes
   straight to ``uv_star``; ``pbvs`` moves the camera on the straight line to the desired pose
   from the pose estimated in each image.
3. Every control step: measure (:mod:`vsplan_sim.sensors`), track (:mod:`vsplan_sim.tracking`: pose estimate,
   short losses bridged; a feature lost for longer stops the camera with status
   ``feature_lost``), filter the features with the camera's motion, the twist sent or what an
   arm's encoders sensed (``planned`` and ``straight``:
   :class:`vsplan.servo.FeatureObserver`, ``[servo] feature_filter_gain``), compute the
   controller's twist (:mod:`vsplan.controllers`, one object per episode behind one call; e.g.
   ``v = -lambda_ L+ (s - s_star(t)) + L_star+ ds_star/dt`` for the plan trackers), saturate it,
   send it (:mod:`vsplan_sim.actuation`), move the camera by
   the applied twist for ``dt`` and step MuJoCo (the ``[servo] push`` fault displaces it at once,
   at ``push_at_s``; an episode does not end converged before it, and its default step limit
   leaves the settling time after it).

With an arm (``[robot] model``, :mod:`vsplan_sim.rigs.panda`) the twist moves the arm through its
differential IK and dynamics; the plan then carries a configuration per waypoint, toward which
the arm's redundant joint is drawn at the trajectory's progress, and a replan starts from the
arm's current joints. A plan's arm stands where its joints put the camera at the initial pose
estimate (:meth:`vsplan.robot.ArmMount.anchored`: the joints are known, the camera's pose
relative to the target only as well as the image gives it). An arm episode's summary adds the
least joint margin.

Rooms: the setup (scene, rig, renderer, sensor, teaching, plan) is here, the loop in
:mod:`vsplan_sim.loop`, the records in :mod:`vsplan_sim.records`, the figures of a result in
:mod:`vsplan_sim.metrics`; this module hands on what a caller needs (``run_episode``,
``summary``, the records).

The controller works with its own camera model (the scenario's, or one off by
``faults.calibration_error``). The ground-truth projection of the target (``uv_true``) is computed
for the log and the checks only; the controller never sees it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.controllers import CONTROLLERS as CONTROLLER_SPECS
from vsplan.controllers import controller_spec
from vsplan.errors import SensingError, check_choice
from vsplan.planning.planner import plan as make_plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.trajectory import FeatureTrajectory
from vsplan.planning.uncertainty import TrackingModel, plan_with_uncertainty
from vsplan.poses import Pose
from vsplan.settings.records import SENSOR_TYPES, Scenario
from vsplan_sim.detect import MIN_AREA_PX, border_loss, ellipse_area_px, sphere_image_bounds
from vsplan_sim.loop import ControlLoop, feature_observer
from vsplan_sim.metrics import convergence_threshold_px, summary
from vsplan_sim.pose_estimation import estimate_pose
from vsplan_sim.records import TIMED, EpisodeContext, EpisodeInterrupted, EpisodeResult, StepRecord
from vsplan_sim.render import SceneRenderer, render_state
from vsplan_sim.rigs import Rig, make_rig
from vsplan_sim.scene import Scene, build_scene
from vsplan_sim.sensors import Sensor, make_sensor

__all__ = [
    "CONTROLLERS",
    "TIMED",
    "EpisodeContext",
    "EpisodeInterrupted",
    "EpisodeResult",
    "StepRecord",
    "controller_camera",
    "convergence_threshold_px",
    "feature_observer",
    "run_episode",
    "summary",
]

Array = NDArray[np.float64]

CONTROLLERS = tuple(CONTROLLER_SPECS)

#: Time allowed after the trajectory's end when servo.max_steps is not given [s].
SETTLE_TIME_S = 15.0


def controller_camera(scenario: Scenario) -> Camera:
    """The camera model the controller uses: the scenario's, with ``faults.calibration_error``."""
    e = scenario.faults.calibration_error  # fx, fy, cx, cy
    c = scenario.camera
    if not any(e):
        return c
    return replace(c, fx=c.fx * (1 + e[0]), fy=c.fy * (1 + e[1]), cx=c.cx * (1 + e[2]), cy=c.cy * (1 + e[3]))


#: Lost frames tolerated while teaching, per frame to average.
TEACH_ATTEMPTS = 100


def _teach(
    sensor: Sensor, rig: Rig, camera: Camera, scene: Scene, T_wc: Pose, what: str, frames: int
) -> tuple[Pose, Array]:
    """Place the camera at ``T_wc``; the pose estimate and the features there, the mean of
    ``frames`` frames (lost frames are taken again). :class:`SensingError` when a marker is not
    measured or no pose explains the features."""
    points_o = scene.points_o
    rig.place(T_wc)
    uv = []
    for _ in range(frames * TEACH_ATTEMPTS):
        detection = sensor.measure(dict.fromkeys(TIMED, 0.0))  # teaching is not timed
        if detection.missing == ("frame lost",) * len(detection.missing):
            continue
        for k, reason in enumerate(detection.missing):
            if reason is not None:
                raise SensingError(
                    f"{what} image: target point {k} {reason}{_too_small(scene, sensor, rig.pose(), k)}"
                )
        uv.append(detection.uv)
        if len(uv) == frames:
            break
    else:
        raise SensingError(f"{what} image: {frames * TEACH_ATTEMPTS} frames lost while teaching")
    try:
        return estimate_pose(camera, points_o, np.mean(uv, axis=0), sensor.marker_radius)
    except SensingError as e:
        raise SensingError(f"{what} image: {e}") from None


#: A marker whose image covers less than this many times the detector's least blob is called too
#: small when it is not found (on `paper` the render's blobs went missing from 4.4 px of ellipse).
SMALL_MARKER_AREAS = 2.0


def _too_small(scene: Scene, sensor: Sensor, T_wc: Pose, k: int) -> str:
    """Why marker ``k`` was not found at ``T_wc``, when its image inside the view is too small for
    the detector (``""`` otherwise, and for sensors without markers)."""
    if sensor.marker_radius <= 0.0:
        return ""
    cam, radius = scene.camera, sensor.marker_radius
    X_c = T_wc.inverse().transform(scene.points_w[k : k + 1])
    bounds = sphere_image_bounds(cam, X_c, radius)
    area = float(ellipse_area_px(bounds)[0])
    if border_loss(bounds, cam.width, cam.height)[0] is not None or area >= SMALL_MARKER_AREAS * MIN_AREA_PX:
        return ""
    return (
        f": its marker (radius {radius:.3g} m, {float(X_c[0, 2]):.2f} m away) covers about {area:.1f} px "
        f"of the image, and the detector needs blobs of {MIN_AREA_PX} px or more; raise [sensor] "
        "marker_radius_m or bring the camera closer"
    )


def run_episode(
    scenario: Scenario,
    controller: str = "planned",
    *,
    sensor: str | None = None,
    on_step: Callable[[StepRecord, EpisodeContext, bool], None] | None = None,
) -> EpisodeResult:
    """Run one closed-loop episode of ``scenario`` with ``controller`` (see the module docstring).

    ``sensor`` overrides the scenario's ``[sensor] type``. ``on_step(record, context, last)`` is
    called after every measured step (videos use it; ``last`` on the episode's final step, the
    camera still where it was measured: ``context.state()`` is what images depend on then). Ctrl-C (or SIGTERM
    turned into ``KeyboardInterrupt``) raises :class:`EpisodeInterrupted` with the steps done so
    far.
    """
    spec = controller_spec(controller)
    kind = check_choice("--sensor", sensor or scenario.sensor.type, SENSOR_TYPES)
    wall_start = time.perf_counter()
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = make_rig(scene, data, scenario)
    servo, cam = scenario.servo, controller_camera(scenario)
    with SceneRenderer(scene) as renderer:
        eye = make_sensor(kind, scenario.sensor, scene, renderer, data, rig)
        frames = scenario.sensor.teaching_frames
        try:
            T_co_star, uv_star = _teach(eye, rig, cam, scene, scenario.T_wc_desired, "desired", frames)
            T_co_0, uv_0 = _teach(eye, rig, cam, scene, scenario.T_wc_initial, "initial", frames)
        except SensingError as e:  # nothing to servo to: an episode of zero steps, with its log
            uv_nan, untimed = np.full((len(scene.points_o), 2), np.nan), dict.fromkeys(TIMED, 0.0)
            wall = time.perf_counter() - wall_start
            return EpisodeResult(
                scenario=scenario, controller=controller, status="sensing_failed", message=str(e), steps=(),
                uv_star=uv_nan, plan=None, trajectory_duration_s=0.0, timings_s=untimed, wall_time_s=wall,
                sensor=kind,
            )  # fmt: skip
        plan = trajectory = None
        if spec.plan is not None:
            problem = PlanningProblem.from_scenario(
                scenario,
                T_wc_initial=scenario.T_wo @ T_co_0.inverse(),
                T_wc_desired=scenario.T_wo @ T_co_star.inverse(),
                q_initial=rig.joints(),  # an arm: where it stands at the initial view
            )
            problem = replace(problem, camera=cam)
            if spec.plan == "visibility":  # with the margins the stated uncertainties call for
                model = TrackingModel.from_scenario(scenario)
                plan = plan_with_uncertainty(problem, model, uv_start=uv_0, uv_end=uv_star)
            else:  # the straight path is not corrected: no margins (or joints) to keep
                plan = make_plan(replace(problem, plan_joints=False))
            trajectory = FeatureTrajectory.timed(
                plan, planned=spec.plan == "visibility", camera=cam, servo=servo, uv_start=uv_0,
                uv_end=uv_star,
            )  # fmt: skip
        duration = trajectory.duration if trajectory else 0.0
        settle_from = max(duration, scenario.faults.push_at_s or 0.0)  # a push after the end is waited for
        max_steps = servo.max_steps or math.ceil((settle_from + SETTLE_TIME_S) / servo.dt)
        context = EpisodeContext(
            scene, scenario, controller, kind, plan, trajectory, uv_star, max_steps,
            lambda: render_state(scene.model, data),
        )  # fmt: skip
        loop = ControlLoop(scenario, scene, cam, controller, trajectory, uv_star, T_co_star, T_co_0, eye, rig)
        try:
            status, message = loop.run(
                max_steps, duration, lambda r, last: on_step(r, context, last) if on_step else None
            )
        except KeyboardInterrupt:
            status, message = "interrupted", f"interrupted after {len(loop.steps)} steps"
            raise EpisodeInterrupted(loop.result(status, message, plan, duration, wall_start, kind)) from None
    return loop.result(status, message, plan, duration, wall_start, kind)
