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

The controller works with its own camera model (the scenario's, or one off by
``servo.calibration_error``). The ground-truth projection of the target (``uv_true``) is computed
for the log and the checks only; the controller never sees it.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.controllers import CONTROLLERS as CONTROLLER_SPECS
from vsplan.controllers import controller_spec
from vsplan.controllers.base import ControlInput, ControlSetup
from vsplan.errors import InfeasibleError, SensingError, SolverError, check_choice
from vsplan.linalg import interp_columns
from vsplan.planning.planner import plan as make_plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import Plan
from vsplan.planning.trajectory import FeatureTrajectory
from vsplan.planning.uncertainty import SETTLED_PX, TrackingModel, plan_with_uncertainty
from vsplan.poses import Pose, log_se3
from vsplan.rotations import rotation_angle
from vsplan.scenario import SENSOR_TYPES, Scenario
from vsplan.servo import FeatureObserver, saturation_scale
from vsplan_sim.actuation import Actuator
from vsplan_sim.detect import MIN_AREA_PX, border_loss, ellipse_area_px, sphere_image_bounds
from vsplan_sim.pose_estimation import estimate_pose
from vsplan_sim.render import SceneRenderer, render_state
from vsplan_sim.rigs import Rig, make_rig
from vsplan_sim.scene import Scene, build_scene
from vsplan_sim.sensors import Sensor, make_sensor
from vsplan_sim.tracking import FeatureTracker, TrackedFeatures

__all__ = [
    "CONTROLLERS",
    "EpisodeInterrupted",
    "EpisodeResult",
    "StepRecord",
    "controller_camera",
    "convergence_threshold_px",
    "feature_observer",
    "run_episode",
]

Array = NDArray[np.float64]

CONTROLLERS = tuple(CONTROLLER_SPECS)
#: Time allowed after the trajectory's end when servo.max_steps is not given [s].
SETTLE_TIME_S = 15.0
#: The episode has diverged when the feature error exceeds this many times its initial value
#: plus the image diagonal, or the camera is this many times farther from the target than at the start.
DIVERGENCE_FACTOR = 10.0


@dataclass(frozen=True, eq=False)
class StepRecord:
    """One control step: time [s], true camera pose, features [px] (N, 2) and the twist (6,).

    ``uv_detected`` are the measured features the controller was given (the observer's estimate
    for ``planned`` and ``straight``; NaN where a point was not measured: its feature was bridged,
    see ``bridged``); ``velocity`` is the twist applied to the camera."""

    t: float
    T_wc: Pose
    uv_detected: Array
    uv_true: Array
    uv_desired: Array
    velocity: Array
    bridged: NDArray[np.bool_]
    q: Array | None = None  # the arm's joints [rad] (n,); None for the free camera


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """The outcome of an episode and everything needed to check or replay it."""

    scenario: Scenario
    controller: str
    status: str  # converged | feature_lost | sensing_failed | max_steps | diverged | interrupted
    message: str
    steps: tuple[StepRecord, ...]
    uv_star: Array  # (N, 2) features detected in the desired image [px]
    plan: Plan | None
    trajectory_duration_s: float
    timings_s: dict[str, float]  # totals [s] of the parts of TIMED
    wall_time_s: float
    sensor: str = "render"
    replan_ms: tuple[float, ...] = ()  # the time of each replan done in the loop
    replan_failures: int = 0  # replans that found no feasible path (the trajectory was kept)
    law_ms: tuple[float, ...] = ()  # the controller's own computation per control step [ms]
    controller_stats: dict = field(default_factory=dict)  # the controller's figures (slack, ...)
    saturated_steps: int = 0  # control periods whose twist the speed limits scaled down
    pushed_at_s: float | None = None  # when the [servo] push displaced the camera (None: it did not)
    replan_unsettled: int = 0  # replans whose margin rounds did not settle (Plan.margin_excess_px)

    @property
    def converged(self) -> bool:
        return self.status == "converged"


class EpisodeInterrupted(KeyboardInterrupt):
    """An episode stopped by Ctrl-C or SIGTERM; ``result`` holds the steps done so far."""

    def __init__(self, result: EpisodeResult) -> None:
        super().__init__(f"episode interrupted after {len(result.steps)} steps")
        self.result = result


