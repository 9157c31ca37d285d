"""The statistics of Fig. 2 and Tables 1-2 on tiny synthetic cases."""

import json

import numpy as np
import pytest
import torch

from qdsega_torch.evaluation.measures import summarize
from qdsega_torch.evaluation.measures import episode_record
from qdsega_torch.stats.fig2 import fig2_lines, fig2_summary, gain_band
from qdsega_torch.stats.resampling import (
    bootstrap_ci, cluster_bootstrap_ci, generations_to_reach, paired_permutation_test, permutation_test,
)
from qdsega_torch.stats.tables import direction_words, format_statistics, tables_summary

PAPER = {m: {"without_adjustment": {"left": 21.0, "ahead": 50.6, "right": 28.2},
             "with_adjustment": {"left": 21.9, "ahead": 63.3, "right": 14.8}} for m in ("conventional", "proposed")}


# ------------------------------------------------------------------------------------------- Fig. 2
def test_band_contains_the_mean_and_shrinks_with_more_experiments():
    g = torch.Generator().manual_seed(0)
    few = 30.0 + torch.randn(4, 10, generator=g, dtype=torch.float64)
    many = 30.0 + torch.randn(400, 10, generator=g, dtype=torch.float64)
    widths = []
    for gains in (few, many):
        mean, low, high = gain_band(gains)
        assert torch.allclose(mean, gains.mean(0))
        assert bool((low < mean).all() and (mean < high).all())
        widths.append(float((high - low).mean()))
    assert widths[1] < widths[0] / 5  # ~ t(3)/sqrt(4) vs 1.97/sqrt(400)
    mean, low, high = gain_band(few[:1])
    assert low is None and high is None  # one experiment: no band


def test_mean_curve_crossing_and_per_experiment_censoring():
    gains = torch.tensor([[30.0, 37.0, 38.0, 39.0, 40.0],    # first above 38 (strictly) at generation 4
                          [36.0, 38.5, 39.0, 39.0, 39.0],    # at 2
                          [30.0, 31.0, 32.0, 33.0, 34.0]])   # never: censored at G + 1 = 6
    assert generations_to_reach(gains, 38.0) == [4, 2, None]
    s = fig2_summary({"proposed": gains}, threshold=38.0)["methods"]["proposed"]
    # mean curve 32, 35.5, 36.33, 37, 37.67: never above 38; above 36 first at generation 3
    assert s["mean_curve_first_above"] is None
    assert fig2_summary({"p": gains}, threshold=36.0)["methods"]["p"]["mean_curve_first_above"] == 3
    assert (s["reached"], s["censored"], s["censored_at"]) == (2, 1, 6)
    assert s["first_above_mean"]["estimate"] == pytest.approx((4 + 2 + 6) / 3)
    assert s["first_above_mean"]["lower_bound"] is True
    assert s["first_above_mean_reached_only"] == pytest.approx(3.0)
    lo, hi = s["first_above_mean"]["ci"]
    assert 2.0 <= lo <= 4.0 <= hi <= 6.0


def test_fig2_summary_compares_the_methods_beside_the_paper():
    g = torch.Generator().manual_seed(1)
    slow = torch.linspace(30, 40, 20, dtype=torch.float64).expand(12, 20) + torch.randn(12, 20, generator=g) * 0.3
    fast = torch.linspace(34, 42, 20, dtype=torch.float64).expand(12, 20) + torch.randn(12, 20, generator=g) * 0.3
    summary = fig2_summary({"conventional": slow, "proposed": fast}, seed=3)
    json.dumps(summary)  # JSON-able
    c = summary["comparison"]
    assert c["methods"] == ["conventional", "proposed"] and c["difference"] > 5
    assert c["two_sample"]["p_value"] < 0.01 and c["paired"]["p_value"] < 0.01
    assert summary["paper"]["conventional"]["paper"] == 108.5 and summary["paper"]["proposed"]["paper"] == 56.2
    assert summary["paper"]["difference"] == pytest.approx(52.3)
    assert summary == fig2_summary({"conventional": slow, "proposed": fast}, seed=3)  # deterministic
    assert any("paper: 108.5" in line for line in fig2_lines(summary))
    # the gain itself, last 10 generations: proposed minus conventional, experiment by experiment
    f = summary["final_gain_comparison"]
    gap = float((fast[:, -10:] - slow[:, -10:]).mean())
    assert f["methods"] == ["proposed", "conventional"] and f["difference"]["mean"] == pytest.approx(gap, abs=1e-4)
    assert f["paired"]["p_value"] < 0.01 and f["paired"]["ahead"] == 12 == f["paired"]["experiments"]
    assert f["conventional_last10"]["mean"] == pytest.approx(float(slow[:, -10:].mean()), abs=1e-4)
    assert any(line.startswith("mean gain over the last 10 generations, proposed minus conventional: +")
               for line in fig2_lines(summary))
    unpaired = fig2_summary({"conventional": slow, "proposed": fast[:5]}, permutations=99, n_resamples=99)
    assert unpaired["final_gain_comparison"]["paired"] is None and unpaired["final_gain_comparison"]["difference"] is None


