"""The statistics of Tables 1 and 2: Left / Ahead / Right shares and max gain with intervals, the
effect of the adjustment with a paired test, and the words that say whether the paper's direction holds.

Input, per configuration, an *episode record* (``episode_record``; JSON-able)::

    {"counts":   [B][E][3] ints   steps with the target left / ahead / right, per experiment b and episode e
     "max_gain": [B][E] floats}   the episode's max gain (``evaluation.episode_measures``)

Episodes are nested in experiments (an experiment's episodes replay one controller), so the
experiments are the independent units: every interval resamples *experiments* with replacement,
each taking all its episodes along (a cluster bootstrap), and the statistic is the one the table
prints (the shares of the pooled counts, the mean max gain over episodes; ``evaluation.summarize``).
Experiment b of every configuration shares its seed, so the with-minus-without difference is
paired by experiment: its interval resamples experiments jointly for both configurations, and its
test swaps the two configurations' labels within experiments (``stats.paired_label_permutation_test``).

    record [B, E, 3] --sum over e--> [B, 3] --resample b--> pooled shares, max gain, with - without
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from envs.task import BEARING_LABELS as LABELS

from .resampling import cluster_bootstrap_ci, paired_label_permutation_test, rounded

BASELINE = "without_adjustment"
TREATMENT = "with_adjustment"


@dataclass
class _Experiments:
    """An episode record summed per experiment, and its statistics for resampled experiments
    (``idx`` ``[R, B']``: row r = the experiments of resample r, repeats allowed)."""

    counts: np.ndarray         # [B, 3] float64: steps left / ahead / right, summed over the experiment's episodes
    gain_sum: np.ndarray       # [B] float64: the sum of its episodes' max gains
    episode_count: np.ndarray  # [B] float64: its episodes

    @classmethod
    def from_record(cls, record: Mapping) -> "_Experiments":
        counts = np.asarray(record["counts"], dtype=np.float64)
        gains = np.asarray(record["max_gain"], dtype=np.float64)
        if counts.ndim != 3 or counts.shape[-1] != 3 or gains.shape != counts.shape[:2] or counts.shape[1] == 0:
            raise ValueError("an episode record needs counts [B][E][3] and max_gain [B][E] with E >= 1, got shapes "
                             f"{counts.shape} and {gains.shape}")
        return cls(counts.sum(1), gains.sum(1), np.full(counts.shape[0], float(counts.shape[1])))

    @property
    def experiments(self) -> int:
        return int(self.counts.shape[0])

    def stacked(self, other: "_Experiments") -> "_Experiments":
        """Both records' experiments as one: rows ``0..B-1`` are this one's, ``B..2B-1`` the other's."""
        return _Experiments(*(np.concatenate((getattr(self, f), getattr(other, f)))
                              for f in ("counts", "gain_sum", "episode_count")))

    def shares(self, idx: np.ndarray) -> np.ndarray:
        """Percent of the pooled steps ``[R, 3]`` (0 where there are none, as ``evaluation.percentages``)."""
        pooled = self.counts[idx].sum(-2)
        total = pooled.sum(-1, keepdims=True)
        return np.where(total > 0, 100.0 * pooled / np.maximum(total, 1e-12), 0.0)

    def max_gain(self, idx: np.ndarray) -> np.ndarray:
        """Mean max gain over the pooled episodes ``[R]``."""
        return self.gain_sum[idx].sum(-1) / self.episode_count[idx].sum(-1)

    def measure(self, name: str, idx: np.ndarray) -> np.ndarray:
        return self.max_gain(idx) if name == "max_gain" else self.shares(idx)[..., LABELS.index(name)]


MEASURES = (*LABELS, "max_gain")


def _row(record: Mapping, *, confidence: float, n_resamples: int, seed: int) -> dict:
    """One configuration's (or reference controller's) row: each measure with its interval.
    A summary dict (``left`` ... ``max_gain`` numbers, no per-episode data) is passed through without intervals."""
    if "counts" not in record:
        missing = [m for m in MEASURES if m not in record]
        if missing:
            raise ValueError(f"a row without per-episode data must give {', '.join(MEASURES)}; missing {missing}")
        return {"experiments": record.get("experiments"), "episodes": record.get("episodes"),
                **{m: {"estimate": rounded(record[m]), "ci": None} for m in MEASURES}}
    data = _Experiments.from_record(record)
    everyone = np.arange(data.experiments)[None]
    row = {"experiments": data.experiments, "episodes": int(data.episode_count.sum())}
    for m in MEASURES:
        row[m] = {"estimate": rounded(data.measure(m, everyone)[0]),
                  "ci": cluster_bootstrap_ci(lambda idx, m=m: data.measure(m, idx), data.experiments,
                                             confidence=confidence, n_resamples=n_resamples, seed=seed)}
    return row


def _difference(treated: Mapping, base: Mapping, *, confidence: float, n_resamples: int, permutations: int,
                seed: int) -> dict:
    """``treated - base`` in Ahead and in max gain, paired by experiment: interval and paired test."""
    t, b = _Experiments.from_record(treated), _Experiments.from_record(base)
    if t.experiments != b.experiments:
        raise ValueError(f"a paired difference needs the same experiments in both configurations, got "
                         f"{t.experiments} and {b.experiments}")
    n = t.experiments
    both = t.stacked(b)  # row codes of the paired test: treated experiment b = b, its baseline = n + b
    out = {"experiments": n}
    everyone = np.arange(n)[None]
    for m in ("ahead", "max_gain"):
        diff = lambda idx, m=m: t.measure(m, idx) - b.measure(m, idx)  # noqa: E731  same experiments in both
        out[m] = {"estimate": rounded(diff(everyone)[0]),
                  "ci": cluster_bootstrap_ci(diff, n, confidence=confidence, n_resamples=n_resamples, seed=seed)}
        test = paired_label_permutation_test(
            lambda first, second, m=m: both.measure(m, first) - both.measure(m, second), n,
            permutations=permutations, seed=seed)
        out[m]["paired_test"] = {"test": "two-sided paired permutation test (labels swapped within experiments)",
                                 "p_value": test["p_value"], "exact": test["exact"],
                                 "permutations": test["permutations"]}
    return out


def tables_summary(
    records: Mapping[str, Mapping[str, Mapping]], *, references: Mapping[str, Mapping] | None = None,
    paper: Mapping | None = None, baseline: str = BASELINE, treatment: str = TREATMENT, confidence: float = 0.95,
    n_resamples: int = 9999, permutations: int = 9999, seed: int = 0,
) -> dict:
    """Tables 1-2 with statistics, from ``records[method][column]`` (episode records).

    Every column gets a row (Left / Ahead / Right %, max gain, each ``{"estimate", "ci"}``); every
    column other than ``baseline`` gets its paired difference from ``baseline`` (Ahead and max gain,
    ``{"estimate", "ci", "paired_test"}``). ``references[name]`` (optional: reference controllers,
    episode records or plain summary dicts) get rows too, printed beside. ``paper``: the paper's
    ``[method][column]`` shares, kept for the words. Returns a JSON-able dict::

        {"confidence", "seed", "intervals", "baseline", "treatment",
         "configs": {method: {column: row}}, "differences": {method: {column: difference}},
         "references": {name: row}, "paper": paper}
    """
    opts = dict(confidence=confidence, n_resamples=n_resamples, seed=seed)
    configs, differences = {}, {}
    for method, columns in records.items():
        if baseline not in columns:
            raise ValueError(f"records[{method!r}] has no {baseline!r} column (the baseline); has {list(columns)}")
        configs[method] = {c: _row(r, **opts) for c, r in columns.items()}
        differences[method] = {c: _difference(r, columns[baseline], permutations=permutations, **opts)
                               for c, r in columns.items() if c != baseline}
    return {
        "confidence": confidence,
        "seed": seed,
        "intervals": f"{confidence:.0%} percentile bootstrap over experiments ({n_resamples} resamples; each "
                     "experiment keeps all its episodes, as episodes are nested in experiments)",
        "paired": "differences pair experiment b of both configurations (they share its seed)",
        "baseline": baseline,
        "treatment": treatment,
        "configs": configs,
        "differences": differences,
        "references": {n: _row(r, **opts) for n, r in (references or {}).items()},
        "paper": None if paper is None else {m: dict(v) for m, v in paper.items()},
    }


# ------------------------------------------------------------------------------------ words
def _est(x: dict, fmt: str = ".1f") -> str:
    ci = "" if x["ci"] is None else f" [{x['ci'][0]:{fmt}}, {x['ci'][1]:{fmt}}]"
    return f"{x['estimate']:{fmt}}{ci}"


def _signed(x: dict) -> str:
    ci = "" if x["ci"] is None else f" [{x['ci'][0]:+.1f}, {x['ci'][1]:+.1f}]"
    return f"{x['estimate']:+.1f}{ci}"


def direction_words(summary: dict, *, low_gain: float = 10.0) -> list[str]:
    """One sentence per method: does the paper's direction (Ahead rises with the adjustment) hold,
    and how sure are we. Always quotes max gain beside Ahead (a robot that stands still can score a
    high Ahead), warns when the adjusted controllers' max gain is below ``low_gain`` and, with a
    ``stationary`` reference row, when Ahead is no higher than standing still's.

    The verdict: *holds* (difference > 0, its interval above 0 and the paired p below
    ``1 - confidence``), *does not hold* (difference <= 0), otherwise *not established*. Both are
    asked for because with few experiments a percentile bootstrap is too narrow (4 experiments
    give only 4^4 resamples), while the exact paired test is not: its p cannot go below 2 / 2^B."""
    base, treat = summary["baseline"], summary["treatment"]
    still = summary["references"].get("stationary", {}).get("ahead", {}).get("estimate")
    lines = []
    for method, diffs in summary["differences"].items():
        if treat not in diffs:
            continue
        d, rows = diffs[treat], summary["configs"][method]
        for col in (base, treat):
            if rows[col]["max_gain"]["estimate"] is None:
                raise ValueError(f"{method}/{col} has no max gain: an Ahead verdict is never given without it")
        ahead, test = d["ahead"], d["ahead"]["paired_test"]
        p_value = None if test is None else test["p_value"]
        alpha = 1.0 - summary["confidence"]
        if ahead["estimate"] is None or ahead["estimate"] <= 0:
            verdict = "does not hold"
        elif ahead["ci"] is not None and ahead["ci"][0] > 0 and p_value is not None and p_value < alpha:
            verdict = "holds"
        else:
            verdict = (f"is not established (Ahead rose, but \"holds\" needs the interval above 0 and "
                       f"paired p < {alpha:g})")
        n = d["experiments"]
        p = "no paired test" if p_value is None else f"paired p = {p_value:.2g}"
        floor = 1.0 if n == 1 else 2.0 / 2 ** n  # the exact two-sided test's smallest p: all pairs one way
        p += f", {n} experiment{'s' if n != 1 else ''}"
        if floor >= alpha:
            p += f": the exact paired test cannot go below {floor:.2g} with so few"
        paper = (summary.get("paper") or {}).get(method)
        paper_txt = "" if not paper else f"; paper Ahead {paper[base]['ahead']} -> {paper[treat]['ahead']}"
        text = (f"{method}: the paper's direction (Ahead rises with the adjustment) {verdict}: Ahead "
                f"{_est(rows[base]['ahead'])} -> {_est(rows[treat]['ahead'])} %, difference {_signed(ahead)} points "
                f"({p}); max gain {_est(rows[base]['max_gain'], '.2f')} -> "
                f"{_est(rows[treat]['max_gain'], '.2f')} (difference {_signed(d['max_gain'])}){paper_txt}.")
        if rows[treat]["max_gain"]["estimate"] < low_gain:
            text += (f" With a max gain below {low_gain:g} the adjusted controllers barely close on the target: "
                     "their Ahead says little about following it.")
        hi = rows[treat]["ahead"]["ci"][1] if rows[treat]["ahead"]["ci"] else rows[treat]["ahead"]["estimate"]
        if still is not None and hi <= still:
            text += f" Their Ahead is no higher than standing still's ({still:.1f} %)."
        lines.append(text)
    if summary["references"]:
        refs = "; ".join(f"{n} Ahead {_est(r['ahead'])} %, max gain {_est(r['max_gain'], '.2f')}"
                         for n, r in summary["references"].items())
        lines.append(f"Reference controllers, beside: {refs}.")
    return lines


def format_statistics(summary: dict, *, title: str = "physics evaluation") -> str:
    """Markdown: each configuration's row with its intervals, the references, then the words."""
    pct = summary["confidence"] * 100
    lines = [f"Statistics ({title}; {summary['intervals']}; {summary['paired']})", "",
             f"| configuration | Left % | Ahead % | Right % | max gain | Ahead minus {summary['baseline']} |",
             "|---|---|---|---|---|---|"]
    for method, rows in summary["configs"].items():
        for col, r in rows.items():
            d = summary["differences"][method].get(col)
            diff = "" if d is None else _signed(d["ahead"])
            lines.append(f"| {method}/{col} | {_est(r['left'])} | {_est(r['ahead'])} | {_est(r['right'])} | "
                         f"{_est(r['max_gain'], '.2f')} | {diff} |")
    for name, r in summary["references"].items():
        lines.append(f"| reference: {name} | {_est(r['left'])} | {_est(r['ahead'])} | {_est(r['right'])} | "
                     f"{_est(r['max_gain'], '.2f')} | |")
    lines += ["", f"Intervals in brackets are {pct:g}% intervals.", ""]
    lines += [f"- {w}" for w in direction_words(summary)]
    return "\n".join(lines)
