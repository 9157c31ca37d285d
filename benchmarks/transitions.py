"""Benchmark posture-transition measurement: naive vs source reuse vs two worker processes.

Workload: a random 50-individual population (random genes); the first ``pairs`` pairs of
"source i -> every destination" in source-major order (200 pairs = first 4 sources x 50
destinations), the shape of a GA population table. Every measurement starts from an
empty, private in-memory cache and no cache_dir.

- ``naive_pairs_per_s``: one process, a fresh settle per pair (reset + save + restore + step),
  on the first ``naive_pairs`` pairs (the rate is what matters; the naive way is slow).
- ``reuse_pairs_per_s``: one process, one settle per source (``workers=1``).
- ``workers2_pairs_per_s``: ``workers=2``, pool started before the clock starts.

``*_cpu_pairs_per_s`` divide by CPU time instead of wall time (for ``workers2``: the workers'
CPU time over two cores): rates that other load on the machine disturbs less.
``workers2_cpu_share`` is the share of two whole cores the workers got while measuring. ``load_avg`` is
the 1-minute load average before the run, for judging the wall-clock numbers.

Run: ``python -m benchmarks.transitions [pairs] [seed]``; prints JSON. Part of ``recipes/benchmark.py``.
"""

from __future__ import annotations

import json
import os
import sys
import time

import torch

from envs.posture import posture_index
from envs.robot import LeggedRobot, RobotConfig
from envs.transitions.measurement import measure_group
from envs.transitions.measured_model import PostureTransitionModel

POPULATION = 50


def workload(pairs: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    pop = torch.randint(0, 4, (POPULATION, 12), generator=torch.Generator().manual_seed(seed))
    sources = -(-pairs // POPULATION)
    src = pop[:sources].repeat_interleave(POPULATION, 0)[:pairs]
    dst = pop.repeat(sources, 1)[:pairs]
    return src, dst


def run(pairs: int = 200, seed: int = 0) -> dict:
    if pairs < 1:
        raise ValueError(f"pairs must be >= 1, got {pairs}")
    config = RobotConfig()
    src, dst = workload(pairs, seed)
    n_unique = len(set((posture_index(src) * 4**12 + posture_index(dst)).tolist()))
    load_avg = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out: dict = {"pairs": pairs, "unique_pairs": n_unique, "sources": len(set(posture_index(src).tolist())),
                 "seed": seed, "cpu_count": os.cpu_count(), "load_avg": load_avg,
                 "digest": config.digest(), "substeps": config.substeps,
                 "solver_iterations": config.solver_iterations}

    # naive: a fresh settle for every pair
    naive_n = min(pairs, 40)
    robot = LeggedRobot(config)
    s_np, d_np = src.numpy(), dst.numpy()
    w0, c0 = time.perf_counter(), time.process_time()
    for i in range(naive_n):
        robot.clear_settled()  # no settled state survives: settle afresh
        measure_group(robot, s_np[i], d_np[i : i + 1])
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    robot.close()
    out.update(naive_pairs=naive_n, naive_pairs_per_s=naive_n / wall, naive_cpu_pairs_per_s=naive_n / cpu)

    # source reuse, in-process
    with PostureTransitionModel(config, workers=1, private_cache=True) as model:
        model.start()
        w0, c0 = time.perf_counter(), time.process_time()
        reuse = model(src, dst)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        assert model.misses == n_unique
    out.update(reuse_pairs_per_s=pairs / wall, reuse_cpu_pairs_per_s=pairs / cpu)

    # two workers
    with PostureTransitionModel(config, workers=2, private_cache=True) as model:
        w0 = time.perf_counter()
        model.start()
        out["workers2_startup_s"] = time.perf_counter() - w0
        w0 = time.perf_counter()
        par = model(src, dst)
        wall = time.perf_counter() - w0
        assert model.misses == n_unique
        worker_cpu = model.worker_cpu_seconds
    out.update(workers2_pairs_per_s=pairs / wall, workers2_cpu_pairs_per_s=pairs / worker_cpu * 2)
    # share of two full cores the workers got: 1.0 = the machine gave them two idle cores
    out["workers2_cpu_share"] = worker_cpu / (2 * wall)
    out["workers2_speedup"] = out["workers2_pairs_per_s"] / out["reuse_pairs_per_s"]
    out["workers2_identical"] = all(torch.equal(reuse[k], par[k]) for k in reuse.keys())
    return out


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:3]]
    print(json.dumps(run(*args), indent=2))
