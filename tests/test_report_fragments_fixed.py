"""The fixed-target and GA-study fragments say what their JSON says: on small made-up results, the
finding's word follows the committed interval and p, a missing statistic is an error naming it, and
the derived numbers (the physics protocol's cost) follow from the counts given."""

from __future__ import annotations

import copy

import pytest

from qdsega_torch.reports.fragments import fixed_target, ga_studies


def _fig2_results(*, p: float, low: float, reached: int = 0, experiments: int = 4, generations: int = 10) -> dict:
    """A Fig. 2 results.json of ``experiments`` per method, proposed ahead by 2 units."""
    curve = [20.0 + 0.5 * g for g in range(generations)]
    method = {"experiments": experiments, "generations": generations, "mean_curve": curve,
              "band": {"low": [c - 3 for c in curve], "high": [c + 3 for c in curve]},
              "mean_curve_first_above": None, "reached": reached}
    return {
        "config": {"experiments": experiments, "generations": generations},
        "methods": {m: {"final_model_gain": [25.0] * experiments, "final_physics_gain": [20.0] * experiments}
                    for m in ("conventional", "proposed")},
        "fig2": {
            "threshold": 38.0,
            "methods": {"conventional": dict(method), "proposed": dict(method)},
            "final_gain_comparison": {
                "conventional_last10": {"mean": 22.0, "ci95": [21.0, 23.0]},
                "proposed_last10": {"mean": 24.0, "ci95": [23.0, 25.0]},
                "difference": {"mean": 2.0, "ci95": [low, 3.0]},
                "paired": {"p_value": p, "ahead": 3, "experiments": experiments},
            },
            "paper": {"conventional": {"paper": 108.5}, "proposed": {"paper": 56.2}},
        },
    }


def test_the_fig2_finding_flips_with_the_committed_p_value():
    held = fixed_target.fig2_qs_finding(_fig2_results(p=0.001, low=1.0, experiments=20))
    assert "**The paper's crossover finding reproduces on this model" in held
    assert "+2.00 [+1.00, +3.00], paired permutation p = 0.001, 20 experiments" in held
    weak = fixed_target.fig2_qs_finding(_fig2_results(p=0.2, low=1.0, experiments=20))
    assert "finding is not established on this model" in weak and "reproduces" not in weak


def test_the_fig2_finding_needs_the_interval_too():
    text = fixed_target.fig2_qs_finding(_fig2_results(p=0.001, low=-0.5, experiments=20))
    assert "is not established on this model" in text


def test_the_threshold_words_follow_the_experiments_that_crossed_it():
    results = _fig2_results(p=0.001, low=1.0, experiments=20)
    assert "no experiment of either method exceeds 38 in 10 generations" in fixed_target.fig2_qs_finding(results)
    results["fig2"]["methods"]["proposed"]["reached"] = 3
    assert "0 and 3 of 20 experiments exceed 38" in fixed_target.fig2_qs_finding(results)


def test_a_missing_statistic_is_an_error_naming_it():
    results = _fig2_results(p=0.001, low=1.0)
    del results["fig2"]["final_gain_comparison"]["paired"]
    with pytest.raises(KeyError, match=r"final_gain_comparison.paired.*no key 'paired' under "
                                        r"final_gain_comparison"):
        fixed_target.fig2_qs(results)


def test_physics_says_the_rise_is_not_tested_and_warns_about_few_experiments():
    text = fixed_target.fig2_physics(_fig2_results(p=0.125, low=-1.0))
    assert "on 4 experiments per method" in text
    assert "Whether the GA climbs is not tested" in text and "no per-experiment curves" in text
    assert "proposed minus conventional is not established" in text
    assert "the exact test cannot go below 0.12 with so few" in text
    assert "from 20.00 to 24.50" in text  # the mean curve's first and last generation
    assert "keep 80 % (conventional)" in text  # 20 of 25 in physics


def test_the_fragments_are_pure():
    results = _fig2_results(p=0.001, low=1.0)
    before = copy.deepcopy(results)
    assert fixed_target.fig2_qs(results) == fixed_target.fig2_qs(results)
    assert results == before


def _transitions(pairs, misses, cpu, experiments, generations):
    return {"config": {"experiments": experiments, "generations": generations},
            "methods": {"conventional": {}, "proposed": {}},
            "run": {"transitions": {"cached_pairs": pairs, "misses": misses, "worker_cpu_seconds": cpu}}}


def test_the_protocol_cost_is_derived_from_the_counts():
    # 2 experiments x (1 shared + 2 methods x 4 later generations) = 18 experiment-generations
    physics = _transitions(pairs=1800, misses=3600, cpu=36.0, experiments=2, generations=5)
    paper = {"config": {"experiments": 10, "generations": 3}, "methods": {"conventional": {}, "proposed": {}}}
    canonical = _transitions(pairs=3600, misses=3600, cpu=72.0, experiments=2, generations=5)
    text = fixed_target.physics_protocol_cost(physics, paper, canonical)
    # paper: 10 x (1 + 2 x 2) = 50 experiment-generations x 100 pairs = 5,000 pairs at 100 pairs/CPU-s
    assert "50 experiment-generations" in text and "100 new pairs per experiment-generation" in text
    assert "(1,800 pairs over 18 experiment-generations)" in text
    assert "100 pairs per worker CPU-second" in text and "about 5.0e3 pairs" in text
    assert "about 0.014 core-hours" in text  # 50 s
    assert "measured 200 pairs per experiment-generation at 50 per CPU-second" in text


