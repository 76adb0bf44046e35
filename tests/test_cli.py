import json
import os
import re
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

from vsplan.planning.straight import StraightPath
from vsplan.poses import Pose
from vsplan.scenario import arm_mount, load_scenario
from vsplan_cli.main import main


def run(*args):
    """The command line in a fresh interpreter, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "vsplan_cli.main", *args], capture_output=True, text=True)


def test_scenarios_lists_builtins(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.startswith("paper ") for line in lines)
    assert all(len(line.split(None, 1)) == 2 for line in lines)  # a name and a description each


def _waypoint_margins(plan_file, which):
    """Least margin [px] of the target at each waypoint of a plan file, projected here with K."""
    c = plan_file["camera"]
    K = np.array([[c["fx"], c["skew"], c["cx"]], [0.0, c["fy"], c["cy"]], [0.0, 0.0, 1.0]])
    out = []
    for w in plan_file["waypoints"]:
        R, t = _pose_of(w[which])
        X = (np.array(plan_file["target_points_world"]) - t) @ R  # R^T (M - t), row-wise
        uv = (K @ X.T).T
        uv = uv[:, :2] / uv[:, 2:]
        out.append(np.min([uv[:, 0], c["width"] - uv[:, 0], uv[:, 1], c["height"] - uv[:, 1]]))
    return np.array(out)


def _pose_of(d):
    """R (Rodrigues, written out here) and t of a plan file's ``{"position", "rotvec"}``."""
    w = np.array(d["rotvec"], dtype=float)
    theta = np.linalg.norm(w)
    Kx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / max(theta, 1e-300)
    R = np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx
    return R, np.array(d["position"], dtype=float)


