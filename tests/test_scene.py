import dataclasses

import mujoco
import numpy as np
import pytest

from vsplan.camera import Camera
from vsplan.poses import Pose
from vsplan.rotations import exp_so3
from vsplan.scenario import load_scenario
from vsplan_sim.rigs import FreeCameraRig
from vsplan_sim.scene import EYE, build_scene, marker_colors


def _variants():
    paper = load_scenario("paper")
    five = np.vstack([paper.target_points, [[0.1, -0.05, 0.05]]])
    yield "paper", paper
    yield "camera", dataclasses.replace(paper, camera=Camera(640, 480, 800.0, 760.0, 300.0, 250.0))
    yield (
        "target",
        dataclasses.replace(
            paper, target_points=five, T_wo=Pose(exp_so3([1.5707963267948966, 0.0, 0.1]), [0.02, 0.0, -0.01])
        ),
    )


@pytest.mark.parametrize(
    ("name", "scenario"), list(_variants()), ids=lambda x: x if isinstance(x, str) else ""
)
def test_scene_compiles_and_steps_without_warnings(name, scenario):
    scene = build_scene(scenario)
    model = scene.model
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (
        scenario.camera.width,
        scenario.camera.height,
    )
    eye = model.camera(EYE)
    np.testing.assert_array_equal(
        model.cam_resolution[eye.id], [scenario.camera.width, scenario.camera.height]
    )
    assert model.opt.timestep == scenario.servo.dt
    markers = [model.geom(f"marker{k}") for k in range(len(scenario.target_points))]
    assert all(g.size[0] == pytest.approx(scenario.marker_radius_m) for g in markers)
    data = mujoco.MjData(model)
    rig = FreeCameraRig(scene, data)
    rig.place(scenario.T_wc_initial)
    for _ in range(100):
        rig.move([0.05, 0.0, 0.02, 0.0, 0.1, 0.0], scenario.servo.dt)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.geom_xpos[markers[0].id], scenario.target_points_world[0], atol=1e-12)
    assert [w.number for w in data.warning] == [0] * len(data.warning)


def test_marker_colours_are_distinct_hues():
    rgb = marker_colors(6)
    assert rgb.tolist() == [
        [255, 0, 0],
        [255, 255, 0],
        [0, 255, 0],
        [0, 255, 255],
        [0, 0, 255],
        [255, 0, 255],
    ]
    assert len({tuple(c) for c in marker_colors(12)}) == 12


def test_an_old_mujoco_is_refused_with_the_version_needed(monkeypatch, capsys):
    from vsplan.errors import DependencyError
    from vsplan_cli.main import main
    from vsplan_sim.scene import MUJOCO_MIN_VERSION, require_mujoco

    assert MUJOCO_MIN_VERSION == (3, 6, 0)
    require_mujoco("3.6.0")
    require_mujoco("4.0.1")
    with pytest.raises(DependencyError, match=r"mujoco 3\.5\.0 is installed, vsplan needs mujoco >= 3\.6\.0"):
        require_mujoco("3.5.0")
    monkeypatch.setattr(mujoco, "__version__", "3.3.0")
    with pytest.raises(DependencyError):
        build_scene(load_scenario("paper"))
    assert main(["run", "paper"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vsplan: error: mujoco 3.3.0 is installed") and err.count("\n") == 1
