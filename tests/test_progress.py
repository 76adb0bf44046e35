"""The progress line: the step counted toward the episode's expected end, not the step budget."""

import io
import re

import pytest

from vsplan.scenario import load_scenario
from vsplan_sim.progress import EpisodeProgress, StatusLine
from vsplan_sim.record import record_episode


def shown_steps(controller):
    """Every progress line of ``paper`` with ``controller`` as (step, expected end), the steps
    run, the result and the step budget."""
    out, budget = io.StringIO(), []
    line = EpisodeProgress(StatusLine(out, interval_s=0.0))

    def progress(record, context, last=False):
        budget.append(context.max_steps)
        line(record, context, last)

    result = record_episode(
        load_scenario("paper", {"sensor.type": "projection"}), controller, progress=progress
    )
    pairs = [(int(a), int(b)) for a, b in re.findall(r"step (\d+)/~?(\d+) ", out.getvalue())]
    return pairs, len(result.steps), result, budget[0]


@pytest.mark.parametrize("controller", ["planned", "ibvs"])
def test_progress_counts_toward_the_expected_end(controller):
    """``planned``: the trajectory's end from the first line on, where it converges. ``ibvs``: the
    steps the error's exponential decay at the gain needs, a lower estimate (the speed limits
    slow the start) that ends where the episode does; both far below the step budget."""
    pairs, steps, result, max_steps = shown_steps(controller)
    assert result.converged
    expected = [end for _, end in pairs]
    assert abs(expected[-1] - steps) <= 2 and max(expected) < 0.8 * max_steps
    if controller == "planned":
        assert len(set(expected)) == 1
    else:
        assert expected[0] < 0.5 * steps
    assert all(step <= end for step, end in pairs)
