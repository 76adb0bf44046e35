"""Plug-ins: a controller registered through the entry points ``vsplan.controllers`` by a package
of its own (``examples/plugin_controller``), its settings table, and a broken one's error.

The example is made installed for the subprocesses by a ``dist-info`` of its own on their
``PYTHONPATH`` (what ``pip install`` writes: the metadata and the entry points), so the test
needs no install into the environment; CI also installs it with pip (``.ci/run``)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "plugin_controller"


def _installed(tmp_path: Path, entry_points: str, name: str = "vsplan_adaptive_gain") -> dict:
    """An environment in which a distribution ``name`` with ``entry_points`` is installed."""
    site = tmp_path / "site"
    info = site / f"{name}-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text(entry_points)
    path = os.pathsep.join([str(EXAMPLE), str(site), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path}


EXAMPLE_ENTRY = "[vsplan.controllers]\nadaptive_ibvs = vsplan_adaptive_gain:SPEC\n"


@pytest.fixture
def plugin_env(tmp_path):
    return _installed(tmp_path, EXAMPLE_ENTRY)


def _vsplan(args: list[str], env: dict, cwd: Path) -> subprocess.CompletedProcess:
    code = "import sys; from vsplan_cli.main import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *args], env=env, cwd=cwd, capture_output=True, text=True, timeout=600
    )


def test_the_example_declares_the_entry_point_the_test_installs():
    import tomllib

    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    entry = project["entry-points"]["vsplan.controllers"]
    assert entry == {"adaptive_ibvs": "vsplan_adaptive_gain:SPEC"}


def test_a_plugin_controller_runs_and_benchmarks_from_the_command_line(plugin_env, tmp_path):
    run = _vsplan(["run", "paper", "--controller", "adaptive_ibvs", "--sensor", "projection", "--json"],
                  plugin_env, tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr
    figures = json.loads(run.stdout)
    assert figures["controller"] == "adaptive_ibvs" and figures["converged"]
    assert figures["min_margin_px"]["true"] > 0.0  # the features stayed in the image
    out = tmp_path / "bench"
    bench = _vsplan(["bench", "paper", "--controllers", "adaptive_ibvs,ibvs", "--sensor", "projection",
                     "--workers", "1", "--out", str(out), "--json"], plugin_env, tmp_path)  # fmt: skip
    assert bench.returncode == 0, bench.stderr
    summary = json.loads(bench.stdout)
    assert set(summary["controllers"]) == {"adaptive_ibvs", "ibvs"}
    assert summary["controllers"]["adaptive_ibvs"]["successes"] == 1
    helped = _vsplan(["run", "--help"], plugin_env, tmp_path)
    assert "adaptive_ibvs" in helped.stdout  # the command line lists what is registered


def test_the_plugin_table_reaches_the_controller_and_its_gain_is_vispss_law(plugin_env, tmp_path):
    scenario = tmp_path / "gain.toml"
    text = (ROOT / "vsplan" / "scenarios" / "paper.toml").read_text()
    scenario.write_text(text + "\n[adaptive_ibvs]\ngain_at_zero = 2.5\nslope_at_zero = 12.0\n")
    code = f"""
from vsplan.controllers import controller_settings
from vsplan.scenario import load_scenario
from vsplan_adaptive_gain import adaptive_gain
s = load_scenario({str(scenario)!r})
g = controller_settings("adaptive_ibvs", s)
h = 1e-7
slope = (adaptive_gain(0.0, g) - adaptive_gain(h, g)) / h  # minus the derivative at zero
print(g.gain_at_zero, g.gain_at_infinity, g.slope_at_zero, adaptive_gain(0.0, g), adaptive_gain(1e3, g),
      slope)
