"""The control loop of an episode, once it is set up (:func:`vsplan_sim.episode.run_episode`): every
step measure, track, control, actuate and step MuJoCo, with replanning, faults and the end test."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.controllers import controller_settings, controller_spec
from vsplan.controllers.base import ControlInput, ControlSetup
from vsplan.errors import InfeasibleError, SolverError
from vsplan.linalg import interp_columns
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import Plan
from vsplan.planning.trajectory import FeatureTrajectory
from vsplan.planning.uncertainty import TrackingModel, plan_with_uncertainty
from vsplan.poses import Pose, log_se3
from vsplan.servo import FeatureObserver, saturation_scale
from vsplan.settings.records import Scenario
from vsplan_sim.actuation import Actuator
from vsplan_sim.metrics import convergence_threshold_px, unsettled
from vsplan_sim.records import TIMED, EpisodeResult, StepRecord
from vsplan_sim.rigs import Rig
from vsplan_sim.scene import Scene
from vsplan_sim.sensors import Sensor
from vsplan_sim.tracking import FeatureTracker, TrackedFeatures

__all__ = ["ControlLoop", "feature_observer"]

Array = NDArray[np.float64]

#: The episode has diverged when the feature error exceeds this many times its initial value
#: plus the image diagonal, or the camera is this many times farther from the target than at the start.
DIVERGENCE_FACTOR = 10.0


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


class ControlLoop:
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
        settings = controller_settings(controller, scenario)
        self.law = self.spec.make(ControlSetup.from_scenario(scenario, cam, uv_star, T_co_star, settings))
        self.law_ms: list[float] = []  # the controller's own time per step [ms]
        self.saturated_steps = 0
        self.tracker = FeatureTracker(
            cam, scene.points_o, eye.marker_radius, T_co_0, scenario.sensor.max_lost_frames
        )
        self.actuator = Actuator(scenario.faults)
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
        push_at_s = self.scenario.faults.push_at_s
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
                finished = t >= duration and (push_at_s is None or self.pushed_at is not None)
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
        """The ``[faults] push``: at ``push_at_s``, displace the camera at once (camera frame)."""
        faults = self.scenario.faults
        if faults.push_at_s is not None and self.pushed_at is None and t >= faults.push_at_s:
            self.pushed_at = t
            self.rig.place(self.rig.commanded_pose() @ Pose(np.eye(3), np.array(faults.push_position_m)))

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
            self.replan_unsettled += unsettled(p)
            self.trajectory = FeatureTrajectory.replanned(
                p, camera=self.cam, servo=s.servo, duration=trajectory.duration, uv_start=tracked.uv,
                uv_end=self.uv_star, start_s=t, law=trajectory.law,
            )  # fmt: skip
        self.replan_ms.append((time.perf_counter() - start) * 1e3)

    def _command(self, inp: ControlInput) -> Array:
        """The controller's saturated twist for ``inp`` (the desired depths with
        ``faults.depth_error``, as the measured ones); its own time is logged."""
        servo = self.scenario.servo
        start = time.perf_counter()
        raw = self.law.velocity(replace(inp, Z_s=inp.Z_s * (1.0 + self.scenario.faults.depth_error)))
        self.law_ms.append((time.perf_counter() - start) * 1e3)
        scale = saturation_scale(raw, servo.max_linear_speed, servo.max_angular_speed)
        self.saturated_steps += scale > 1.0
        return raw / scale

    def _depths(self, tracked: TrackedFeatures) -> Array:
        """The controller's depths [m] (N,): from its pose estimate, with ``faults.depth_error``."""
        return tracked.T_co.transform(self.scene.points_o)[:, 2] * (1.0 + self.scenario.faults.depth_error)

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
            scenario=self.scenario, controller=self.controller, status=status, message=message,
            steps=tuple(self.steps), uv_star=self.uv_star, plan=plan, trajectory_duration_s=duration,
            timings_s=self.timings, wall_time_s=time.perf_counter() - wall_start, sensor=kind,
            replan_ms=tuple(self.replan_ms), replan_failures=self.replan_failures,
            law_ms=tuple(self.law_ms), controller_stats=self.law.stats(),
            saturated_steps=self.saturated_steps, pushed_at_s=self.pushed_at,
            replan_unsettled=self.replan_unsettled,
        )  # fmt: skip
