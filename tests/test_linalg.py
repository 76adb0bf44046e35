"""The direct LAPACK solves against numpy's wrappers of the same routines, and the row
reductions against numpy's own."""

import numpy as np
import pytest

from vsplan.linalg import interp_columns, lstsq, row_max, row_min, row_norm, solve


@pytest.mark.parametrize("shape", [(8, 6), (6, 6), (4, 6), (12, 6), (2, 3)])
def test_lstsq_is_numpys_least_norm_solution(shape):
    """Full-rank and rank-deficient, over- and under-determined: the same numbers as
    ``numpy.linalg.lstsq(A, b, rcond=None)`` (the same routine and cut-off), and for a
    rank-deficient ``A`` the least-norm solution (orthogonal to ``A``'s null space)."""
    rng = np.random.default_rng(shape[0] * 10 + shape[1])
    for k in range(50):
        A = rng.normal(size=shape)
        if k % 2:
            A[:, -1] = 2.0 * A[:, 0]  # rank-deficient
        b = rng.normal(size=shape[0])
        x = lstsq(A, b)
        np.testing.assert_allclose(x, np.linalg.lstsq(A, b, rcond=None)[0], rtol=0, atol=1e-12)
        if k % 2:
            null = np.zeros(shape[1])
            null[0], null[-1] = 2.0, -1.0  # A null = 0
            assert abs(x @ null) < 1e-10
        np.testing.assert_allclose(A.T @ (A @ x - b), 0.0, atol=1e-10)  # the normal equations


def test_solve_is_numpys_and_refuses_a_singular_matrix():
    rng = np.random.default_rng(1)
    for _ in range(50):
        A, b = rng.normal(size=(6, 6)), rng.normal(size=6)
        x = solve(A, b)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=0, atol=1e-12)
        np.testing.assert_allclose(A @ x, b, atol=1e-10)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        solve(np.ones((3, 3)), np.ones(3))


@pytest.mark.parametrize("shape", [(253, 4), (7, 5, 16), (3, 1), (11,)])
def test_row_reductions_are_numpys_bit_for_bit(shape):
    """``row_max``, ``row_min`` and ``row_norm`` (of vectors up to 7 long) give numpy's ``max``,
    ``min`` along the last axis and ``linalg.norm`` exactly (the same bits: the planner's plans
    do not change with them), with infinities and a NaN, which numpy's reductions propagate."""
    rng = np.random.default_rng(len(shape))
    x = rng.normal(size=shape)
    x.flat[::7] = np.inf
    x.flat[3::11] = -np.inf
    x.flat[-1] = np.nan
    np.testing.assert_array_equal(row_max(x), x.max(axis=-1))
    np.testing.assert_array_equal(row_min(x), x.min(axis=-1))
    for n in (2, 3, 7):  # numpy sums up to 7 squares in order, longer rows pairwise
        y = rng.normal(size=(*shape[:-1], n))
        assert np.array_equal(row_norm(y), np.linalg.norm(y, axis=-1))
    np.testing.assert_array_equal(row_max(x, initial=0.5), x.max(axis=-1, initial=0.5))


def test_row_reductions_of_empty_rows_take_the_initial_value():
    empty = np.zeros((5, 0))
    np.testing.assert_array_equal(row_max(empty, initial=-np.inf), np.full(5, -np.inf))
    np.testing.assert_array_equal(row_min(empty, initial=2.0), np.full(5, 2.0))
    with pytest.raises(ValueError):
        row_max(empty)  # as numpy: no identity without an initial value


def test_interp_columns_is_the_piecewise_linear_path_through_the_rows():
    xp = np.array([0.0, 0.25, 1.0])
    fp = np.array([[0.0, 1.0, -2.0], [1.0, 3.0, 0.0], [4.0, 3.0, 6.0]])
    x = np.array([[-0.5, 0.1], [0.625, 2.0]])
    out = interp_columns(x, xp, fp)
    assert out.shape == (2, 2, 3)
    np.testing.assert_allclose(out[0, 0], fp[0])  # constant before the first knot
    np.testing.assert_allclose(out[0, 1], 0.6 * fp[0] + 0.4 * fp[1])  # 0.1 of the way 0 -> 0.25
    np.testing.assert_allclose(out[1, 0], 0.5 * fp[1] + 0.5 * fp[2])  # half way 0.25 -> 1
    np.testing.assert_allclose(out[1, 1], fp[2])  # constant after the last
