"""Run figures (``vsplan figure LOG.json ...``): what they draw is the logs' data."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from vsplan.camera import Camera
from vsplan.errors import InputError
from vsplan.figures import run_figure, run_figure_axes
from vsplan.poses import Pose
from vsplan.rotations import exp_so3
from vsplan.scenario import ServoSettings, load_scenario
from vsplan_sim.episode import run_episode
from vsplan_sim.log import episode_to_dict


@pytest.fixture(scope="module")
def logs():
    """Logs of `paper` by planned and ibvs (150 steps, projection sensor)."""
    scenario = load_scenario("paper")
    scenario = dataclasses.replace(scenario, servo=ServoSettings(max_steps=150))
    return [
        json.loads(json.dumps(episode_to_dict(run_episode(scenario, c, sensor="projection"))))
        for c in ("planned", "ibvs")
    ]


def line(ax, label):
    (found,) = [a for a in ax.get_lines() if a.get_label() == label]
    return found


def test_the_panels_draw_the_logs(logs):
    _, ax = run_figure_axes(logs)
    for log in logs:
        who = log["controller"]
        uv = np.array(
            [[p if p is not None else [np.nan] * 2 for p in s["uv_detected"]] for s in log["steps"]]
        )
        for k in range(len(log["uv_star"])):
            np.testing.assert_array_equal(line(ax["image"], f"{who} point {k}").get_xydata(), uv[:, k])
            desired = np.array([s["uv_desired"][k] for s in log["steps"]])
            np.testing.assert_array_equal(line(ax["image"], f"{who} desired point {k}").get_xydata(), desired)
        t = np.array([s["t"] for s in log["steps"]])
        error = np.sqrt(((uv - np.array(log["uv_star"])) ** 2).sum(axis=(1, 2)))  # |s - s*| over all points
        np.testing.assert_allclose(line(ax["error"], who).get_ydata(), error, rtol=1e-12)
        np.testing.assert_array_equal(line(ax["error"], who).get_xdata(), t)
        v = np.array([s["velocity"] for s in log["steps"]])
        for j, name in enumerate(("vx", "vy", "vz", "wx", "wy", "wz")):
            panel = ax["linear"] if j < 3 else ax["angular"]
            np.testing.assert_array_equal(line(panel, f"{who} {name}").get_ydata(), v[:, j])
        path = line(ax["path"], who).get_data_3d()
        np.testing.assert_array_equal(np.array(path).T, [s["camera"]["position"] for s in log["steps"]])
    goal = line(ax["image"], "goal").get_xydata()
    np.testing.assert_array_equal(goal, logs[0]["uv_star"])
    spans = [np.diff(lim)[0] for lim in (ax["path"].get_xlim(), ax["path"].get_ylim(), ax["path"].get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-9)  # equal scales


def test_the_frustums_are_the_cameras_image_corners(logs):
    """The far ends of a frustum's spokes project, with the log's camera at that pose, to the
    image's corners."""
    from vsplan.figures import _frustum

    log = logs[0]
    cam = Camera(**{k: log["camera"][k] for k in ("width", "height", "fx", "fy", "cx", "cy")})
    step = log["steps"][60]["camera"]
    position, rotvec = np.array(step["position"]), np.array(step["rotvec"])
    segments = _frustum(log["camera"], position, rotvec, 0.2)
    far = segments[:4, 1]
    uv, Z = cam.project(far, Pose(exp_so3(rotvec), position))
    np.testing.assert_allclose(
        uv, [[0, 0], [cam.width, 0], [cam.width, cam.height], [0, cam.height]], atol=1e-9
    )
    np.testing.assert_allclose(Z, 0.2)


def test_cli_figure_of_logs(logs, tmp_path):
    paths = []
    for log in logs:
        paths.append(tmp_path / f"{log['controller']}.json")
        paths[-1].write_text(json.dumps(log))
    out = tmp_path / "runs.png"
    cli = [sys.executable, "-m", "vsplan_cli.main", "figure"]
    result = subprocess.run([*cli, *map(str, paths), "--out", str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mixed = subprocess.run([*cli, "paper", str(paths[0]), "--out", str(out)], capture_output=True, text=True)
    assert mixed.returncode == 2 and "expected logs only" in mixed.stderr and mixed.stderr.count("\n") == 1
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({**logs[0], "steps": []}))
    bad = subprocess.run([*cli, str(empty), "--out", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and "a log written by vsplan run --log (no steps)" in bad.stderr


def test_a_figure_is_written_in_the_format_of_its_suffix(logs, tmp_path):
    magic = {"f.png": b"\x89PNG", "f.pdf": b"%PDF", "F.SVG": b"<?xml"}
    for name, head in magic.items():
        run_figure(logs, tmp_path / name)
        assert (tmp_path / name).read_bytes()[: len(head)] == head
    with pytest.raises(
        InputError, match=r"figure = '.*f\.jpg': expected a file ending in \.png, \.pdf or \.svg"
    ):
        run_figure(logs, tmp_path / "f.jpg")
    assert not (tmp_path / "f.jpg").exists()


def test_every_run_gets_a_label_of_its_own():
    """Controllers label their runs; where one repeats, the scenarios, else the names given
    (the logs' file stems), else the order tell its runs apart."""
    from vsplan.figures import run_labels

    a, b, c = {"controller": "planned", "scenario": "paper"}, {"controller": "ibvs", "scenario": "paper"}, {
        "controller": "planned", "scenario": "oblique"}  # fmt: skip
    assert run_labels([a, b, c]) == ["planned (paper)", "ibvs", "planned (oblique)"]
    assert run_labels([a, b, a], ["slow", "x", "fast"]) == ["planned (slow)", "ibvs", "planned (fast)"]
    assert run_labels([a, b, a]) == ["planned #1", "ibvs", "planned #2"]
    assert run_labels([a, b, a], ["same", "x", "same"]) == ["planned #1", "ibvs", "planned #2"]
