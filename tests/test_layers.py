"""Project structure: the layer order, and the README's commands are the ones CI runs."""

import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_library_imports_without_mujoco_or_the_simulator():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('mujoco', 'vsplan_sim', 'vsplan_cli', 'cv2', 'imageio'):\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import vsplan, vsplan.planning.planner, vsplan.planning.result, vsplan.qp\n"
        "import vsplan.scenario, vsplan.io\n"
        "vsplan.plan(vsplan.PlanningProblem.from_scenario(vsplan.load_scenario('paper')))\n"
        "print('ok')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_lower_layers_never_import_higher_ones():
    for path in (ROOT / "vsplan").rglob("*.py"):
        text = path.read_text()
        assert not re.search(r"^\s*(from|import)\s+(vsplan_sim|vsplan_cli|mujoco)\b", text, re.M), path
    for path in (ROOT / "sim").rglob("*.py"):
        assert not re.search(r"^\s*(from|import)\s+vsplan_cli\b", path.read_text(), re.M), path


def test_every_installed_import_name_is_vsplans_own():
    """The folders map to import names in pyproject.toml (sim/ -> vsplan_sim, models/ -> vsplan_models);
    every package folder is installed, under a name that starts with vsplan."""
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {name: Path(folder) for name, folder in setuptools["package-dir"].items()}
    expected = set()
    for top in ("vsplan", "vsplan_cli", *folders):
        root = ROOT / folders.get(top, Path(top))
        for init in root.rglob("__init__.py"):
            expected.add(".".join((top, *init.parent.relative_to(root).parts)))
    assert set(setuptools["packages"]) == expected
    assert all(name.split(".")[0].startswith("vsplan") for name in expected)
    for path in ROOT.glob("*/**/*.py"):
        if path.parts[len(ROOT.parts)] in ("vsplan", "sim", "vsplan_cli", "tests", "scripts", "models"):
            text = path.read_text()
            assert not re.search(r"^\s*(from|import)\s+(sim|models)\b", text, re.M), path


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(
        r"```bash\n(.*?)\n```", readme.split("## Quickstart", 1)[1].split("\n## ", 1)[0], re.S
    )
    assert len(blocks) == 2, "the Quickstart has exactly two one-line commands"
    assert all("\n" not in b for b in blocks)
    test_command = blocks[1]
    assert 'pip install -e ".[test]"' in test_command and "pytest" in test_command
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_command in ci.splitlines()


def test_readme_documents_every_scenario_key():
    from vsplan.scenario import TABLE_KEYS, TOP_LEVEL_KEYS

    readme = (ROOT / "README.md").read_text()
    blocks = "\n".join(re.findall(r"```toml\n(.*?)```", readme, re.S))
    for table in TABLE_KEYS:
        assert f"[{table}]" in blocks, table
    top = set(TOP_LEVEL_KEYS) - set(TABLE_KEYS)  # name, description
    for key in top | {k for keys in TABLE_KEYS.values() for k in keys}:
        assert re.search(rf"(^|[\s#]){key}\b", blocks, re.M), f"{key} is not in the README's scenario tables"
