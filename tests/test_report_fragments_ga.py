"""The GA-diagnostics and GA-ablation finding fragments say what their JSON says: on small made-up
results, the words follow the recorded numbers (who decides the gain, whether a gait is used, the
direction of a paired test from its p alone where no interval was recorded), and a missing
measurement is an error naming it."""

from __future__ import annotations

import copy

import pytest

from qdsega_torch.reports.fragments import ga_studies


def _diag(*, within=0.3, between=3.0, wave3_shares=(0.7, 1.0), calibration="fastest-gait") -> dict:
    gain = {"mean": 21.0, "ci95": [18.0, 24.0]}
    return {
        "experiments": 2, "calibration": calibration,
        "1_trajectories": {"gain": gain, "speed_units_per_step": {"mean": 0.2, "ci95": [0.18, 0.22]},
                           "final_distance": [12.0, 20.0], "final_lateral_units": [0.5, -2.0],
                           "final_yaw_deg": [1.0, -20.0], "reached": 0},
        "2_luck": {"per_population_mean": [17.0, 27.0], "per_population_std": [0.0, 0.6], "mean_std": within,
                   "std_of_population_means": between},
        "3_gait_gamma_0.7": {"gait": "forward", "gamma": 0.7, "gain": {"mean": 19.0}, "gait_share_of_steps": [0.0, 0.5]},
        "3_gait_gamma_0.95": {"gait": "forward", "gamma": 0.95, "gain": {"mean": 20.0}, "gait_share_of_steps": [0.1, 0.2]},
        "3_wave3_gamma_0.7": {"gait": "wave3", "gamma": 0.7, "gain": {"mean": 27.3, "ci95": [27.2, 27.4]},
                              "gait_share_of_steps": list(wave3_shares)},
        "4_ga_steps": {"path_postures_surviving_a_ga_step": {"mean": 0.6}, "share_of_ga_steps_after_which_the_gain_fell": 0.5,
                       "gain_by_generation": [20.0] * 10 + [22.0] * 10},
    }


def test_the_readme_summary_says_who_decides_the_gain_from_the_two_spreads():
    text = ga_studies.ga_diagnostics_readme(_diag(), _diag(within=1.6, between=1.0, calibration="canonical-80"))
    assert "the population decides the gain" in text
    assert "std 3.00 between 2 populations, 0.30 within one" in text
    assert "at canonical-80 it was the other way round, 1.00 between against 1.60 within" in text
    assert "is used (wave3: gain 27.30 [27.20, 27.40], 70-100 % of the greedy controller's steps)" in text
    flipped = ga_studies.ga_diagnostics_readme(_diag(within=2.0, between=1.0, wave3_shares=(0.0, 0.4)), _diag())
    assert "the luck of one Q-learning run decides the gain" in flipped and "is used in part" in flipped


def test_the_diagnostics_refuse_a_run_at_another_calibration_and_name_a_missing_measurement():
    with pytest.raises(ValueError, match="canonical-80"):
        ga_studies.ga_diagnostics_readme(_diag(calibration="canonical-80"), _diag())
    broken = _diag()
    del broken["3_wave3_gamma_0.7"]
    with pytest.raises(KeyError, match="3_wave3_gamma_0.7"):
        ga_studies.ga_diagnostics_readme(broken, _diag())


def _variant(relearn_d, relearn_p, vs=None, at50=21.0):
    v = {f"gain_at_{k}": {"mean": m} for k, m in ((1, 20.0), (10, 21.0), (50, at50), (100, at50), (200, at50))}
    v.update({"gain_last10": {"mean": at50, "ci95": [at50 - 1, at50 + 1]},
              "relearn_final_vs_initial": {"difference": relearn_d, "p_value": relearn_p}})
    if vs is not None:
        v["vs_paper_ga_last10"] = {"difference": vs[0], "p_value": vs[1]}
    return v


def _ablation():
    return {"config": {"experiments": 16, "generations": 200},
            "variants": {"paper-ga": _variant(1.5, 0.29), "keep-path": _variant(7.8, 0.0002, vs=(4.5, 0.0002), at50=27.4),
                         "worse": _variant(-2.0, 0.01, vs=(-1.8, 0.02))}}


def test_the_climb_is_worded_by_p_alone_and_says_no_interval_was_recorded():
    text = ga_studies.ga_climbs(_ablation())
    assert text.startswith("**With the paper's GA (conventional crossover) the climb is not established**")
    assert "+1.50 (paired permutation p = 0.29, 16 experiments, no interval recorded)" in text
    assert "relearn higher than the initial ones with `keep-path` +7.80" in text
    assert "They relearn lower with `worse` -2.00" in text
    results = _ablation()
    results["variants"]["paper-ga"]["relearn_final_vs_initial"]["p_value"] = 0.01
    assert ga_studies.ga_climbs(results).startswith(
        "**With the paper's GA (conventional crossover) the final populations relearn higher than the initial ones**")


def test_the_findings_name_the_ceiling_and_the_comparison_with_the_paper_ga(monkeypatch):
    import qdsega_torch.reports.fragments.robot as robot

    # wave3's gain on the model, as robot._reach derives it from fidelity.json
    monkeypatch.setattr(robot, "_reach", lambda report, **kw: {"wave3_units": 27.37})
    text = ga_studies.ga_ablation_findings(_ablation(), _diag(), {})
    luck = ga_studies.ga_ablation_findings(_ablation(), _diag(within=2.0, between=1.0), {})
    assert "- `paper-ga`: the climb is not established, +1.50" in text
    assert ("- `keep-path`: the final populations relearn higher than the initial ones, +7.80 (paired permutation "
            "p = 0.0002, 16 experiments, no interval recorded); against the paper's GA over the last 10 generations "
            "higher, +4.50") in text
    assert "at the model's ceiling (wave3 gains 27.4 on it) by generation 50 (27.40)" in text
    assert "`worse`: the final populations relearn lower" in text and "generations lower, -1.80" in text
    assert "ceiling" not in text.split("- `worse`")[1]
    assert "accumulated progress in the postures, not kept luck" in text
    assert "kept luck is not ruled out" in luck


def test_canonical_80_words_follow_its_numbers():
    fig2 = {"fig2": {"methods": {m: {"mean_curve": [36.0, 36.5, 35.5], "first_above_mean_reached_only": 5.5,
                                     "reached": 10, "experiments": 10} for m in ("conventional", "proposed")}}}
    ablation = {"config": {"experiments": 8, "generations": 200},
                "variants": {"paper-ga": _variant(-1.0, 0.1), "best": _variant(0.3, 0.4, at50=39.9)}}
    text = ga_studies.ga_canonical_80(_diag(within=1.6, between=1.0), ablation, fig2)
    assert "the luck of one Q-learning run decides the gain more than the population does" in text
    assert "no GA variant of the 2 made the final populations relearn higher (-1.0 to +0.3 units" in text
    assert "`best`'s 39.90 (`paper-ga` 21.00)" in text and "stayed flat" in text
    moved = copy.deepcopy(fig2)
    moved["fig2"]["methods"]["proposed"]["mean_curve"] = [30.0, 36.0]
    assert "moved by up to 6.0 units" in ga_studies.ga_canonical_80(_diag(), ablation, moved)
