"""The learned model's Fig. 2 at the paper's protocol, reported as pre-registered (docs/algorithm.md section 12):
the second threshold computed from the committed files, the paired crossover words following the data."""

import copy
import json
from pathlib import Path

import pytest

from qdsega_torch.reports.fragments.learned import (FIG2_LEARNED_PAPER, GAITS_F78791BD, fig2_learned_paper,
                                                    model_ceiling_threshold)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def committed():
    return json.loads((ROOT / FIG2_LEARNED_PAPER).read_text()), json.loads((ROOT / GAITS_F78791BD).read_text())


def test_the_second_threshold_is_95_percent_of_the_models_fastest_gait_gain(committed):
    results, walks = committed
    ceiling, threshold = model_ceiling_threshold(results, walks)
    assert ceiling == pytest.approx(40 * 1.3155698 / 1.4851, abs=1e-3)  # the pre-registered 35.43
    assert threshold == pytest.approx(33.66, abs=5e-3)
    shorter = copy.deepcopy(walks)
    shorter["gaits"]["fastest"]["learned"]["forward_m"] /= 2
    assert model_ceiling_threshold(results, shorter)[1] == pytest.approx(threshold / 2)
    other = copy.deepcopy(walks)  # the gaits of another model than the run's cannot give its ceiling
    other["models"]["learned"]["digest"] = "0123456789abcdef"
    with pytest.raises(ValueError, match="the ceiling must be the run's own model's"):
        model_ceiling_threshold(results, other)


def test_the_crossover_words_follow_which_method_gets_there_first(committed):
    results, walks = committed
    text = fig2_learned_paper(results, walks)
    assert "Threshold 38.00 (the paper's)" in text and "Threshold 33.66 (95 % of that ceiling" in text
    swapped = copy.deepcopy(results)
    swapped["methods"]["conventional"], swapped["methods"]["proposed"] = (results["methods"]["proposed"],
                                                                          results["methods"]["conventional"])
    f2 = swapped["fig2"]
    f2["methods"]["conventional"], f2["methods"]["proposed"] = (results["fig2"]["methods"]["proposed"],
                                                                results["fig2"]["methods"]["conventional"])
    words = {t: fig2_learned_paper(r, walks) for t, r in (("as run", results), ("swapped", swapped))}
    # as run the proposed method is earlier at 38 and at 33.66; swapped, the same tests must say the reverse
    assert words["as run"].count("proposed earlier holds") == 2
    assert "proposed earlier holds" not in words["swapped"]
    assert words["swapped"].count("proposed earlier is reversed") >= 1


def test_the_replay_aim_is_judged_per_method(committed):
    results, walks = committed
    assert "**not met**" in fig2_learned_paper(results, walks).split("The physics replay against its aim")[1]
    perfect = copy.deepcopy(results)
    for m in ("conventional", "proposed"):
        perfect["methods"][m]["final_physics_gain"] = list(perfect["methods"][m]["final_model_gain"])
    tail = fig2_learned_paper(perfect, walks).split("The physics replay against its aim")[1]
    assert "**met**" in tail and "0 of 200 final controllers below" in tail


@pytest.fixture(scope="module")
def measured_run():
    """A run exact and closed from the start on the shipped model (20 x 100): the paper-protocol run's layout."""
    from qdsega_torch.reports.fragments.learned import FIG2_LEARNED_CLOSED_20, GAITS

    return json.loads((ROOT / FIG2_LEARNED_CLOSED_20).read_text()), json.loads((ROOT / GAITS).read_text())


def test_the_measured_pairs_report_has_the_pre_registered_thresholds(measured_run):
    from qdsega_torch.reports.fragments.learned import fig2_measured_paper

    results, walks = measured_run
    assert model_ceiling_threshold(results, walks, model="learned")[1] == pytest.approx(31.89, abs=5e-3)
    assert model_ceiling_threshold(results, walks, model="physics")[1] == pytest.approx(36.64, abs=5e-3)
    with pytest.raises(ValueError, match="model must be one of"):
        model_ceiling_threshold(results, walks, model="measured")
    text = fig2_measured_paper(results, walks)
    for threshold in ("Threshold 38.00 (the paper's)", "Threshold 31.89 (95 % of the learned model's",
                      "Threshold 36.64 (95 % of the physics-measured model's"):
        assert threshold in text
    assert "Neither method's mean curve reaches 38 in 100 generations" in text  # it never did in this run
    reached = copy.deepcopy(results)
    reached["fig2"]["methods"]["proposed"]["mean_curve_first_above"] = 90
    assert "Neither method's mean curve reaches 38" not in fig2_measured_paper(reached, walks)


def test_the_measured_pairs_report_judges_closed_and_corrected_replays_apart(measured_run):
    from qdsega_torch.reports.fragments.learned import fig2_measured_paper

    results, walks = measured_run
    tail = fig2_measured_paper(results, walks).split("The replay against issue 25's aim")[1]
    assert tail.count("**not met**") == 4  # closed and corrected, per method: each lowest is below 0.75
    corrected = copy.deepcopy(results)
    for m in ("conventional", "proposed"):
        c = corrected["methods"][m]["correction"]
        c["kept_report_gain"] = list(c["kept_model_gain"])
    tail = fig2_measured_paper(corrected, walks).split("The replay against issue 25's aim")[1]
    assert tail.count("**not met**") == 2 and tail.count("**met**") == 2


def test_the_one_machine_report_judges_the_replays_and_the_wall_time(measured_run):
    """The report of the paper's protocol on the shipped model with the correction (its layout: the measured
    run's, less active measurement and closure): as trained and corrected judged apart, and the command's wall
    time against issue 25's 2 hours."""
    from qdsega_torch.reports.fragments.learned import fig2_unmeasured_paper

    results, walks = measured_run
    timed = copy.deepcopy(results)
    timed["run"]["elapsed_s"] = 7100.0
    timed["run"]["transitions"].update(compute_seconds=1500.0, hits=100_000_000, computed_pairs_per_s=66_667.0)
    text = fig2_unmeasured_paper(timed, walks)
    assert "Threshold 36.64 (95 % of the physics-measured model's" in text
    assert "as trained" in text and "corrected in context" in text
    assert "took 118 min on this 2-core machine, within issue 25's 2 hours" in text
    assert "tables 25 min of it (100,000,000 pairs at 66,667 pairs/s)" in text
    timed["run"]["elapsed_s"] = 7300.0
    assert "beyond issue 25's 2 hours" in fig2_unmeasured_paper(timed, walks)
