"""Statistics primitives for the results, on ``scipy.stats`` with every random draw seeded.

What the report modules (``fig2``, ``tables``) build on:

- ``generations_to_reach(gains [B, G], threshold)``: each experiment's first generation above a gain.
- ``mean_ci(values [B])``: mean, std and a Student-t interval.
- ``cluster_bootstrap_ci(statistic, clusters)``: a percentile bootstrap that resamples whole
  clusters (experiments), for statistics of nested data (episodes within experiments);
  ``bootstrap_ci(values [B])`` is its special case for one value per experiment.
- ``permutation_test(a [B1], b [B2])``: two-sample test of the difference in means.
- ``paired_label_permutation_test(statistic, pairs)``: the paired test (swap the two labels within
  each pair); ``paired_permutation_test(x [B], y [B])`` is its special case for paired values.

Choices [ours]: intervals are percentile bootstraps (defined for any statistic, and they stay
finite where BCa's jackknife degenerates: few experiments, or many tied values such as censored
generations); tests are two-sided, on the difference of means, exact (every relabelling) whenever
that takes no more relabellings than ``permutations``, Monte Carlo otherwise. The same inputs and
``seed`` always give the same numbers.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np
import scipy.stats
import torch

DIGITS = 4
"""Decimals kept in the JSON-able results."""


def rounded(x: float | None) -> float | None:
    """``x`` to ``DIGITS`` decimals for JSON (None for None, nan or inf)."""
    return None if x is None or not np.isfinite(x) else round(float(x), DIGITS)


def generations_to_reach(gains: torch.Tensor, threshold: float) -> list[int | None]:
    """For each row of ``gains`` ``[B, G]`` (experiment b's gain at generation g + 1), the first
    generation (1-based) whose gain is strictly above ``threshold``, or None if it never is.

        gains [[10, 39, 20],      threshold 38  ->  [2, None]
               [ 1,  2,  3]]
    """
    if gains.dim() != 2:
        raise ValueError(f"gains must be [B, G] (experiments x generations), got shape {tuple(gains.shape)}")
    above = gains > threshold
    first = above.to(torch.int64).argmax(dim=1)  # argmax of a bool row: its first True (0 where none)
    return [int(f) + 1 if bool(hit) else None for f, hit in zip(first, above.any(dim=1))]


def mean_ci(values: Sequence[float], *, confidence: float = 0.95) -> dict:
    """Mean, sample std (ddof 1) and the Student-t interval ``mean +/- t_{(1+c)/2, n-1} std / sqrt(n)``
    of ``values`` ``[n]``; ``std`` and ``ci95`` are None below two values. (The key stays ``ci95``
    whatever ``confidence`` is, for the results already written.)"""
    x = np.asarray(values, dtype=np.float64)
    n = int(x.size)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95": None}
    mean = float(x.mean())
    if n == 1:
        return {"n": 1, "mean": rounded(mean), "std": None, "ci95": None}
    std = float(x.std(ddof=1))
    half = float(scipy.stats.t.ppf(0.5 + confidence / 2, df=n - 1)) * std / np.sqrt(n)
    return {"n": n, "mean": rounded(mean), "std": rounded(std), "ci95": [rounded(mean - half), rounded(mean + half)]}


def cluster_bootstrap_ci(
    statistic: Callable[[np.ndarray], np.ndarray], clusters: int, *, confidence: float = 0.95,
    n_resamples: int = 9999, seed: int = 0,
) -> list[float] | None:
    """Percentile bootstrap interval of a statistic of ``clusters`` clusters, resampling whole clusters.

    ``statistic(idx)`` takes ``idx`` ``[R, clusters]`` (int64; row r = one resample: cluster indices
    drawn with replacement) and returns ``[R]``, the statistic of each resample. Everything inside
    a cluster (say, an experiment's episodes) travels with it, so the interval respects the nesting.

        clusters 3, idx [[2, 0, 2],    ->  statistic over clusters {2, 0, 2}
                         [1, 1, 0], ...]   ->  ... over {1, 1, 0}

    Returns ``[low, high]``, or None for fewer than two clusters (no spread to resample).
    """
    if clusters < 2:
        return None
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")

    def vectorized(idx, axis=-1):
        idx = np.moveaxis(np.asarray(idx), axis, -1)
        lead = idx.shape[:-1]
        return np.asarray(statistic(idx.reshape(-1, clusters).astype(np.int64)), dtype=np.float64).reshape(lead)

    res = scipy.stats.bootstrap((np.arange(clusters),), vectorized, vectorized=True, n_resamples=n_resamples,
                                confidence_level=confidence, method="percentile", rng=np.random.default_rng(seed))
    return [rounded(res.confidence_interval.low), rounded(res.confidence_interval.high)]


def bootstrap_ci(values: Sequence[float], *, confidence: float = 0.95, n_resamples: int = 9999,
                 seed: int = 0) -> dict:
    """Mean of ``values`` ``[B]`` (one per experiment) with its percentile bootstrap interval
    (``ci`` None below two values)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return {"n": 0, "mean": None, "ci": None}
    ci = cluster_bootstrap_ci(lambda idx: x[idx].mean(-1), x.size, confidence=confidence, n_resamples=n_resamples,
                              seed=seed)
    return {"n": int(x.size), "mean": rounded(x.mean()), "ci": ci}


def _p_value(res, relabellings: int, permutations: int) -> dict:
    exact = relabellings <= permutations  # scipy enumerates them all then
    return {"p_value": rounded(min(1.0, float(res.pvalue))), "exact": bool(exact),
            "permutations": int(res.null_distribution.size)}


def permutation_test(a: Sequence[float], b: Sequence[float], *, permutations: int = 9999, seed: int = 0) -> dict:
    """Two-sided two-sample permutation test of ``mean(a) - mean(b)`` (``a`` ``[B1]``, ``b`` ``[B2]``,
    independent samples): the values are relabelled at random between the groups.

    Returns ``{"difference", "p_value", "exact", "permutations"}`` (``permutations``: the relabellings
    actually used); an empty group gives p = nan.
    """
    if len(a) == 0 or len(b) == 0:
        return {"difference": None, "p_value": float("nan"), "exact": False, "permutations": 0}
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    relabellings = math.comb(x.size + y.size, x.size)
    if min(x.size, y.size) == 1:  # scipy wants two values a group; the exact test is a loop away
        pooled = np.concatenate((x, y))
        lone = pooled  # the singleton group's value under each of the N relabellings
        rest = (pooled.sum() - lone) / (pooled.size - 1)
        diffs = (lone - rest) if x.size == 1 else (rest - lone)
        observed = x.mean() - y.mean()
        p = float(np.mean(np.abs(diffs) >= abs(observed) - 1e-12))
        return {"difference": rounded(observed), "p_value": rounded(p), "exact": True, "permutations": pooled.size}
    res = scipy.stats.permutation_test(
        (x, y), lambda u, v, axis=-1: u.mean(axis) - v.mean(axis), permutation_type="independent", vectorized=True,
        n_resamples=permutations, alternative="two-sided", rng=np.random.default_rng(seed),
    )
    return {"difference": rounded(x.mean() - y.mean()), **_p_value(res, relabellings, permutations)}


def paired_label_permutation_test(
    statistic: Callable[[np.ndarray, np.ndarray], np.ndarray], pairs: int, *, permutations: int = 9999,
    seed: int = 0,
) -> dict:
    """Two-sided paired permutation test: under the null the two labels are exchangeable *within*
    each pair, so each resample swaps them in a random subset of pairs.

    Rows are coded ``0..pairs-1`` (pair b's first member) and ``pairs..2*pairs-1`` (its second).
    ``statistic(first, second)`` takes two ``[R, pairs]`` int64 arrays of row codes (column b holds
    pair b's two members, possibly swapped) and returns ``[R]``.

        pairs 3:  first [0, 1, 2], second [3, 4, 5]  ->  observed
                  first [3, 1, 2], second [0, 4, 5]  ->  pair 0 swapped

    Returns ``{"statistic", "p_value", "exact", "permutations"}``.
    """
    if pairs < 1:
        return {"statistic": None, "p_value": float("nan"), "exact": False, "permutations": 0}

    def vectorized(u, v, axis=-1):
        u, v = np.moveaxis(np.asarray(u), axis, -1), np.moveaxis(np.asarray(v), axis, -1)
        lead = u.shape[:-1]
        out = statistic(u.reshape(-1, pairs).astype(np.int64), v.reshape(-1, pairs).astype(np.int64))
        return np.asarray(out, dtype=np.float64).reshape(lead)

    codes = np.arange(2 * pairs)
    if pairs == 1:  # scipy wants two pairs; with one, the swap only flips the sign: p = 1
        observed = float(vectorized(codes[None, :1], codes[None, 1:])[0])
        return {"statistic": rounded(observed), "p_value": 1.0, "exact": True, "permutations": 2}
    res = scipy.stats.permutation_test(
        (codes[:pairs], codes[pairs:]), vectorized, permutation_type="samples", vectorized=True,
        n_resamples=permutations, alternative="two-sided", rng=np.random.default_rng(seed),
    )
    return {"statistic": rounded(res.statistic), **_p_value(res, 2**pairs, permutations)}


def paired_permutation_test(x: Sequence[float], y: Sequence[float], *, permutations: int = 9999,
                            seed: int = 0) -> dict:
    """Two-sided paired (sign-flip) permutation test of ``mean(x - y)`` for paired values
    ``x``, ``y`` ``[B]`` (pair b = experiment b of two configurations sharing its seed)."""
    if len(x) != len(y):
        raise ValueError(f"paired samples must have the same length, got {len(x)} and {len(y)}")
    values = np.concatenate((np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)))
    out = paired_label_permutation_test(lambda u, v: (values[u] - values[v]).mean(-1), len(x),
                                        permutations=permutations, seed=seed)
    return {"difference": out.pop("statistic"), **out}
