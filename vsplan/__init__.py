"""vsplan: visual servoing with guaranteed feature visibility.

The planning library, pure numpy + ProxSuite (no MuJoCo): camera model and poses
(:mod:`vsplan.camera`, :mod:`vsplan.rotations`, :mod:`vsplan.poses`), scenario files
(:mod:`vsplan.scenario`), constraints (:mod:`vsplan.constraints`), the QP
(:mod:`vsplan.qp`), the straight-line planner of eq. (9)-(11) (:mod:`vsplan.straight`) and the
corrected plan (:mod:`vsplan.planner`, :mod:`vsplan.plan`).
"""

from vsplan.camera import Camera
from vsplan.errors import InfeasibleError, InputError, SolverError, VsplanError
from vsplan.plan import Plan, Waypoint
from vsplan.poses import Pose
from vsplan.problem import PlanningProblem
from vsplan.scenario import Scenario, load_scenario

# The import above bound ``plan`` to the submodule; ``vsplan.plan`` is the planner's function,
# imported when first used (``__getattr__`` below).
del plan  # noqa: F821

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
    """``plan`` (:func:`vsplan.planner.plan`) on first use (PEP 562): the planner loads ProxSuite
    and SciPy (0.2 s), which a program that only reads scenarios or draws videos does not need."""
    if name != "plan":
        raise AttributeError(f"module 'vsplan' has no attribute {name!r}")
    from vsplan.planner import plan

    globals()["plan"] = plan
    return plan


__version__ = "0.2.0"
