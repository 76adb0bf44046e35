"""The image margins: every margin vsplan keeps, made in one place from the scenario's settings.

A margin is a pair ``(u, v)`` [px]: the distance kept from the left and right borders (``u``)
and from the top and bottom ones (``v``); a feature ``uv`` keeps it when ``m_u <= u <= W - m_u``
and ``m_v <= v <= H - m_v`` (``W``, ``H``: the image size [px]).

- **hard**: the guarantee, kept by every true feature at every step (``[constraints]
  margin_px``, ``margin_u_px``, ``margin_v_px``); an episode's success is measured against it.
- **planning**: what the planner enforces along the whole path: ``[constraints]
  planning_margin_*`` (default the hard margin + :data:`PLANNING_MARGIN_OFFSET_PX`) plus, at
  progress ``sigma``, the :class:`MarginProfile` of the tracking error that the stated
  uncertainties allow (:mod:`vsplan.planning.uncertainty` derives it from the plan; a planning
  margin stated in the scenario is kept as given, with no profile).
- **online**: what the online controllers (``cbf``, ``vpc``) keep at every control period:
  their table's ``margin_px``, default the hard margin + :data:`BUFFER_PX` + 3 ``sensor.noise_px``.

:class:`Margins` holds them; the planning problem (:attr:`vsplan.planning.problem.PlanningProblem.margins`)
and the controllers (:attr:`vsplan.controllers.ControlSetup.margins`) are handed theirs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.settings.controllers import BUFFER_PX
from vsplan.settings.records import PLANNING_MARGIN_OFFSET_PX, ConstraintSettings

__all__ = ["BUFFER_PX", "PLANNING_MARGIN_OFFSET_PX", "MarginProfile", "Margins", "default_planning_margin"]

Array = NDArray[np.float64]
#: A pair of margins [px] (u, v): numbers, or arrays of one shape (margins along a path).
Pair = tuple[float | Array, float | Array]


def default_planning_margin(hard_px: float) -> float:
    """The planning margin [px] of a border whose hard margin is ``hard_px`` [px], where the
    scenario states none."""
    return hard_px + PLANNING_MARGIN_OFFSET_PX


@dataclass(frozen=True, eq=False)
class MarginProfile:
    """Extra margins [px] along a path, added to the planning margins: ``extra`` (K, 2) for the
    u borders (left, right) and the v borders (top, bottom) at progress ``sigma`` (K,),
    increasing; linear in between, constant beyond the ends (see :mod:`vsplan.planning.uncertainty`)."""

    sigma: Array
    extra: Array

    def at(self, sigma: ArrayLike) -> Array:
        """The extra margins (..., 2) [px] at progress ``sigma`` (...)."""
        s = np.asarray(sigma, dtype=float)
        out = np.empty((*s.shape, 2))
        for k, column in enumerate(self._columns):
            out[..., k] = np.interp(s, self.sigma, column)
        return out

    @cached_property
    def _columns(self) -> tuple[Array, Array]:
        """The two columns of ``extra``, each contiguous (``interp`` would copy a strided one)."""
        return np.ascontiguousarray(self.extra[:, 0]), np.ascontiguousarray(self.extra[:, 1])

    @cached_property
    def variation(self) -> MarginProfile:
        """The total variation (K, 2) [px] of each column from the start, as a profile."""
        steps = np.abs(np.diff(self.extra, axis=0))
        return MarginProfile(self.sigma, np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)]))

    @property
    def largest(self) -> Array:
        """The largest extra margin (2,) [px] of the u and the v borders."""
        return self.extra.max(axis=0)


@dataclass(frozen=True, eq=False)
class Margins:
    """The margins of one scenario (module docstring), each ``(u, v)`` [px].

    ``stated``: the scenario states its planning margin (the planner keeps it as given and adds
    no profile); ``profile``: the extra planning margins along the path, ``None`` for none."""

    hard: tuple[float, float]
    planning: tuple[float, float]
    online: tuple[float, float]
    stated: bool = False
    profile: MarginProfile | None = None

    @classmethod
    def of(cls, constraints: ConstraintSettings, noise_px: float = 0.0) -> Margins:
        """The margins of the ``[constraints]`` table, with the detector's pixel noise
        ``noise_px`` [px] (one standard deviation: ``sensor.noise_px``)."""
        c = constraints
        extra = BUFFER_PX + 3.0 * noise_px
        return cls(
            hard=(c.margin_u_px, c.margin_v_px),
            planning=(c.planning_margin_u_px, c.planning_margin_v_px),
            online=(c.margin_u_px + extra, c.margin_v_px + extra),
            stated=c.planning_margin_given,
        )

    def with_profile(self, profile: MarginProfile | None) -> Margins:
        return replace(self, profile=profile)

    def at(self, sigma: ArrayLike | None = None, *, planning: bool = True) -> Pair:
        """The margins ``(m_u, m_v)`` the planner keeps: the planning ones (with the profile at
        progress ``sigma`` (...), arrays of that shape, where both are given) or the hard ones."""
        if not planning:
            return self.hard
        m_u, m_v = self.planning
        if sigma is not None and self.profile is not None:
            extra = self.profile.at(sigma)
            return m_u + extra[..., 0], m_v + extra[..., 1]
        return m_u, m_v

    def online_or(self, margin_px: float | None) -> tuple[float, float]:
        """What an online controller keeps: ``margin_px`` [px] on every border where its table
        sets one, else :attr:`online`."""
        return self.online if margin_px is None else (margin_px, margin_px)
