"""The statistics of Fig. 2: average gain over the generations, and generations to a gain above 38.

Input: per method, the gains ``[B, G]`` (experiment b's greedy-controller gain at generation g + 1).

    gains [B, G] --mean over b--> curve [G] +/- t band --first g with curve > 38--> "mean curve crosses at"
           \\--first g per row with gain > 38--> [B] (censored at G + 1) --mean, bootstrap CI--> "first above"
                                                   \\--conventional vs proposed--> permutation tests

The paper: "We calculated the average number of generations when the robot gained more than 38 in
average over 100 experiments. The conventional method required 108.5 generations, and the
proposed method 56.2." We read it as the mean over experiments of each experiment's first
generation above 38 (a mean of integers that is not an integer), and report the generation at
which the mean curve first exceeds 38 beside it, since the sentence also allows that reading [ours].

Choices [ours]: the curve's band is the per-generation Student-t interval of the mean over
experiments (experiments are independent; exact under normal gains, and no resampling noise in a
drawn curve); an experiment that never exceeds the threshold is *censored*: counted at generation
G + 1, so with censored experiments the mean is a lower bound on the true mean and is said to be;
the methods are compared on these censored values by a two-sample permutation test (the paper's
comparison) and, where experiment b of both methods shares its seed, by a paired one as well.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import scipy.stats
import torch

from ..paper import PAPER_GENERATIONS, THRESHOLD
from .resampling import bootstrap_ci, generations_to_reach, mean_ci, paired_permutation_test, permutation_test, rounded



def gain_band(gains: torch.Tensor, *, confidence: float = 0.95) -> tuple[torch.Tensor, torch.Tensor | None,
                                                                         torch.Tensor | None]:
    """Mean curve ``[G]`` of ``gains`` ``[B, G]`` and its Student-t band ``low``, ``high`` ``[G]``:
    ``mean +/- t_{(1+c)/2, B-1} std_b / sqrt(B)`` per generation (None, None for B < 2)."""
    gains = torch.as_tensor(gains, dtype=torch.float64)
    if gains.dim() != 2 or gains.shape[0] == 0 or gains.shape[1] == 0:
        raise ValueError(f"gains must be a non-empty [B, G] (experiments x generations), got {tuple(gains.shape)}")
    mean = gains.mean(0)
    b = gains.shape[0]
    if b < 2:
        return mean, None, None
    half = float(scipy.stats.t.ppf(0.5 + confidence / 2, df=b - 1)) * gains.std(0, unbiased=True) / b ** 0.5
    return mean, mean - half, mean + half


def _curve(x: torch.Tensor | None) -> list[float] | None:
    return None if x is None else [rounded(v) for v in x.tolist()]


def method_summary(gains: torch.Tensor, *, threshold: float = THRESHOLD, confidence: float = 0.95,
                   n_resamples: int = 9999, seed: int = 0) -> dict:
    """One method's Fig. 2 numbers from its gains ``[B, G]`` (JSON-able; generations are 1-based)."""
    gains = torch.as_tensor(gains, dtype=torch.float64)
    mean, low, high = gain_band(gains, confidence=confidence)
    b, g = gains.shape
    first = generations_to_reach(gains, threshold)
    reached = [f for f in first if f is not None]
    censored = [f if f is not None else g + 1 for f in first]
    stat = bootstrap_ci(censored, confidence=confidence, n_resamples=n_resamples, seed=seed)
    return {
        "experiments": b,
        "generations": g,
        "mean_curve": _curve(mean),
        "band": None if low is None else {"low": _curve(low), "high": _curve(high)},
        "mean_curve_first_above": generations_to_reach(mean[None], threshold)[0],
        "first_above": first,
        "reached": len(reached),
        "censored": b - len(reached),
        "censored_at": g + 1,
        "first_above_mean": {"estimate": stat["mean"], "ci": stat["ci"], "lower_bound": len(reached) < b},
        "first_above_mean_reached_only": rounded(float(np.mean(reached))) if reached else None,
        "climb": climb_summary(gains, confidence=confidence, seed=seed),
    }


def climb_summary(gains: torch.Tensor, *, confidence: float = 0.95, seed: int = 0) -> dict | None:
    """Does the gain rise over the run? Per experiment, the last generation's gain minus the first's
    (``gains [B, G]``), its mean with a t interval and the paired sign-flip test (None for G < 2). A rise
    of the mean curve alone is no evidence: its generation-1 and last-generation bands can overlap."""
    gains = torch.as_tensor(gains, dtype=torch.float64)
    if gains.shape[1] < 2:
        return None
    first, last = gains[:, 0].tolist(), gains[:, -1].tolist()
    return {"statistic": f"gain at generation {gains.shape[1]} minus generation 1, per experiment",
            **mean_ci([b - a for a, b in zip(first, last)], confidence=confidence),
            "paired": ({"test": "two-sided paired (sign-flip) permutation test over experiments",
                        **paired_permutation_test(last, first, seed=seed)} if len(first) > 1 else None),
            "rose": int(sum(b > a for a, b in zip(first, last)))}


