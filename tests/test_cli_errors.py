"""Every class of bad input, through the command line: one line on stderr, exit code 2."""

import json

import pytest
from test_scenario import BASE, changed

from vsplan.plugins import CONTROLLER_GROUP, names_of
from vsplan_cli.main import main

#: The registered controllers, as the error lists them (a user's installed plug-ins too).
CONTROLLERS = ", ".join(names_of(CONTROLLER_GROUP))

CASES = [
    # files
    ("missing", None, "SCENARIO = '{dir}/absent.toml': expected an existing scenario file"),
    ("not json", "{nope", "{path}: file = 's.json': expected valid JSON"),
    ("unknown key", changed(["camera", "zoom"], 2.0), "{path}: camera.zoom = 2.0: expected a known key"),
    ("missing field", changed(["camera", "cx"], ...), "{path}: camera.cx is missing: expected a finite number"),
    ("wrong type", changed(["camera", "fy"], [1.0]), "{path}: camera.fy = [1.0]: expected a finite number"),
    ("wrong length", changed(["target", "position"], [0.0, 0.0]), "{path}: target.position = [0.0, 0.0]: expected a list of 3"),
    ("nan", changed(["camera", "cy"], float("nan")), "{path}: camera.cy = nan: expected a finite number"),
    # camera
    ("focal", changed(["camera", "fx"], 0.0), "{path}: camera.fx = 0.0: expected a positive focal length [px]"),
    ("size", changed(["camera", "width"], -4), "{path}: camera.width = -4: expected a positive integer number of pixels"),
    ("principal point", changed(["camera", "cy"], 900.0), "{path}: camera.cy = 900.0: expected a principal point inside the image"),
    ("margin", changed(["constraints"], {"margin_px": 300.0}), "{path}: constraints.margin_u_px = 300.0: expected a margin that leaves room"),
    # poses
    ("rotvec", changed(["desired"], {"position": [0.3, -1.2, 0.2], "rotvec": [float("inf"), 0.0, 0.0]}), "{path}: desired.rotvec = [inf, 0.0, 0.0]: expected a list of 3 finite numbers"),
    ("quaternion", changed(["target", "rotvec"], ...) | {"target": BASE["target"] | {"quat_wxyz": [2.0, 0.0, 0.0, 0.0]}}, "expected exactly one orientation form"),
    ("quaternion not finite", changed(["desired"], {"position": [0.3, -1.2, 0.2], "quat_wxyz": [float("nan"), 0.0, 0.0, 1.0]}), "{path}: desired.quat_wxyz = [nan, 0.0, 0.0, 1.0]: expected a list of 4 finite numbers"),
    ("quaternion not unit", changed(["desired"], {"position": [0.3, -1.2, 0.2], "quat_wxyz": [0.5, 0.0, 0.0, 0.5]}), "{path}: desired.quat_wxyz = [0.5, 0.0, 0.0, 0.5]: expected a unit quaternion"),
    ("two forms", changed(["initial", "rpy"], [0.0, 0.0, 0.0]), "{path}: initial.look_at = [0.0, 0.0, 0.0]: expected exactly one orientation form"),
    ("look_at", changed(["desired", "look_at"], [0.3, -1.2, 0.2]), "{path}: desired.look_at = [0.3, -1.2, 0.2]: expected a point different from the position"),
    ("parallel up", changed(["desired", "up"], [-0.3, 1.2, -0.2]), "{path}: desired.up = [-0.3, 1.2, -0.2]: expected a direction not parallel"),
    # target
    ("few points", changed(["target", "points"], BASE["target"]["points"][:3]), "{path}: target.points = [[0.25, 0.25, 0.0]"),
    ("duplicate", changed(["target", "points", 2], [0.25, 0.25, 0.0]), "{path}: target.points[2] = [0.25, 0.25, 0.0]: expected a point distinct from point 0"),
    ("outside margin", changed(["desired", "look_at"], [0.35, 0.0, 0.0]), "{path}: desired = 'target point"),
    # constraints
    ("empty box", changed(["constraints"], {"workspace_min": [0.0] * 3, "workspace_max": [0.0, 1.0, 1.0]}), "{path}: constraints.workspace_max = [0.0, 1.0, 1.0]: expected a non-empty box"),
    ("box excludes desired", changed(["constraints"], {"workspace_min": [-1.0, -2.0, -1.0], "workspace_max": [0.2, 1.0, 1.0]}), "{path}: desired.position = [0.3, -1.2, 0.2]: expected a camera inside the workspace box"),
    # servo and sensor
    ("gain", changed(["servo"], {"gain": -1.0}), "{path}: servo.gain = -1.0: expected a positive number [1/s]"),
    ("max_steps", changed(["servo"], {"max_steps": 0}), "{path}: servo.max_steps = 0: expected an integer number of steps >= 1"),
    ("drop rate", changed(["sensor"], {"drop_rate": 1.0}), "{path}: sensor.drop_rate = 1.0: expected a probability in [0, 1)"),
    ("calibration", changed(["faults"], {"calibration_error": 0.9}), "{path}: faults.calibration_error = 0.9: expected a fraction in (-0.5, 0.5)"),
    ("rotation", changed(["planner"], {"rotation": "free"}), "{path}: planner.rotation = 'free': expected one of geodesic, adapt"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "data", "message"), CASES, ids=[c[0] for c in CASES])
