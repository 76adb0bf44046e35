"""The starter scenario (``vsplan new``) and ``vsplan scenarios --show``."""

import re
import tomllib
from dataclasses import fields

import numpy as np
import pytest

from vsplan.planning.result import summary
from vsplan.planning.uncertainty import plan_scenario
from vsplan.scenario import TABLE_KEYS, TOP_LEVEL_KEYS, builtin_text, load_scenario
from vsplan.starter import STARTER_ROBOTS, optional_keys, starter_scenario
from vsplan_cli.main import main

COMMENTED = re.compile(r"^# (\w+) = ")


def uncommented(text: str, robot: str) -> str:
    """``text`` with every optional key that has a default uncommented (its value as written)."""
    defaults = {(k.table, k.key) for k in optional_keys(robot) if k.has_default}
    out, table = [], ""
    for line in text.splitlines():
        header = re.match(r"^\[(\w+)\]", line)
        table = header.group(1) if header else table
        key = COMMENTED.match(line)
        out.append(line[2:] if key and (table, key.group(1)) in defaults else line)
    return "\n".join(out) + "\n"


def settings(s):
    """Every parsed setting of a scenario that the optional keys reach, comparable with ==."""
    c = s.constraints
    constraints = {f.name: getattr(c, f.name) for f in fields(c)}
    constraints = {k: None if v is None else np.asarray(v).tolist() for k, v in constraints.items()}
    planner = (s.step, s.planner_method, s.smoothing, s.planner_rotation, s.replan_period_s)
    robot = (s.robot.model, s.robot.T_wb.t.tolist(), s.robot.T_fc.t.tolist(), s.robot.joint_margin_rad)
    return constraints, planner, s.servo, s.faults, s.sensor, s.cbf, s.vpc, robot


@pytest.mark.parametrize("robot", STARTER_ROBOTS)
def test_the_starter_plans_as_written_and_its_defaults_are_the_readers(tmp_path, capsys, robot):
    path = tmp_path / f"my_{robot}.toml"
    assert main(["new", str(path), "--robot", robot]) == 0
    assert str(path) in capsys.readouterr().out
    text = path.read_text()
    assert text == starter_scenario(path.stem, robot)
    scenario = load_scenario(path)
    assert scenario.name == path.stem and scenario.robot.model == robot
    margins = summary(plan_scenario(scenario))["min_margin_px"]
    assert margins["planned"] >= scenario.constraints.planning_margin_px
    assert margins["straight"] < scenario.constraints.margin_px  # the plan has something to do
    full = tmp_path / "full.toml"
    full.write_text(uncommented(text, robot))
    assert full.read_text() != text
    assert settings(load_scenario(full)) == settings(scenario)


def test_the_starters_show_every_key_of_every_table():
    """Every key the reader knows is in a starter (the free camera's or the arm's): as a key, or,
    for the alternatives of one (orientation forms), named in its table's comments."""
    sections = {}
    for robot in STARTER_ROBOTS:
        table = ""
        for line in starter_scenario("s", robot).splitlines():
            header = re.match(r"^(?:# )?\[(\w+)\]", line)
            table = header.group(1) if header else table
            sections[table] = sections.get(table, "") + line + "\n"
    for table, keys in {"": TOP_LEVEL_KEYS, **TABLE_KEYS}.items():
        for key in keys:
            if table == "" and key in TABLE_KEYS:
                assert f"[{key}]" in sections[key]
            else:
                assert re.search(rf"\b{key}\b", sections[table]), f"[{table}] {key} is not in a starter"


def test_the_starter_runs_as_written(tmp_path):
    """The free camera's starter, in the closed loop with rendered images: converged, margin kept."""
    from vsplan_sim.episode import run_episode
    from vsplan_sim.episode import summary as episode_summary

    path = tmp_path / "mine.toml"
    path.write_text(starter_scenario("mine"))
    f = episode_summary(run_episode(load_scenario(path), "planned"))
    assert f["converged"], f["message"]
    assert f["min_margin_px"]["true"] >= f["margin_px"]


def test_new_never_overwrites_a_file(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text("# mine\n")
    assert main(["new", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"FILE = '{path}': expected a file that does not exist yet" in err
    assert path.read_text() == "# mine\n"
    assert main(["new", str(tmp_path / "s.json")]) == 2
    assert "expected a file ending in .toml" in capsys.readouterr().err
    assert main(["new", str(tmp_path / "arm.toml"), "--robot", "pand"]) == 2
    assert "(did you mean panda?)" in capsys.readouterr().err
    assert not (tmp_path / "arm.toml").exists()


def test_show_prints_a_builtin_file(capsys):
    assert main(["scenarios", "--show", "paper"]) == 0
    out = capsys.readouterr().out
    assert out == builtin_text("paper")
    assert tomllib.loads(out)["name"] == "paper"
    assert main(["scenarios", "--show", "papr"]) == 2
    assert (
        "--show = 'papr': expected a built-in scenario name (did you mean paper?)" in capsys.readouterr().err
    )
