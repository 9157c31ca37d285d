"""The correction's generated blocks on made-up records: what --correction-rounds k keeps, the change that
can come out negative, the choose-only control, the aims, and the moving target's correction table."""

from __future__ import annotations

import pytest

from qdsega_torch.reports.fragments.correction import ablation_rows, aim_line, control_rows, kept_by_round


def _record(selection, report, model=None):
    model = model or [[10.0] * len(selection[0]) for _ in selection]
    return {"model_gain": model, "selection_gain": selection, "report_gain": report, "physics_steps": 100}


def test_what_k_rounds_keep_is_the_last_best_selection_round_among_0_to_k():
    selection = [[1.0, 5.0, 2.0], [3.0, 5.0, 1.0], [2.0, 4.0, 9.0]]
    assert kept_by_round(selection, 0) == [0, 0, 0]
    assert kept_by_round(selection, 1) == [1, 1, 0]  # experiment 1: a tie, the later round
    assert kept_by_round(selection, 2) == [1, 1, 2]


def test_a_choice_that_does_worse_on_the_report_episodes_is_reported_as_a_loss():
    # every experiment's selection episodes prefer round 1, whose report gain is lower
    selection = [[1.0, 1.0, 1.0, 1.0], [2.0, 2.0, 2.0, 2.0]]
    report = [[5.0, 6.0, 5.5, 6.5], [3.0, 4.1, 3.2, 4.4]]
    rows = ablation_rows(_record(selection, report), label="m", seed=0)
    assert rows[0].startswith("| m | 0 |")
    assert "| -2.0" in rows[1] and "is not established" in rows[1]  # 4 experiments: the test cannot decide
    report8 = [[5.0 + i for i in range(8)], [3.0 + i for i in range(8)]]
    rows8 = ablation_rows(_record([[1.0] * 8, [2.0] * 8], report8), label="m", seed=0)
    assert "-2.00" in rows8[1] and "is reversed" in rows8[1]


def test_a_record_from_before_the_report_episodes_is_refused_by_name():
    with pytest.raises(KeyError, match="no 'report_gain'"):
        ablation_rows({"model_gain": [[1.0]], "physics_gain": [[1.0]]}, label="old run", seed=0)


def test_the_control_must_start_from_the_same_controllers_and_its_difference_is_paired():
    corrected = _record([[1.0] * 8, [2.0] * 8], [[5.0] * 8, [7.0 + 0.1 * i for i in range(8)]])
    control = _record([[1.0] * 8, [2.0] * 8], [[5.0] * 8, [6.0 + 0.1 * i for i in range(8)]])
    row = control_rows(corrected, control, label="m", seed=0)[0]
    assert "| 5.00 | 6.35 | 7.35 |" in row and "+1.00" in row and "holds" in row
    control["report_gain"][0][0] = 4.0
    with pytest.raises(ValueError, match="round 0 differs"):
        control_rows(corrected, control, label="m", seed=0)


def test_the_aim_line_follows_the_ratio_and_the_lowest_experiment():
    model = [[10.0, 10.0]] * 4
    good = _record([[0.0, 0.0]] * 4, [[9.6, 9.8]] * 4, model)
    assert "**met**" in aim_line(good, label="m", model="physics-measured")
    low = _record([[0.0, 0.0]] * 4, [[10.0, 8.0]] * 4, model)  # mean 0.9, lowest 0.8
    assert "**not met**" in aim_line(low, label="m", model="physics-measured")
    assert "**met**" in aim_line(low, label="m", model="quasi-static")  # 0.8 on the mean only
