import copy
import json

import numpy as np
import pytest

from vsplan.errors import InputError
from vsplan.rotations import exp_so3, from_rpy, log_so3, look_at, to_quat_wxyz
from vsplan.scenario import builtin_scenarios, load_scenario

BASE = {
    "camera": {"width": 512, "height": 512, "fx": 1000.0, "fy": 1000.0, "cx": 256.0, "cy": 256.0},
    "target": {
        "points": [[0.25, 0.25, 0.0], [-0.25, 0.25, 0.0], [-0.25, -0.25, 0.0], [-0.2, -0.2, 0.1]],
        "position": [0.0, 0.0, 0.0],
        "rotvec": [1.5707963267948966, 0.0, 0.0],
    },
    "initial": {"position": [0.0, -1.5, 0.0], "look_at": [0.0, 0.0, 0.0]},
    "desired": {"position": [0.3, -1.2, 0.2], "look_at": [0.0, 0.0, 0.0]},
}


def write(tmp_path, data, name="s.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def changed(path_keys, value):
    data = copy.deepcopy(BASE)
    node = data
    for key in path_keys[:-1]:
        node = node[key]
    if value is ...:
        del node[path_keys[-1]]
    else:
        node[path_keys[-1]] = value
    return data


def error_of(tmp_path, data, name="s.json") -> InputError:
    path = write(tmp_path, data, name)
    with pytest.raises(InputError) as e:
        load_scenario(path)
    assert str(e.value).startswith(f"{path}: ")
    assert "\n" not in str(e.value)
    return e.value


def test_builtin_paper_loads_and_is_listed():
    assert "paper" in builtin_scenarios()
    s = load_scenario("paper")
    assert s.name == "paper" and s.source == "builtin:paper"
    assert s.camera.fx == 1000.0 and s.camera.width == 512
    assert s.constraints.margin_px == 20.0 and s.constraints.planning_margin_px == 22.0
    np.testing.assert_allclose(s.T_wc_initial.t, [0.0, -1.5, 0.0])
    assert s.target_points.shape == (4, 3)


def test_defaults_and_name_from_stem(tmp_path):
    s = load_scenario(write(tmp_path, BASE, "my_case.json"))
    assert s.name == "my_case"
    c = s.constraints
    assert (c.margin_u_px, c.margin_v_px, c.planning_margin_u_px, c.depth_min_m) == (20.0, 20.0, 22.0, 0.05)
    assert c.workspace_min is None and s.step == 0.01
    # look_at: the target centre is on the optical axis
    uv, _ = s.camera.project(np.zeros((1, 3)), s.T_wc_initial)
    np.testing.assert_allclose(uv, [[256.0, 256.0]], atol=1e-9)


def test_every_orientation_form_gives_the_same_pose(tmp_path):
    position = np.array([0.3, -1.2, 0.2])
    R = look_at(position, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    roll_pitch_yaw = _rpy_of(R)
    forms = {
        "look_at": {"look_at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0]},
        "rotvec": {"rotvec": log_so3(R).tolist()},
        "rpy": {"rpy": roll_pitch_yaw.tolist()},
        "quat_wxyz": {"quat_wxyz": to_quat_wxyz(R).tolist()},
    }
    for form, keys in forms.items():
        data = changed(["desired"], {"position": position.tolist(), **keys})
        s = load_scenario(write(tmp_path, data, f"{form}.json"))
        np.testing.assert_allclose(s.T_wc_desired.R, R, atol=1e-12, err_msg=form)


def _rpy_of(R):
    pitch = -np.arcsin(R[2, 0])
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    rpy = np.array([roll, pitch, yaw])
    np.testing.assert_allclose(from_rpy(rpy), R, atol=1e-12)
    return rpy


def test_toml_and_json_agree(tmp_path):
    toml = """
name = "t"
[camera]
width = 512
height = 512
fx = 1000.0
fy = 1000.0
cx = 256.0
cy = 256.0
[target]
points = [[0.25, 0.25, 0.0], [-0.25, 0.25, 0.0], [-0.25, -0.25, 0.0], [-0.2, -0.2, 0.1]]
position = [0.0, 0.0, 0.0]
rotvec = [1.5707963267948966, 0.0, 0.0]
[initial]
position = [0.0, -1.5, 0.0]
look_at = [0.0, 0.0, 0.0]
[desired]
position = [0.3, -1.2, 0.2]
look_at = [0.0, 0.0, 0.0]
[constraints]
margin_u_px = 15.0
margin_v_px = 25.0
workspace_min = [-3.0, -3.0, -3.0]
workspace_max = [3.0, 3.0, 3.0]
[planner]
step = 0.02
"""
    a = load_scenario(write(tmp_path, toml, "t.toml"))
    data = copy.deepcopy(BASE) | {
        "name": "t",
        "constraints": {
            "margin_u_px": 15.0,
            "margin_v_px": 25.0,
            "workspace_min": [-3.0] * 3,
            "workspace_max": [3.0] * 3,
        },
        "planner": {"step": 0.02},
    }
    b = load_scenario(write(tmp_path, data, "t.json"))
    for x, y in ((a.T_wc_initial, b.T_wc_initial), (a.T_wc_desired, b.T_wc_desired), (a.T_wo, b.T_wo)):
        np.testing.assert_array_equal(x.as_matrix(), y.as_matrix())
    assert (a.constraints.margin_u_px, a.constraints.margin_v_px) == (15.0, 25.0)
    assert (a.constraints.planning_margin_u_px, a.constraints.planning_margin_v_px) == (17.0, 27.0)
    assert a.step == b.step == 0.02
    np.testing.assert_array_equal(a.constraints.workspace_max, b.constraints.workspace_max)


# ---------------------------------------------------------------- invalid input, one case per class


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"SCENARIO = '.*nope.toml': expected an existing scenario file"):
        load_scenario(tmp_path / "nope.toml")


def test_unknown_builtin_name():
    with pytest.raises(
        InputError,
        match=r"SCENARIO = 'nope': expected a scenario file or a built-in scenario name \(apriltag, arm_elbow_limit, arm_joint_limit, arm_roll170, arm_tabletop, near_margin, oblique, paper",
    ):
        load_scenario("nope")


def test_unreadable_file(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(InputError, match="expected a readable file"):
        load_scenario(tmp_path / "dir.toml")


def test_invalid_toml(tmp_path):
    e = error_of(tmp_path, "[camera\nwidth = 1", "bad.toml")
    assert "expected valid TOML" in str(e)


def test_invalid_json(tmp_path):
    e = error_of(tmp_path, "{not json", "bad.json")
    assert "expected valid JSON" in str(e)


@pytest.mark.parametrize(
    ("keys", "value", "message"),
    [
        (["camera", "focal"], 3.0, "camera.focal = 3.0: expected a known key: one of width, height, fx"),
        (
            ["servo_gain"],
            1.0,
            "servo_gain = 1.0: expected a known table or key (did you mean servo?): one of name, description, camera",
        ),
        (["camera", "fx"], ..., "camera.fx is missing: expected a finite number"),
        (["desired"], ..., "desired is missing: expected a table"),
        (["camera", "fx"], "1000", "camera.fx = '1000': expected a finite number"),
        (["camera", "width"], 512.5, "camera.width = 512.5: expected a positive integer number of pixels"),
        (
            ["initial", "position"],
            [0.0, -1.5],
            "initial.position = [0.0, -1.5]: expected a list of 3 finite numbers",
        ),
        (
            ["target", "points"],
            [[0, 0, 0]] * 3,
            "target.points = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]: expected a list of at least 4 points",
        ),
        (
            ["target", "points", 2],
            [0.1, 0.2],
            "target.points[2] = [0.1, 0.2]: expected a point [x, y, z] of 3 numbers [m], each finite",
        ),
        (["camera", "fx"], float("nan"), "camera.fx = nan: expected a finite number"),
        (
            ["desired", "position"],
            [0.3, float("inf"), 0.2],
            "desired.position = [0.3, inf, 0.2]: expected a list of 3 finite numbers",
        ),
    ],
)
def test_structure_errors_name_field_value_and_expectation(tmp_path, keys, value, message):
    assert message in str(error_of(tmp_path, changed(keys, value)))


def test_nan_in_toml(tmp_path):
    toml = "[camera]\nwidth = 512\nheight = 512\nfx = nan\n"
    assert "camera.fx = nan: expected a finite number" in str(error_of(tmp_path, toml, "n.toml"))


@pytest.mark.parametrize(
    ("keys", "value", "message"),
    [
        (["camera", "fx"], -5.0, "camera.fx = -5.0: expected a positive focal length [px]"),
        (["camera", "height"], 0, "camera.height = 0: expected a positive integer number of pixels"),
        (["camera", "cx"], 600.0, "camera.cx = 600.0: expected a principal point inside the image (0, 512)"),
        (
            ["constraints"],
            {"margin_px": 256.0},
            "constraints.margin_u_px = 256.0: expected a margin that leaves room",
        ),
        (
            ["constraints"],
            {"planning_margin_px": 10.0},
            "constraints.planning_margin_u_px = 10.0: expected a planning margin >= the margin 20.0 px",
        ),
        (
            ["constraints"],
            {"depth_min_m": 0.0},
            "constraints.depth_min_m = 0.0: expected a positive depth [m]",
        ),
        (
            ["constraints"],
            {"calibration_uncertainty": 5.0},
            "constraints.calibration_uncertainty = 5.0: expected a fraction in [0, 0.5), e.g. 0.05",
        ),
        (
            ["constraints"],
            {"depth_uncertainty": -0.1},
            "constraints.depth_uncertainty = -0.1: expected a fraction in [0, 0.5), e.g. 0.05",
        ),
        (
            ["constraints"],
            {"calibration_uncertainty": 0.45, "depth_uncertainty": 0.4},
            "constraints.depth_uncertainty = 0.4: expected (1 + depth_uncertainty) (1 + "
            "calibration_uncertainty) < 2: with calibration_uncertainty = 0.45 the controller's "
            "depths may be off by 103%",
        ),
        (
            ["constraints"],
            {"separation_px": -1.0},
            "constraints.separation_px = -1.0: expected a finite number >= 0 [px]",
        ),
        (["planner"], {"step": -0.1}, "planner.step = -0.1: expected a positive step gamma"),
        (
            ["target", "points"],
            [[0.25, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.25, 0.0, 0.0], [-0.1, 0.0, 0.0]],
            "target.points = [[0.25, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.25, 0.0, 0.0], [-0.1, 0.0, 0.0]]: "
            "expected points not all on one line (no camera pose follows from their image)",
        ),
        (
            ["servo"],
            {"convergence_window": 0},
            "servo.convergence_window = 0: expected an integer number of frames >= 1",
        ),
        (
            ["planner"],
            {"replan_period_s": 0.0},
            "planner.replan_period_s = 0.0: expected a positive number [s]",
        ),
        (
            ["faults"],
            {"push_at_s": 2.0},
            "faults.push_position_m is missing: expected push_at_s and push_position_m together",
        ),
        (
            ["faults"],
            {"push_at_s": 2.0, "push_position_m": [0.1, 0.0]},
            "faults.push_position_m = [0.1, 0.0]: expected a list of 3 finite numbers",
        ),
    ],
)
def test_camera_constraint_and_planner_values(tmp_path, keys, value, message):
    assert message in str(error_of(tmp_path, changed(keys, value)))


@pytest.mark.parametrize(
    ("keys", "value", "message"),
    [
        (
            ["initial", "rotvec"],
            [0.0, 0.0, 0.1],
            "initial.look_at = [0.0, 0.0, 0.0]: expected exactly one orientation form, but rotvec and look_at are both given",
        ),
        (
            ["desired"],
            {"position": [0.3, -1.2, 0.2]},
            "desired is missing: expected an orientation: exactly one of rotvec, rpy, quat_wxyz, look_at",
        ),
        (["target", "quat_wxyz"], [1.0, 0.1, 0.0, 0.0], "expected exactly one orientation form"),
        (
            ["initial"],
            {"position": [0.0, -1.5, 0.0], "quat_wxyz": [0.9, 0.0, 0.0, 0.0]},
            "initial.quat_wxyz = [0.9, 0.0, 0.0, 0.0]: expected a unit quaternion",
        ),
        (
            ["initial"],
            {"position": [0.0, -1.5, 0.0], "rotvec": [float("nan"), 0.0, 0.0]},
            "initial.rotvec = [nan, 0.0, 0.0]: expected a list of 3 finite numbers",
        ),
        (
            ["initial", "look_at"],
            [0.0, -1.5, 0.0],
            "initial.look_at = [0.0, -1.5, 0.0]: expected a point different from the position",
        ),
        (
            ["initial", "up"],
            [0.0, 1.0, 0.0],
            "initial.up = [0.0, 1.0, 0.0]: expected a direction not parallel to the viewing direction",
        ),
        (
            ["desired"],
            {"position": [0.3, -1.2, 0.2], "rotvec": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0]},
            "desired.up = [0.0, 0.0, 1.0]: expected up only together with look_at",
        ),
    ],
)
def test_pose_errors(tmp_path, keys, value, message):
    assert message in str(error_of(tmp_path, changed(keys, value)))


@pytest.mark.parametrize(
    ("keys", "value", "message"),
    [
        (
            ["target", "points", 3],
            [0.25, 0.25, 0.0],
            "target.points[3] = [0.25, 0.25, 0.0]: expected a point distinct from point 0",
        ),
        (
            ["initial", "position"],
            [0.0, 1.5, 0.0],
            "initial = 'target point 0 at depth -1.5 m': expected every target point at depth >= depth_min_m 0.05 m",
        ),
        (["desired", "look_at"], [0.3, 0.0, 0.0], "desired = 'target point 1 at pixel"),
    ],
)
def test_target_errors(tmp_path, keys, value, message):
    data = changed(keys, value)
    if keys[0] == "initial":  # look away from the target: keep looking along +y
        data["initial"]["look_at"] = [0.0, 3.0, 0.0]
    assert message in str(error_of(tmp_path, data))


@pytest.mark.parametrize(
    ("constraints", "message"),
    [
        (
            {"workspace_min": [0.0, 0.0, 0.0], "workspace_max": [1.0, 0.0, 1.0]},
            "constraints.workspace_max = [1.0, 0.0, 1.0]: expected a non-empty box",
        ),
        (
            {"workspace_min": [-1.0, -1.0, -1.0]},
            "constraints.workspace_max is missing: expected workspace_min and workspace_max together",
        ),
        (
            {"workspace_min": [-1.0, -1.3, -1.0], "workspace_max": [1.0, 1.0, 1.0]},
            "initial.position = [0.0, -1.5, 0.0]: expected a camera inside the workspace box",
        ),
    ],
)
def test_workspace_errors(tmp_path, constraints, message):
    assert message in str(error_of(tmp_path, changed(["constraints"], constraints)))


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"servo": {"gain": 0.0}}, "servo.gain = 0.0: expected a positive number [1/s]"),
        ({"servo": {"dt": -0.01}}, "servo.dt = -0.01: expected a positive number [s]"),
        ({"servo": {"max_steps": 0}}, "servo.max_steps = 0: expected an integer number of steps >= 1"),
        (
            {"servo": {"feedback_damping": -0.1}},
            "servo.feedback_damping = -0.1: expected a finite number >= 0 [normalized units]",
        ),
        (
            {"servo": {"interaction": "inverse"}},
            "servo.interaction = 'inverse': expected one of current, desired, mean",
        ),
        (
            {"servo": {"gian": 1.0}},
            "servo.gian = 1.0: expected a known key (did you mean gain?): one of gain, dt, max_steps",
        ),
        (
            {"sensor": {"marker_radius_m": -1.0}},
            "sensor.marker_radius_m = -1.0: expected a positive number [m]",
        ),
    ],
)
def test_servo_and_sensor_errors(tmp_path, table, message):
    assert message in str(error_of(tmp_path, copy.deepcopy(BASE) | table))


