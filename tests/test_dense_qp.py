"""The small dense QP wrapper (vsplan.dense_qp): answers equal an independent solver's (DAQP),
cold and warm-started, and infeasibility is reported as such."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers

from vsplan.dense_qp import DenseQP, QPData
from vsplan.errors import InfeasibleError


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
