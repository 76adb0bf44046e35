"""Bounds on settings that the scenario reader checks and the planner enforces too."""

from __future__ import annotations

from vsplan.errors import InputError

__all__ = ["MAX_STEPS", "check_step_count"]

#: Most steps of eq. (11) a path may have (a guard against a step far too small).
MAX_STEPS = 100_000


def check_step_count(length: float, gamma: float) -> None:
    """:class:`InputError` unless a path of ``||P_0|| = length`` [m and rad, the pose vector's norm]
    takes at most ``MAX_STEPS`` steps of ``gamma``."""
    if length / gamma > MAX_STEPS:
        raise InputError(
            "planner.step",
            gamma,
            f"a step >= {length / MAX_STEPS:.3g}: ||P_0|| = {length:.4g} in at most {MAX_STEPS} steps",
        )
