import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import exact_projection, random_rotation

from vsplan.camera import Camera
from vsplan.constraints import (
    DepthConstraint,
    LinearRows,
    VisibilityConstraint,
    WorkspaceConstraint,
    stack_rows,
)
from vsplan.errors import InfeasibleError
from vsplan.qp import KKT_TOL, ProjectionQP, closest_violation, kkt_residuals

CAM = Camera(width=512, height=512, fx=1000.0, fy=1000.0, cx=256.0, cy=256.0)


def random_instance(rng):
    """A visibility QP like the planner's: random rotation, target, margin, t_hat; sometimes a box."""
    R = random_rotation(rng)
    n = int(rng.integers(4, 7))
    points = rng.uniform(-0.3, 0.3, size=(n, 3))
    margin = float(rng.uniform(0.0, 60.0))
    cs = [
        VisibilityConstraint(CAM, points, margin, margin),
        DepthConstraint(points, float(rng.uniform(0.01, 0.5))),
    ]
    centre = points.mean(axis=0) - R[:, 2] * rng.uniform(0.5, 3.0)
    if rng.random() < 0.3:  # a box around a feasible-looking camera position, sometimes cutting
        half = rng.uniform(0.3, 3.0, size=3)
        cs.append(WorkspaceConstraint(centre - half, centre + half))
    t_hat = centre + rng.normal(size=3) * rng.uniform(0.1, 2.0)
    return t_hat, stack_rows(cs, R)


def test_qp_agrees_with_exact_active_set_enumeration():
    rng = np.random.default_rng(12345)
    qp = ProjectionQP()  # one object: every solve warm-starts from an unrelated previous problem
    solved = disagreements = infeasible = 0
    worst = 0.0
    for _ in range(1500):
        t_hat, rows = random_instance(rng)
        exact = exact_projection(rows.G, rows.h, t_hat)
        if exact is None:
            with pytest.raises(InfeasibleError):
                qp.solve(t_hat, rows)
            infeasible += 1
            continue
        t = qp.solve(t_hat, rows).t
        err = float(np.linalg.norm(t - exact))
        worst = max(worst, err)
        disagreements += err > 1e-6
        solved += 1
    assert solved >= 1000
    assert disagreements == 0, f"worst error {worst:.3g} m"


def _rows_strategy():
    quat = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1)
    vec = st.tuples(*[st.floats(-3, 3)] * 3).map(np.array)
    return st.tuples(quat, vec, st.integers(0, 2**32 - 1))


def _instance(params):
    q, t_hat, seed = params
    w, x, y, z = np.array(q) / np.linalg.norm(q)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    points = np.random.default_rng(seed).uniform(-0.3, 0.3, size=(4, 3))
    rows = stack_rows([VisibilityConstraint(CAM, points, 20.0, 20.0), DepthConstraint(points, 0.05)], R)
    return t_hat, rows


@settings(max_examples=300, deadline=None)
@given(_rows_strategy())
def test_solution_is_feasible_and_satisfies_kkt(params):
    t_hat, rows = _instance(params)
    answer = ProjectionQP().solve(t_hat, rows)
    res = kkt_residuals(t_hat, rows, answer.t, answer.z)
    assert res["primal"] <= KKT_TOL
    assert res["dual"] <= KKT_TOL
    assert res["stationarity"] <= KKT_TOL
    assert res["complementarity"] <= KKT_TOL


@settings(max_examples=200, deadline=None)
@given(_rows_strategy(), st.floats(0.05, 1.0))
def test_feasible_t_hat_is_returned_unchanged(params, shrink):
    _, rows = _instance(params)
    # a strictly feasible point: the projection of anything, pulled back along the view direction
    inner = ProjectionQP().solve(np.zeros(3), rows).t
    optical_axis = rows.G[-1]  # the last row is a depth row, its normal the optical axis
    t_hat = inner - shrink * optical_axis  # move back: deeper, closer to the image centre
    assert rows.residual(t_hat).max() <= 0.0
    np.testing.assert_allclose(ProjectionQP().solve(t_hat, rows).t, t_hat, atol=1e-9)


def test_infeasible_problem_raises_typed_error():
    rows = LinearRows(
        np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([-1.0, -1.0])
    )  # x <= -1, x >= 1
    assert closest_violation(rows) == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(InfeasibleError, match="least violation 1 m"):
        ProjectionQP().solve(np.zeros(3), rows)


