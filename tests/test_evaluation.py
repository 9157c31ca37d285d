"""The Tables 1-2 measures on hand-made bearings and distances."""

import pytest
import torch

from qdsega_torch.evaluation.measures import (
    EpisodeLog, alternating_sides, bearing_classes, episode_measures, max_gain_after, percentages,
    position_counts, summarize,
)
from qdsega_torch.stats.resampling import generations_to_reach, mean_ci, permutation_test


def test_bearing_classes_at_the_boundaries():
    b = torch.tensor([15.0001, 15.0, 0.0, -15.0, -15.0001, 170.0, -90.0])
    classes = bearing_classes(b).int().tolist()
    assert classes == [[1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 0, 1]]


def test_counts_percentages_and_validity_mask():
    b = torch.tensor([[20.0, 0.0, 0.0, -30.0], [5.0, 5.0, 5.0, 5.0]])
    valid = torch.tensor([[True, True, True, False], [True, True, False, False]])
    counts = position_counts(b, valid)
    assert counts.tolist() == [[1, 2, 0], [0, 2, 0]]
    pct = percentages(counts)
    assert pct[0].tolist() == pytest.approx([100 / 3, 200 / 3, 0.0]) and pct.sum(-1).tolist() == pytest.approx([100, 100])
    assert percentages(torch.zeros(3)).tolist() == [0.0, 0.0, 0.0]


def test_max_gain_after_the_target_starts_moving():
    d = torch.tensor([40.0, 39.0, 38.0, 36.0, 37.0, 35.5, 36.0])
    assert max_gain_after(d, 2).item() == pytest.approx(38.0 - 35.5)
    assert max_gain_after(torch.tensor([10.0, 11.0, 12.0]), 0).item() == 0.0  # never closer: 0
    valid = torch.tensor([True] * 5 + [False] * 2)
    assert max_gain_after(d, 2, valid).item() == pytest.approx(2.0)


def test_episode_measures_and_summary():
    steps = 6
    log = EpisodeLog(
        poses=torch.zeros(steps + 1, 3), targets=torch.zeros(steps + 1, 2),
        distances=torch.tensor([40.0, 39.0, 38.0, 37.0, 37.5, 36.0, 36.5]),
        bearings=torch.tensor([0.0, 0.0, 0.0, 20.0, -20.0, 0.0, 0.0]), rewards=torch.ones(steps), side=1,
    )
    m = episode_measures(log, hold_steps=2)
    assert m["counts"].tolist() == [1, 2, 1]  # steps 3..6: left, right, ahead, ahead
    assert m["max_gain"] == pytest.approx(2.0)
    s = summarize([m, m])
    assert (s["left"], s["ahead"], s["right"]) == (25.0, 50.0, 25.0) and s["episodes"] == 2
    with pytest.raises(ValueError):
        summarize([])
    assert alternating_sides(3) == [1, -1, 1]


def test_stats_helpers():
    gains = torch.tensor([[10.0, 39.0, 20.0], [1.0, 2.0, 3.0]])
    assert generations_to_reach(gains, 38.0) == [2, None]
    ci = mean_ci([1.0, 2.0, 3.0])
    assert ci["mean"] == 2.0 and ci["ci95"][0] < 2.0 < ci["ci95"][1]
    assert mean_ci([])["mean"] is None
    same = permutation_test([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], permutations=500)
    apart = permutation_test([1.0, 1.1, 0.9, 1.0, 1.05], [9.0, 9.1, 8.9, 9.0, 9.05], permutations=2000)
    assert same["p_value"] > 0.5 and apart["p_value"] < 0.05
    assert permutation_test([1.0], [2.0], seed=3) == permutation_test([1.0], [2.0], seed=3)
