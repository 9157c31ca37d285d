"""The prose fragments (`qdsega_torch.reports.fragments.findings`) say what their JSON says: on small
made-up results, a changed number changes the sentence, a changed statistic changes the finding's word
(flat or not, the unit changing the verdict or not, where a model's error lies), and a missing key is
an error naming it. Made-up JSON only."""

from __future__ import annotations

import copy
import math

import pytest

from qdsega_torch.reports.fragments import findings

START = (0.0, 0.0)


# ================================================================================ made-up inputs
def _seq(end, model_end, *, heading_physics=0.0, heading_model=0.0):
    return {"physics_final_pose": [*end, 0.0], "model_final_pose": [*model_end, 0.0],
            "centre_distance_m": math.hypot(*end), "heading_physics_deg": heading_physics,
            "heading_model_deg": heading_model}


def _fidelity(*, wave3_model=1.0, fastest_model=0.01, slip=0.4):
    """Physics: forward 0.5 m, wave3 0.9 m, fastest 1.6 m (= 40 units); the quasi-static model walks
    forward 0.45 m and the given wave3 and fastest distances."""
    physics = {"forward": _seq((0.5, 0.0), (0.5, 0.0)), "wave3": _seq((0.9, 0.0), (0.9, 0.0)),
               "fastest": _seq((1.6, 0.0), (1.6, 0.0)),
               "turn_left": _seq((0.0, 0.003), (0.0, 0.003), heading_physics=100.0),
               "turn_right": _seq((0.002, 0.0), (0.002, 0.0), heading_physics=-101.0),
               "random_walks": {"walks": [_seq((0.02, 0.03), (0.02, 0.03))]}}
    qs = copy.deepcopy(physics)
    qs["forward"]["model_final_pose"] = [0.45, 0.0, 0.0]
    qs["wave3"]["model_final_pose"] = [wave3_model, 0.0, 0.0]
    qs["fastest"]["model_final_pose"] = [fastest_model, 0.0, 0.0]
    qs["turn_left"]["heading_model_deg"], qs["turn_right"]["heading_model_deg"] = 98.0, -97.5
    qs["config"] = {"displacement_scale": slip}
    return {**physics, "quasi_static": qs}


def _method(start, curve, relearn_mean=3.0, relearn_low=1.0, relearn_p=0.001):
    return {"gain_at_1": {"mean": start}, "gain_curve": list(curve),
            "relearn_final_minus_initial": {"mean": relearn_mean, "ci95": [relearn_low, relearn_mean + 2],
                                            "paired": {"p_value": relearn_p}}}


def _cell(*, diff_p=0.001, diff_low=1.0, curve=(20.0, 22.0, 24.0), relearn_p=0.001, relearn_low=1.0):
    return {"conventional": _method(curve[0], curve, relearn_p=relearn_p, relearn_low=relearn_low),
            "proposed": _method(curve[0], curve, relearn_p=relearn_p, relearn_low=relearn_low),
            "proposed_minus_conventional_last10": {"mean": 2.0, "ci95": [diff_low, 3.0], "experiments": 16,
                                                   "paired": {"p_value": diff_p}}}


TASKS = {"old": (0.435, 0.010875, "canonical-80"), "default": (1.4851, 0.0371275, "fastest-gait"),
         "default,old-unit": (1.4851, 0.010875, "custom"), "far": (2.0, 0.05, "custom"),
         "far,old-unit": (2.0, 0.010875, "custom")}


def _grid(cells: dict) -> dict:
    return {"config": {"experiments": 16, "generations": 3, "report_unit_m": 0.0371275,
                       "tasks": {n: dict(zip(("target_distance_m", "unit_m", "calibration"), TASKS[n])) for n in cells},
                       "qdsega": {f"{n}/conventional": {"ga": {"keep_start": False}} for n in cells}},
            "cells": cells}