def test_warm_start_sequence_reports_timings():
    rng = np.random.default_rng(7)
    t_hat, rows = random_instance(rng)
    qp = ProjectionQP()
    first = qp.solve(t_hat, rows)
    second = qp.solve(t_hat + 1e-3, rows)
    assert not first.warm and second.warm
    assert first.solve_us > 0 and second.solve_us > 0
    np.testing.assert_allclose(second.t, exact_projection(rows.G, rows.h, t_hat + 1e-3), atol=1e-6)


def test_infeasible_families_are_refused_as_the_exact_enumeration_says():
    """Two families of infeasible instances: a workspace box beyond the target along the view
    (every point behind the camera: infeasible by construction), and a small box off to the side
    (decided by the exact enumeration). ProxSuite must refuse exactly those."""
    rng = np.random.default_rng(99)
    qp = ProjectionQP()
    refused = 0
    for k in range(400):
        R = random_rotation(rng)
        points = rng.uniform(-0.3, 0.3, size=(int(rng.integers(4, 7)), 3))
        margin, depth_min = float(rng.uniform(0.0, 60.0)), float(rng.uniform(0.01, 0.3))
        half = rng.uniform(0.01, 0.3, size=3)
        if k % 2 == 0:  # beyond the target: depths <= 0.3 sqrt(3) + |half| - d < 0
            d = 0.6 + np.linalg.norm(half) + depth_min + rng.uniform(0.0, 1.0)
            centre, certain = points.mean(axis=0) + d * R[:, 2], True
        else:  # to the side of the view cone at 1-3 m
            side = R[:, 0] * rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 3.0)
            centre, certain = points.mean(axis=0) - R[:, 2] * rng.uniform(1.0, 3.0) + side, False
        cs = [
            VisibilityConstraint(CAM, points, margin, margin),
            DepthConstraint(points, depth_min),
            WorkspaceConstraint(centre - half, centre + half),
        ]
        rows = stack_rows(cs, R)
        t_hat = centre + rng.normal(size=3)
        exact = exact_projection(rows.G, rows.h, t_hat)
        assert (exact is None) or not certain
        if exact is None:
            assert closest_violation(rows) > KKT_TOL
            with pytest.raises(InfeasibleError):
                qp.solve(t_hat, rows)
            refused += 1
        else:
            np.testing.assert_allclose(qp.solve(t_hat, rows).t, exact, atol=1e-6)
    assert refused >= 250


def test_batch_projection_is_exact_and_refuses_to_guess_on_infeasible_instances():
    """``project_batch`` on the binding rows of 800 random instances at once, against the exact
    enumeration on the full rows; infeasible ones are left unverified (ProxSuite's to decide)."""
    from vsplan.qp import project_batch

    rng = np.random.default_rng(12345)
    instances = [random_instance(rng) for _ in range(800)]
    exact = [exact_projection(rows.G, rows.h, t_hat) for t_hat, rows in instances]
    by_size: dict[int, list[int]] = {}
    for i, (_, rows) in enumerate(instances):
        by_size.setdefault(len(rows.h), []).append(i)
    checked = 0
    for idx in by_size.values():  # the binding rows of instances with and without a box
        rows = [_binding(instances[i]) for i in idx]
        t, verified = project_batch(
            np.array([instances[i][0] for i in idx]),
            LinearRows(np.array([r.G for r in rows]), np.array([r.h for r in rows])),
        )
        for j, i in enumerate(idx):
            assert verified[j] == (exact[i] is not None)
            if verified[j]:
                np.testing.assert_allclose(t[j], exact[i], atol=1e-12)
                checked += 1
    assert checked >= 750


def _binding(instance):
    """The instance's binding rows, picked here from its full rows: of each block of rows that
    share a normal (4 borders, depth), the one of least offset; the box rows as they are."""
    _, rows = instance
    k = len(rows.h)
    n = (k - 6) // 5 if k % 5 == 1 else k // 5  # with a box: 5 n + 6 rows
    picked = [b * n + int(np.argmin(rows.h[b * n : (b + 1) * n])) for b in range(5)]
    keep = picked + list(range(5 * n, k))
    return LinearRows(rows.G[keep], rows.h[keep])
