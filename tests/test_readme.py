"""The README's "From Python" section: its code blocks run as written."""

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks() -> list[str]:
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## From Python\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_from_python_blocks_run(tmp_path):
    """The first block as a user's script, in a folder that also holds a ``models.py``, a ``sim.py``
    and a ``models/`` of their own (first on ``sys.path``): vsplan imports none of them."""
    calls, tests = _blocks()
    assert re.findall(r"^(?:import|from) (\S+)", calls, re.M) == ["vsplan", "vsplan_sim"]  # the two tops
    (tmp_path / "example.py").write_text(calls)
    (tmp_path / "models.py").write_text("raise ImportError('a user models.py was imported')\n")
    (tmp_path / "sim.py").write_text("raise ImportError('a user sim.py was imported')\n")
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "scene.xml").write_text("<mujoco><worldbody/></mujoco>\n")
    result = subprocess.run(
        [sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr
    assert "256 waypoints (256, 3)" in result.stdout  # paper's plan, as `vsplan plan` says
    assert (tmp_path / "ibvs.mp4").stat().st_size > 10_000 and (tmp_path / "ibvs.json").stat().st_size > 0
    namespace: dict = {}
    exec(compile(tests, "README.md (From Python, 2)", "exec"), namespace)
    namespace["test_planned_keeps_every_feature_20_px_inside"]("paper")  # one of its three cases


def test_the_tops_of_both_packages_give_every_name_they_list():
    import vsplan
    import vsplan_sim

    for package in (vsplan, vsplan_sim):
        for name in package.__all__:
            assert getattr(package, name) is not None, (package.__name__, name)
