"""Crash safety and reproducibility: interrupted runs, identical reruns, resumed benchmarks."""

import json
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from vsplan.scenario import load_scenario
from vsplan_sim.bench import Journal
from vsplan_sim.record import record_episode

TIMINGS = ("wall_time_s", "ms_per_step", "ms_per_step_split", "control_law_ms")


def _without_timings(log: dict) -> dict:
    return {k: v for k, v in log.items() if k not in TIMINGS}


def test_same_scenario_options_and_seed_give_identical_logs(tmp_path):
    text = (resources.files("vsplan.scenarios") / "paper.toml").read_text()
    faults = "[faults]\nactuation_noise_linear = 0.002\nseed = 4\n\n"
    text = text.replace("[servo]\n", f"{faults}[servo]\nmax_steps = 150\n")
    text += "\n[sensor]\nnoise_px = 0.5\ndrop_rate = 0.05\nseed = 3\n"
    path = tmp_path / "noisy.toml"
    path.write_text(text)
    logs = []
    for k in range(2):
        record_episode(load_scenario(path), "planned", log=tmp_path / f"{k}.json")
        logs.append(json.loads((tmp_path / f"{k}.json").read_text()))
    assert logs[0]["bridged_frames"] > 0  # the faults were really there
    assert _without_timings(logs[0]) == _without_timings(logs[1])
    # a different seed gives a different episode
    record_episode(load_scenario(path, {"sensor.seed": 9}), "planned", log=tmp_path / "other.json")
    other = json.loads((tmp_path / "other.json").read_text())
    assert other["steps"][50]["uv_detected"] != logs[0]["steps"][50]["uv_detected"]


#: Runs ``python -m vsplan_cli.main ARGS`` with SIGINT and SIGTERM at their defaults: a shell
#: without job control starts background jobs with SIGINT ignored, and a process keeps that.
_WITH_DEFAULT_SIGNALS = (
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    "signal.signal(signal.SIGTERM, signal.SIG_DFL); os.execv(sys.executable, sys.argv[1:])"
)


def _start(args, tmp_path, stderr=subprocess.PIPE):
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-c", _WITH_DEFAULT_SIGNALS, sys.executable, "-m", "vsplan_cli.main", *args]
    return subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=stderr, text=True)


def _wait_for(path, timeout=60.0):
    start = time.monotonic()
    while not path.exists():
        assert time.monotonic() - start < timeout, f"{path} never appeared"
        time.sleep(0.05)


class Terminal:
    """A pseudo-terminal as the stderr of a process: what a user sees, progress line included."""

    def __init__(self):
        self.master, self.slave = pty.openpty()
        self.text = ""

    def read(self, until=None, timeout=60.0):
        """Read until the regular expression ``until`` matches (or, without one, until EOF)."""
        deadline = time.monotonic() + timeout
        while until is None or not re.search(until, self.text):
            assert time.monotonic() < deadline, f"no {until!r} on the terminal: {self.text[-300:]!r}"
            ready, _, _ = select.select([self.master], [], [], 0.1)
            if ready:
                try:
                    chunk = os.read(self.master, 65536)
                except OSError:  # EIO: the process closed the terminal
                    chunk = b""
                if not chunk:
                    assert until is None, f"EOF before {until!r}: {self.text[-300:]!r}"
                    return self.text
                self.text += chunk.decode(errors="replace")
        return self.text

    def lines(self):
        """The lines as the terminal shows them over time: every rewrite of a line is one entry."""
        text = self.text.replace("\x1b[K", "")
        return [line for line in re.split(r"[\r\n]+", text) if line.strip()]


