"""Benchmark greedy physics episodes (the in-context correction's and the replays' physics): this process vs
worker processes (``qdsega_torch.evaluation.episode_pool.PhysicsEpisodes``).

Workload: the greedy controllers of ``experiments`` experiments of a small QDSEGA run on the quasi-static
model (n = 12, 50 trials, seed 0), each walked on the fixed target from its start individual for at most
``steps`` steps, ``repeats`` times over: ``experiments x repeats`` episodes a call, the shape of one
correction round's batch.

- ``here_episodes_per_s``: one process (``workers=1``).
- ``workers2_episodes_per_s``: ``workers=2``, the pool started (and its workers' envs built) before the
  clock starts; ``workers2_speedup``: the ratio of the two (what to compare across machines).
- ``same_results``: whether both gave the same gains (they must: each episode starts from a canonical reset).

Run: ``python -m benchmarks.episodes``; prints JSON. Part of ``recipes/benchmark.py``.
"""

from __future__ import annotations

import os
import time


def run(experiments: int = 8, steps: int = 30, repeats: int = 2) -> dict:
    from envs.transitions.quasi_static import QuasiStaticModel
    from qdsega_torch.evaluation.episode_pool import PhysicsEpisodes
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig

    if experiments < 1 or steps < 1 or repeats < 1:
        raise ValueError(f"experiments, steps and repeats must be >= 1, got {experiments}, {steps}, {repeats}")
    data = QDSEGAConfig().to_dict()
    data["ga"]["population_size"] = 12
    data["qlearning"].update(trials=50, steps=steps)
    runner = QDSEGA(QDSEGAConfig.from_dict(data), QuasiStaticModel(), experiments=experiments, seed=0)
    runner.step(evolve=False)
    population, q, starts = runner.population, runner.q_table, runner.start_index()
    jobs = [(population[b], q[b], int(starts[b]), 1, 0.0) for b in range(experiments)] * repeats
    out: dict = {"experiments": experiments, "steps": steps, "episodes_per_call": len(jobs),
                 "load_avg": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    gains = {}
    for name, workers in (("here", 1), ("workers2", 2)):
        with PhysicsEpisodes(runner.task, max_steps=steps, workers=workers) as episodes:
            episodes.run(jobs[:workers + 1])  # warm-up: the pool's processes and every worker's env
            t0 = time.perf_counter()
            results = episodes.run(jobs)
            seconds = time.perf_counter() - t0
        gains[name] = [g for g, _ in results]
        out[f"{name}_episodes_per_s"] = round(len(jobs) / seconds, 2)
        out[f"{name}_physics_steps"] = sum(int(s["src"].shape[0]) for _, s in results)
    out["workers2_speedup"] = round(out["workers2_episodes_per_s"] / out["here_episodes_per_s"], 3)
    out["same_results"] = gains["here"] == gains["workers2"]
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
