"""The whole-path plan (``[planner] method = "path"``): its QP against ProxSuite, its limits,
the plan it gives (smooth, inside the margins, ends fixed) and an episode that tracks it."""

from dataclasses import replace

import numpy as np
import pytest

from vsplan.errors import InputError, SolverError
from vsplan.planning.path_qp import path_qp, smooth_positions, solve_active_set, solve_proxqp
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import max_turn_deg, path_min_margin
from vsplan.planning.result import summary as plan_summary
from vsplan.planning.uncertainty import plan_scenario
from vsplan.scenario import load_scenario
from vsplan_sim.episode import run_episode, summary


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


@pytest.fixture(scope="module")
def plans(paper):
    return {m: plan_scenario(replace(paper, planner_method=m)) for m in ("waypoint", "path")}


def paper_qp(paper, smoothing=0.05):
    problem = PlanningProblem.from_scenario(paper)
    sig = problem.straight.sigmas(problem.step)
    R, t = problem.straight.rotation(sig), problem.straight.position(sig)
    return problem, sig, R, t, path_qp(problem, sig, R, t, smoothing)


def test_the_active_set_answer_is_proxsuites(paper):
    """The active-set solver and ProxSuite's sparse ProxQP (an independent solver) agree on
    `paper`'s whole-path QP: the same centres to 1e-7 m, the same objective, every row met."""
    *_, qp = paper_qp(paper)
    answer = solve_active_set(qp, None)
    assert answer.solved
    x, active = answer.x, answer.active
    x_ref = solve_proxqp(qp)
    assert np.abs(x - x_ref).max() < 1e-7
    assert qp.objective(x) == pytest.approx(qp.objective(x_ref), rel=1e-12)
    assert (qp.C @ x - qp.u).max() <= 1e-9
    assert 50 < active.sum() < len(active)  # a real contact, not all rows


def test_proxqp_solves_an_ill_conditioned_path_qp(paper):
    """A long smoothing length (0.2) makes ``H``'s condition number about 1e8 and ``|H x|``
    about 1e5: ProxQP's dual residual cannot reach an absolute 1e-10 there (it ran out of
    iterations), its relative tolerance ends it. Its answer has the objective of the active-set
    method's, whose KKT conditions were checked; the centres themselves agree only to about
    1e-5 m, the objective being that flat along ``H``'s weakest direction."""
    *_, qp = paper_qp(paper, smoothing=0.2)
    x = solve_proxqp(qp)  # raises SolverError where ProxQP does not end SOLVED
    answer = solve_active_set(qp, None)
    assert answer.solved
    assert qp.objective(x) == pytest.approx(qp.objective(answer.x), rel=1e-12)
    assert (qp.C @ x - qp.u).max() <= 1e-9
    assert answer.active.sum() > 10  # a real contact


def test_a_warm_start_that_misleads_proxqp_is_solved_cold(paper, monkeypatch):
    """Where the active-set method stops far off and ProxQP, warm-started there, fails (seen
    with dependent rows on a thin rail), ProxQP solved cold gives the answer."""
    import vsplan.planning.path_qp as path_module

    problem, sig, R, t, qp = paper_qp(paper)
    reference, _ = smooth_positions(problem, sig, R, t, 0.05)
    n, rows = qp.H.shape[0], len(qp.u)
    lost = path_module.ActiveSetAnswer(np.full(n, 7.0), np.zeros(rows), np.zeros(rows, dtype=bool), False)
    monkeypatch.setattr(path_module, "solve_active_set", lambda *_: lost)
    starts = []

    def proxqp(path, start=None):
        starts.append(start)
        if start is not None:
            raise SolverError("ProxQP did not solve the whole-path QP (PROXQP_PRIMAL_INFEASIBLE)")
        return solve_proxqp(path)

    monkeypatch.setattr(path_module, "solve_proxqp", proxqp)
    out, _ = smooth_positions(problem, sig, R, t, 0.05)
    assert starts == [lost, None]  # warm from the lost iterate, then cold
    assert np.abs(out - reference).max() < 1e-7


def test_no_active_row_gives_the_straight_path(paper):
    """With no row binding (margins 0, the three points the straight path keeps in view) the
    QP's minimum is the straight path itself, of cost 0 (analytic)."""
    problem, sig, R, t, _ = paper_qp(paper)
    loose = replace(problem.settings, planning_margin_u_px=0.0, planning_margin_v_px=0.0, margin_u_px=0.0)
    loose = replace(loose, margin_v_px=0.0)
    problem = replace(problem, settings=loose, points_w=problem.points_w[1:], method="path")  # point 0 leaves
    answer = solve_active_set(path_qp(problem, sig, R, t, 0.05), None)
    x, active = answer.x, answer.active
    assert answer.solved and not active.any()
    assert np.abs(x - t[1:-1].ravel()).max() < 1e-9


