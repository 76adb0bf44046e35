import dataclasses
import pickle
import threading

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from vsplan.errors import InputError, OutputError
from vsplan.scenario import ServoSettings, load_scenario
from vsplan_sim.record import record_episode
from vsplan_sim.render import SceneRenderer, render_state, set_render_state
from vsplan_sim.rigs import make_rig
from vsplan_sim.scene import build_scene
from vsplan_sim.video import VideoWriter, _Worker
from vsplan_sim.video_drawing import VideoFrame, VideoInputs


def test_episode_video_plays_in_real_time_and_has_the_expected_size(tmp_path):
    """A frame every 4 steps of 10 ms (25 frames per second of episode time) and the last step's;
    the overlays drawn once are in every frame, the trail grows."""
    scenario = load_scenario("paper")
    scenario = dataclasses.replace(scenario, servo=ServoSettings(max_steps=40))
    path = tmp_path / "episode.mp4"
    result = record_episode(scenario, "planned", video=path)
    assert result.status == "max_steps" and len(result.steps) == 41
    frames = np.stack(list(iio.imiter(path)))
    assert frames.shape == (11, 512, 1024, 3)  # steps 0, 4, ..., 40
    assert iio.immeta(path)["fps"] == 25.0
    # the left panel is the camera image: the red marker is where it was detected in the first step
    u, v = np.round(result.steps[0].uv_detected[0]).astype(int)
    r, g, b = frames[0, v, u].astype(int)
    assert r > 150 and g < 90 and b < 90
    # the margin box (drawn once) is in the last frame too, in its colour
    m = round(scenario.constraints.margin_u_px)
    r, g, b = frames[-1, 256, m].astype(int)  # orange (255, 150, 0), as a 1 px line survives H.264
    assert r - b > 80 and r > g > b, (r, g, b)
    # the outside view is framed on a sky: nothing black (unrendered) left in it
    outside = frames[-1, :, 512:].astype(int)
    assert (outside.max(axis=2) < 20).mean() < 0.01
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_video_writer_pads_odd_sizes_and_is_atomic(tmp_path):
    path = tmp_path / "odd.mp4"
    writer = VideoWriter(path, fps=10)
    assert not path.exists()
    for k in range(5):
        writer.append(np.full((21, 33, 3), 40 * k, dtype=np.uint8))
    writer.close()
    frames = np.stack(list(iio.imiter(path)))
    assert frames.shape == (5, 22, 34, 3)
    assert abs(int(frames[3, 10, 10, 0]) - 120) <= 3


def test_a_video_or_snapshot_is_named_as_what_it_is(tmp_path):
    from vsplan_sim.snapshot import write_png

    with pytest.raises(
        InputError, match=r"video = '.*v\.avi': expected a file ending in \.mp4 \(the video is H\.264"
    ):
        VideoWriter(tmp_path / "v.avi", fps=10)
    with pytest.raises(InputError, match=r"video = '.*v\.avi': expected a file ending in \.mp4"):
        record_episode(load_scenario("paper"), "planned", video=tmp_path / "v.avi")  # before anything runs
    with pytest.raises(InputError, match=r"image = '.*s\.jpg': expected a file ending in \.png"):
        write_png(tmp_path / "s.jpg", np.zeros((4, 4, 3), dtype=np.uint8))
    write_png(tmp_path / "S.PNG", np.zeros((4, 4, 3), dtype=np.uint8))  # any case
    assert [p.name for p in tmp_path.iterdir()] == ["S.PNG"]


def test_discarded_video_leaves_no_file(tmp_path):
    writer = VideoWriter(tmp_path / "gone.mp4", fps=10)
    writer.append(np.zeros((16, 16, 3), dtype=np.uint8))
    writer.close(keep=False)
    assert list(tmp_path.iterdir()) == []


def test_outputs_get_normal_file_permissions(tmp_path):
    import os

    from vsplan.io import write_json

    umask = os.umask(0o022)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
        writer = VideoWriter(tmp_path / "b.mp4", fps=5)
        writer.append(np.zeros((16, 16, 3), dtype=np.uint8))
        writer.close()
    finally:
        os.umask(umask)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "b.mp4").stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize("name", ["paper", "arm_roll170"])
def test_a_scene_built_again_from_the_state_renders_the_detectors_pixels(name):
    """The video worker's premise: the scenario's scene built a second time, given the render
    state (joints, mocap) of the loop's data, renders in another context and thread exactly the
    eye frame the loop rendered, after the camera (or arm) moved."""
    scenario = load_scenario(name)
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = make_rig(scene, data, scenario)
    rig.place(scenario.T_wc_initial)
    for _ in range(5):
        rig.move(np.array([0.05, -0.02, 0.1, 0.2, -0.1, 0.3]), scenario.servo.dt)
    with SceneRenderer(scene) as renderer:
        loop_image = renderer.eye_frame(data)
    state = render_state(scene.model, data)
    images = {}

    def worker() -> None:
        again = build_scene(pickle.loads(pickle.dumps(scenario)))
        copy = mujoco.MjData(again.model)
        set_render_state(again.model, copy, state)
        with SceneRenderer(again) as renderer:
            images["eye"] = renderer.eye_frame(copy)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert (loop_image > 0).any()  # the target is in view
    np.testing.assert_array_equal(images["eye"], loop_image)


def test_a_failing_worker_is_an_output_error_with_its_reason_and_leaves_no_file(tmp_path):
    scenario = load_scenario("paper")
    path = tmp_path / "v.mp4"
    worker = _Worker(path)
    inputs = VideoInputs(scenario, "ibvs", np.zeros((4, 2)), None, None, None)
    worker.start(25.0, inputs)
    worker.send(VideoFrame(0.0, scenario.T_wc_initial, np.zeros((4, 2)), np.zeros(3), np.zeros((1, 3))))
    with pytest.raises(OutputError, match=r"could not write .*v\.mp4: TypeError: state size"):
        worker.close(keep=True)
    assert list(tmp_path.iterdir()) == []


def test_the_video_worker_leaves_the_loops_cpu_to_the_loop():
    """The worker runs on every allowed CPU but one (the loop's, when it started): one fewer
    than allowed when there are several, all of them when there is one."""
    import json
    import os
    import subprocess
    import sys

    code = "import json, os; from vsplan_sim.video_worker import _leave_the_loops_cpu as f; f(); "
    code += "print(json.dumps(sorted(os.sched_getaffinity(0))))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    allowed = os.sched_getaffinity(0)
    got = set(json.loads(out))
    assert got <= allowed and len(got) == max(len(allowed) - 1, 1)
