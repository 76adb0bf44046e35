import dataclasses

import imageio.v3 as iio
import numpy as np

from sim.record import record_episode
from sim.video import VideoWriter
from vsplan.scenario import ServoSettings, load_scenario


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