# ================================================================================ task sensitivity
def test_canonical_80_is_flat_only_when_its_curves_are():
    flat = findings.canonical_80_words(_grid({"old": _cell(diff_p=0.9, diff_low=-1.0, curve=(10.9, 10.5, 10.7),
                                                           relearn_p=0.5, relearn_low=-1.0)}))
    assert flat.startswith("**At canonical-80 nothing is selected**")
    # 10.9 default units at 37.1275 mm are 37.2 of canonical-80's 10.875 mm units
    assert "the gain starts at 10.90 in the default's unit (37.2 of that calibration's own 40)" in flat
    assert "stays flat with both crossovers (mean curves 10.50 to 10.90)" in flat
    assert "relearn better than the initial ones with neither crossover" in flat
    rising = findings.canonical_80_words(_grid({"old": _cell(curve=(10.0, 12.0, 14.0))}))
    assert "the GA does select" in rising and "moves by up to 4.0 units" in rising
    assert "with the conventional and proposed crossover" in rising


def test_the_unit_sentence_follows_each_d0s_verdicts():
    grid = _grid({"default": _cell(), "default,old-unit": _cell(diff_p=0.09, diff_low=-0.3),
                  "far": _cell(), "far,old-unit": _cell()})
    text = findings.task_sensitivity_unit(grid)
    assert "at D0 = 1.4851 m it changes the verdict" in text
    assert "is not established in the 10.875 mm unit (`default,old-unit`)" in text
    assert "at D0 = 2.0 m it does not change the verdict" in text
    grid["cells"]["default,old-unit"] = _cell()
    assert "at D0 = 1.4851 m it does not change the verdict" in findings.task_sensitivity_unit(grid)
    assert "no D0 of the grid was run in more than one unit" in findings.task_sensitivity_unit(
        _grid({"old": _cell(), "default": _cell()}))


def test_the_readme_sentence_quotes_the_ceiling_and_the_grids_highest_curve():
    grid = _grid({"old": _cell(curve=(10.9, 10.8, 10.9)), "default": _cell(curve=(20.0, 25.0, 26.5))})
    text = findings.task_sensitivity_reach(grid, _fidelity())
    # wave3 walks 1.0 m on the model, the fastest gait 1.6 m in physics: 1.0 / 1.6 x 40 = 25.0 units
    assert "wave3, gains 25.0 of the 40 units (1.000 m)" in text and "40 units are out of reach" in text
    assert "the highest mean curve of the grid reaches 26.50 (`default`, conventional), below the threshold of 38" in text
    assert "40 units are in reach" in findings.task_sensitivity_reach(grid, _fidelity(fastest_model=1.7))


def test_a_missing_canonical_cell_is_an_error_naming_it():
    with pytest.raises(KeyError, match="canonical-80"):
        findings.canonical_80_words(_grid({"default": _cell()}))


# ================================================================================ Fig. 2
def test_the_rise_generation_is_the_first_at_the_share_of_the_rise():
    curve = [20.0, 22.0, 24.0, 25.0] + [25.0] * 10
    assert findings.rise_generation(curve) == 4  # 90 % of 20 -> 25 is 24.5
    assert findings.rise_generation(curve, share=0.8) == 3
    assert findings.rise_generation([20.0] + [19.0] * 10) is None


def _fig2(curves, *, reached=(0, 0)):
    return {"config": {"generations": len(curves["conventional"]), "calibration": "fastest-gait"},
            "fig2": {"threshold": 38.0,
                     "methods": {m: {"mean_curve": c, "reached": r, "experiments": 100}
                                 for (m, c), r in zip(curves.items(), reached)},
                     "paper": {"conventional": {"paper": 108.5}, "proposed": {"paper": 56.2}}}}


def _ablation(last10):
    return {"config": {"calibration": "fastest-gait"},
            "variants": {n: {"gain_last10": {"mean": x}, "experiments_ever_above_38": 0} for n, x in last10.items()}}


def _c80(curve):
    return {"fig2": {"methods": {m: {"mean_curve": curve} for m in ("conventional", "proposed")}},
            "run": {"transitions": {"quasi_static": {"displacement_scale": 0.44}}}}