def test_servo_and_sensor_settings(tmp_path):
    s = load_scenario(
        write(
            tmp_path,
            copy.deepcopy(BASE)
            | {
                "servo": {"gain": 2.5, "max_steps": 10, "interaction": "current", "feedback_damping": 0.1},
                "sensor": {"marker_radius_m": 0.01},
            },
        )
    )
    assert (s.servo.gain, s.servo.max_steps, s.servo.interaction, s.servo.dt) == (2.5, 10, "current", 0.01)
    assert s.servo.feedback_damping == 0.1
    assert s.marker_radius_m == 0.01
    default = load_scenario(write(tmp_path, BASE, "d.json"))
    assert default.marker_radius_m == pytest.approx(0.02 * np.sqrt(0.5**2 + 0.5**2))


def test_target_pose_rotates_the_points(tmp_path):
    s = load_scenario(write(tmp_path, BASE))
    np.testing.assert_allclose(
        s.target_points_world, s.target_points @ exp_so3([np.pi / 2, 0, 0]).T, atol=1e-15
    )


@pytest.mark.parametrize(
    ("table", "key", "suggestion"),
    [("camera", "fx", "fx"), ("target", "position", "position"), ("initial", "look_at", "look_at"),
     ("constraints", "margin_px", "margin_px"), ("planner", "step", "step"), ("servo", "gain", "gain"),
     ("sensor", "noise_px", "noise_px")],
)  # fmt: skip
def test_a_misspelled_key_is_named_with_the_closest_known_one_in_every_table(
    tmp_path, table, key, suggestion
):
    data = copy.deepcopy(BASE) | {"servo": {"gain": 2.0}, "sensor": {"noise_px": 0.1}}
    data["constraints"], data["planner"] = {"margin_px": 20.0}, {"step": 0.01}
    misspelled = key[:-1] + key[-1] * 2  # fx -> fxx: the required key is then missing too
    data[table][misspelled] = data[table].pop(key)
    e = error_of(tmp_path, data)
    assert e.field == f"{table}.{misspelled}"
    assert f"expected a known key (did you mean {suggestion}?): one of " in str(e)


def test_a_misspelled_table_is_named_with_the_closest_known_one(tmp_path):
    for wrong, right in (("sevro", "servo"), ("snesor", "sensor"), ("contraints", "constraints")):
        e = error_of(tmp_path, BASE | {wrong: {"gain": 1.0}})
        assert f"{wrong} = {{'gain': 1.0}}: expected a known table or key (did you mean {right}?)" in str(e)
        assert "servo, faults, sensor" in str(e)  # every table is listed


@pytest.mark.parametrize(
    ("keys", "value", "message"),
    [
        (["target", "points", 0, 0], 1e200, "target.points[0] = [1e+200, 0.25, 0.0]: expected a point [x, y, z] of 3 numbers [m], each finite, of magnitude <= 1e6"),
        (["initial", "position", 1], -2e6, "initial.position = [0.0, -2000000.0, 0.0]: expected a list of 3 numbers, each finite, of magnitude <= 1e6"),
        (["camera", "fx"], 1e300, "camera.fx = 1e+300: expected a finite number (finite, of magnitude <= 1e6)"),
    ],
)  # fmt: skip
def test_huge_numbers_are_refused_before_they_overflow(tmp_path, keys, value, message):
    assert message in str(error_of(tmp_path, changed(keys, value)))
