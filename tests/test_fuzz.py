"""Fuzzing scenario files: the library raises only its own errors, and every valid file plans."""

import copy
import json

import numpy as np
import pytest
import test_scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsplan.errors import InputError
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.scenario import load_scenario, scenario_to_toml

# The mutated files plan with the paper's method: a mutation can make the step tiny (11,202
# waypoints were seen), which the per-waypoint projection takes in its stride and the whole-path
# QP in a minute; the nudged ones (step >= 0.005) plan with the default, the whole-path QP.
BASE = test_scenario.BASE | {
    "constraints": {"margin_px": 20.0},
    "planner": {"step": 0.02, "method": "waypoint"},
    "servo": {"gain": 4.0},
    "sensor": {"noise_px": 0.0},
}

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
)  # fmt: skip
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=8,
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


@st.composite
def mutated(draw):
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(data) if p]
        path = draw(st.sampled_from(paths))
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "delete", "nudge", "add"]))
        last = path[-1]
        if action == "delete":
            del parent[last]
        elif action == "nudge" and isinstance(parent[last], float):
            parent[last] = parent[last] * draw(st.floats(0.5, 1.5)) + draw(st.floats(-0.2, 0.2))
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=6))] = draw(values)
        else:
            parent[last] = draw(values)
    return data


def _write(tmp_path, data, as_toml):
    if as_toml:
        try:
            text = scenario_to_toml(data)
        except TypeError:
            as_toml = False
    path = tmp_path / ("s.toml" if as_toml else "s.json")
    path.write_text(text if as_toml else json.dumps(data))
    return path


def _check_margins(p):
    """Every planned waypoint moved by the QP keeps the planning margin; the path, sampled
    densely and independently of the planner's own check, keeps the margin."""
    problem, cam = p.problem, p.problem.camera
    s = problem.settings
    for w in p.waypoints:
        m = cam.margins(problem.points_w, w.planned)
        if w.corrected:
            assert m.min() >= s.planning_margin_px - 1e-3, (w.index, m)
    sigma = np.linspace(0.0, 1.0, 4001)
    R, t = p.poses(sigma)
    uv, Z = cam.project_batch(problem.points_w, R, t)
    assert Z.min() >= s.depth_min_m - 1e-9
    assert cam.margin(uv).min() >= s.margin_px - 0.05


@pytest.mark.filterwarnings("error::RuntimeWarning")  # an overflow is a bug, not noise
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutated(), st.booleans())
def test_random_files_raise_only_input_errors_and_valid_ones_plan(tmp_path, data, as_toml):
    path = _write(tmp_path, data, as_toml)
    try:
        scenario = load_scenario(path)
    except InputError as e:
        message = str(e)
        assert message.startswith(f"{path}: ") and "\n" not in message and "expected" in message
        return
    p = plan(PlanningProblem.from_scenario(scenario))  # every valid scenario plans
    assert p.waypoints[0].sigma == 0.0 and p.waypoints[-1].sigma == 1.0
    _check_margins(p)


@st.composite
def nudged(draw):
    """Small changes of every number: mostly valid scenarios, with varied geometry."""
    data = copy.deepcopy(BASE)
    for path in [p for p in _paths(data) if p]:
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        if isinstance(parent[path[-1]], float) and path[0] in ("target", "initial", "desired"):
            parent[path[-1]] += draw(st.floats(-0.3, 0.3))
    data["constraints"]["margin_px"] = draw(st.floats(0.0, 60.0))
    data["planner"] = {"step": draw(st.floats(0.005, 0.5))}  # the default method
    return data


@pytest.mark.filterwarnings("error::RuntimeWarning")
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(nudged())
def test_nudged_scenarios_plan_or_are_refused_clearly(tmp_path, data):
    test_random_files_raise_only_input_errors_and_valid_ones_plan.hypothesis.inner_test(tmp_path, data, False)