def _steps_in(data, log):
    return f"the {len(data['steps'])} steps done are in {log} (complete: false)"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_episode_leaves_a_complete_partial_log_and_no_video(tmp_path, sig):
    log, video = tmp_path / "log.json", tmp_path / "video.mp4"
    terminal = Terminal()
    proc = _start(["run", "paper", "--log", str(log), "--video", str(video)], tmp_path, terminal.slave)
    os.close(terminal.slave)
    # the progress line shows the loop's steps: wait until it has run 30 of them
    terminal.read(until=r"step ([3-9]\d|\d{3,})/")
    proc.send_signal(sig)
    proc.wait(timeout=60)
    terminal.read()
    assert proc.returncode == 130, terminal.text
    lines = terminal.lines()
    data = json.loads(log.read_text())  # parses: complete as a file
    # the progress line was cleared first; the line says where the steps done went
    assert (
        lines[-1]
        == f"vsplan: interrupted; the {len(data['steps'])} steps done are in {log} (complete: false)"
    )
    assert all(re.fullmatch(r"paper planned: step \d+/~?\d+ .*", line) for line in lines[:-1]), lines
    assert data["complete"] is False and data["status"] == "interrupted"
    shown = max(int(n) for n in re.findall(r"step (\d+)/", terminal.text))
    assert shown < len(data["steps"]) < 1000
    assert not video.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["log.json"]  # no temporary file left


def _wait_until_vsplan_holds_interrupts(proc, timeout=60.0):
    """Wait until ``vsplan`` runs its own first lines: it blocks SIGINT while the libraries load
    (``SigBlk`` in ``/proc/PID/status``). Before that, Python itself starts (the site module and
    the ``.pth`` files of site-packages, 0.05 to 0.3 s): an interrupt there is Python's, a traceback
    that no program can prevent, so the moments below count from vsplan's start."""
    sigint = 1 << (signal.SIGINT - 1)
    deadline = time.monotonic() + timeout
    while True:
        assert proc.poll() is None, "vsplan ended before it loaded its libraries"
        assert time.monotonic() < deadline, "vsplan never held SIGINT while loading"
        status = Path(f"/proc/{proc.pid}/status").read_text()
        blocked = int(re.search(r"^SigBlk:\s*([0-9a-f]+)$", status, re.M).group(1), 16)
        if blocked & sigint:
            return
        time.sleep(0.001)


@pytest.mark.parametrize("delay_s", [0.0, 0.15, 0.6, 1.0, 1.6, 2.4])
def test_an_interrupt_at_any_moment_prints_one_line_and_leaves_no_partial_file(tmp_path, delay_s):
    """Interrupts while the libraries load, the scene is built, the views are taught or the loop
    runs: always one line and code 130; the log is absent or a complete file of the steps done."""
    log, video = tmp_path / "log.json", tmp_path / "video.mp4"
    proc = _start(["run", "paper", "--log", str(log), "--video", str(video)], tmp_path)
    _wait_until_vsplan_holds_interrupts(proc)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert out == ""
    if log.exists():
        data = json.loads(log.read_text())
        assert data["complete"] is False and data["status"] == "interrupted" and len(data["steps"]) >= 1
        assert (
            err
            == f"vsplan: interrupted; the {len(data['steps'])} steps done are in {log} (complete: false)\n"
        )
    else:
        assert err == "vsplan: interrupted\n"
    assert not video.exists()
    assert [p.name for p in tmp_path.iterdir()] in ([], ["log.json"])


def test_progress_line_only_on_a_terminal_and_never_with_json(tmp_path):
    text = (
        (resources.files("vsplan.scenarios") / "paper.toml")
        .read_text()
        .replace("[servo]\n", "[servo]\nmax_steps = 30\n")
    )
    path = tmp_path / "short.toml"
    path.write_text(text)
    piped = subprocess.run([sys.executable, "-m", "vsplan_cli.main", "run", str(path)], capture_output=True,
                           text=True)  # fmt: skip
    assert piped.returncode == 1 and piped.stderr == ""  # max_steps: ran, did not converge
    for args, shown in (([], True), (["--json"], False)):
        terminal = Terminal()
        proc = _start(["run", str(path), *args], tmp_path, terminal.slave)
        os.close(terminal.slave)
        out, _ = proc.communicate(timeout=60)
        terminal.read()
        assert proc.returncode == 1
        assert bool(re.search(r"paper planned: step \d+/30 ", terminal.text)) is shown, terminal.text
        assert terminal.text.endswith("\r\x1b[K") is shown  # cleared before the summary
        if not shown:
            assert terminal.text == "" and json.loads(out)["status"] == "max_steps"


