"""ProxSuite's settings for one solve, shared by every QP of vsplan (:mod:`vsplan.qp`).

ProxQP's defaults (``eps_abs = 1e-5``, ``eps_rel = 0``) stop far from the solution and can
report a false ``PRIMAL_INFEASIBLE`` on feasible problems (measured in :mod:`vsplan.qp.projection`):
every QP here states its accuracy, its infeasibility tolerances, its iteration budget and its
start in a :class:`ProxSettings`, which :func:`configure` gives to a ProxQP object before its
``init`` (the initial guess cannot change after it: the next ``solve`` crashes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from proxsuite import proxqp

__all__ = ["NO_LOWER", "ProxSettings", "configure", "solved"]

#: The lower bound of one-sided rows ``C x <= u`` (ProxQP takes ``l <= C x <= u``).
NO_LOWER = -1e20
_GUESS = {
    "none": proxqp.InitialGuess.NO_INITIAL_GUESS,
    "previous": proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT,
    "given": proxqp.InitialGuess.WARM_START,
}


@dataclass(frozen=True)
class ProxSettings:
    """The settings of one ProxQP solve; ``None`` leaves ProxQP's default.

    ``eps_abs``, ``eps_rel``: the accuracy of the primal and dual residuals; ``eps_primal_inf``,
    ``eps_dual_inf``: the infeasibility tests' tolerances; ``duality_gap``: also stop on the
    duality gap, to ``eps_abs`` (without it, warm-started solves were seen to stop early with
    status ``SOLVED``); ``max_iter``, ``max_iter_in``: the outer and inner iteration budgets;
    ``refinement``: steps of iterative refinement per linear solve; ``guess``: the start
    (``None``: ProxQP's default, the equality-constrained one; ``none``: from zero;
    ``previous``: the object's last answer; ``given``: the ``x``, ``y``, ``z`` passed to
    ``solve``); ``mu_in``: the first proximal parameter of the inequalities of a
    ``given`` start (a small one keeps the guessed active set; ProxQP's 0.1 is for a cold one)."""

    eps_abs: float
    eps_rel: float = 0.0
    eps_primal_inf: float | None = None
    eps_dual_inf: float | None = None
    duality_gap: bool = False
    max_iter: int | None = None
    max_iter_in: int | None = None
    refinement: int | None = None
    guess: Literal["none", "previous", "given"] | None = None
    mu_in: float | None = None


def configure(qp: proxqp.dense.QP | proxqp.sparse.QP, settings: ProxSettings) -> None:
    """Give ``settings`` to the ProxQP object ``qp`` (before its ``init``)."""
    s, p = qp.settings, settings
    s.eps_abs, s.eps_rel = p.eps_abs, p.eps_rel
    if p.eps_primal_inf is not None:
        s.eps_primal_inf = p.eps_primal_inf
    if p.eps_dual_inf is not None:
        s.eps_dual_inf = p.eps_dual_inf
    if p.duality_gap:
        s.check_duality_gap = True
        s.eps_duality_gap_abs, s.eps_duality_gap_rel = p.eps_abs, 0.0
    if p.max_iter is not None:
        s.max_iter = p.max_iter
    if p.max_iter_in is not None:
        s.max_iter_in = p.max_iter_in
    if p.refinement is not None:
        s.nb_iterative_refinement = p.refinement
    s.verbose = False
    if p.guess is not None:
        s.initial_guess = _GUESS[p.guess]
        if p.guess == "given" and p.mu_in is not None:
            s.default_mu_in = p.mu_in


def solved(qp: proxqp.dense.QP | proxqp.sparse.QP) -> bool:
    """ProxQP solved ``qp`` (status ``SOLVED``) to a finite answer."""
    status = qp.results.info.status
    return status == proxqp.QPSolverOutput.PROXQP_SOLVED and bool(np.all(np.isfinite(qp.results.x)))
