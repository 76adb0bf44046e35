"""vsplan: visual servoing with guaranteed feature visibility.

The planning library, pure numpy + ProxSuite (no MuJoCo): camera model and poses
(:mod:`vsplan.camera`, :mod:`vsplan.rotations`, :mod:`vsplan.poses`), scenario files
(:mod:`vsplan.scenario`), constraints (:mod:`vsplan.constraints`), the QP
(:mod:`vsplan.qp`), and the planning package (:mod:`vsplan.planning`: the straight-line path of
eq. (9)-(11), the corrected plan, the margins from the stated uncertainties).
"""

from vsplan.camera import Camera
from vsplan.errors import InfeasibleError, InputError, SolverError, VsplanError
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import Plan, Waypoint
from vsplan.poses import Pose
from vsplan.scenario import load_scenario
from vsplan.settings.records import Scenario

__all__ = [
    "Camera",
    "InfeasibleError",
    "InputError",
    "Plan",
    "PlanningProblem",
    "Pose",
    "Scenario",
    "SolverError",
    "VsplanError",
    "Waypoint",
    "load_scenario",
    "plan",
]


def __getattr__(name: str) -> object:
    """``plan`` (:func:`vsplan.planning.planner.plan`) on first use (PEP 562): the planner loads ProxSuite
    and SciPy (0.2 s), which a program that only reads scenarios or draws videos does not need."""
    if name != "plan":
        raise AttributeError(f"module 'vsplan' has no attribute {name!r}")
    from vsplan.planning.planner import plan

    globals()["plan"] = plan
    return plan


__version__ = "0.2.0"