def test_a_short_smoothing_length_approaches_the_papers_projection(paper):
    """As the smoothing length goes to 0 the QP falls apart into the paper's projections, one
    per waypoint: with 1e-3 the centres are within 1 mm of them."""
    problem = PlanningProblem.from_scenario(paper)
    waypoint = plan(problem)
    sharp = plan(replace(problem, method="path", smoothing=1e-3))
    sig = waypoint.sigmas[~waypoint.inserted]
    t_w = waypoint.planned_positions[~waypoint.inserted]
    t_p = np.stack([np.interp(sig, sharp.sigmas, sharp.planned_positions[:, k]) for k in range(3)], axis=1)
    assert np.abs(t_p - t_w).max() < 1e-3
    smooth = plan(replace(problem, method="path"))
    assert np.abs(smooth.planned_positions - smooth.straight_positions).max() > 1e-3  # it did move


def test_the_path_plan_is_smooth_keeps_the_margin_and_the_ends(plans):
    w, p = plans["waypoint"], plans["path"]
    problem = p.problem
    assert p.problem.method == "path" and w.problem.method == "waypoint"
    # ends are the given poses
    assert np.allclose(p.planned_positions[[0, -1]], [problem.T_wc_initial.t, problem.T_wc_desired.t], atol=0)
    # inside the planning margin everywhere between waypoints, as the paper's plan
    m = problem.settings.planning_margin_px
    assert path_min_margin(problem, p.sigmas, p.planned_positions) >= m - 0.05
    # smooth: the largest turn between consecutive segments is under 1 degree (the paper's 27.7)
    assert max_turn_deg(p.planned_positions) < 1.0 < 20.0 < max_turn_deg(w.planned_positions)
    f_p, f_w = plan_summary(p), plan_summary(w)
    assert f_p["path_length_m"]["planned"] <= f_w["path_length_m"]["planned"]
    assert f_p["method"] == "path"
    assert f_p["max_turn_deg"]["planned"] == pytest.approx(max_turn_deg(p.planned_positions))


def test_every_builtin_plans_with_the_path_method():
    """Every built-in scenario plans with `path` too, inside the margin at every dense sample."""
    from vsplan.scenario import builtin_scenarios

    for name in builtin_scenarios():
        s = load_scenario(name)
        p = plan_scenario(replace(s, planner_method="path"))
        margin = path_min_margin(p.problem, p.sigmas, p.planned_positions)
        assert margin >= s.constraints.margin_px, name


def test_an_episode_tracks_the_path_plan_with_smaller_accelerations(paper):
    """Closed loop (projection sensor) on `paper`: both methods converge keeping 20 px; the
    camera's peak acceleration is at least 10 times lower on the smooth path."""
    out = {}
    for m in ("waypoint", "path"):
        s = summary(run_episode(replace(paper, planner_method=m), "planned", sensor="projection"))
        assert s["status"] == "converged" and s["min_margin_px"]["true"] >= 20.0, m
        out[m] = s["peak_acceleration_m_s2"]
    assert out["path"] * 10.0 < out["waypoint"]


@pytest.mark.parametrize(
    ("planner", "message"),
    [
        ({"method": "spline"}, r"planner\.method = 'spline': expected one of waypoint, path"),
        ({"smoothing": 0.0}, r"planner\.smoothing = 0\.0: expected a progress in \(0, 1\]"),
        ({"smoothing": 2}, r"planner\.smoothing = 2: expected a progress in \(0, 1\]"),
    ],
)
def test_bad_planner_settings_are_named(planner, message):
    with pytest.raises(InputError, match=message):
        load_scenario("paper", {f"planner.{k}": v for k, v in planner.items()})


def test_the_cli_method_option_and_a_sweep_of_methods(capsys):
    import json

    from vsplan_cli.commands.bench import _sweep
    from vsplan_cli.main import main

    assert main(["plan", "paper", "--json", "--method", "path"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["method"] == "path" and figures["max_turn_deg"]["planned"] < 1.0
    assert figures["inserted"] == 0 and figures["min_margin_px"]["planned"] >= 22.0
    assert main(["plan", "paper", "--method", "spline"]) == 2
    assert "planner.method = 'spline': expected one of waypoint, path" in capsys.readouterr().err
    assert _sweep("planner.method=waypoint,path") == ("planner.method", ("waypoint", "path"))
    assert _sweep("sensor.noise_px=0,0.5") == ("sensor.noise_px", (0, 0.5))
    with pytest.raises(InputError, match="--sweep"):
        _sweep("sensor.noise_px=0,a b")


def test_proxqp_warm_started_from_the_active_set_gives_the_cold_answer(paper):
    """Where the active-set method cycles, ProxQP finishes from its last iterate: warm-started
    from an iterate it reaches the answer of a cold start."""
    *_, qp = paper_qp(paper)
    answer = solve_active_set(qp, None)
    rough = replace(answer, x=answer.x + 1e-3, solved=False)  # an iterate off the answer
    assert np.abs(solve_proxqp(qp, rough) - solve_proxqp(qp)).max() < 1e-7
