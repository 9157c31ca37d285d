"""Throughput of QDSEGA's Q-learning (:func:`qdsega_torch.qlearning.learn`), agent-steps per second.

Random transition tables with ``n = 50`` individuals (a forward bias, 2 % stuck, no falls, so most
trials run the full 100 steps), the paper's schedule, moving target and adjusted reward (the
most work per step). The fast backend runs hundreds of trials; the torch reference only a few
(its cost per step does not depend on the trial). ``compile_s`` is the time to compile the C
kernel from scratch (into a temporary directory; the cached one is not touched), ``load_s`` the
time this process took to get the kernel (a cache hit when it was built before).

    .venv/bin/python recipes/bench_qlearning.py          # prints JSON
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import torch

from envs.task import TaskConfig
from qdsega_torch import _kernels
from qdsega_torch.qlearning import QLearningConfig, fast_backend_available, learn

N = 50
HEAD_OFFSET_M = 0.15
FAST_TRIALS = {1: 2000, 64: 300, 1024: 30}
REFERENCE_TRIALS = {1: 2, 64: 2, 1024: 1}


def random_tables(B: int, n: int = N, seed: int = 0):
    task = TaskConfig()
    g = torch.Generator().manual_seed(seed)
    delta = torch.empty(B, n, n, 3)
    delta[..., 0] = (torch.randn(B, n, n, generator=g) * 0.4 + 0.2) * task.unit_m
    delta[..., 1] = torch.randn(B, n, n, generator=g) * 0.2 * task.unit_m
    delta[..., 2] = torch.randn(B, n, n, generator=g) * 0.05
    stuck = torch.rand(B, n, n, generator=g) < 0.02
    fallen = torch.zeros(B, n, n, dtype=torch.bool)
    start = torch.randint(0, n, (B,), generator=g)
    return delta, stuck, fallen, start


def steps_per_s(B: int, trials: int, backend: str) -> float:
    delta, stuck, fallen, start = random_tables(B)
    q = torch.zeros(B, N, N)
    gens = [torch.Generator().manual_seed(1000 + b) for b in range(B)]
    res = learn(
        q, delta, stuck, fallen, start, config=QLearningConfig(trials=trials), task=TaskConfig(),
        target="moving", reward="adjusted", head_offset_m=HEAD_OFFSET_M, generators=gens, backend=backend,
    )
    return res.steps_per_s


def compile_seconds() -> float | None:
    compiler = _kernels.find_compiler()
    if compiler is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        _kernels._compile(compiler, _kernels.source_path("qlearning"), Path(tmp) / "qlearning.so")
        return time.perf_counter() - t0


def run() -> dict:
    t0 = time.perf_counter()
    fast_ok = fast_backend_available()
    out: dict = {"load_s": time.perf_counter() - t0, "compile_s": compile_seconds() if fast_ok else None}
    out["threads"] = torch.get_num_threads()
    out["n"] = N
    out["fast"] = {str(B): steps_per_s(B, trials, "fast") for B, trials in FAST_TRIALS.items()} if fast_ok else None
    out["reference"] = {str(B): steps_per_s(B, trials, "reference") for B, trials in REFERENCE_TRIALS.items()}
    out["total_s"] = time.perf_counter() - t0
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