def test_plan_json_prints_exactly_one_object_that_agrees_with_the_plan_file(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", "paper", "--json", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    figures = json.loads(text)
    assert text.count("\n") == 1
    plan_file = json.loads(out.read_text())
    w = plan_file["waypoints"]
    assert figures["waypoints"] == len(w) and figures["inserted"] == sum(x["inserted"] for x in w)
    assert figures["corrected"] == figures["qp_solves"] == sum(x["corrected"] for x in w) > 100
    planned, straight = _waypoint_margins(plan_file, "planned"), _waypoint_margins(plan_file, "straight")
    m = figures["min_margin_px"]
    # the figures are densely sampled: never above the least margin at the waypoints
    assert 20.0 <= m["planned"] <= planned.min() + 1e-9
    assert planned[[x["corrected"] for x in w]].min() >= 22.0 - 1e-6  # the planning margin
    assert m["straight"] <= straight.min() + 1e-9 and straight.min() < 20.0
    assert m["straight"] == pytest.approx(straight.min(), abs=1.0)  # the waypoints are 1 step apart
    for which in ("straight", "planned"):
        positions = np.array([x[which]["position"] for x in w])
        length = np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()
        assert figures["path_length_m"][which] == pytest.approx(length, rel=1e-12)


def test_plan_reports_the_trajectory_and_its_time_law(capsys, tmp_path):
    """`vsplan plan` gives the duration of the trajectory `planned` will track: on `oblique` with
    the paper's time law the paper's, ``(||P_0|| / gamma) waypoint_period_s``, on the quintic; on
    `paper` (whose path asks 0.49 m/s of the centre at the quintic's peak) longer, the quintic
    slowed, and said so; on `oblique` as it is (the default time law), the limits law."""
    oblique = tmp_path / "oblique.toml"
    text = (resources.files("vsplan.scenarios") / "oblique.toml").read_text()
    oblique.write_text(text + '\n[servo]\ntiming = "waypoints"\n')
    for name, law in ((str(oblique), "quintic"), ("paper", "slowed quintic")):
        assert main(["plan", name, "--json"]) == 0
        figures = json.loads(capsys.readouterr().out)
        s = load_scenario(name)
        P0 = StraightPath(s.T_wc_initial, s.T_wc_desired).P0  # [t, u theta] of eq. (9)
        paper_time = np.linalg.norm(P0) / s.step * s.servo.waypoint_period_s
        assert figures["trajectory_law"] == law
        if law == "quintic":
            assert figures["trajectory_duration_s"] == pytest.approx(paper_time, rel=1e-12)
        else:
            assert paper_time < figures["trajectory_duration_s"] < 1.01 * paper_time
    assert main(["plan", "paper"]) == 0
    assert (
        "time law slowed quintic (slowed where the camera centre would pass 95 % of"
        in capsys.readouterr().out
    )
    assert main(["plan", "oblique", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["trajectory_law"] == "limits" and figures["time_scale"] == 1.0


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


def test_a_turned_plan_file_holds_the_rotation_it_turned(tmp_path, capsys):
    """``rail_roll`` plans with ``rotation = "adapt"``: the file's rotation keys give back, by
    the geodesic between neighbouring keys, every planned waypoint's rotation; the straight
    waypoints keep the geodesic."""
    from vsplan.rotation_path import KeyedRotation
    from vsplan.rotations import exp_so3, rotation_angle

    out = tmp_path / "plan.json"
    assert main(["plan", "rail_roll", "--out", str(out)]) == 0
    assert "rotation adapt: the camera turned from the geodesic by up to" in capsys.readouterr().out
    plan = json.loads(out.read_text())
    assert plan["rotation"] == "adapt" and plan["summary"]["turned_deg"] > 1.0
    keys = plan["rotation_keys"]
    assert keys[0]["sigma"] == 0.0 and keys[-1]["sigma"] == 1.0
    sig, rotvecs = np.array([k["sigma"] for k in keys]), np.array([k["rotvec"] for k in keys])
    turned = KeyedRotation(sig, exp_so3(rotvecs))
    scenario = load_scenario("rail_roll")
    worst = 0.0
    for w in plan["waypoints"]:
        R = exp_so3(np.array(w["planned"]["rotvec"]))
        worst = max(worst, rotation_angle(R.T @ turned.rotation(w["sigma"])))
        assert np.all(np.array(w["planned"]["position"]) >= scenario.constraints.workspace_min - 1e-9)
    assert worst < 1e-9
    T0, T1 = scenario.T_wc_initial, scenario.T_wc_desired
    mid = plan["waypoints"][len(plan["waypoints"]) // 2]
    geodesic = T0.R @ exp_so3(mid["sigma"] * Pose(T0.R.T @ T1.R, np.zeros(3)).rotvec)
    assert rotation_angle(exp_so3(np.array(mid["straight"]["rotvec"])).T @ geodesic) < 1e-9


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
        (
            ["snapshot", "paper", "--view", "middle", "--out", "x.png"],
            "vsplan: error: --view = 'middle': expected one of initial, desired",
        ),
        (
            ["snapshot", "paper", "--view", "initial", "--out", "/nonexistent/dir/x.png"],
            "vsplan: error: --out = '/nonexistent/dir/x.png': expected a file in an existing directory",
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
    paper = (resources.files("vsplan.scenarios") / "paper.toml").read_text()
    text = paper.replace("[servo]\n", "[servo]\nmax_steps = 20\n") + extra  # into paper's own table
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
    ("controller", "status", "code"),
    [
        ("ibvs", "converged", 0),
        ("straight", "feature_lost", 1),
        ("cbf", "converged", 0),
        ("vpc", "converged", 0),
    ],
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
    assert image.shape[0] > 500 and image.shape[1] > 2.5 * image.shape[0]  # three panels
    assert image[..., :3].std() > 10  # not blank


def test_fig7_shows_the_paths_of_the_plan():
    """The data drawn, against the plan: (b) the straight path takes a point out of the margin,
    (c) the planned path keeps every point inside it, "+" at the desired image, (a) the camera
    paths from the initial to the desired centre."""
    pytest.importorskip("matplotlib")
    from vsplan.figures import fig7_figure
    from vsplan.planning.planner import plan as make_plan
    from vsplan.planning.problem import PlanningProblem

    scenario = load_scenario("paper")
    p = make_plan(PlanningProblem.from_scenario(scenario))
    fig = fig7_figure(p)
    ax3d, straight, planned = fig.axes
    cam, m = scenario.camera, scenario.constraints.margin_px
    K = cam.K
    goal = (K @ (scenario.T_wc_desired.inverse().transform(scenario.target_points_world)).T).T
    goal = goal[:, :2] / goal[:, 2:]
    from vsplan.colors import marker_colors

    for ax, inside in ((straight, False), (planned, True)):
        lines = {line.get_label(): line for line in ax.get_lines()}
        curves = [lines[f"point {k}"].get_xydata() for k in range(4)]
        pluses = lines["desired"].get_xydata()
        assert len(pluses) == 4
        np.testing.assert_allclose(pluses, goal, atol=1e-9)
        least = min(np.nanmin([c[:, 0], cam.width - c[:, 0], c[:, 1], cam.height - c[:, 1]]) for c in curves)
        assert bool(least >= m) == inside, least
        starts = [line.get_xydata()[0] for line in ax.get_lines() if line.get_marker() == "o"]
        for k, c in enumerate(
            curves
        ):  # every curve starts at its "o", ends at its "+", in its marker's colour
            assert np.min(np.linalg.norm(pluses - c[-1], axis=1)) < 1e-6
            np.testing.assert_allclose(starts[k], c[0])
            np.testing.assert_allclose(lines[f"point {k}"].get_color(), marker_colors(4)[k] / 255.0)
        (u0, u1), (v1, v0) = ax.get_xlim(), ax.get_ylim()  # v grows downwards
        every = np.vstack(curves)
        assert u0 < np.nanmin(every[:, 0]) and np.nanmax(every[:, 0]) < u1  # every curve inside the axes
        assert v0 < np.nanmin(every[:, 1]) and np.nanmax(every[:, 1]) < v1
        assert ax.get_aspect() == 1.0
    paths = [line for line in ax3d.get_lines() if line.get_label() in ("straight", "planned")]
    for line in paths:
        xyz = np.array(line.get_data_3d()).T
        np.testing.assert_allclose(xyz[0], scenario.T_wc_initial.t, atol=1e-9)
        np.testing.assert_allclose(xyz[-1], scenario.T_wc_desired.t, atol=1e-9)
    assert len(paths) == 2
    spans = [np.diff(lim)[0] for lim in (ax3d.get_xlim(), ax3d.get_ylim(), ax3d.get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-9)  # equal scales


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


def test_scenarios_random_for_the_arm(tmp_path):
    """Random arm scenarios: reachable views (the loader checks), the arm named, reproducible."""
    out = tmp_path / "arm"
    done = run("scenarios", "--random", "2", "--seed", "3", "--robot", "panda", "--out", str(out))
    assert done.returncode == 0
    files = sorted(out.iterdir())
    assert [p.name for p in files] == ["random_panda_s3_000.toml", "random_panda_s3_001.toml"]
    for path in files:
        scenario = load_scenario(path)
        mount = arm_mount(scenario.robot)
        assert scenario.robot.model == "panda" and mount is not None
        q = scenario.robot.q_initial
        assert np.all(q >= mount.q_lower) and np.all(q <= mount.q_upper)
        np.testing.assert_allclose(mount.camera_pose(q).t, scenario.T_wc_initial.t, atol=1e-9)
    bad = run("scenarios", "--random", "2", "--robot", "ur5", "--out", str(out))
    assert bad.returncode == 2
    assert bad.stderr.startswith("vsplan: error: --robot = 'ur5': expected one of free, varied, rail, panda")


def test_scenarios_random_varied_cameras_and_planar_targets(tmp_path):
    """``--robot varied``: image sizes from VARIED_SIZES, fx != fy, off-centre principal points,
    planar targets in every other scenario; valid (every point inside the margin in both views),
    reproducible, and each plans with the default margins keeping 20 px along the path."""
    from vsplan.generate import VARIED_SIZES
    from vsplan.planning.result import summary
    from vsplan.planning.uncertainty import plan_scenario

    out = tmp_path / "varied"
    done = run("scenarios", "--random", "6", "--seed", "5", "--robot", "varied", "--out", str(out))
    assert done.returncode == 0
    files = sorted(out.iterdir())
    assert [p.name for p in files] == [f"random_varied_s5_00{k}.toml" for k in range(6)]
    again = run(
        "scenarios", "--random", "6", "--seed", "5", "--robot", "varied", "--out", str(tmp_path / "b")
    )
    assert again.returncode == 0 and [p.read_bytes() for p in files] == [
        p.read_bytes() for p in sorted((tmp_path / "b").iterdir())
    ]
    sizes = set()
    for k, path in enumerate(files):
        s = load_scenario(path)
        cam = s.camera
        sizes.add((cam.width, cam.height))
        assert (cam.width, cam.height) in VARIED_SIZES
        assert cam.fx != cam.fy and abs(cam.fy / cam.fx - 1.0) <= 0.08
        assert (
            abs(cam.cx - cam.width / 2) <= 0.06 * cam.width
            and abs(cam.cy - cam.height / 2) <= 0.06 * cam.height
        )
        assert (np.ptp(s.target_points[:, 2]) == 0.0) == (k % 2 == 1)  # planar in every other one
        for T in (s.T_wc_initial, s.T_wc_desired):
            assert s.camera.margins(s.target_points_world, T).min() >= s.constraints.margin_px
        assert summary(plan_scenario(s))["min_margin_px"]["planned"] >= s.constraints.margin_px
    assert len(sizes) >= 3


def test_scenarios_random_on_a_rail(tmp_path):
    """Random rails: a 2 cm box around the chord between the views, rotation adapt; every one
    plans inside its box and 20 px inside the image, reproducibly."""
    from vsplan.planning.uncertainty import plan_scenario

    out = tmp_path / "rail"
    done = run("scenarios", "--random", "3", "--seed", "5", "--robot", "rail", "--out", str(out))
    assert done.returncode == 0
    files = sorted(out.iterdir())
    assert [p.name for p in files] == [f"random_rail_s5_00{k}.toml" for k in range(3)]
    for path in files:
        scenario = load_scenario(path)
        c = scenario.constraints
        assert scenario.planner_rotation == "adapt"
        lo = np.minimum(scenario.T_wc_initial.t, scenario.T_wc_desired.t)
        np.testing.assert_allclose(c.workspace_min, lo - 0.01, atol=1e-4)
        assert np.all(np.delete(c.workspace_max - c.workspace_min, 0) <= 0.0201)  # thin across
        p = plan_scenario(scenario)
        assert np.all(p.planned_positions >= c.workspace_min - 1e-9)
        assert np.all(p.planned_positions <= c.workspace_max + 1e-9)
        R, t = p.poses(np.linspace(0.0, 1.0, 5001))
        assert scenario.camera.margins_batch(scenario.target_points_world, R, t).min() >= c.margin_px


@pytest.mark.parametrize("view", ["initial", "desired"])
def test_snapshot_writes_the_camera_image_of_the_view(tmp_path, view):
    """The PNG is the eye image at the view: its markers, detected as the loop does, are where
    the analytic projection of the spheres puts them."""
    import cv2

    from vsplan_sim.detect import MarkerDetector, sphere_image_centre
    from vsplan_sim.scene import build_scene

    out = tmp_path / f"{view}.png"
    result = run("snapshot", "paper", "--view", view, "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"{view} image written to {out}"
    assert not list(tmp_path.glob(".*"))  # no temporary file left
    scenario = load_scenario("paper")
    image = cv2.cvtColor(cv2.imread(str(out)), cv2.COLOR_BGR2RGB)
    assert image.shape == (scenario.camera.height, scenario.camera.width, 3)
    scene = build_scene(scenario)
    detection = MarkerDetector(scene.marker_rgb).detect(image)
    assert detection.all_found, detection.missing
    T_wc = scenario.T_wc_initial if view == "initial" else scenario.T_wc_desired
    expected = sphere_image_centre(
        scenario.camera, T_wc.inverse().transform(scene.points_w), scene.marker_radius
    )
    assert np.abs(detection.uv - expected).max() <= 0.3


@pytest.mark.parametrize("backend", ["glfw", "osmesa"])
def test_a_renderer_that_cannot_start_is_one_line_and_exit_2(tmp_path, backend):
    """Without a display (glfw) or without libOSMesa (osmesa), rendering fails in one line that
    names the backend and what it needs, with no traceback and nothing printed after it."""
    if backend == "osmesa":
        import ctypes.util

        if ctypes.util.find_library("OSMesa"):
            pytest.skip("libOSMesa is installed here: osmesa makes a context")
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")
    }
    args = ["snapshot", "paper", "--view", "initial", "--out", str(tmp_path / "s.png")]
    command = [sys.executable, "-m", "vsplan_cli.main", *args]
    result = subprocess.run(command, capture_output=True, text=True, env=env | {"MUJOCO_GL": backend})
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    expected = f"vsplan: error: no OpenGL context through {backend} (MUJOCO_GL={backend})"
    assert result.stderr.startswith(expected)
    assert "it needs" in result.stderr and not (tmp_path / "s.png").exists()


def test_a_backend_that_pyopengl_is_not_set_for_is_one_line_and_exit_2(tmp_path):
    """``MUJOCO_GL=osmesa`` with ``PYOPENGL_PLATFORM=egl`` (MuJoCo's osmesa module refuses to
    load): one line naming the backend, exit 2."""
    args = ["snapshot", "paper", "--view", "initial", "--out", str(tmp_path / "s.png")]
    env = os.environ | {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}
    result = subprocess.run(
        [sys.executable, "-m", "vsplan_cli.main", *args], capture_output=True, text=True, env=env
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith("vsplan: error: no OpenGL context through osmesa (MUJOCO_GL=osmesa): ")
    assert "PYOPENGL_PLATFORM" in result.stderr


def test_plan_says_how_the_arm_was_planned_and_how_long_it_took(tmp_path, capsys):
    from vsplan.generate import random_scenario
    from vsplan.scenario import scenario_to_toml

    assert main(["plan", "arm_elbow_limit"]) == 0
    assert re.search(
        r"^  arm: the camera's plan, realized by the joints; .* plan \d+\.\d\d s$",
        capsys.readouterr().out,
        re.M,
    )
    path = tmp_path / "s1_001.toml"
    path.write_text(scenario_to_toml(random_scenario(1, 1, "panda")))  # its plan presses a joint limit
    assert main(["plan", str(path)]) == 0
    line = re.search(
        r"^  arm: planned in joint space .* at least (\d\.\d+) rad .* plan (\d+\.\d\d) s$",
        capsys.readouterr().out,
        re.M,
    )
    assert line and float(line.group(1)) >= 0.05 - 1e-6 and float(line.group(2)) > 0.0
