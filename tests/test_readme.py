"""The README's "From Python" section: its code blocks run as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks() -> list[str]:
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## From Python\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_from_python_blocks_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the example writes its video and log here
    calls, tests = _blocks()
    exec(compile(calls, "README.md (From Python, 1)", "exec"), {})
    assert "256 waypoints (256, 3)" in capsys.readouterr().out  # paper's plan, as `vsplan plan` says
    assert (tmp_path / "ibvs.mp4").stat().st_size > 10_000 and (tmp_path / "ibvs.json").stat().st_size > 0
    namespace: dict = {}
    exec(compile(tests, "README.md (From Python, 2)", "exec"), namespace)
    namespace["test_planned_keeps_every_feature_20_px_inside"]("paper")  # one of its three cases
