"""Benchmarks: the hard scenarios, vsplan bench on local processes and on Dask, the generator."""

import csv
import json
import math
import subprocess
import sys
from importlib import resources

import pytest

from vsplan.generate import CATEGORIES, random_scenario, write_random_scenarios
from vsplan.scenario import builtin_scenarios, load_scenario
from vsplan_sim.bench import COLUMNS, BenchSpec, EpisodeTask, run_task, run_tasks, sweep_levels
from vsplan_sim.episode import run_episode
from vsplan_sim.episode import summary as episode_summary

HARD = ("paper", "rotation180", "rotate_translate", "oblique", "near_margin")


@pytest.fixture(scope="module")
def hard_rows():
    tasks = [EpisodeTask(s, "planned", "render") for s in HARD]
    tasks += [EpisodeTask("rotation180", "ibvs", "render")]
    tasks += [EpisodeTask(s, c, "render") for s in ("paper", "oblique") for c in ("straight", "pbvs")]
    rows = run_tasks(tasks, workers=2)
    return {(r["source"], r["controller"]): r for r in rows}


def test_builtin_hard_scenarios_are_listed_with_descriptions():
    listed = builtin_scenarios()
    assert set(HARD) <= set(listed) and all(listed[name] for name in HARD)


@pytest.mark.parametrize("name", HARD)
def test_planned_succeeds_on_every_hard_scenario(hard_rows, name):
    row = hard_rows[(name, "planned")]
    assert row["success"], row
    assert row["min_margin_px"] >= 20.0 and row["final_feature_error_px"] <= 0.5


def test_ibvs_fails_the_180_degree_rotation(hard_rows):
    row = hard_rows[("rotation180", "ibvs")]
    assert not row["success"] and row["status"] != "converged"
    assert row["max_depth_m"] > 2.0  # it retreated from 1.2 m


@pytest.mark.parametrize("name", ["paper", "oblique"])
@pytest.mark.parametrize("controller", ["straight", "pbvs"])
def test_straight_line_controllers_fail_paper_and_oblique(hard_rows, name, controller):
    row = hard_rows[(name, controller)]
    assert not row["success"]
    assert row["min_margin_px"] < 20.0


def test_a_failing_episode_is_recorded_not_raised(tmp_path):
    path = tmp_path / "skewed.toml"  # loads (the planner handles skew) but cannot be rendered
    paper = (resources.files("vsplan.scenarios") / "paper.toml").read_text()
    path.write_text(paper.replace("cy = 256.0", "cy = 256.0\nskew = 1.0"))
    row = run_task(EpisodeTask(str(path), "planned", "render"))
    assert row["status"] == "error" and not row["success"]
    assert "InputError" in row["error"] and "skew" in row["error"]
    assert set(row) == set(COLUMNS)