def test_the_chosen_path_is_bold_and_the_criteria_come_from_the_flag():
    row = {"hold_steps": 5, "target_speed": 0.5, "sweep_deg": 45.0, "feasible": False,
           "physics": {"stationary": {"ahead": 21.58, "beyond_side_bin": 17.37},
                       "straight": {"ahead": 17.37, "max_gain": 12.706},
                       "oracle": {"ahead": 88.42, "max_gain": 12.753}}}
    other = {**row, "sweep_deg": 60.0, "feasible": True}
    text = fixed_target.moving_target_paths({"rows": [row, other], "chosen": row})
    lines = text.splitlines()
    assert lines[2] == ("| **0.5** | **45** | **21.6** | **17.4** | **17.4, 12.71** | **88.4, 12.75** | **no (chosen)** |")
    assert lines[3].endswith("| yes |") and "**" not in lines[3]


def _task(d0, unit, calibration):
    return {"target_distance_m": d0, "unit_m": unit, "calibration": calibration}


def _cell(diff_p, diff_low, relearn_p=0.001):
    def method():
        return {"gain_at_1": {"mean": 20.0}, "gain_last10": {"mean": 22.0},
                "relearn_final_minus_initial": {"mean": 3.0, "ci95": [1.0, 5.0], "paired": {"p_value": relearn_p}}}
    return {"conventional": method(), "proposed": method(),
            "proposed_minus_conventional_last10": {"mean": 2.0, "ci95": [diff_low, 3.0], "experiments": 16,
                                                   "paired": {"p_value": diff_p}}}


def _grid(cells):
    names = list(cells)
    tasks = {"old": _task(0.435, 0.010875, "canonical-80"), "default": _task(1.4851, 0.0371275, "fastest-gait"),
             "far": _task(2.0, 0.05, "custom")}
    return {"config": {"tasks": {n: tasks[n] for n in names},
                       "qdsega": {f"{n}/conventional": {"ga": {"keep_start": False}} for n in names}},
            "cells": cells}


def test_the_grid_counts_the_cells_where_the_lead_holds():
    both = ga_studies.task_sensitivity_findings(_grid({"old": _cell(0.9, -1.0), "default": _cell(0.001, 1.0),
                                                       "far": _cell(0.001, 1.0)}))
    assert "the neighboring crossover is ahead in 2 of 2 (`default`, `far`)" in both
    assert "`old`: the neighboring crossover's lead is not established" in both
    one = ga_studies.task_sensitivity_findings(_grid({"old": _cell(0.9, -1.0), "default": _cell(0.001, 1.0),
                                                      "far": _cell(0.09, -0.3)}))
    assert "ahead in 1 of 2 (`default`), not established in `far`" in one
    assert "`far` +2.00 [-0.30, +3.00], paired permutation p = 0.09, 16 experiments" in one


def test_the_relearned_populations_count_only_where_the_improvement_holds():
    text = ga_studies.task_sensitivity_findings(_grid({"default": _cell(0.001, 1.0, relearn_p=0.2),
                                                       "far": _cell(0.001, 1.0)}))
    assert "relearn better than the initial ones in 1 of 2" in text


def test_the_grid_table_labels_cells_from_their_committed_task():
    table = ga_studies.task_sensitivity_readme(_grid({"old": _cell(0.9, -1.0), "default": _cell(0.001, 1.0)}))
    assert "| 0.435 m, canonical-80 (10.875 mm) |" in table
    assert "| **1.4851 m, fastest-gait (37.127 mm), the default** |" in table
    assert ": holds |" in table and ": is not established |" in table


def test_the_ablation_names_a_missing_test():
    variant = {"gain_at_1": {"mean": 20.0}, "gain_at_10": {"mean": 21.0}, "gain_last10": {"mean": 22.0,
               "ci95": [21.0, 23.0]}, "proposal_gain_last10": {"mean": 22.0}, "relearn_initial": {"mean": 19.0},
               "relearn_final": {"mean": 21.0}, "relearn_final_vs_initial": {"difference": 2.0, "p_value": 0.04},
               "experiments_ever_above_38": 0}
    results = {"config": {"generations": 10, "experiments": 16}, "variants": {"paper-ga": variant}}
    assert "21.00 (+2.00, p = 0.04)" in ga_studies.ga_ablation(results)
    del variant["relearn_final_vs_initial"]
    with pytest.raises(KeyError, match="relearn_final_vs_initial"):
        ga_studies.ga_ablation(results)


def test_the_moving_target_cost_uses_the_same_model():
    # 2 experiments x (1 + 2 x 4) = 18 experiment-generations, 1,800 pairs: 100 per experiment-generation, 100/s
    physics = _transitions(pairs=1800, misses=3600, cpu=36.0, experiments=2, generations=5)
    paper = {"config": {"experiments": 10, "generations": 3}, "methods": {"conventional": {}, "proposed": {}}}
    moving = {"config": {"qdsega": {"a/x": {}, "a/y": {}, "a/y/target-aware": {}}}}
    text = fixed_target.moving_target_protocol_cost(physics, paper, moving)
    # 3 configurations: 10 x (1 + 3 x 2) = 70 experiment-generations x 100 pairs / 100 per s = 70 s; 2: 50 s
    assert "(3 configurations x 10 experiments x 3 generations: 70 experiment-generations)" in text
    assert "about 0.019 core-hours of measurement" in text and "about 0.014 with the paper's 2 configurations" in text


def test_the_ray_rates_come_from_the_benchmark():
    from qdsega_torch.reports.fragments import speed

    bench = {"transitions": {"reuse_pairs_per_s": 40.4, "workers2_pairs_per_s": 79.6, "cpu_count": 2}}
    assert speed.ray_transition_rates(bench).startswith(
        "`python recipes/benchmark.py`: about 40 pairs/s per core with one settle per source, 80 with 2 workers")
    del bench["transitions"]["workers2_pairs_per_s"]
    with pytest.raises(KeyError, match="workers2_pairs_per_s"):
        speed.ray_transition_rates(bench)
