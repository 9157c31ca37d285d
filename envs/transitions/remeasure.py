"""Measuring a cache's pairs again: does a store hold what this code measures now, whatever ran before?

A pair's measurement is meant to depend on the pair alone (:mod:`envs.transitions.measurement`), not on
what the worker measured before it. :func:`remeasure` checks a cache directory against that: it measures
every stored source group again with one robot, the groups in an order shuffled by ``seed`` (so each
follows other histories than when it was stored), and compares every value bit for bit::

    stored  A:[a1 a2]  B:[b1]  C:[c1 c2 c3]     (as the pool measured them)
    again   C:[c1 c2 c3]  A:[a1 a2]  B:[b1]     (one robot, shuffled)  ->  pairs that differ

``recipes/remeasure_pairs.py`` is its command.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..posture import NUM_POSTURES
from ..robot import RobotConfig
from .measurement import TransitionMeasurer
from .store import SHARD_SUFFIX, read_shard

__all__ = ["stored_pairs", "remeasure"]


def stored_pairs(cache_dir: str | Path, config: RobotConfig) -> np.ndarray:
    """Every record of ``cache_dir/<config digest>/``'s shards, one per pair (the first copy of a pair stored
    twice), sorted by key. ``FileNotFoundError`` if the folder holds no shard."""
    folder = Path(cache_dir) / config.digest()
    files = sorted(folder.glob("*" + SHARD_SUFFIX))
    if not files:
        raise FileNotFoundError(f"no {SHARD_SUFFIX} files in {folder}: not a transition cache of robot digest "
                                f"{config.digest()}")
    records = np.concatenate([read_shard(f, config.digest()) for f in files])
    keys = records["src"] * NUM_POSTURES + records["dst"]
    _, first = np.unique(keys, return_index=True)  # sorted keys, first copy of each
    return records[first]


def remeasure(cache_dir: str | Path, config: RobotConfig | None = None, *, limit: int | None = None, seed: int = 0,
              log: Callable[[str], None] | None = None) -> dict:
    """Measure ``cache_dir``'s source groups again (at most ``limit`` of them, drawn by ``seed``) in an order
    shuffled by ``seed``, in this process, and compare.

    Returns ``{"cache_dir", "digest", "groups", "pairs", "pairs_differ", "groups_differ", "max_abs_delta_diff",
    "differing", "seconds"}``: ``differing`` lists per group that differs ``{"src", "pairs", "differ",
    "max_abs_delta_diff"}`` (a pair differs where its delta, flags or substeps are not bit-identical).
    """
    if limit is not None and limit < 1:
        raise ValueError(f"limit must be a positive number of groups or None, got {limit}")
    config = config or RobotConfig()
    records = stored_pairs(cache_dir, config)
    starts = np.flatnonzero(np.r_[True, records["src"][1:] != records["src"][:-1]])
    bounds = list(zip(starts, np.r_[starts[1:], len(records)]))
    order = np.random.default_rng(seed).permutation(len(bounds))[:limit]
    measurer = TransitionMeasurer(config, workers=1)
    differing, pairs, t0 = [], 0, time.time()
    try:
        for i, g in enumerate(order, 1):
            a, b = bounds[g]
            stored = records[a:b]
            again = measurer.measure(stored["src"] * NUM_POSTURES + stored["dst"])
            gap = np.abs(again.delta - stored["delta"]).max(axis=1)
            differ = (gap > 0) | (again.flags != stored["flags"]) | (again.substeps != stored["substeps"])
            pairs += b - a
            if differ.any():
                differing.append({"src": int(stored["src"][0]), "pairs": int(b - a), "differ": int(differ.sum()),
                                  "max_abs_delta_diff": float(gap.max())})
            if log is not None and (i % 100 == 0 or i == len(order)):
                log(f"{i} of {len(order)} groups, {pairs:,} pairs, {sum(d['differ'] for d in differing)} differ "
                    f"({time.time() - t0:.0f} s)")
    finally:
        measurer.close()
    return {
        "cache_dir": str(cache_dir), "digest": config.digest(), "groups": int(len(order)), "pairs": int(pairs),
        "pairs_differ": int(sum(d["differ"] for d in differing)), "groups_differ": len(differing),
        "max_abs_delta_diff": max((d["max_abs_delta_diff"] for d in differing), default=0.0),
        "differing": differing, "seconds": round(time.time() - t0, 1),
    }
