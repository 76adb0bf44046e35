import json
import re
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

from vsplan.poses import Pose
from vsplan.scenario import load_scenario
from vsplan_cli.main import main


def run(*args):
    """The command line in a fresh interpreter, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "vsplan_cli.main", *args], capture_output=True, text=True)


def test_scenarios_lists_builtins(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.startswith("paper ") for line in lines)
    assert all(len(line.split(None, 1)) == 2 for line in lines)  # a name and a description each


def test_plan_json_prints_exactly_one_object(capsys):
    assert main(["plan", "paper", "--json"]) == 0
    out = capsys.readouterr().out
    figures = json.loads(out)
    assert out.count("\n") == 1
    assert figures["waypoints"] > 100 and 0 < figures["corrected"] < figures["waypoints"]
    assert figures["min_margin_px"]["straight"] < 20.0 <= figures["min_margin_px"]["planned"]
    assert figures["path_length_m"]["planned"] > figures["path_length_m"]["straight"] > 2.0
    assert (
        figures["qp_solve_us"]["median"] > 0
        and figures["qp_solve_us"]["max"] >= figures["qp_solve_us"]["median"]
    )
    assert figures["plan_time_ms"] > 0


def test_plan_out_writes_the_plan_file(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", "paper", "--out", str(out)]) == 0
    assert "plan written to" in capsys.readouterr().out
    plan = json.loads(out.read_text())
    assert plan["camera"] == {
        "width": 512,
        "height": 512,
        "fx": 1000.0,
        "fy": 1000.0,
        "cx": 256.0,
        "cy": 256.0,
        "skew": 0.0,
    }
    assert len(plan["target_points_world"]) == 4
    assert plan["margin_px"] == 20.0 and plan["planning_margin_px"] == 22.0 and plan["depth_min_m"] == 0.05
    w = plan["waypoints"]
    assert [x["index"] for x in w] == list(range(len(w)))
    assert w[0]["planned"] == w[0]["straight"] and not w[0]["corrected"]
    assert w[-1]["planned"]["position"] == pytest.approx([-2.1521, -2.0901, 0.0], abs=1e-12)
    corrected = [x for x in w if x["corrected"]]
    assert corrected and all(x["planned"]["position"] != x["straight"]["position"] for x in corrected)
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["plan", "nope"],
            "vsplan: error: SCENARIO = 'nope': expected a scenario file or a built-in scenario name",
        ),
        (
            ["plan", "paper", "--out", "/nonexistent/dir/plan.json"],
            "vsplan: error: --out = '/nonexistent/dir/plan.json': expected a file in an existing directory",
        ),
    ],
)
def test_errors_print_one_line_and_exit_2(args, message):
    result = run(*args)
    assert result.returncode == 2
    assert result.stderr.strip().startswith(message)
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert result.stdout == ""


def test_invalid_scenario_file_exits_2_naming_file_and_field(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[camera]\nwidth = 512\nheight = 512\nfx = -3.0\nfy = 1.0\ncx = 1.0\ncy = 1.0\n")
    result = run("plan", str(path))
    assert result.returncode == 2
    assert (
        result.stderr == f"vsplan: error: {path}: camera.fx = -3.0: expected a positive focal length [px]\n"
    )


def test_infeasible_plan_exits_2(tmp_path):
    # The paper's scene turned so that the straight path runs along +x, with a thin box around
    # that line: feasible at both ends, not where the detour is needed (as in test_planner).
    s = load_scenario("paper")
    d = s.T_wc_desired.t - s.T_wc_initial.t
    x = d / np.linalg.norm(d)
    y = np.cross([0.0, 0.0, 1.0], x)
    y /= np.linalg.norm(y)
    R = np.vstack([x, y, np.cross(x, y)])
    turn = Pose(R, -R @ s.T_wc_initial.t)
    data = {
        "camera": s.camera.to_dict(),
        "target": {"points": turn.transform(s.target_points_world).tolist(), "position": [0.0, 0.0, 0.0]},
        "initial": (turn @ s.T_wc_initial).to_dict(),
        "desired": (turn @ s.T_wc_desired).to_dict(),
        "constraints": {
            "workspace_min": [-0.01] * 3,
            "workspace_max": [float(np.linalg.norm(d)) + 0.01, 0.01, 0.01],
        },
    }
    path = tmp_path / "boxed.json"
    path.write_text(json.dumps(data))
    result = run("plan", str(path), "--json")
    assert result.returncode == 2
    assert result.stderr.startswith("vsplan: error: no feasible camera position at waypoint ")
    assert "the visibility and workspace constraints cannot hold together" in result.stderr
    assert result.stderr.count("\n") == 1 and result.stdout == ""


def _short_paper(tmp_path, extra=""):
    text = (
        (resources.files("vsplan.scenarios") / "paper.toml").read_text()
        + "\n[servo]\nmax_steps = 20\n"
        + extra
    )
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def test_run_json_video_and_log(tmp_path):
    video, log = tmp_path / "v.mp4", tmp_path / "l.json"
    result = run("run", str(_short_paper(tmp_path)), "--json", "--video", str(video), "--log", str(log))
    assert result.returncode == 1, result.stderr  # ran, but did not converge in 20 steps
    figures = json.loads(result.stdout)
    for key in ("scenario", "controller", "status", "converged", "steps", "dt_s", "final_feature_error_px",
                "final_position_error_m", "final_rotation_error_rad", "min_margin_px", "path_length_m",
                "straight_line_length_m", "wall_time_s", "ms_per_step", "video", "log"):  # fmt: skip
        assert key in figures, key
    assert figures["status"] == "max_steps" and figures["steps"] == 21 and figures["controller"] == "planned"
    assert set(figures["min_margin_px"]) == {"detected", "true"}
    assert figures["video"] == str(video) and video.stat().st_size > 1000
    assert len(json.loads(log.read_text())["steps"]) == 21


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--controller", "pid"],
            "vsplan: error: --controller = 'pid': expected one of planned, straight, ibvs",
        ),
        (
            ["--video", "/nonexistent/v.mp4"],
            "vsplan: error: --video = '/nonexistent/v.mp4': expected a file in an existing directory",
        ),
        (
            ["--log", "/nonexistent/l.json"],
            "vsplan: error: --log = '/nonexistent/l.json': expected a file in an existing directory",
        ),
    ],
)
def test_run_errors_exit_2(tmp_path, args, message):
    result = run("run", str(_short_paper(tmp_path)), *args)
    assert result.returncode == 2
    assert result.stderr.startswith(message) and result.stderr.count("\n") == 1


@pytest.mark.parametrize(
    ("controller", "status", "code"), [("ibvs", "converged", 0), ("straight", "feature_lost", 1)]
)
def test_run_exit_code_says_whether_the_episode_converged(controller, status, code):
    result = run("run", "paper", "--controller", controller, "--sensor", "projection", "--json")
    assert result.returncode == code, result.stderr
    assert json.loads(result.stdout)["status"] == status and result.stderr == ""


def test_version_names_vsplan_and_its_dependencies():
    from importlib import metadata

    result = run("--version")
    assert result.returncode == 0
    line = result.stdout.strip()
    assert "\n" not in line and line.startswith(f"vsplan {metadata.version('vsplan')} (")
    assert (
        f"mujoco {metadata.version('mujoco')}" in line
        and f"proxsuite {metadata.version('proxsuite')}" in line
    )


def test_help_is_plain_text():
    result = run("--help")
    assert result.returncode == 0 and "``" not in result.stdout
    assert "exit codes: 0 done" in result.stdout


def test_run_summary_prints_large_angles_in_radians_and_degrees(tmp_path):
    result = run("run", str(_short_paper(tmp_path)), "--sensor", "projection")
    assert result.returncode == 1
    # after 20 steps the camera is still over 1 rad (and 2 m) from the desired pose
    line = next(x for x in result.stdout.splitlines() if x.startswith("  final error"))
    rad, deg = re.search(r" m, (\d+\.\d+) rad \((\d+\.\d) deg\)$", line).groups()
    assert float(rad) > 1.0 and float(deg) == pytest.approx(np.degrees(float(rad)), abs=0.06)


def test_run_refuses_a_skewed_camera(tmp_path):
    path = _short_paper(tmp_path)
    path.write_text(path.read_text().replace("cy = 256.0", "cy = 256.0\nskew = 1.5"))
    result = run("run", str(path))
    assert result.returncode == 2
    assert (
        result.stderr == f"vsplan: error: {path}: camera.skew = 1.5: expected 0: "
        "the MuJoCo renderer cannot show a skewed pixel grid\n"
    )


def test_figure_writes_fig7(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "fig7.png"
    result = run("figure", "paper", "--out", str(out))
    assert result.returncode == 0, result.stderr
    import imageio.v3 as iio

    image = iio.imread(out)
    assert image.shape[:2] == (600, 1800)
    assert image[..., :3].std() > 10  # not blank


def test_scenarios_random_writes_reproducible_files(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run("scenarios", "--random", "3", "--seed", "7", "--out", str(a)).returncode == 0
    assert run("scenarios", "--random", "3", "--seed", "7", "--out", str(b)).returncode == 0
    files = sorted(p.name for p in a.iterdir())
    assert files == ["random_s7_000.toml", "random_s7_001.toml", "random_s7_002.toml"]
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    bad = run("scenarios", "--random", "0", "--out", str(a))
    assert bad.returncode == 2 and bad.stderr.startswith(
        "vsplan: error: --random = 0: expected a number of scenarios >= 1"
    )