def test_the_fig2_prose_follows_the_curves_the_control_and_the_ceiling():
    curves = {"conventional": [20.0, 21.0] + [21.0] * 11, "proposed": [20.0, 22.0, 24.0] + [25.0] * 10}
    grid = _grid({"default": _cell(relearn_p=0.3, relearn_low=-1.0)})
    text = findings.fig2_qs_curves(_fig2(curves), grid, _ablation({"paper-ga": 21.0, "keep-path": 24.9}),
                                   _fidelity(), _c80([36.0, 36.5, 35.8]))
    assert ("neighboring (proposed) crossover's mean curve covers 90 % of its rise (20.00 to 25.00, generation 1 "
            "to the last 10) by generation 4 and stays between 25.00 and 25.00 through generation 13") in text
    assert "conventional crossover's mean curve covers 90 % of its rise (20.00 to 21.00" in text
    assert "cell `default`, 16 experiments x 3 generations" in text and "p = 0.3: is not established" in text
    # the ceiling is 25.0 units: keep-path's 24.9 is at least 99 % of it, the paper's GA is not
    assert "of the GA ablation's variants `keep-path` (24.90) reach at least 99 %" in text
    assert "`paper-ga`" not in text
    assert "No experiment reaches 38 (0 and 0 of 100)" in text
    assert "slip 0.44) was flat with both crossovers (mean curves 35.8 to 36.5" in text
    moved = findings.fig2_qs_curves(_fig2(curves, reached=(1, 3)), grid, _ablation({"paper-ga": 21.0}), _fidelity(),
                                    _c80([30.0, 36.5]))
    assert "Some experiment reaches 38 (1 and 3 of 100)" in moved and "no variant of the GA ablation reaches" in moved
    assert "moved by up to 6.5 units" in moved


def test_the_fig2_prose_refuses_runs_at_different_calibrations():
    curves = {"conventional": [20.0] * 11, "proposed": [20.0] * 11}
    ablation = _ablation({"keep-path": 25.0})
    ablation["config"]["calibration"] = "canonical-80"
    with pytest.raises(ValueError, match="different calibrations"):
        findings.fig2_qs_curves(_fig2(curves), _grid({"default": _cell()}), ablation, _fidelity(), _c80([36.0]))


# ================================================================================ the slip
def test_the_slip_sentence_follows_the_fidelity_report():
    text = findings.robot_qs_slip(_fidelity(slip=0.4))
    assert "slip **0.4**" in text
    assert "forward gait 0.4500 m (-10.0 %) and wave3 1.0000 m (+11.1 %)" in text
    assert "turn +98.0 / -97.5 deg (physics +100.0 / -101.0)" in text
    assert "moves **0.010 m** on it, so 40 units of the default task are out of reach" in text
    assert "wave3, gains 25.0." in text
    assert "gains 27.5." in findings.robot_qs_slip(_fidelity(wave3_model=1.1))


# ================================================================================ on-policy fidelity
def _row(steps, fwd_mae, *, ratio=1.0, turn=1.0, yaw_mae=0.5):
    return {"steps": steps, "forward_mae_mm": fwd_mae, "lateral_mae_mm": 0.1, "yaw_mae_deg": yaw_mae,
            "forward_bias_mm": 0.0, "forward_ratio": ratio, "turn_ratio": turn}


def _episode(fp, fm, yp, ym, steps=100):
    return {"steps": steps, "forward_physics_m": fp, "forward_model_m": fm, "yaw_physics_deg": yp, "yaw_model_deg": ym}