def test_plot_fig2_writes_a_png(tmp_path):
    from qdsega_torch.stats.plots import plot_fig2

    gains = torch.tensor([[30.0, 37.0, 39.0], [31.0, 38.5, 39.0]])
    summary = fig2_summary({"conventional": gains, "proposed": gains + 1}, permutations=99, n_resamples=99)
    path = plot_fig2(summary, tmp_path / "fig2.png", model="quasi-static")
    assert path.stat().st_size > 1000
    one = fig2_summary({"conventional": gains[:1]})  # one experiment: no band, still drawn
    assert plot_fig2(one, tmp_path / "one.png", model="physics").stat().st_size > 1000


# ------------------------------------------------------------------------------------------- tests, intervals
def test_permutation_test_separates_and_is_seeded():
    g = np.random.default_rng(0)
    a, b = g.normal(0, 1, 30), g.normal(3, 1, 30)  # C(60, 30) relabellings: Monte Carlo
    apart = permutation_test(a, b, permutations=2000, seed=5)
    assert apart["p_value"] < 0.01 and not apart["exact"] and apart["difference"] < 0
    same = permutation_test(a, a + g.normal(0, 1e-3, 30), permutations=2000, seed=5)
    assert same["p_value"] > 0.5
    near = g.normal(0.3, 1, 30)
    assert permutation_test(a, near, permutations=500, seed=5) == permutation_test(a, near, permutations=500, seed=5)
    assert permutation_test(a, near, permutations=500, seed=5) != permutation_test(a, near, permutations=500, seed=6)
    tiny = permutation_test([1.0, 1.1, 0.9, 1.0, 1.05], [9.0, 9.1, 8.9, 9.0, 9.05])
    assert tiny["exact"] and tiny["permutations"] == 252 and tiny["p_value"] == pytest.approx(2 / 252, abs=1e-4)


def test_paired_test_uses_the_pairing():
    # experiments differ widely (base); the paired effect is a steady +1: only pairing sees it
    base = np.array([0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0])
    treated = base + 1.0 + np.array([0.1, -0.1, 0.05, -0.05, 0.0, 0.1, -0.1, 0.0])
    paired = paired_permutation_test(treated, base)
    unpaired = permutation_test(treated, base)
    assert paired["p_value"] < 0.01 and paired["exact"] and paired["permutations"] == 256
    assert unpaired["p_value"] > 0.5
    assert paired["difference"] == pytest.approx(1.0)
    one = paired_permutation_test([3.0], [1.0])  # one pair: its swap only flips the sign
    assert one["difference"] == 2.0 and one["p_value"] == 1.0


def test_bootstrap_interval_is_seeded_and_contains_the_mean():
    x = [3.0, 7.0, 1.0, 9.0, 4.0, 6.0]
    ci = bootstrap_ci(x, seed=4)
    assert ci == bootstrap_ci(x, seed=4)
    assert ci["ci"] != bootstrap_ci(x, seed=5)["ci"]  # the seed is what makes it repeatable
    assert ci["mean"] == pytest.approx(np.mean(x))
    assert ci["ci"][0] < ci["mean"] < ci["ci"][1]
    assert bootstrap_ci([5.0])["ci"] is None


def test_cluster_bootstrap_resamples_experiments_not_episodes():
    # 3 experiments x 50 identical episodes: the spread is between experiments only, and repeating
    # an experiment's episodes must not narrow the interval
    per_experiment = np.array([10.0, 20.0, 60.0])
    episodes = np.repeat(per_experiment[:, None], 50, axis=1)  # [B, E]
    nested = cluster_bootstrap_ci(lambda idx: episodes[idx].mean((-1, -2)), 3, seed=0)
    flat = cluster_bootstrap_ci(lambda idx: per_experiment[idx].mean(-1), 3, seed=0)
    assert nested == pytest.approx(flat)
    assert nested[1] - nested[0] > 20


# ------------------------------------------------------------------------------------------- Tables 1-2
def _record(ahead_per_experiment, *, episodes=3, gain=12.0, steps=80):
    """An episode record whose experiment b has the target ahead ``ahead_per_experiment[b]`` % of its steps."""
    counts, gains = [], []
    for b, share in enumerate(ahead_per_experiment):
        ahead = round(steps * share / 100)
        left = (steps - ahead) // 2
        counts.append([[left, ahead, steps - ahead - left]] * episodes)
        gains.append([gain + b + e for e in range(episodes)])
    return {"counts": counts, "max_gain": gains}


