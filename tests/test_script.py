"""The entry points in ``scripts/`` (vsplan_cli.script): they start, and bad input is one line
and exit code 2, as for ``vsplan``."""

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from vsplan_cli.script import choices_list, float_list, positive_int

SCRIPTS = sorted((Path(__file__).resolve().parents[1] / "scripts").glob("*.py"))


def _run(script: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_every_script_starts_and_says_what_it_takes(script):
    result = _run(script, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: ")


@pytest.mark.parametrize(
    ("name", "args", "message"),
    [
        ("bench_qp", ["nothing"], "bench_qp.py: error: SCENARIO = 'nothing': expected a scenario file or a built-in"),
        ("bench_uncertainty", ["--n", "0"], "bench_uncertainty.py: error: argument --n: '0': expected an integer >= 1"),
        ("bench_uncertainty", ["--conditions", "none,bogus"], "argument --conditions: 'bogus': expected one of none, calibration, depth, all"),
        ("bench_noise", ["--sigmas", "0.5,x"], "argument --sigmas: '0.5,x': expected comma-separated numbers"),
        ("bench_apriltag", ["--family", "99h9", "--views", "1"], "bench_apriltag.py: error: tag_study: target.apriltag.family = '99h9': expected one of"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_exit_2(name, args, message):
    result = _run(next(s for s in SCRIPTS if s.stem == name), *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and message in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(f"{name}.py: error: ")


def test_argument_types():
    assert positive_int("3") == 3 and float_list("0.5, 1,2") == [0.5, 1.0, 2.0]
    assert choices_list(("a", "b"))("b, a") == ["b", "a"]
    for parse, text in ((positive_int, "0"), (positive_int, "x"), (float_list, "1,nan"), (float_list, "")):
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)
    with pytest.raises(argparse.ArgumentTypeError, match="'c': expected one of a, b"):
        choices_list(("a", "b"))("a,c")
