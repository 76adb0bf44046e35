"""The records of an episode: each control step, the outcome, and what ``on_step`` callbacks see."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vsplan.planning.result import Plan
from vsplan.planning.trajectory import FeatureTrajectory
from vsplan.poses import Pose
from vsplan.settings.records import Scenario
from vsplan_sim.scene import Scene

__all__ = [
    "TIMED",
    "EpisodeContext",
    "EpisodeInterrupted",
    "EpisodeResult",
    "StepRecord",
]

Array = NDArray[np.float64]

#: The parts of a control step that are timed (``EpisodeResult.timings_s``): the eye's render
#: (the scene update and the draw call), the read-back of its pixels (the software renderer
#: rasterizes when they are first read, so most of the drawing is timed here), the
#: detection, pose estimation and tracking, control (the desired features, the observer, the
#: control law, the actuator), logging (the step's record, the ground truth, and ``on_step``:
#: the video, when one is written) and simulation.
TIMED = ("render", "readback", "detect", "pose", "control", "log", "simulate")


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