def fig2_summary(
    gains_by_method: Mapping[str, torch.Tensor], *, threshold: float = THRESHOLD,
    compare: Sequence[str] = ("conventional", "proposed"), paper: Mapping[str, float] = PAPER_GENERATIONS,
    confidence: float = 0.95, n_resamples: int = 9999, permutations: int = 9999, seed: int = 0,
) -> dict:
    """Fig. 2's statistics for every method, their comparison and the paper's numbers beside ours.

    ``gains_by_method[m]``: ``[B_m, G]`` gains of method m. ``compare``: the two methods tested
    (first minus second; skipped when either is missing). Returns a JSON-able dict::

        {"threshold", "confidence", "seed", "band", "censoring",     (how things were computed, in words)
         "methods": {m: method_summary(...)},
         "comparison": {"methods", "difference", "two_sample", "paired"} | None,
         "final_gain_comparison": {"methods", "statistic", "<m>_last10", "difference", "paired"} | None,
                                      (the gain itself: what a speed task compares when few cross the threshold)
         "paper": {m: {"paper", "ours_first_above_mean", "ours_mean_curve_first_above"}, "difference", "reading"}}
    """
    if not gains_by_method:
        raise ValueError("gains_by_method is empty: give at least one method's [B, G] gains")
    if len(compare) != 2:
        raise ValueError(f"compare must name two methods, got {tuple(compare)!r}")
    methods = {m: method_summary(g, threshold=threshold, confidence=confidence, n_resamples=n_resamples, seed=seed)
               for m, g in gains_by_method.items()}
    comparison = None
    a, b = compare
    if a in methods and b in methods:
        ca = [f if f is not None else methods[a]["censored_at"] for f in methods[a]["first_above"]]
        cb = [f if f is not None else methods[b]["censored_at"] for f in methods[b]["first_above"]]
        comparison = {
            "methods": [a, b],
            "statistic": f"mean first generation above {threshold:g}, {a} minus {b} (censored values included)",
            "difference": rounded(float(np.mean(ca) - np.mean(cb))),
            "two_sample": {"test": "two-sided two-sample permutation test",
                           **permutation_test(ca, cb, permutations=permutations, seed=seed)},
            "paired": ({"test": "two-sided paired (sign-flip) permutation test, experiment b of both methods "
                                "sharing its seed", **paired_permutation_test(ca, cb, permutations=permutations,
                                                                              seed=seed)}
                       if len(ca) == len(cb) else None),
        }
    final = None
    if a in methods and b in methods:
        last = {m: gains_by_method[m][:, -min(10, gains_by_method[m].shape[1]):].double().mean(1) for m in (a, b)}
        final = {
            "methods": [b, a],
            "statistic": f"mean gain over the last {min(10, gains_by_method[a].shape[1])} generations, {b} minus {a}",
            **{f"{m}_last10": mean_ci(last[m].tolist(), confidence=confidence) for m in (a, b)},
            "difference": (mean_ci((last[b] - last[a]).tolist(), confidence=confidence)
                           if len(last[a]) == len(last[b]) else None),
            "paired": ({"test": "two-sided paired (sign-flip) permutation test, experiment b of both methods sharing "
                                "its seed", **paired_permutation_test(last[b].tolist(), last[a].tolist(),
                                                                      permutations=permutations, seed=seed),
                        "ahead": int((last[b] > last[a]).sum()), "experiments": len(last[a])}
                       if len(last[a]) == len(last[b]) else None),
        }
    paper_entry = {m: {"paper": paper[m], "ours_first_above_mean": methods[m]["first_above_mean"]["estimate"],
                       "ours_mean_curve_first_above": methods[m]["mean_curve_first_above"]}
                   for m in methods if m in paper}
    if a in paper and b in paper:
        paper_entry["difference"] = rounded(paper[a] - paper[b])
    paper_entry["reading"] = ("the paper's figures are averages over 100 experiments of the generation at which "
                              "the gain first exceeded the threshold: compare them with ours_first_above_mean")
    return {
        "threshold": threshold,
        "confidence": confidence,
        "seed": seed,
        "band": f"per-generation Student-t {confidence:.0%} interval of the mean over experiments",
        "censoring": "an experiment never above the threshold counts as generation G + 1 (censored_at); with any "
                     "censored, first_above_mean is a lower bound (lower_bound: true)",
        "intervals": f"{confidence:.0%} percentile bootstrap over experiments ({n_resamples} resamples)",
        "methods": methods,
        "comparison": comparison,
        "final_gain_comparison": final,
        "paper": paper_entry,
    }


def fig2_lines(summary: dict) -> list[str]:
    """The summary in a few printable lines (one per method, then the test)."""
    lines = []
    for m, s in summary["methods"].items():
        fa = s["first_above_mean"]
        ci = "" if fa["ci"] is None else f" [{fa['ci'][0]:g}, {fa['ci'][1]:g}]"
        bound = f" (a lower bound: {s['censored']} never reached, counted as {s['censored_at']})" if fa["lower_bound"] \
            else ""
        paper = summary["paper"].get(m, {}).get("paper")
        crossing = (f"at generation {s['mean_curve_first_above']}" if s["mean_curve_first_above"] is not None
                    else f"never in {s['generations']} generations")
        lines.append(f"{m}: mean gain first above {summary['threshold']:g} {crossing}; "
                     f"per experiment first above: mean {fa['estimate']:g}{ci}{bound}; reached by "
                     f"{s['reached']}/{s['experiments']}" + ("" if paper is None else f" (paper: {paper})"))
    c = summary["comparison"]
    if c is not None:
        paired = "" if c["paired"] is None else f", paired p = {c['paired']['p_value']:.3g}"
        lines.append(f"{c['methods'][0]} - {c['methods'][1]}: {c['difference']:+g} generations "
                     f"(paper: {summary['paper'].get('difference', 'n/a')}); two-sample permutation p = "
                     f"{c['two_sample']['p_value']:.3g}{paired}")
    f = summary.get("final_gain_comparison")  # results from before it have none
    if f is not None and f["paired"] is not None:
        d = f["difference"]
        ci = "" if d["ci95"] is None else f" [{d['ci95'][0]:g}, {d['ci95'][1]:g}]"
        lines.append(f"{f['statistic']}: {d['mean']:+g}{ci}; paired p = {f['paired']['p_value']:.3g} "
                     f"({f['methods'][0]} ahead in {f['paired']['ahead']} of {f['paired']['experiments']})")
    return lines