def test_generator_is_valid_reproducible_and_spans_the_categories(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = write_random_scenarios(12, 5, tmp_path / "a")
    b = write_random_scenarios(12, 5, tmp_path / "b")
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    assert random_scenario(5, 3) == random_scenario(5, 3) != random_scenario(6, 3)
    seen = set()
    for path in a:
        s = load_scenario(path)  # valid: every point in front and inside the margin in both views
        seen.add(s.description.split()[1])
        for T in (s.T_wc_initial, s.T_wc_desired):
            assert s.camera.margins(s.target_points_world, T).min() >= s.constraints.margin_px
    assert seen == set(CATEGORIES)


def _bench(tmp_path, name, *args):
    out = tmp_path / name
    result = subprocess.run(
        [sys.executable, "-m", "vsplan_cli.main", "bench", *args, "--out", str(out), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return out, json.loads(result.stdout)


def _episodes(out):
    with open(out / "episodes.csv") as f:
        return list(csv.DictReader(f))


def test_bench_random_writes_three_consistent_files(tmp_path):
    args = ["--random", "8", "--seed", "1", "--workers", "2", "--controllers", "planned,ibvs,cbf,vpc"]
    out, summary = _bench(tmp_path, "b", *args)
    rows = _episodes(out)
    required = {"scenario", "controller", "sensor", "success", "status", "min_margin_px"}
    required |= {"final_feature_error_px", "path_ratio", "max_depth_m", "steps", "wall_time_s", "error"}
    assert len(rows) == 32 and set(rows[0]) >= required
    assert {r["sensor"] for r in rows} == {"render"} and summary["sensor"] == "render"
    assert json.loads((out / "summary.json").read_text())["controllers"] == summary["controllers"]
    md = (out / "summary.md").read_text()
    assert "Sensor: render" in md
    for name, c in summary["controllers"].items():
        mine = [r for r in rows if r["controller"] == name]
        assert c["episodes"] == len(mine) == 8
        assert c["success_rate"] == pytest.approx(sum(r["success"] == "True" for r in mine) / 8)
        margins = sorted(float(r["min_margin_px"]) for r in mine if r["min_margin_px"])
        assert c["min_margin_px"]["worst"] == pytest.approx(margins[0])
        assert f"| {name} | 8 | {100 * c['success_rate']:.0f} % |" in md
    assert len(list((out / "scenarios").glob("*.toml"))) == 8
    assert (out / "summary.png").stat().st_size > 1000


def test_sweep_levels_of_a_grid_and_the_spec_of_an_older_bench_json():
    grid = (("faults.calibration_error", (0, 0.05)), ("sensor.noise_px", (0, 1, 2)))
    levels = sweep_levels(grid)
    assert [label for label, _ in levels][:4] == [
        "faults.calibration_error=0 sensor.noise_px=0", "faults.calibration_error=0 sensor.noise_px=1",
        "faults.calibration_error=0 sensor.noise_px=2", "faults.calibration_error=0.05 sensor.noise_px=0",
    ]  # fmt: skip
    assert len(levels) == 6 and levels[5][1] == (("faults.calibration_error", 0.05), ("sensor.noise_px", 2))
    assert sweep_levels(()) == [("", ())] and sweep_levels(grid[1:])[1][0] == "sensor.noise_px=1"
    spec = BenchSpec(("paper",), ("planned",), "render", grid)
    assert BenchSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    old = {"sources": ["paper"], "controllers": ["planned"], "sensor": "render"}
    single = BenchSpec.from_dict(old | {"sweep": {"field": "sensor.noise_px", "values": [0, 1]}})
    assert single.sweep == (("sensor.noise_px", (0, 1)),)
    assert [t.sweep for t in single.tasks()] == ["sensor.noise_px=0", "sensor.noise_px=1"]  # labels as before
    assert BenchSpec.from_dict(old | {"sweep": None}).tasks()[0].overrides == ()


def test_sweep_values_are_toml_lists_and_strings_split_at_top_level_commas():
    from vsplan_cli.commands.bench import _sweep

    assert _sweep("faults.push_position_m=[0.1,0,0],[0.2, 0, 0]") == (
        "faults.push_position_m", ([0.1, 0, 0], [0.2, 0, 0]),
    )  # fmt: skip
    assert _sweep('planner.method="waypoint,path",path') == ("planner.method", ("waypoint,path", "path"))
    assert _sweep("sensor.noise_px=0, 0.5") == ("sensor.noise_px", (0, 0.5))
    levels = sweep_levels((_sweep("faults.push_position_m=[0.1,0,0],[0.2,0,0]"),))
    assert [label for label, _ in levels] == [
        "faults.push_position_m=[0.1, 0, 0]", "faults.push_position_m=[0.2, 0, 0]",
    ]  # fmt: skip
    assert load_scenario("paper", {**dict(levels[1][1]), "faults.push_at_s": 3.0}).faults.push_position_m == (
        0.2, 0.0, 0.0,
    )  # fmt: skip


def test_a_grid_of_two_fields_runs_every_combination_as_run_alone(tmp_path):
    """Two --sweep fields: every combination is an episode, labelled by both; the one with the
    calibration 5 % off and no depth error is the episode run with those overrides by itself."""
    out, summary = _bench(
        tmp_path, "g", "paper", "--controllers", "planned", "--sensor", "projection", "--workers", "1",
        "--sweep", "faults.calibration_error=0,0.05", "--sweep", "faults.depth_error=0,0.1",
    )  # fmt: skip
    rows = {r["sweep"]: r for r in _episodes(out)}
    assert len(rows) == 4 and list(summary["levels"]) == sorted(rows)
    alone = run_episode(
        load_scenario("paper", {"faults.calibration_error": 0.05, "faults.depth_error": 0}), "planned",
        sensor="projection",
    )  # fmt: skip
    row = rows["faults.calibration_error=0.05 faults.depth_error=0"]
    assert float(row["min_margin_px"]) == pytest.approx(
        episode_summary(alone)["min_margin_px"]["true"], abs=1e-9
    )
    assert int(row["steps"]) == len(alone.steps)
    assert row["min_margin_px"] != rows["faults.calibration_error=0 faults.depth_error=0"]["min_margin_px"]
    ok = "100 %" if row["success"] == "True" else "0 %"  # one episode per level
    line = (
        f"| faults.calibration_error=0.05 faults.depth_error=0 | {ok}, {float(row['min_margin_px']):.1f} px |"
    )
    assert line in (out / "summary.md").read_text()


def test_the_report_says_how_far_the_camera_left_the_rail():
    """``rail_turn`` has a workspace box: the summary gives each controller's farthest excursion
    out of it, the table a column for it (absent without a box, as on ``paper``)."""
    from vsplan_sim.bench.reports import summary_markdown
    from vsplan_sim.bench.stats import summarize

    tasks = [EpisodeTask(s, c, "projection") for s in ("rail_turn", "paper") for c in ("planned", "ibvs")]
    rows = run_tasks(tasks, workers=2)
    rail = summarize([r for r in rows if r["scenario"] == "rail_turn"], ("planned", "ibvs"))
    excess = {c: rail["controllers"][c]["max_workspace_excess_m"] for c in ("planned", "ibvs")}
    assert excess["planned"] < 0.005 < 0.1 < excess["ibvs"]
    md = summary_markdown(rail)
    assert "farthest outside the box [m]" in md and f"| {excess['ibvs']:.3f} |" in md
    paper = summarize([r for r in rows if r["scenario"] == "paper"], ("planned", "ibvs"))
    assert paper["controllers"]["planned"]["max_workspace_excess_m"] is None
    assert "outside the box" not in summary_markdown(paper)


def test_dask_cluster_gives_the_same_episodes(tmp_path):
    distributed = pytest.importorskip("distributed")
    args = ["paper", "rotation180", "--controllers", "planned,ibvs"]
    local, _ = _bench(tmp_path, "local", *args, "--workers", "2")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask, summary = _bench(tmp_path, "dask", *args, "--scheduler", cluster.scheduler_address)
    assert summary["scheduler"] == cluster.scheduler_address

    timed = ("wall_time_s", "control_ms_median", "control_ms_max")
    rows_local, rows_dask = _episodes(local), _episodes(dask)
    assert len(rows_local) == len(rows_dask) == 4
    for a, b in zip(rows_local, rows_dask, strict=True):
        assert a.keys() == b.keys()
        for key in a.keys() - set(timed):
            assert _same_figure(a[key], b[key]), (a["scenario"], a["controller"], key, a[key], b[key])


def _same_figure(a: str, b: str) -> bool:
    """Equal words and counts; figures [m, rad, px] within 1e-4 (relative or absolute): Dask's
    workers run BLAS on one thread, so other last bits, and the whole-path QP's optimum (its
    smoothing is ill-conditioned) is determined to about 1e-6 m; measured on ``rotation180``:
    the paths 3e-6 m apart, the final errors where the loop stopped 4e-6 m and 5e-6 px."""
    try:
        x, y = float(a), float(b)
    except ValueError:
        return a == b
    return a == b or math.isclose(x, y, rel_tol=1e-4, abs_tol=1e-4)


def test_projection_sensor_is_stated_in_every_output(tmp_path):
    out, summary = _bench(tmp_path, "p", "paper", "--sensor", "projection", "--controllers", "planned")
    assert summary["sensor"] == "projection"
    assert _episodes(out)[0]["sensor"] == "projection"
    assert "Sensor: projection" in (out / "summary.md").read_text()


def _cli(*args, code=""):
    """``vsplan ARGS`` in a fresh interpreter, after ``code`` (e.g. to hide a package)."""
    script = f"import sys\n{code}\nfrom vsplan_cli.main import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True)


def test_bench_without_matplotlib_writes_the_rest_and_notes_the_figure(tmp_path):
    out = tmp_path / "b"
    args = [
        "bench",
        "paper",
        "--controllers",
        "ibvs",
        "--sensor",
        "projection",
        "--workers",
        "1",
        "--out",
        str(out),
    ]
    result = _cli(*args, code="sys.modules['matplotlib'] = None  # as if not installed")
    assert result.returncode == 0, result.stderr
    note = 'vsplan: summary.png skipped: matplotlib is not installed: pip install -e ".[plots]"'
    assert note in result.stderr.splitlines() and "Traceback" not in result.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "bench.json", "episodes.csv", "episodes.jsonl", "summary.json", "summary.md",
    ]  # fmt: skip
    assert "summary.png" not in result.stdout and "episodes.csv" in result.stdout


def test_unreachable_scheduler_is_one_line_after_the_timeout(tmp_path):
    pytest.importorskip("distributed")
    args = [
        "bench",
        "paper",
        "--scheduler",
        "tcp://127.0.0.1:1",
        "--scheduler-timeout",
        "1",
        "--out",
        str(tmp_path),
    ]
    result = _cli(*args)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        "vsplan: connecting to the Dask scheduler at tcp://127.0.0.1:1",
        "vsplan: error: --scheduler = 'tcp://127.0.0.1:1': expected the address of a running Dask scheduler "
        "(no answer within 1 s)",
    ]


def test_bench_exits_1_when_an_episode_raised_an_error(tmp_path):
    path = tmp_path / "skewed.toml"
    paper = (resources.files("vsplan.scenarios") / "paper.toml").read_text()
    path.write_text(paper.replace("cy = 256.0", "cy = 256.0\nskew = 1.0"))
    args = [str(path), "paper", "--controllers", "ibvs", "--sensor", "projection", "--workers", "1", "--json"]
    result = _cli("bench", *args, "--out", str(tmp_path / "b"))
    assert result.returncode == 1, result.stderr
    summary = json.loads(result.stdout)
    assert summary["controllers"]["ibvs"]["errors"] == 1 and summary["controllers"]["ibvs"]["successes"] == 1


def test_an_episode_whose_teaching_failed_is_an_outcome_not_an_error(monkeypatch):
    import vsplan_sim.episode
    from vsplan.errors import SensingError

    def no_pose(*args, **kwargs):
        raise SensingError("pose estimate puts a target point behind the camera")

    monkeypatch.setattr(vsplan_sim.episode, "estimate_pose", no_pose)
    row = run_task(EpisodeTask("paper", "planned", "projection"))
    assert row["status"] == "sensing_failed" and row["success"] is False and row["steps"] == 0
    assert row["error"] == "desired image: pose estimate puts a target point behind the camera"
    assert row["max_depth_m"] is None and row["min_margin_px"] is None