def test_episode_record_and_point_estimates_match_summarize():
    measures = [{"counts": torch.tensor([b, 10 + e, 5]), "max_gain": 2.0 * b + e} for b in range(3) for e in range(2)]
    record = episode_record(measures, experiments=3)
    assert record["counts"][2][1] == [2, 11, 5] and record["max_gain"][2][1] == 5.0
    with pytest.raises(ValueError, match="experiments"):
        episode_record(measures, experiments=4)
    row = tables_summary({"proposed": {"without_adjustment": record}})["configs"]["proposed"]["without_adjustment"]
    table = summarize(measures)
    for k in ("left", "ahead", "right", "max_gain"):
        assert row[k]["estimate"] == pytest.approx(table[k], abs=1e-2)
        assert row[k]["ci"][0] <= row[k]["estimate"] <= row[k]["ci"][1]
    assert (row["experiments"], row["episodes"]) == (3, 6)


def test_tables_summary_pairs_by_experiment():
    base = [20.0, 40.0, 60.0, 80.0, 30.0, 50.0, 70.0, 25.0]  # experiments differ widely
    records = {"proposed": {"without_adjustment": _record(base),
                            "with_adjustment": _record([a + 5.0 for a in base], gain=15.0)}}
    s = tables_summary(records, paper=PAPER, seed=1)
    json.dumps(s)
    d = s["differences"]["proposed"]["with_adjustment"]
    assert d["ahead"]["estimate"] == pytest.approx(5.0, abs=0.7) and d["ahead"]["ci"][0] > 0
    assert d["ahead"]["paired_test"]["p_value"] < 0.05 and d["ahead"]["paired_test"]["permutations"] == 256
    assert d["max_gain"]["estimate"] == pytest.approx(3.0)
    # unpaired, the same numbers show nothing: the experiments' spread swamps +5 points
    ahead = lambda rec: [sum(e[1] for e in exp) / sum(sum(e) for e in exp) * 100 for exp in rec["counts"]]  # noqa: E731
    assert permutation_test(ahead(records["proposed"]["with_adjustment"]),
                            ahead(records["proposed"]["without_adjustment"]))["p_value"] > 0.5
    words = direction_words(s)
    assert words[0].startswith("proposed: the paper's direction (Ahead rises with the adjustment) holds")
    assert "max gain" in words[0] and "paired p" in words[0] and "8 experiments" in words[0]
    assert s == tables_summary(records, paper=PAPER, seed=1)


def test_one_experiment_gives_estimates_without_intervals():
    records = {"proposed": {"without_adjustment": _record([40.0]), "with_adjustment": _record([60.0])}}
    s = tables_summary(records)
    d = s["differences"]["proposed"]["with_adjustment"]
    assert d["ahead"]["estimate"] == pytest.approx(20.0, abs=1) and d["ahead"]["ci"] is None
    assert d["ahead"]["paired_test"]["p_value"] == 1.0
    assert s["configs"]["proposed"]["with_adjustment"]["ahead"]["ci"] is None
    assert "not established" in direction_words(s)[0]


def test_words_say_does_not_hold_and_always_quote_max_gain():
    base = [50.0, 55.0, 60.0, 45.0]
    records = {"conventional": {"without_adjustment": _record(base), "with_adjustment": _record([a - 8 for a in base])},
               "proposed": {"without_adjustment": _record(base),
                            "with_adjustment": _record([a + 6 for a in base], gain=1.0)}}
    refs = {"stationary": {"left": 20.0, "ahead": 67.0, "right": 13.0, "max_gain": 0.0},
            "oracle": _record([90.0, 92.0, 88.0, 91.0], gain=30.0)}
    s = tables_summary(records, references=refs, paper=PAPER)
    words = direction_words(s)
    conventional, proposed, references = words
    assert "does not hold" in conventional and "max gain" in conventional
    # positive but only 4 experiments: the exact paired test cannot reach p < 0.05, so not established
    assert "not established" in proposed and "cannot go below 0.12" in proposed
    assert "barely close on the target" in proposed and "no higher than standing still" in proposed
    assert "stationary Ahead 67.0 %" in references and "oracle" in references and "max gain" in references
    md = format_statistics(s)
    assert "reference: stationary" in md and "does not hold" in md
    s["configs"]["proposed"]["with_adjustment"]["max_gain"]["estimate"] = None
    with pytest.raises(ValueError, match="max gain"):
        direction_words(s)
    with pytest.raises(ValueError, match="max_gain"):
        tables_summary(records, references={"stationary": {"left": 20.0, "ahead": 67.0, "right": 13.0}})
