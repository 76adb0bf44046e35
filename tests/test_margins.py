"""The margin model: every margin made in one place from the settings (vsplan.settings.margins)."""

import numpy as np

from vsplan.controllers.base import ControlSetup, online_margins
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.uncertainty import TrackingModel
from vsplan.scenario import load_scenario
from vsplan.settings.margins import MarginProfile, Margins


def test_the_margins_of_a_scenario_are_its_settings_with_the_stated_offsets():
    s = load_scenario("paper", {"constraints.margin_u_px": 15.0, "constraints.margin_v_px": 25.0,
                                "sensor.noise_px": 0.5})  # fmt: skip
    m = Margins.of(s.constraints, s.sensor.noise_px)
    assert m.hard == (15.0, 25.0)
    assert m.planning == (17.0, 27.0)  # the hard margin + 2 px where the scenario states none
    assert m.online == (15.0 + 2.0 + 1.5, 25.0 + 2.0 + 1.5)  # + BUFFER_PX + 3 sigma of the noise
    assert not m.stated and m.profile is None
    assert m.online_or(None) == m.online and m.online_or(30.0) == (30.0, 30.0)
    stated = load_scenario("paper", {"constraints.planning_margin_px": 40.0})
    assert Margins.of(stated.constraints).planning == (40.0, 40.0) and Margins.of(stated.constraints).stated
    assert TrackingModel.from_scenario(stated) is None  # stated: planned with as given, no rounds
    assert TrackingModel.from_scenario(s) is not None


def test_the_planning_margins_along_a_path_add_the_profile_and_the_hard_ones_do_not():
    profile = MarginProfile(np.array([0.0, 0.5, 1.0]), np.array([[0.0, 0.0], [3.0, 1.0], [1.0, 5.0]]))
    m = Margins(hard=(20.0, 20.0), planning=(22.0, 23.0), online=(22.0, 22.0), profile=profile)
    u, v = m.at(np.array([0.0, 0.25, 0.75, 1.0]))
    np.testing.assert_allclose(u, [22.0, 23.5, 24.0, 23.0], atol=1e-12)  # linear between knots
    np.testing.assert_allclose(v, [23.0, 23.5, 26.0, 28.0], atol=1e-12)
    assert m.at(None) == (22.0, 23.0)  # no progress: the planning margins alone
    assert m.at(np.array([0.5]), planning=False) == (20.0, 20.0)


def test_the_planner_and_the_controllers_are_handed_the_same_margins():
    s = load_scenario("paper", {"sensor.noise_px": 1.0})
    problem = PlanningProblem.from_scenario(s)
    setup = ControlSetup.from_scenario(s, s.camera, np.zeros((4, 2)), s.T_wc_desired.inverse() @ s.T_wo)
    assert problem.margins.hard == setup.margins.hard == (20.0, 20.0)
    assert problem.margins.planning == setup.margins.planning == (22.0, 22.0)
    assert online_margins(setup, None) == (25.0, 25.0)  # 20 + 2 + 3 x 1 px
    visibility = problem.constraints()[0]
    assert (visibility.margin_u, visibility.margin_v) == problem.margins.planning
    profile = MarginProfile(np.array([0.0, 1.0]), np.array([[0.0, 0.0], [2.0, 4.0]]))
    along = problem.replaced(margin_profile=profile)
    assert along.margins.profile is profile and problem.margins.profile is None  # derived, not kept
