"""The small dense QP wrapper (vsplan.qp.dense): answers equal an independent solver's (DAQP),
cold and warm-started, and infeasibility is reported as such."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers

from vsplan.errors import InfeasibleError
from vsplan.qp.dense import DenseQP, QPData


def _random_qp(rng: np.random.Generator) -> QPData:
    """Feasible by construction (a point ``x0`` inside every constraint), with active bounds."""
    M = rng.normal(size=(7, 7))
    A, G = rng.normal(size=(3, 7)), rng.normal(size=(6, 7))
    x0 = rng.uniform(-0.15, 0.15, 7)
    return QPData.make(
        M @ M.T + 0.1 * np.eye(7), 3.0 * rng.normal(size=7), A=A, b=A @ x0,
        G=G, h=G @ x0 + 0.05 * rng.random(6), lb=np.full(7, -0.3), ub=np.full(7, 0.3),
    )  # fmt: skip


def _daqp(qp: QPData) -> np.ndarray:
    return qpsolvers.solve_qp(qp.H, qp.c, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub, solver="daqp")


def test_dense_qp_equals_daqp_on_random_problems():
    rng = np.random.default_rng(2)
    solver = DenseQP()
    for _ in range(40):
        qp = _random_qp(rng)
        np.testing.assert_allclose(solver.solve(qp), _daqp(qp), atol=1e-8)


def test_warm_started_answers_equal_daqp_along_a_drifting_problem():
    """A sequence of nearby problems (as a controller's), each warm-started from the previous
    answer and its multipliers: the box goes in as rows then, and answers stay exact."""
    rng = np.random.default_rng(5)
    qp, solver, x = _random_qp(rng), DenseQP(), None
    active = 0
    for _ in range(30):
        qp = dataclasses.replace(qp, c=qp.c + 0.2 * rng.normal(size=7))
        x = solver.solve(qp, x0=x, z0=solver.z if x is not None else None)
        ref = _daqp(qp)
        np.testing.assert_allclose(x, ref, atol=1e-8)
        active += int(np.isclose(np.abs(ref), 0.3, atol=1e-9).any())
    assert active >= 5  # the box was binding in some of them
    assert len(solver.z) == 6 + 14  # the rows, then the 7 upper and 7 lower bounds


def test_dense_qp_reports_an_infeasible_problem():
    qp = QPData.make(np.eye(2), np.zeros(2), G=np.array([[1.0, 0.0], [-1.0, 0.0]]), h=np.array([-1.0, -1.0]))
    with pytest.raises(InfeasibleError):
        DenseQP().solve(qp)
    with pytest.raises(InfeasibleError):
        DenseQP().solve(qp, x0=np.zeros(2))


@pytest.mark.parametrize("short", [2e-9, 5e-8])
def test_a_qp_met_only_to_within_roundoff_is_solved_to_that(short):
    """``x1 + x2 = 2 + short`` in the box ``[0, 1]^2``: the constraints hold only to within
    ``short`` (below ``FEASIBILITY_TOL``). ProxQP asked for ``EPS_ABS`` does not solve it; the
    wrapper then asks for ``NEAR_INFEASIBLE_EPS`` times the least violation, and the answer is
    the box's corner to within that."""
    from proxsuite import proxqp

    from vsplan.qp.dense import EPS_ABS, FEASIBILITY_TOL, NEAR_INFEASIBLE_EPS, least_violation

    qp = QPData.make(
        np.eye(2), np.array([0.3, -0.2]), A=np.array([[1.0, 1.0]]), b=np.array([2.0 + short]),
        lb=np.zeros(2), ub=np.ones(2),
    )  # fmt: skip
    assert EPS_ABS < least_violation(qp) < FEASIBILITY_TOL
    first = DenseQP._solver(qp, careful=False)
    first.solve()
    assert first.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED
    x = DenseQP().solve(qp)
    bound = NEAR_INFEASIBLE_EPS * least_violation(qp)
    assert np.abs(x - 1.0).max() <= bound
    assert abs(x.sum() - qp.b[0]) <= bound
    with pytest.raises(InfeasibleError):
        DenseQP().solve(dataclasses.replace(qp, b=np.array([2.0 + 1e-6])))
