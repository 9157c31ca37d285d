"""The moving target's generated findings: a rise counts as following only beside standing still, and the
table says how the target's side was drawn."""

import copy
import json
from pathlib import Path

import pytest

from qdsega_torch.reports.fragments.moving_target import (
    POSTURE_OPTIMUM, POSTURE_OPTIMUM_SWEEP45, _following_words, configurations_table, findings,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("rise_holds, beats_still, expected", [
    (True, True, "a rise in following"),
    (False, True, "a rise from the adjustment is not shown"),
    (True, False, "comes from stopping"),
    (False, False, "do no better than standing still"),
])
def test_following_needs_both_the_rise_and_standing_still_beaten(rise_holds, beats_still, expected):
    words = _following_words(rise_holds=rise_holds, beats_still=beats_still)
    assert expected in words
    assert ("no following is shown" in words) == (not beats_still)


def _results(run: str) -> dict:
    return json.loads((ROOT / "docs/results" / run / "results.json").read_text())


def test_adjusted_controllers_that_walk_beside_standing_still_are_not_called_stopping():
    results = _results("moving_target-default")
    text = findings(results)
    for method in ("conventional", "proposed"):
        line = next(l for l in text.splitlines() if l.startswith(f"- **{method}**"))
        adjusted = results["statistics"]["physics"]["configs"][method]["with_adjustment"]
        still = results["references"]["stationary"]
        beats = all(adjusted[k]["ci"][0] > still[k] for k in ("ahead", "max_gain"))
        assert ("follow better than standing still" in line) == beats
        assert ("no following is shown" in line) == (not beats)


def test_a_standing_still_run_is_called_so():
    results = copy.deepcopy(_results("moving_target-default"))
    still = results["references"]["stationary"]
    for method in ("conventional", "proposed"):
        row = results["statistics"]["physics"]["configs"][method]["with_adjustment"]
        row["max_gain"] = {"estimate": still["max_gain"], "ci": [0.0, still["max_gain"] + 1.0]}
    assert findings(results).count("do no better than standing still") == 2


def _optimum(path: str = POSTURE_OPTIMUM_SWEEP45) -> dict:
    """The posture-only optimum's search on the path the committed runs read here met (sweep 45 deg)."""
    return json.loads((ROOT / path).read_text())


def test_the_table_says_how_the_side_was_drawn():
    per_experiment = configurations_table(_results("moving_target-default-sweep45"), _optimum())
    assert "one per experiment (`--target-side per-experiment`: experiment 0 left, 1 right)" in per_experiment
    per_trial = configurations_table(_results("moving_target-per-trial"), _optimum())  # made before the option
    assert "drawn per training trial" in per_trial
    recorded = copy.deepcopy(_results("moving_target-default-sweep45"))
    recorded["target_side"] = {"mode": "per-trial"}
    assert "drawn per training trial" in configurations_table(recorded, _optimum())


def test_the_posture_only_optimum_is_a_reference_row_only_on_the_path_it_was_searched_on():
    optimum = _optimum()
    best = optimum["row"]["physics"]["posture_optimum"]
    recorded = _results("moving_target-default-sweep45")
    run = {k: v for k, v in recorded.items() if k != "posture_optimum"}  # a run saved before it recorded one
    row = next(line for line in configurations_table(run, optimum).splitlines() if "posture-only optimum" in line)
    assert f"| {best['ahead']:.1f} |" in row and f"| {best['max_gain']:.2f} |" in row
    # of several searches, the one made on the run's path
    other = _optimum(POSTURE_OPTIMUM)
    assert other["task"]["sweep_deg"] != optimum["task"]["sweep_deg"]
    assert configurations_table(run, other, optimum) == configurations_table(run, optimum)
    elsewhere = copy.deepcopy(optimum)
    elsewhere["task"]["sweep_deg"] += 15.0  # searched on another path: its scores are not this run's bound
    row = next(line for line in configurations_table(run, elsewhere).splitlines() if "posture-only optimum" in line)
    assert "not searched on this run's path" in row and f"{best['ahead']:.1f}" not in row
    # a run that recorded its optimum keeps its own record, whatever searches are passed
    assert recorded["posture_optimum"]["physics"] == best
    assert configurations_table(recorded, elsewhere) == configurations_table(run, optimum)


def test_the_transfer_block_puts_the_training_models_verdict_beside_the_physics_one():
    from qdsega_torch.reports.fragments.moving_target import transfer

    results = _results("moving_target-reproduce-learned-16x100")
    text = transfer(results)
    for method in ("conventional", "proposed"):
        row = next(line for line in text.splitlines() if line.startswith(f"| {method} |"))
        model_cell, physics_cell = row.split(" | ")[1:3]
        for where, cell in (("model", model_cell), ("physics", physics_cell)):
            ahead = results["statistics"][where]["differences"][method]["with_adjustment"]["ahead"]
            assert cell.startswith(f"{ahead['estimate']:+.1f} [")
            expected = ("holds" if ahead["ci"][0] > 0 else "is reversed" if ahead["ci"][1] < 0 else "not established")
            if ahead["paired_test"]["p_value"] >= 0.05:
                expected = "not established"
            assert cell.endswith(expected) or expected in cell
    flipped = copy.deepcopy(results)
    flipped["statistics"]["model"]["differences"]["conventional"]["with_adjustment"]["ahead"]["paired_test"][
        "p_value"] = 0.5
    assert "p = 0.5: is not established" in transfer(flipped).splitlines()[2]