print(controller_settings("adaptive_ibvs", load_scenario("paper")).gain_at_zero)
"""
    out = subprocess.run([sys.executable, "-c", code], env=plugin_env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.split("\n")[:2]
    l0, linf, slope_set, at_zero, at_large, slope = map(float, first.split())
    assert (l0, linf, slope_set) == (2.5, 0.4, 12.0)  # given, default, given
    assert at_zero == pytest.approx(2.5, abs=1e-12) and at_large == pytest.approx(0.4, abs=1e-12)
    assert slope == pytest.approx(12.0, rel=1e-5)  # finite differences of the law, step 1e-7
    assert float(second) == 4.0  # a scenario without the table: the settings' defaults


def test_a_mistyped_key_in_a_plugin_table_is_one_line_and_exit_2(plugin_env, tmp_path):
    scenario = tmp_path / "typo.toml"
    text = (ROOT / "vsplan" / "scenarios" / "paper.toml").read_text()
    scenario.write_text(text + "\n[adaptive_ibvs]\ngain_zero = 2.5\n")
    out = _vsplan(["run", str(scenario), "--controller", "adaptive_ibvs", "--sensor", "projection"],
                  plugin_env, tmp_path)  # fmt: skip
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "adaptive_ibvs.gain_zero" in out.stderr and "gain_at_zero" in out.stderr  # the closest key
    bad = scenario.with_name("bad.toml")
    bad.write_text(text + "\n[adaptive_ibvs]\ngain_at_zero = -1.0\n")
    out = _vsplan(["plan", str(bad)], plugin_env, tmp_path)
    assert out.returncode == 2 and "adaptive_ibvs.gain_at_zero" in out.stderr, out.stderr
    assert "a positive gain [1/s]" in out.stderr


def test_without_the_plugin_its_table_is_an_unknown_table(tmp_path):
    # registered under a name of its own, so that the test holds where the example is installed
    env = _installed(
        tmp_path, "[vsplan.controllers]\nmy_gain_law = vsplan_adaptive_gain:SPEC\n", "my_gain_law"
    )
    scenario = tmp_path / "gain.toml"
    text = (ROOT / "vsplan" / "scenarios" / "paper.toml").read_text()
    scenario.write_text(text + "\n[my_gain_law]\ngain_at_zero = 2.5\n")
    assert _vsplan(["plan", str(scenario)], env, tmp_path).returncode == 0  # with it: its table
    out = _vsplan(["plan", str(scenario)], dict(os.environ), tmp_path)
    assert out.returncode == 2 and "my_gain_law" in out.stderr and "a known table or key" in out.stderr


def test_a_broken_plugin_is_one_line_naming_it(tmp_path):
    env = _installed(
        tmp_path, "[vsplan.controllers]\nbroken = vsplan_adaptive_gain:AdaptiveGain\n", "broken_law"
    )
    out = _vsplan(["run", "paper", "--controller", "ibvs", "--sensor", "projection"], env, tmp_path)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "'broken'" in out.stderr and "expected a vsplan ControllerSpec" in out.stderr


SENSOR_MODULE = '''
from vsplan_sim.sensors import ProjectionSensor


def make(scene, renderer, data, rig):
    """The analytic projection under another name: a third party's sensor."""
    return ProjectionSensor(scene, rig)
'''


def test_a_plugin_sensor_is_a_scenario_sensor_type_and_a_command_line_choice(tmp_path):
    (tmp_path / "my_sensor.py").write_text(SENSOR_MODULE)
    env = _installed(tmp_path, "[vsplan.sensors]\nmirror = my_sensor:make\n", "my_sensor")
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env["PYTHONPATH"]])
    run = _vsplan(["run", "paper", "--controller", "ibvs", "--sensor", "mirror", "--json"], env, tmp_path)
    assert run.returncode == 0, run.stderr
    figures = json.loads(run.stdout)
    assert figures["sensor"] == "mirror" and figures["converged"]
    scenario = tmp_path / "mirror.toml"
    text = (ROOT / "vsplan" / "scenarios" / "paper.toml").read_text()
    scenario.write_text(text + '\n[sensor]\ntype = "mirror"\n')
    from_file = _vsplan(["run", str(scenario), "--controller", "ibvs", "--json"], env, tmp_path)
    assert from_file.returncode == 0, from_file.stderr
    assert json.loads(from_file.stdout)["sensor"] == "mirror"
    wrong = _vsplan(["run", "paper", "--sensor", "mirorr"], env, tmp_path)
    assert wrong.returncode == 2 and "did you mean mirror?" in wrong.stderr, wrong.stderr


def test_a_broken_plugin_sensor_is_one_line_naming_it(tmp_path):
    env = _installed(tmp_path, "[vsplan.sensors]\nbroken = vsplan_adaptive_gain:SPEC\n", "broken_sensor")
    out = _vsplan(["run", "paper", "--controller", "ibvs", "--sensor", "broken"], env, tmp_path)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "'broken'" in out.stderr and "expected a factory of sensors" in out.stderr


CEILING_MODULE = '''
"""A third party's constraint kind: the camera centre at most ``z_max_m`` high, ``t_z <= z_max_m``."""

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from vsplan.constraints import Constraint, LinearRows
from vsplan.constraints.kinds import ConstraintRequest, ConstraintSpec


