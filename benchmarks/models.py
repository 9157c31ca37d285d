"""The computed transition models' table speed: pairs per second of ``model.table(populations)`` for
``B`` random populations of ``n`` individuals (``B * n^2`` pairs a call, the work a QDSEGA generation
asks of its model), for the quasi-static model and the learned model (the shipped weights), and
their ratio. Nothing is cached between calls by either model, so every call computes every pair.

- ``<kind>_pairs_per_s``: the best of ``repeats`` timed calls after one untimed warm-up call.
- ``learned_over_quasi_static``: the ratio of the two (what to compare across machines).
- ``threads``: torch's intra-op threads during the run; ``load_avg``: the 1-minute load before it.

Run: ``python -m benchmarks.models``; prints JSON. Part of ``recipes/benchmark.py``.
"""

from __future__ import annotations

import os
import time

import torch


def run(experiments: int = 16, n: int = 50, repeats: int = 3, seed: int = 0) -> dict:
    from envs.transitions.learned import LearnedTransitionModel
    from envs.transitions.quasi_static import QuasiStaticModel

    if experiments < 1 or n < 2 or repeats < 1:
        raise ValueError(f"experiments >= 1, n >= 2 and repeats >= 1, got {experiments}, {n}, {repeats}")
    populations = torch.randint(0, 4, (experiments, n, 12), generator=torch.Generator().manual_seed(seed))
    pairs = experiments * n * n
    out: dict = {"experiments": experiments, "n": n, "pairs_per_call": pairs, "repeats": repeats,
                 "threads": torch.get_num_threads(),
                 "load_avg": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    for kind, model in (("quasi_static", QuasiStaticModel()), ("learned", LearnedTransitionModel.default())):
        with model:
            model.table(populations[:1])  # warm up: first-call allocations, lazy imports
            best = float("inf")
            for _ in range(repeats):
                t0 = time.perf_counter()
                model.table(populations)
                best = min(best, time.perf_counter() - t0)
        out[f"{kind}_pairs_per_s"] = round(pairs / best)
    out["learned_over_quasi_static"] = round(out["learned_pairs_per_s"] / out["quasi_static_pairs_per_s"], 4)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
