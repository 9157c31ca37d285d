"""Small statistics for the results: generations-to-threshold, mean with a 95% CI, a permutation test."""

from __future__ import annotations

import math

import torch

# two-sided 97.5% quantiles of Student's t for df = 1..30 (beyond: the normal 1.96)
_T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042]


def generations_to_reach(gains: torch.Tensor, threshold: float) -> list[int | None]:
    """For each row of ``gains`` ``[B, G]`` (per-generation gains), the first generation (1-based)
    whose gain is above ``threshold``, or None."""
    above = gains > threshold
    out = []
    for row in above:
        hit = row.nonzero()
        out.append(int(hit[0]) + 1 if hit.numel() else None)
    return out


def mean_ci(values: list[float]) -> dict:
    """Mean, sample std and a 95% t confidence interval (None where undefined)."""
    n = len(values)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95": None}
    x = torch.tensor(values, dtype=torch.float64)
    mean = float(x.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": None, "ci95": None}
    std = float(x.std(unbiased=True))
    t = _T975[n - 2] if n - 1 <= len(_T975) else 1.96
    half = t * std / math.sqrt(n)
    return {"n": n, "mean": round(mean, 3), "std": round(std, 3), "ci95": [round(mean - half, 3), round(mean + half, 3)]}


def permutation_test(a: list[float], b: list[float], *, permutations: int = 10_000, seed: int = 0) -> dict:
    """Two-sided permutation test of mean(a) - mean(b) (seeded: the same inputs give the same p)."""
    if not a or not b:
        return {"difference": None, "p_value": float("nan"), "permutations": 0}
    x = torch.tensor(list(a) + list(b), dtype=torch.float64)
    observed = float(x[: len(a)].mean() - x[len(a):].mean())
    g = torch.Generator().manual_seed(seed)
    perms = torch.argsort(torch.rand(permutations, x.numel(), generator=g), dim=1)
    shuffled = x[perms]
    diffs = shuffled[:, : len(a)].mean(1) - shuffled[:, len(a):].mean(1)
    extreme = int((diffs.abs() >= abs(observed) - 1e-12).sum())
    return {"difference": round(observed, 4), "p_value": (extreme + 1) / (permutations + 1), "permutations": permutations}
