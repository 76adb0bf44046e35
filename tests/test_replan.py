"""Online replanning (``[planner] replan_period_s``) and the push fault (``[faults] push_*``)."""

import numpy as np
import pytest

from vsplan.scenario import load_scenario
from vsplan_sim.episode import run_episode, summary

PUSH = {"faults.push_at_s": 3.0, "faults.push_position_m": [0.2, 0.0, 0.0]}


def _paper(**overrides):
    return load_scenario("paper", {"sensor.type": "projection", **overrides})


def test_a_push_displaces_the_camera_at_once_in_its_own_frame():
    calm = run_episode(_paper(**{"servo.max_steps": 320}), "planned")
    pushed = run_episode(_paper(**{"servo.max_steps": 320, **PUSH}), "planned")
    k = next(i for i, r in enumerate(pushed.steps) if r.t >= 3.0)
    for i in range(k):  # the same episode until then
        np.testing.assert_array_equal(pushed.steps[i].T_wc.t, calm.steps[i].T_wc.t)
    before = calm.steps[k].T_wc
    np.testing.assert_allclose(pushed.steps[k].T_wc.t - before.t, before.R @ [0.2, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(pushed.steps[k].T_wc.R, before.R, atol=1e-12)


def _after_push(result) -> float:
    """The least true margin [px] from the step after the push on (the push's own displacement
    is the disturbance: no controller acts on it)."""
    camera = result.scenario.camera
    t = np.array([r.t for r in result.steps])
    k = int(np.flatnonzero(t >= PUSH["faults.push_at_s"] - 1e-9)[0])
    moved = [np.linalg.norm(result.steps[i].T_wc.t - result.steps[i - 1].T_wc.t) for i in (k, k + 1)]
    k += int(np.argmax(moved))  # the step at which the camera jumped
    return min(float(camera.margin(r.uv_true).min()) for r in result.steps[k + 1 :])


def test_replanning_keeps_the_margin_where_the_fixed_plan_loses_it_after_a_push():
    fixed_run = run_episode(_paper(**PUSH), "planned")
    replanned_run = run_episode(_paper(**PUSH, **{"planner.replan_period_s": 0.25}), "planned")
    fixed, replanned = summary(fixed_run), summary(replanned_run)
    assert fixed["replans"] is None
    # the fixed plan steers the displaced camera back to a plan made for where it was
    assert fixed["status"] == "converged" and _after_push(fixed_run) < 19.5
    # replanning from the current pose estimate and image plans the way back with the margin
    assert replanned["status"] == "converged" and _after_push(replanned_run) >= 20.0
    r = replanned["replans"]
    duration = replanned["trajectory_duration_s"]
    assert r["failed"] == 0 and r["count"] == int(np.floor(duration / 0.25)) - 1  # none in the last period
    assert r["median_ms"] > 0.0


def test_replans_on_a_rail_are_slowed_where_their_centres_jump():
    """``rail_turn`` replanning every second (4 times in its 5.5 s trajectory on the limits time law,
    not in its last period): each replanned path's centre slides along the rail
    where the turning camera's feasible stretch moves, at other progresses than the first
    plan's; its trajectory is slowed there too (``FeatureTrajectory.replanned``), so no control
    period saturates (21 did while replans kept the episode's law as it was), and the features
    keep the margin."""
    s = summary(run_episode(load_scenario("rail_turn", {"planner.replan_period_s": 1.0}), "planned"))
    assert s["status"] == "converged" and s["replans"]["count"] >= 4 and s["replans"]["failed"] == 0
    assert s["saturated_steps"] == 0
    assert s["min_margin_px"]["true"] >= 20.0


def test_a_push_after_the_trajectory_is_waited_for_and_reported():
    """A push at the goal (13 s, after `paper`'s 10.08 s trajectory): the episode does not end
    converged before it, comes back after it, and says when it was applied; with a step limit
    that ends the episode first, it says that the push was not applied."""
    at_goal = {"faults.push_at_s": 13.0, "faults.push_position_m": [0.05, 0.0, 0.0]}
    result = run_episode(_paper(**at_goal), "planned")
    assert result.converged and result.pushed_at_s == pytest.approx(13.0, abs=0.011)
    k = next(i for i, r in enumerate(result.steps) if r.t >= result.pushed_at_s)
    before, after = result.steps[k - 1].T_wc, result.steps[k].T_wc
    np.testing.assert_allclose(after.t - before.t, before.R @ [0.05, 0.0, 0.0], atol=1e-6)
    assert result.steps[-1].t > result.pushed_at_s + 0.25  # a convergence window after the push
    s = summary(result)
    assert s["push"] == {"at_s": 13.0, "position_m": [0.05, 0.0, 0.0], "applied_at_s": result.pushed_at_s}
    assert s["final_position_error_m"] < 1e-3
    short = run_episode(_paper(**at_goal, **{"servo.max_steps": 1100}), "planned")
    assert short.status == "max_steps" and short.pushed_at_s is None  # converged, but the push was due
    assert summary(short)["push"]["applied_at_s"] is None
    assert summary(run_episode(_paper(**{"servo.max_steps": 5}), "planned"))["push"] is None


def test_plans_whose_margins_did_not_settle_are_counted(monkeypatch):
    """Stopped after one round with margins (`paper` needs three), the episode's first plan and
    its replans end unsettled, and the summary says so; with the default rounds none is."""
    import vsplan.planning.uncertainty

    every_2s = {"planner.replan_period_s": 2.0}
    s = summary(run_episode(_paper(**every_2s), "planned"))
    assert (
        s["replans"]["unsettled"] == 0
        and s["uncertainty_excess_px"] <= vsplan.planning.uncertainty.SETTLED_PX
    )
    monkeypatch.setattr(vsplan.planning.uncertainty, "MAX_ROUNDS", 1)
    s = summary(run_episode(_paper(**every_2s), "planned"))
    assert s["uncertainty_excess_px"] > 0.5
    r = s["replans"]
    assert r["count"] == 4 and r["failed"] == 0 and 1 <= r["unsettled"] <= 4
