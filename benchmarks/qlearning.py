"""Throughput of QDSEGA's Q-learning (:func:`qdsega_torch.learning.qlearning.learn`), agent-steps per second.

Each figure is the best of ``REPEATS`` runs of :func:`qdsega_torch.learning.qlearning.measure_rate`
(random transition tables with a forward bias, 2 % stuck, no falls, so most trials run all 100
steps) of about ``SECONDS`` each, with ``torch.get_num_threads()`` kernel threads (at most B).
Every point is measured for ``fast`` (the library's kernel, ``_kernels/qlearning.c``) and
``baseline`` (the plain kernel ``benchmarks/qlearning_baseline.c``, :mod:`benchmarks.qlearning_baseline`,
timed through ``measure_rate(learn_fn=...)``), the runs alternating, so the ``ratio`` holds on a shared, noisy machine where the absolute figures
do not.

* ``grid``: B = 1, 64, 1024 experiments at n = 50 and n = 20, 100 at B = 64, for both targets
  and both rewards, at the start of the paper's temperature schedule (T ~ 408, the setting of
  the committed figures, ``docs/bench-qlearning-2core.json``).
  At B = 1024 a run of ``SECONDS`` is only a few trials, so every experiment starts with its
  tables out of cache (a real run learns 50 trials per experiment and block) and both kernels
  pay the same memory time: the ratio there understates the kernel's.
* ``schedule_paper``: B = 64, n = 50, moving / adjusted, with the whole paper schedule
  (T 408 -> 1) compressed into the measured trials: the rate a paper run sees.
* ``reference``: the plain-torch backend (B = 64, n = 50, a few trials).

``compile_s`` is the time to compile the C kernel from scratch (into a temporary directory; the
cached one is not touched), ``load_s`` the time this process took to get it.

    .venv/bin/python -m benchmarks.qlearning          # prints JSON
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import torch

from qdsega_torch.learning import _kernels
from qdsega_torch.learning.qlearning import fast_backend_available, measure_rate

from .qlearning_baseline import learn_baseline

SECONDS = 0.4
REPEATS = 3
GRID = [(1, 50), (64, 50), (1024, 50), (64, 20), (64, 100)]
TASKS = [("fixed", "progress"), ("fixed", "adjusted"), ("moving", "progress"), ("moving", "adjusted")]


def compile_seconds() -> float | None:
    compiler = _kernels.find_compiler()
    if compiler is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        _kernels._compile(compiler, _kernels.source_path("qlearning"), Path(tmp) / "qlearning.so")
        return time.perf_counter() - t0


def pair(B: int, n: int, **kw) -> dict:
    """The library's kernel and the baseline at one point: the best of REPEATS alternating runs each."""
    fast = base = 0.0
    for _ in range(REPEATS):
        fast = max(fast, measure_rate(n, B, SECONDS, kernel="fast", **kw))
        base = max(base, measure_rate(n, B, SECONDS, learn_fn=learn_baseline, **kw))
    return {"fast": round(fast), "baseline": round(base), "ratio": round(fast / base, 3)}


def run() -> dict:
    t0 = time.perf_counter()
    fast_ok = fast_backend_available()
    out: dict = {"load_s": time.perf_counter() - t0, "compile_s": compile_seconds() if fast_ok else None}
    out["threads"] = torch.get_num_threads()
    out["seconds_per_run"], out["repeats"] = SECONDS, REPEATS
    if fast_ok:
        out["grid"] = {
            f"{target}/{reward}": {
                f"B={B},n={n}": pair(B, n, target=target, reward=reward, schedule="start") for B, n in GRID
            }
            for target, reward in TASKS
        }
        out["schedule_paper"] = pair(64, 50, target="moving", reward="adjusted", schedule="paper")
    else:
        out["grid"] = out["schedule_paper"] = None
    out["reference"] = round(measure_rate(50, 64, 0.5, kernel="reference", schedule="start"))
    out["total_s"] = time.perf_counter() - t0
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