@dataclass(frozen=True)
class CeilingSettings:
    z_max_m: float = field(default=1.0, metadata={"unit": "m"})


@dataclass(frozen=True, eq=False)
class Ceiling(Constraint):
    z_max: float
    group: str = "ceiling"
    rotation_free: ClassVar[bool] = True

    def rows(self, R_wc):
        batch = np.shape(R_wc)[:-2]
        G = np.broadcast_to(np.array([[0.0, 0.0, 1.0]]), (*batch, 1, 3))
        return LinearRows(G, np.full((*batch, 1), self.z_max))


def build(request: ConstraintRequest) -> Ceiling:
    return Ceiling(request.settings.z_max_m)


KIND = ConstraintSpec(build, "the camera centre at most z_max_m high", CeilingSettings)
'''

CEILING_PLANS = """
import json, sys
import numpy as np
import vsplan
out = {}
for method in ("waypoint", "path"):
    for z_max in (None, 0.05, 0.0):
        changes = {"planner.method": method} | ({} if z_max is None else {"ceiling.z_max_m": z_max})
        plan = vsplan.plan_scenario(vsplan.load_scenario("paper", changes))
        sigma = np.linspace(0.0, 1.0, 4001)  # between the waypoints too
        R, t = plan.poses(sigma)
        margins = plan.problem.camera.margins_batch(plan.problem.points_w, R, t)
        out[f"{method} {z_max}"] = {"highest": float(t[:, 2].max()), "margin": float(margins.min()),
                                    "positions": plan.planned_positions.tolist()}
json.dump(out, sys.stdout)
"""


def test_a_plugin_constraint_kind_is_planned_with_where_its_table_is_given(tmp_path):
    (tmp_path / "my_ceiling.py").write_text(CEILING_MODULE)
    env = _installed(tmp_path, "[vsplan.constraints]\nceiling = my_ceiling:KIND\n", "ceiling")
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env["PYTHONPATH"]])
    run = subprocess.run([sys.executable, "-c", CEILING_PLANS], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    plans = json.loads(run.stdout)
    import vsplan

    for method in ("waypoint", "path"):
        alone = vsplan.plan_scenario(vsplan.load_scenario("paper", {"planner.method": method}))
        # installed but not in the scenario: the plan of a vsplan without it (the same
        # computation in another process: equal to rounding, 1e-12 m of paths of metres)
        without = np.array(plans[f"{method} None"]["positions"])
        assert without.shape == alone.planned_positions.shape
        assert np.abs(without - alone.planned_positions).max() <= 1e-12
        assert plans[f"{method} None"]["highest"] > 0.09  # the paper's plan climbs to 0.10 m
        for z_max in (0.05, 0.0):
            plan = plans[f"{method} {z_max}"]
            assert plan["highest"] <= z_max + 1e-9  # the planner's row tolerance [m]
            assert plan["highest"] >= z_max - 1e-9  # and the ceiling binds: it made a detour
            assert plan["margin"] >= 20.0 - 1e-6  # the visibility margin, sampled along the path
    scenario = tmp_path / "typo.toml"
    text = (ROOT / "vsplan" / "scenarios" / "paper.toml").read_text()
    scenario.write_text(text + "\n[ceiling]\nz_max = 0.05\n")
    out = _vsplan(["plan", str(scenario)], env, tmp_path)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "ceiling.z_max" in out.stderr and "z_max_m" in out.stderr  # the closest key


def test_a_broken_constraint_kind_is_one_line_naming_it(tmp_path):
    env = _installed(tmp_path, "[vsplan.constraints]\nbroken = vsplan_adaptive_gain:SPEC\n", "broken_kind")
    out = _vsplan(["plan", "paper"], env, tmp_path)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "'broken'" in out.stderr and "expected a vsplan ConstraintSpec" in out.stderr