def controller_camera(scenario: Scenario) -> Camera:
    """The camera model the controller uses: the scenario's, with ``servo.calibration_error``."""
    e = scenario.servo.calibration_error  # fx, fy, cx, cy
    c = scenario.camera
    if not any(e):
        return c
    return replace(c, fx=c.fx * (1 + e[0]), fy=c.fy * (1 + e[1]), cx=c.cx * (1 + e[2]), cy=c.cy * (1 + e[3]))


#: The parts of a control step that are timed (``EpisodeResult.timings_s``): the eye's render
#: (the scene update and the draw call), the read-back of its pixels (the software renderer
#: rasterizes when they are first read, so most of the drawing is timed here), the
#: detection, pose estimation and tracking, control (the desired features, the observer, the
#: control law, the actuator), logging (the step's record, the ground truth, and ``on_step``:
#: the video, when one is written) and simulation.
TIMED = ("render", "readback", "detect", "pose", "control", "log", "simulate")


class _Stopwatch:
    """Adds the time since the last lap to one of ``timings`` [s] per lap."""

    def __init__(self, timings: dict[str, float]) -> None:
        self.timings, self.last = timings, time.perf_counter()

    def start(self) -> None:
        self.last = time.perf_counter()

    def lap(self, part: str) -> None:
        now = time.perf_counter()
        self.timings[part] += now - self.last
        self.last = now


#: Lost frames tolerated while teaching, per frame to average.
TEACH_ATTEMPTS = 100
#: Convergence test: the feature error averaged over n frames may exceed ``convergence_px`` by
#: this many standard deviations of that mean, ``sigma / sqrt(n)`` per coordinate.
CONVERGENCE_Z = 3.0


def convergence_threshold_px(scenario: Scenario) -> float:
    """The largest feature error [px], averaged over ``convergence_window`` frames, that counts as
    converged: ``convergence_px + CONVERGENCE_Z * noise_px / sqrt(convergence_window)``.

    Without noise this is ``convergence_px``. With Gaussian pixel noise of ``sigma`` the mean of
    ``n`` frames still scatters by ``sigma / sqrt(n)`` per coordinate around where the features
    really are, so a camera at the goal passes the test (a 3-sigma excursion of one point of N
    fails it, about 1 % per point and frame, and the next frame is tested again), while a camera
    whose features are off by more than that scatter does not.
    """
    servo, sigma = scenario.servo, scenario.sensor.noise_px
    return servo.convergence_px + CONVERGENCE_Z * sigma / math.sqrt(servo.convergence_window)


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
                scenario, controller, "sensing_failed", str(e), (), uv_nan, None, 0.0, untimed, wall, kind
            )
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
        settle_from = max(duration, servo.push_at_s or 0.0)  # a push after the trajectory is waited for
        max_steps = servo.max_steps or math.ceil((settle_from + SETTLE_TIME_S) / servo.dt)
        context = EpisodeContext(
            scene, scenario, controller, kind, plan, trajectory, uv_star, max_steps,
            lambda: render_state(scene.model, data),
        )  # fmt: skip
        loop = _Loop(scenario, scene, cam, controller, trajectory, uv_star, T_co_star, T_co_0, eye, rig)
        try:
            status, message = loop.run(
                max_steps, duration, lambda r, last: on_step(r, context, last) if on_step else None
            )
        except KeyboardInterrupt:
            status, message = "interrupted", f"interrupted after {len(loop.steps)} steps"
            raise EpisodeInterrupted(loop.result(status, message, plan, duration, wall_start, kind)) from None
    return loop.result(status, message, plan, duration, wall_start, kind)


#: A detection this far [px] from the observer's prediction, plus 5 sigma of the pixel noise, is
#: a jump (a push, a marker found again elsewhere): the observer restarts from it.
OBSERVER_RESET_PX = 2.0


def feature_observer(scenario: Scenario, controller: str, cam: Camera) -> FeatureObserver | None:
    """The observer through which ``controller`` sees the features (``planned`` and
    ``straight``; ``None`` for the others), with the controller's camera ``cam``."""
    if not controller_spec(controller).observer:
        return None
    reset_px = OBSERVER_RESET_PX + 5.0 * scenario.sensor.noise_px
    return FeatureObserver(cam, scenario.servo.feature_filter_gain, reset_px)