def test_bad_scenario_gives_one_line_and_exit_2(tmp_path, capsys, name, data, message):
    path = tmp_path / ("absent.toml" if data is None else "s.json")
    if data is not None:
        path.write_text(data if isinstance(data, str) else json.dumps(data))
    assert main(["plan", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("vsplan: error: ")
    assert message.format(path=path, dir=tmp_path) in captured.err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "paper", "--sensor", "camera"], "--sensor = 'camera': expected one of render, projection"),
        # a misspelled name gets the closest one
        (["run", "paper", "--controller", "ibvss"], f"--controller = 'ibvss': expected one of {CONTROLLERS} (did you mean ibvs?)"),
        (["bench", "paper", "--controllers", "planed", "--out", "{dir}/b"], "(did you mean planned?)"),
        (["plan", "papr"], "SCENARIO = 'papr': expected a scenario file or a built-in scenario name (did you mean paper?)"),
        (["bench", "paper", "--controllers", "planned,mpc", "--out", "{dir}/b"], "--controllers = 'mpc': expected one of planned, straight, ibvs, pbvs"),
        (["bench", "paper", "--sweep", "sensor.noise_px", "--out", "{dir}/b"], "--sweep = 'sensor.noise_px': expected FIELD=V1,V2"),
        (["bench", "paper", "--sweep", "sensor.noise_px=-1", "--out", "{dir}/b"], "builtin:paper: sensor.noise_px = -1: expected a finite number >= 0"),
        (["bench", "paper", "--sweep", "sensor.noise_px=0", "--sweep", "sensor.noise_px=1", "--out", "{dir}/b"], "--sweep = 'sensor.noise_px=1': expected each field swept once (sensor.noise_px is given twice)"),
        (["bench", "paper", "--sweep", "sensor.noise_px=0,1", "--sweep", "servo.gain=4,0", "--out", "{dir}/b"], "builtin:paper: servo.gain = 0: expected a positive number [1/s]"),
        (["bench", "--resume", "{dir}/nothing"], "--resume = '{dir}/nothing': expected a benchmark directory"),
        # options that would do nothing are refused, not ignored
        (["bench", "--resume", "{dir}/nothing", "--controllers", "ibvs"], "--controllers = 'ibvs': expected nothing with --resume (it runs the benchmark its bench.json defines)"),
        (["bench", "--resume", "{dir}/nothing", "paper", "oblique"], "SCENARIO = 'paper oblique': expected nothing with --resume"),
        (["bench", "--resume", "{dir}/nothing", "--sweep", "sensor.noise_px=1"], "--sweep = 'sensor.noise_px=1': expected nothing with --resume"),
        (["bench", "paper", "--seed", "3", "--out", "{dir}/b"], "--seed = 3: expected only with --random N (it sets the random scenarios)"),
        (["scenarios", "--robot", "panda"], "--robot = 'panda': expected only with --random N (without it the built-ins are listed)"),
        (["bench", "paper", "--out", "{dir}/no/such"], "--out = '{dir}/no/such': expected a directory in an existing directory"),
        (["plan", "paper", "--out", "{dir}/no/plan.json"], "--out = '{dir}/no/plan.json': expected a file in an existing directory"),
        # an output's suffix is what it is written as (an .avi held MP4, a .jpg snapshot PNG)
        (["run", "paper", "--video", "{dir}/v.avi"], "--video = '{dir}/v.avi': expected a file ending in .mp4 (the video is H.264 in MP4)"),
        (["run", "paper", "--video", "{dir}/v.mp4", "--log", "{dir}/v.mp4"], "--log = '{dir}/v.mp4': expected a file ending in .json (the log is JSON, which vsplan figure reads from .json files)"),
        (["plan", "paper", "--out", "{dir}/plan.toml"], "--out = '{dir}/plan.toml': expected a file ending in .json (the plan is written as JSON)"),
        (["snapshot", "paper", "--view", "initial", "--out", "{dir}/s.jpg"], "--out = '{dir}/s.jpg': expected a file ending in .png (the image is written as PNG)"),
        (["figure", "paper", "--out", "{dir}/f.jpg"], "--out = '{dir}/f.jpg': expected a file ending in .png, .pdf or .svg (the figure's format follows it)"),
        (["plan", "paper", "--rotation", "sideways"], "builtin:paper: planner.rotation = 'sideways': expected one of geodesic, adapt"),
        (["plan", "rail_turn", "--rotation", "geodesic"], 'no feasible camera position at waypoint 40 of 237 (progress 0.170): the visibility and workspace constraints cannot hold together; widen the workspace box, lower the margins or change the poses, or let the planner turn the camera ([planner] rotation = "adapt")'),
        # unwritable outputs are refused before any work starts
        (["plan", "paper", "--out", "/proc/plan.json"], "--out = '/proc/plan.json': expected a file in a writable directory (/proc: "),
        (["figure", "paper", "--out", "/proc/fig.png"], "--out = '/proc/fig.png': expected a file in a writable directory (/proc: "),
        (["bench", "paper", "--out", "/proc/d"], "--out = '/proc/d': expected a directory that can be created ("),
        (["run", "paper", "--video", "/proc/v.mp4"], "--video = '/proc/v.mp4': expected a file in a writable directory (/proc: "),
        (["run", "paper", "--log", "/sys/log.json"], "--log = '/sys/log.json': expected a file in a writable directory (/sys: "),
        (["scenarios", "--random", "2", "--out", "/proc/s"], "--out = '/proc/s': expected a directory that can be created ("),
    ],
)  # fmt: skip
def test_bad_options_give_one_line_and_exit_2(tmp_path, capsys, args, message):
    assert main([a.format(dir=tmp_path) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.format(dir=tmp_path) in err, err


def test_a_write_that_fails_after_the_work_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    import errno
    import os

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("vsplan.io.os.fsync", full)
    out = tmp_path / "plan.json"
    assert main(["plan", "paper", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"vsplan: error: could not write {out}: No space left on device\n"
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_an_earlier_benchmark_is_never_overwritten_silently(tmp_path, capsys):
    out = tmp_path / "b"
    out.mkdir()
    (out / "episodes.jsonl").write_text('{"earlier": 1}\n')
    args = ["bench", "paper", "--controllers", "ibvs", "--sensor", "projection", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert (
        f"--out = '{out}': expected a directory without an earlier benchmark (it holds episodes.jsonl)" in err
    )
    assert f"--resume {out}" in err and "--overwrite" in err
    assert (out / "episodes.jsonl").read_text() == '{"earlier": 1}\n'
    assert main([*args, "--overwrite", "--json"]) == 0
    assert "earlier" not in (out / "episodes.jsonl").read_text()
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
