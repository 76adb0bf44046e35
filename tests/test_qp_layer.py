"""The QP layer's shared parts: ProxQP's settings (vsplan.qp.settings), the sparse solve
(vsplan.qp.sparse) and the one infeasibility test (vsplan.qp.dense.least_violation)."""

import numpy as np
import pytest
import scipy.sparse as sp
from proxsuite import proxqp

from vsplan.constraints import LinearRows
from vsplan.qp import (
    DenseQP,
    ProxSettings,
    QPData,
    closest_violation,
    configure,
    least_violation,
    solve_sparse,
)


def test_configure_sets_what_is_stated_and_leaves_proxqps_defaults_elsewhere():
    fresh, qp = proxqp.dense.QP(3, 0, 2), proxqp.dense.QP(3, 0, 2)
    configure(qp, ProxSettings(eps_abs=1e-9, duality_gap=True, max_iter=77, guess="given", mu_in=1e-5))
    s, d = qp.settings, fresh.settings
    assert (s.eps_abs, s.eps_rel, s.max_iter) == (1e-9, 0.0, 77)
    assert s.check_duality_gap and (s.eps_duality_gap_abs, s.eps_duality_gap_rel) == (1e-9, 0.0)
    assert s.initial_guess == proxqp.InitialGuess.WARM_START and s.default_mu_in == 1e-5
    # not stated: ProxQP's own
    assert (s.eps_primal_inf, s.eps_dual_inf, s.max_iter_in) == (
        d.eps_primal_inf,
        d.eps_dual_inf,
        d.max_iter_in,
    )
    assert s.nb_iterative_refinement == d.nb_iterative_refinement
    cold = proxqp.dense.QP(3, 0, 2)
    configure(cold, ProxSettings(eps_abs=1e-9, mu_in=1e-5))  # no given start: mu_in is not used
    assert cold.settings.initial_guess == d.initial_guess and cold.settings.default_mu_in == d.default_mu_in


def _random_qp(rng, n=12, k=20):
    A = rng.normal(size=(n, n))
    H = A @ A.T + n * np.eye(n)  # strictly convex
    g, C = rng.normal(size=n), rng.normal(size=(k, n))
    u = C @ rng.normal(size=n) + rng.uniform(0.0, 0.5, size=k)  # feasible: a point meets every row
    return H, g, C, u


def test_the_sparse_solve_equals_the_dense_one_on_random_qps():
    rng = np.random.default_rng(3)
    for _ in range(20):
        H, g, C, u = _random_qp(rng)
        settings = ProxSettings(eps_abs=1e-10, eps_rel=0.0, max_iter=10_000)
        sparse = solve_sparse(sp.csc_matrix(H), g, sp.csr_matrix(C), u, settings)
        dense = DenseQP().solve(QPData.make(H, g, G=C, h=u))  # another ProxQP path, KKT-verified
        assert sparse.solved and sparse.status == "PROXQP_SOLVED"
        # both solved to 1e-10 in the residuals; H's condition number is below 1e3 here
        np.testing.assert_allclose(sparse.x, dense, atol=1e-7)
        warm_start = ProxSettings(eps_abs=1e-10, guess="given", mu_in=1e-5)
        warm = solve_sparse(sp.csc_matrix(H), g, sp.csr_matrix(C), u, warm_start, (dense, np.zeros(len(u))))
        np.testing.assert_allclose(warm.x, dense, atol=1e-7)


def test_one_infeasibility_test_measures_the_least_violation_of_both_kinds_of_qp():
    # t_x <= -0.5 and t_x >= 0.5: the least largest violation is 0.5 m, at t_x = 0
    G = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    h = np.array([-0.5, -0.5])
    assert closest_violation(LinearRows(G, h)) == pytest.approx(0.5, abs=1e-7)
    assert least_violation(QPData.make(np.eye(3), np.zeros(3), G=G, h=h)) == pytest.approx(0.5, abs=1e-7)
    assert closest_violation(LinearRows(G, np.array([0.5, 0.5]))) <= 1e-9  # feasible: none
