"""vsplan: visual servoing with guaranteed feature visibility.

The planning library, pure numpy + ProxSuite (no MuJoCo): camera model and poses
(:mod:`vsplan.camera`, :mod:`vsplan.rotations`, :mod:`vsplan.poses`), scenario files
(:mod:`vsplan.scenario`), constraints (:mod:`vsplan.constraints`), the QP
(:mod:`vsplan.qp`), and the planning package (:mod:`vsplan.planning`: the straight-line path of
eq. (9)-(11), the corrected plan, the margins from the stated uncertainties).

The names below are loaded on first use (PEP 562): ``import vsplan`` itself imports only the
standard library, so the command line and the plug-in registry can read it before the numerical
libraries load.
"""

from __future__ import annotations

from vsplan.lazy import lazy_names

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
    "plan_scenario",
]

#: Where each public name is defined.
_HOMES = {
    "Camera": "vsplan.camera",
    "InfeasibleError": "vsplan.errors",
    "InputError": "vsplan.errors",
    "SolverError": "vsplan.errors",
    "VsplanError": "vsplan.errors",
    "Plan": "vsplan.planning.result",
    "Waypoint": "vsplan.planning.result",
    "PlanningProblem": "vsplan.planning.problem",
    "Pose": "vsplan.poses",
    "Scenario": "vsplan.settings.records",
    "load_scenario": "vsplan.scenario",
    "plan": "vsplan.planning.planner",
    "plan_scenario": "vsplan.planning.uncertainty",
}


__getattr__, __dir__ = lazy_names("vsplan", _HOMES, globals(), __all__)


__version__ = "0.2.0"