class _Loop:
    """The control loop's state: tracker, actuator, steps, timings."""

    def __init__(
        self,
        scenario: Scenario,
        scene: Scene,
        cam: Camera,
        controller: str,
        trajectory: FeatureTrajectory | None,
        uv_star: Array,
        T_co_star: Pose,
        T_co_0: Pose,
        eye: Sensor,
        rig: Rig,
    ) -> None:
        self.scenario, self.scene, self.cam, self.controller = scenario, scene, cam, controller
        self.trajectory, self.uv_star, self.T_co_star = trajectory, uv_star, T_co_star
        self.eye, self.rig = eye, rig
        self.spec = controller_spec(controller)
        self.law = self.spec.make(ControlSetup(scenario, cam, uv_star, T_co_star))
        self.law_ms: list[float] = []  # the controller's own time per step [ms]
        self.saturated_steps = 0
        self.tracker = FeatureTracker(
            cam, scene.points_o, eye.marker_radius, T_co_0, scenario.sensor.max_lost_frames
        )
        self.actuator = Actuator(scenario.servo)
        self.observer = feature_observer(scenario, controller, cam)
        self.sensed = rig.sensed_pose()  # the pose the rig's own sensors give at the last frame
        self.Z_star = T_co_star.transform(scene.points_o)[:, 2]
        self.distance_0 = float(np.linalg.norm(T_co_0.t))
        self.timings = dict.fromkeys(TIMED, 0.0)
        self.steps: list[StepRecord] = []
        self.recent: deque[Array] = deque(maxlen=scenario.servo.convergence_window)
        self.converged_px = convergence_threshold_px(scenario)
        self.pushed_at: float | None = None
        self.replan_ms: list[float] = []
        self.replan_failures = 0
        self.replan_unsettled = 0
        self.next_replan = scenario.replan_period_s
        self._table: tuple | None = None  # the trajectory tabulated per control period (_desired)

    def run(
        self, max_steps: int, duration: float, on_step: Callable[[StepRecord, bool], None]
    ) -> tuple[str, str]:
        servo, clock = self.scenario.servo, _Stopwatch(self.timings)
        sent, error_0 = np.zeros(6), None
        for k in range(max_steps + 1):
            t = self.rig.time  # MuJoCo's clock: k dt
            self._push(t)
            detection = self.eye.measure(self.timings)
            clock.start()
            moved = self._motion(sent, servo.dt)
            tracked = self.tracker.update(detection, moved, servo.dt)
            clock.lap("pose")
            due = self.next_replan is not None and t >= self.next_replan - servo.dt / 2
            if due and tracked.lost is None:
                self._replan(t, tracked)
            self._posture(t)
            uv_s, duv_s, Z_s = self._desired(k, t)
            if tracked.lost is not None:
                status, message, command = tracked.status, f"{tracked.lost} at step {k}", np.zeros(6)
            else:
                error = float(np.linalg.norm(tracked.uv - uv_s, axis=1).max())
                error_0 = error if error_0 is None else error_0
                finished = t >= duration and (servo.push_at_s is None or self.pushed_at is not None)
                status, message = self._status(tracked.uv, error, error_0, finished, tracked.T_co)
                Z = self._depths(tracked)
                if self.observer is not None:  # the features filtered with the camera's motion
                    tracked = replace(tracked, uv=self.observer.update(tracked.uv, Z, moved, servo.dt))
                command = (
                    self._command(ControlInput(t, tracked.uv, Z, tracked.T_co, uv_s, duv_s, Z_s))
                    if status == "running"
                    else np.zeros(6)
                )
                if not np.all(np.isfinite(command)):
                    status, message, command = (
                        "diverged",
                        "the control law gave a non-finite velocity",
                        np.zeros(6),
                    )
            sent, applied = (
                self.actuator.apply(command) if status == "running" else (np.zeros(6), np.zeros(6))
            )
            clock.lap("control")
            T_wc = self.rig.pose()
            uv_true, _ = self.scenario.camera.project(self.scene.points_w, T_wc)  # logged, for checking
            uv_measured = np.where(tracked.bridged[:, None], np.nan, tracked.uv)
            record = StepRecord(
                t, T_wc, uv_measured, uv_true, uv_s, applied, tracked.bridged, self.rig.joints()
            )
            self.steps.append(record)
            on_step(record, status != "running")
            clock.lap("log")
            if status != "running":
                return status, message
            self.rig.move(applied, servo.dt)
            clock.lap("simulate")
        return "max_steps", f"not converged after {max_steps} steps"

    def _motion(self, sent: Array, dt: float) -> Array:
        """The camera's twist (6,) [m/s, rad/s] (its own frame) since the last frame, with which the
        tracker and the observer predict: from the rig's motion sensors where it has them (an arm's
        encoders: the motion the servos really made, which lags the command), else the twist
        ``sent`` over the period ``dt`` [s]."""
        now = self.rig.sensed_pose()
        if now is None or self.sensed is None:
            return sent
        before, self.sensed = self.sensed, now
        return log_se3(before.inverse() @ now) / dt

    def _desired(self, k: int, t: float) -> tuple[Array, Array | None, Array]:
        """``uv_star``, ``d uv_star / dt`` and ``Z_star`` at step ``k`` (time ``t``): from a table of
        the trajectory sampled at every control period to its end, made at once when the
        trajectory is (re)made (one batch instead of a projection per step)."""
        if self.trajectory is None:
            return self.uv_star, None, self.Z_star
        if self._table is None or self._table[0] is not self.trajectory:
            dt = self.scenario.servo.dt
            n = max(math.ceil((self.trajectory.duration - t) / dt) + 2, 1)
            self._table = (self.trajectory, k, *self.trajectory.sample(t + dt * np.arange(n)))
        _, k0, uv, duv, Z = self._table
        j = min(k - k0, len(uv) - 1)  # after the end the last sample holds: s* at rest
        return uv[j], duv[j], Z[j]

    def _posture(self, t: float) -> None:
        """Draw an arm's redundant joint toward the plan's configuration at the current progress."""
        plan = self.trajectory.plan if self.trajectory is not None else None
        if plan is None or plan.configurations is None:
            return
        sigma = float(self.trajectory.progress(t)[0])
        at_rest = t >= self.trajectory.duration
        self.rig.set_posture(interp_columns(sigma, plan.sigmas, plan.configurations), at_rest)

    def _push(self, t: float) -> None:
        """The ``[servo] push`` fault: at ``push_at_s``, displace the camera at once (camera frame)."""
        servo = self.scenario.servo
        if servo.push_at_s is not None and self.pushed_at is None and t >= servo.push_at_s:
            self.pushed_at = t
            self.rig.place(self.rig.commanded_pose() @ Pose(np.eye(3), np.array(servo.push_position_m)))

    def _replan(self, t: float, tracked: TrackedFeatures) -> None:
        """Plan again from the current pose estimate and image to the desired pose, over the
        time that remains (``[planner] replan_period_s``; not in the last period of the path)."""
        period, trajectory = self.scenario.replan_period_s, self.trajectory
        self.next_replan += period  # on a fixed schedule: every period from the start
        if self.spec.plan != "visibility" or trajectory is None or t + period > trajectory.duration + 1e-9:
            self.next_replan = None
            return
        start = time.perf_counter()
        s, T_wo = self.scenario, self.scenario.T_wo
        problem = PlanningProblem.from_scenario(
            s, T_wc_initial=T_wo @ tracked.T_co.inverse(), T_wc_desired=T_wo @ self.T_co_star.inverse(),
            q_initial=self.rig.joints(),  # an arm: from where it is now
        )  # fmt: skip
        try:
            p = plan_with_uncertainty(
                replace(problem, camera=self.cam), TrackingModel.from_scenario(s), uv_start=tracked.uv,
                uv_end=self.uv_star, start_s=t, duration_s=trajectory.duration, law=trajectory.law,
            )  # fmt: skip
        except (InfeasibleError, SolverError):  # no path, or (method path) no solver solved it
            self.replan_failures += 1  # the current trajectory is kept
        else:
            self.replan_unsettled += _unsettled(p)
            self.trajectory = FeatureTrajectory.replanned(
                p, camera=self.cam, servo=s.servo, duration=trajectory.duration, uv_start=tracked.uv,
                uv_end=self.uv_star, start_s=t, law=trajectory.law,
            )  # fmt: skip
        self.replan_ms.append((time.perf_counter() - start) * 1e3)

    def _command(self, inp: ControlInput) -> Array:
        """The controller's saturated twist for ``inp`` (the desired depths with
        ``servo.depth_error``, as the measured ones); its own time is logged."""
        servo = self.scenario.servo
        start = time.perf_counter()
        raw = self.law.velocity(replace(inp, Z_s=inp.Z_s * (1.0 + servo.depth_error)))
        self.law_ms.append((time.perf_counter() - start) * 1e3)
        scale = saturation_scale(raw, servo.max_linear_speed, servo.max_angular_speed)
        self.saturated_steps += scale > 1.0
        return raw / scale

    def _depths(self, tracked: TrackedFeatures) -> Array:
        """The controller's depths [m] (N,): from its pose estimate, with ``servo.depth_error``."""
        return tracked.T_co.transform(self.scene.points_o)[:, 2] * (1.0 + self.scenario.servo.depth_error)

    def _status(self, uv: Array, error: float, error_0: float, finished: bool, T_co: Pose) -> tuple[str, str]:
        """``running``, ``converged`` or ``diverged`` after measuring ``uv`` (tracking error ``error``)."""
        servo = self.scenario.servo
        self.recent.append(uv)
        if finished and len(self.recent) == servo.convergence_window:
            final_error = float(np.linalg.norm(np.mean(self.recent, axis=0) - self.uv_star, axis=1).max())
            if final_error <= self.converged_px:
                window = servo.convergence_window
                return "converged", f"feature error {final_error:.3f} px (mean of {window} frames)"
        diagonal = math.hypot(self.cam.width, self.cam.height)
        if error > DIVERGENCE_FACTOR * error_0 + diagonal:
            return "diverged", f"feature error {error:.1f} px grew beyond {DIVERGENCE_FACTOR:g} x the initial"
        if float(np.linalg.norm(T_co.t)) > DIVERGENCE_FACTOR * self.distance_0:
            return (
                "diverged",
                f"the camera retreated beyond {DIVERGENCE_FACTOR:g} x its initial distance to the target",
            )
        return "running", ""

    def result(
        self, status: str, message: str, plan: Plan | None, duration: float, wall_start: float, kind: str
    ) -> EpisodeResult:
        return EpisodeResult(
            self.scenario, self.controller, status, message, tuple(self.steps), self.uv_star, plan, duration,
            self.timings, time.perf_counter() - wall_start, kind, tuple(self.replan_ms), self.replan_failures,
            tuple(self.law_ms), self.law.stats(), self.saturated_steps, self.pushed_at, self.replan_unsettled,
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
    state: Callable[[], NDArray[np.float64]]  # what images depend on, now: vsplan_sim.render.render_state


def _least(values: Array) -> float | None:
    """The least value but NaN (not measured), ``-inf`` included (behind the camera); ``None``
    when there is none (no step, nothing measured)."""
    measured = values[~np.isnan(values)]
    return float(measured.min()) if measured.size else None


def _unsettled(plan: Plan) -> bool:
    """Whether ``plan``'s margin rounds ended unsettled (its own margins exceed those it keeps)."""
    return plan.margin_excess_px is not None and plan.margin_excess_px > SETTLED_PX


def _replans(result: EpisodeResult) -> dict | None:
    """How many replans ran in the loop, how many failed, and their time [ms]; ``None`` when
    the scenario does not replan."""
    if result.scenario.replan_period_s is None:
        return None
    ms = np.array(result.replan_ms)
    return {
        "count": len(ms),
        "failed": result.replan_failures,
        "unsettled": result.replan_unsettled,
        "median_ms": float(np.median(ms)) if len(ms) else None,
        "max_ms": float(ms.max()) if len(ms) else None,
    }


def _law_ms(result: EpisodeResult) -> dict | None:
    """The controller's own time per control step [ms], median and max; ``None`` without steps."""
    if not result.law_ms:
        return None
    ms = np.array(result.law_ms)
    return {"median": float(np.median(ms)), "max": float(ms.max())}


def _joint_margin(result: EpisodeResult) -> float | None:
    """The least distance of any joint to its limit over the steps [rad] (negative: a joint
    left its range); ``None`` for the free camera or an episode of zero steps."""
    mount = result.scenario.robot.mount
    if mount is None or not result.steps:
        return None
    return float(mount.arm.limit_margin(np.array([r.q for r in result.steps])).min())


def _peak_acceleration(positions: Array, dt: float) -> float | None:
    """The largest acceleration [m/s^2] of the camera centre ``positions`` (n, 3), one per
    control period ``dt`` (second differences)."""
    if len(positions) < 3:
        return None
    return float(np.linalg.norm(np.diff(positions, n=2, axis=0), axis=1).max() / dt**2)


def _workspace_excess(s: Scenario, positions: Array) -> float | None:
    """The farthest [m] the camera centre ``positions`` (n, 3) went outside the scenario's
    workspace box (0 inside it), or ``None`` without a box."""
    lo, hi = s.constraints.workspace_min, s.constraints.workspace_max
    if lo is None or len(positions) == 0:
        return None
    out = np.maximum(lo - positions, 0.0) + np.maximum(positions - hi, 0.0)
    return float(np.linalg.norm(out, axis=1).max())


def _push_summary(result: EpisodeResult) -> dict | None:
    """The ``[servo] push`` fault: when it was set and when it displaced the camera (``None``: it
    did not, the episode having ended first), or ``None`` without one."""
    servo = result.scenario.servo
    if servo.push_at_s is None:
        return None
    return {
        "at_s": servo.push_at_s,
        "position_m": list(servo.push_position_m),
        "applied_at_s": result.pushed_at_s,
    }


def summary(result: EpisodeResult) -> dict:
    """The figures of an episode, as printed by ``vsplan run --json`` (``None`` where an episode
    of zero steps, one whose teaching failed, has no value)."""
    s, steps = result.scenario, result.steps
    cam, n, N = s.camera, len(steps), len(s.target_points)
    detected = np.array([r.uv_detected for r in steps]).reshape(n, N, 2)
    with np.errstate(invalid="ignore"):
        m_det = cam.margin(detected)
    positions = np.array([r.T_wc.t for r in steps]).reshape(n, 3)
    R = np.array([r.T_wc.R for r in steps]).reshape(n, 3, 3)
    m_true = cam.margins_batch(s.target_points_world, R, positions)
    last = steps[-1] if steps else None
    final_error = np.linalg.norm(last.uv_detected - result.uv_star, axis=1) if last else np.full(N, np.nan)
    bridged = np.array([r.bridged for r in steps]).reshape(n, N)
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
        "convergence_threshold_px": convergence_threshold_px(s),
        "final_feature_error_px": float(np.nanmax(final_error)) if np.isfinite(final_error).any() else None,
        "final_position_error_m": float(np.linalg.norm(last.T_wc.t - s.T_wc_desired.t)) if last else None,
        "final_rotation_error_rad": rotation_angle(last.T_wc.R.T @ s.T_wc_desired.R) if last else None,
        "min_margin_px": {"detected": _least(m_det), "true": _least(m_true)},
        "bridged_frames": int(bridged.any(axis=1).sum()),
        "bridged_features": int(bridged.sum()),
        "margin_px": s.constraints.margin_px,
        "path_length_m": float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()),
        "peak_acceleration_m_s2": _peak_acceleration(positions, s.servo.dt),
        "workspace_excess_m": _workspace_excess(s, positions),
        "straight_line_length_m": float(np.linalg.norm(s.T_wc_desired.t - s.T_wc_initial.t)),
        "trajectory_duration_s": result.trajectory_duration_s,
        "min_joint_margin_rad": _joint_margin(result),
        "replans": _replans(result),
        "uncertainty_excess_px": None if result.plan is None else result.plan.margin_excess_px,
        "plan_min_separation_px": None if result.plan is None else result.plan.min_separation_px,
        "plan_separation_short_px": None if result.plan is None else result.plan.separation_short_px,
        "control_law_ms": _law_ms(result),
        "saturated_steps": result.saturated_steps,
        "push": _push_summary(result),
        "controller_stats": result.controller_stats,
        "wall_time_s": result.wall_time_s,
        "ms_per_step": 1e3 * busy / n if n else None,
        "ms_per_step_split": {k: 1e3 * v / n if n else None for k, v in result.timings_s.items()},
    }