def test_interrupted_benchmark_resumes_without_counting_twice(tmp_path):
    out = tmp_path / "b"
    args = ["bench", "paper", "oblique", "rotation180", "--controllers", "planned,ibvs", "--workers", "2",
            "--out", str(out)]  # fmt: skip
    proc = _start(args, tmp_path)
    journal = out / "episodes.jsonl"
    _wait_for(journal, timeout=120)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    done = Journal(journal).rows()  # a line cut short by the signal would be skipped
    assert err.endswith(
        f"vsplan: interrupted; the {len(done)} episodes done are in {out} (complete: false); "
        f"finish with vsplan bench --resume {out}\n"
    ), err
    assert 1 <= len(done) < 6
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["episodes"] == len(done)
    assert len((out / "episodes.csv").read_text().splitlines()) == len(done) + 1
    command = [sys.executable, "-m", "vsplan_cli.main", "bench", "--resume", str(out), "--json"]
    resumed = subprocess.run(command, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    final = json.loads(resumed.stdout)
    assert final["complete"] is True and final["episodes"] == 6 and final["resumed_episodes"] == len(done)
    rows = (out / "episodes.csv").read_text().splitlines()[1:]
    keys = [tuple(r.split(",")[:3]) for r in rows]
    assert len(keys) == len(set(keys)) == 6
    assert len(journal.read_text().splitlines()) == 6  # each episode ran once


def test_an_interrupt_while_a_journal_line_is_written_waits_for_the_line(tmp_path, monkeypatch):
    journal = Journal(tmp_path / "episodes.jsonl")
    row = {"source": "paper", "controller": "planned", "sensor": "render", "success": True}

    def interrupted_open(*args, **kwargs):  # Ctrl-C once the file exists, before its line is in
        f = open(*args, **kwargs)  # noqa: SIM115 (the caller closes it)
        os.kill(os.getpid(), signal.SIGINT)
        return f

    monkeypatch.setattr("vsplan_sim.bench.journal.open", interrupted_open, raising=False)
    # Ctrl-C as a Python program starts with it (in the whole suite, some earlier test or plugin
    # left another handler: the interrupt then raised nothing, on two CI-like runs)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            journal.append(row)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert journal.rows() == [row]


def test_resume_of_a_finished_benchmark_runs_nothing(tmp_path):
    out = tmp_path / "b"
    base = [sys.executable, "-m", "vsplan_cli.main", "bench"]
    args = ["paper", "--controllers", "ibvs", "--sensor", "projection", "--out", str(out), "--json"]
    first = subprocess.run([*base, *args], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    again = subprocess.run([*base, "--resume", str(out), "--json"], capture_output=True, text=True)
    summary = json.loads(again.stdout)
    assert summary["resumed_episodes"] == 1 and summary["episodes"] == 1
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1


def test_feature_lost_for_long_stops_the_camera_short_losses_are_bridged(tmp_path):
    scenario = load_scenario(
        "paper", {"sensor.drop_rate": 0.2, "sensor.seed": 1, "sensor.type": "projection"}
    )
    result = record_episode(scenario, "planned")
    bridged = np.array([r.bridged.any() for r in result.steps])
    assert bridged.sum() > 20  # about one frame in five was lost, and bridged
    assert result.status == "converged"
    strict = load_scenario("paper", {"sensor.drop_rate": 0.5, "sensor.seed": 1, "sensor.max_lost_frames": 0,
                                      "sensor.type": "projection"})  # fmt: skip
    lost = record_episode(strict, "planned")
    assert lost.status == "feature_lost" and "frame lost for 1 frames" in lost.message
    assert np.all(lost.steps[-1].velocity == 0.0)
