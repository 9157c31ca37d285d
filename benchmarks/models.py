"""The computed transition models' table speed: pairs per second of ``model.table(populations)`` for
``B`` random populations of ``n`` individuals (``B * n^2`` pairs a call, the work a QDSEGA generation
asks of its model), for the quasi-static model and the learned model (the shipped weights), and
their ratio. Nothing is cached between calls by either model, so every call computes every pair.

- ``<kind>_pairs_per_s``: the best of ``repeats`` timed calls after one untimed warm-up call.
- ``learned_over_quasi_static``: the ratio of the two (what to compare across machines).
- ``learned_one_pass_pairs_per_s``: the learned model computing in passes of 32,768 pairs (its setting
  before the cache-sized passes of ``envs.transitions.learned._CHUNK_PAIRS``), timed alternately with
  the default so both see the same machine; ``learned_passes_speedup``: default over that.
- ``threads``: torch's intra-op threads during the run; ``load_avg``: the 1-minute load before it.

Run: ``python -m benchmarks.models``; prints JSON. Part of ``recipes/benchmark.py``.
"""

from __future__ import annotations

import contextlib
import os

import torch


def run(experiments: int = 16, n: int = 50, repeats: int = 3, seed: int = 0) -> dict:
    from envs.transitions.learned import LearnedTransitionModel
    from envs.transitions.protocol import best_table_seconds
    from envs.transitions.quasi_static import QuasiStaticModel

    if experiments < 1 or n < 2 or repeats < 1:
        raise ValueError(f"experiments >= 1, n >= 2 and repeats >= 1, got {experiments}, {n}, {repeats}")
    populations = torch.randint(0, 4, (experiments, n, 12), generator=torch.Generator().manual_seed(seed))
    pairs = experiments * n * n
    out: dict = {"experiments": experiments, "n": n, "pairs_per_call": pairs, "repeats": repeats,
                 "one_pass_pairs": ONE_PASS_PAIRS,
                 "threads": torch.get_num_threads(),
                 "load_avg": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    with QuasiStaticModel() as model:
        out["quasi_static_pairs_per_s"] = round(pairs / best_table_seconds(model, populations, repeats=repeats))
    with LearnedTransitionModel.default() as model:
        best = {"learned": float("inf"), "learned_one_pass": float("inf")}
        for _ in range(repeats):  # alternated, so that a noisy spell hits both settings
            best["learned"] = min(best["learned"], best_table_seconds(model, populations, repeats=1))
            with _passes_of(ONE_PASS_PAIRS):
                best["learned_one_pass"] = min(best["learned_one_pass"], best_table_seconds(model, populations, repeats=1))
    for key, seconds in best.items():
        out[f"{key}_pairs_per_s"] = round(pairs / seconds)
    out["learned_over_quasi_static"] = round(out["learned_pairs_per_s"] / out["quasi_static_pairs_per_s"], 4)
    out["learned_passes_speedup"] = round(out["learned_pairs_per_s"] / out["learned_one_pass_pairs_per_s"], 3)
    return out


ONE_PASS_PAIRS = 32768
"""The learned model's pass size before the cache-sized passes (the comparison's other setting)."""


@contextlib.contextmanager
def _passes_of(pairs: int):
    """The learned model computing in passes of ``pairs`` pairs for the ``with`` block."""
    from envs.transitions import learned

    before = learned._CHUNK_PAIRS
    learned._CHUNK_PAIRS = pairs
    try:
        yield
    finally:
        learned._CHUNK_PAIRS = before


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