def _on_policy(*, physics_first=0.0, qs_first=2.0, turn=0.5):
    phys = {"all": _row(200, 1.6, ratio=0.96, turn=turn), "first": _row(2, physics_first, yaw_mae=0.0),
            "revisit": _row(190, 1.7), "after_turn_1": _row(70, 0.8, turn=0.7), "after_turn_5+": _row(60, 2.5, turn=0.2)}
    if physics_first == 0.0:
        phys["first"]["lateral_mae_mm"] = 0.0
    oracle = {"all": _row(400, 3.0, turn=0.45), "first": _row(4, 0.4), "after_turn_1": _row(200, 3.1, ratio=0.6),
              "after_turn_2-4": _row(160, 3.3, ratio=0.8)}
    qs = {"all": _row(200, 3.9, ratio=0.5, turn=3.0), "first": _row(2, qs_first), "revisit": _row(192, 4.0),
          "after_turn_1": _row(90, 4.5, ratio=0.35)}
    qs_oracle = {"all": _row(400, 6.5), "first": _row(4, 4.3)}
    return {"config": {"experiments": 2, "models": ["physics", "quasi-static"]},
            "own": {"physics": "trained_on_physics", "quasi-static": "trained_on_quasi-static"},
            "errors": {"physics": {"trained_on_physics": phys, "oracle": oracle},
                       "quasi-static": {"trained_on_quasi-static": qs, "oracle": qs_oracle}},
            "gains": {"trained_on_physics": {"physics": [17.0, 16.0], "model": {"physics": [-0.3, 19.0]}},
                      "trained_on_quasi-static": {"physics": [3.0, 14.0], "model": {"quasi-static": [13.0, 23.0]}},
                      "oracle": {"physics": [14.0, 11.5], "model": {"physics": [25.0, 23.0], "quasi-static": [0.3, 0.0]}}},
            "per_episode": {"physics": {"trained_on_physics": [_episode(0.76, 0.75, 23.6, 96.5),
                                                               _episode(0.62, 0.70, -1.2, 4.5)],
                                        "oracle": [_episode(0.6, 0.8, 43.0, 84.0), _episode(0.5, 0.7, -51.0, -109.0)]},
                            "quasi-static": {"trained_on_quasi-static": [_episode(0.1, 0.5, 1.0, 2.0),
                                                                         _episode(0.5, 0.9, 1.0, 2.0)],
                                             "oracle": [_episode(0.6, 0.03, 43.0, 4.0), _episode(0.5, 0.04, 51.0, 5.0)]}}}


def test_the_on_policy_findings_say_where_each_models_error_lies():
    text = findings.robot_on_policy_findings(_on_policy())
    assert "Physics-measured model: the error is history, and mostly heading." in text
    assert "Its first step is exact" in text
    assert "on steps of 6.2-7.6 mm forward on average in physics" in text
    assert "**0.50 of what the model says** (0.20 in `after_turn_5+`" in text
    assert "Experiment 0's controller turns +96.5 deg over 100 steps on the model and +23.6 deg in physics, gain -0.3" in text
    assert "fall furthest short of the model's forward prediction in `after_turn_1`" in text
    assert "0.60 in `after_turn_1` (200 steps), 0.80 in `after_turn_2-4` (160 steps)" in text
    assert "\\|yaw\\| 43-51 deg per episode in physics against 84-109 predicted" in text
    assert "Quasi-static model: the error is in the pair, not the history." in text
    assert "make 0.50 of the forward progress it predicts (0.35 right after a turn)" in text
    assert "at most 0.3" in text
    assert "2 controllers per model, 200 steps per model; 190-192 of those steps revisit" in text


def test_the_on_policy_words_flip_with_the_numbers():
    off = findings.robot_on_policy_findings(_on_policy(physics_first=1.0, qs_first=0.1, turn=0.97))
    assert "Physics-measured model: the error is in the pair, not the history, and mostly forward motion." in off
    assert "off by 1.00 mm forward" in off
    assert "Quasi-static model: the error is history." in off


def test_the_on_policy_findings_name_a_missing_key():
    report = _on_policy()
    del report["errors"]["physics"]["trained_on_physics"]["revisit"]
    with pytest.raises(KeyError, match="revisit"):
        findings.robot_on_policy_findings(report)
