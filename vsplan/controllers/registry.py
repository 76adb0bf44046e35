"""The controllers by name: what each needs from the episode, and how it is built."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from vsplan.controllers.base import Controller, ControlSetup
from vsplan.controllers.cbf import CBF
from vsplan.controllers.ibvs import IBVS
from vsplan.controllers.pbvs import PBVS
from vsplan.controllers.vpc import VPC
from vsplan.errors import check_choice

__all__ = ["CONTROLLERS", "ControllerSpec", "controller_spec", "make_controller"]


@dataclass(frozen=True)
class ControllerSpec:
    """A controller: its class and what the episode prepares for it.

    ``plan``: the trajectory it tracks (``"visibility"``: the paper's plan with the margins of
    the stated uncertainties, replanned in the loop with ``[planner] replan_period_s``;
    ``"straight"``: the uncorrected straight line; ``None``: it servoes to the taught features).
    ``observer``: it sees the features through :class:`vsplan.servo.FeatureObserver`."""

    make: Callable[[ControlSetup], Controller]
    plan: str | None
    observer: bool
    description: str


CONTROLLERS: dict[str, ControllerSpec] = {
    "planned": ControllerSpec(IBVS, "visibility", True, "IBVS tracking the visibility plan (the paper)"),
    "straight": ControllerSpec(IBVS, "straight", True, "IBVS tracking the uncorrected straight line"),
    "ibvs": ControllerSpec(IBVS, None, False, "classic IBVS to the desired features"),
    "pbvs": ControllerSpec(PBVS, None, False, "classic PBVS: the straight line to the desired pose"),
    "cbf": ControllerSpec(CBF, None, False, "IBVS behind a field-of-view barrier filter"),
    "vpc": ControllerSpec(VPC, None, False, "visual predictive control, field of view constrained"),
}


def controller_spec(name: str, field: str = "--controller") -> ControllerSpec:
    """The controller ``name``; :class:`~vsplan.errors.InputError` naming ``field`` otherwise."""
    return CONTROLLERS[check_choice(field, name, tuple(CONTROLLERS))]


def make_controller(name: str, setup: ControlSetup) -> Controller:
    """A new controller ``name`` for an episode of ``setup``."""
    return controller_spec(name).make(setup)
