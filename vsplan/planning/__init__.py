"""Planning: from a scenario's two views to the camera path the controllers track.

Named stages, each a module, behind one entry (:func:`vsplan.planning.planner.plan` for a fixed
margin, :func:`vsplan.planning.uncertainty.plan_scenario` for the margins the stated
uncertainties call for):

- :mod:`~vsplan.planning.problem`: the planning problem (camera, target, views, constraints);
- :mod:`~vsplan.planning.straight`: the straight path of eq. (9)-(11), rotation on the geodesic;
- :mod:`~vsplan.planning.planner`: the per-waypoint QP of eq. (12)-(16) or the whole-path QP
  (:mod:`~vsplan.planning.path_qp`), then the dense check between waypoints
  (:mod:`~vsplan.planning.dense_check`, :mod:`~vsplan.planning.support`), rotation adaptation
  (:mod:`~vsplan.planning.adapt`) and marker separation (:mod:`~vsplan.planning.separation`);
- :mod:`~vsplan.planning.joints` and :mod:`~vsplan.planning.joint_path`: an arm's joints in the
  plan (per waypoint, or the path in joint space);
- :mod:`~vsplan.planning.uncertainty`: the rounds of margins from the tracking bound;
- :mod:`~vsplan.planning.result`: the plan (:class:`~vsplan.planning.result.Plan`), its
  summary, poses and dense samples; :mod:`~vsplan.planning.infeasible`: why a waypoint has none.

Importing the package loads no solver: ``plan`` and ``plan_scenario`` are imported on first use.
"""

__all__ = ["plan", "plan_scenario"]


def __getattr__(name: str) -> object:
    """``plan`` and ``plan_scenario`` on first use (PEP 562): they load ProxSuite and SciPy."""
    if name == "plan":
        from vsplan.planning.planner import plan as entry
    elif name == "plan_scenario":
        from vsplan.planning.uncertainty import plan_scenario as entry
    else:
        raise AttributeError(f"module 'vsplan.planning' has no attribute {name!r}")
    globals()[name] = entry
    return entry
