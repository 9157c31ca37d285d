"""``benchmarks``: the baseline kernel builds outside the library and is timed like ``learn``."""

from __future__ import annotations

import pytest
import torch

from benchmarks.qlearning_baseline import SOURCE, learn_baseline
from envs.task import Task, TaskConfig
from qdsega_torch.learning import _kernels
from qdsega_torch.learning.qlearning import QLearningConfig, fast_backend_available, measure_rate, random_tables

needs_fast = pytest.mark.skipif(not fast_backend_available(), reason="no C compiler for the kernels")


def test_the_baseline_source_is_outside_the_library_kernels():
    assert SOURCE.is_file()
    assert not _kernels.source_path("qlearning_baseline").exists()


@needs_fast
def test_measure_rate_times_the_baseline_kernel():
    rate = measure_rate(n=8, experiments=2, seconds=0.05, steps=10, learn_fn=learn_baseline, schedule="start")
    assert 1e4 < rate < 1e10


@needs_fast
def test_the_baseline_runs_every_step_and_refuses_what_it_cannot_run():
    tables = random_tables(2, 6, seed=1)
    cfg = QLearningConfig(trials=4, steps=10, block_trials=2)
    gens = [torch.Generator().manual_seed(b) for b in range(2)]
    kw = dict(config=cfg, generators=gens)
    task = lambda config: Task(target="moving", reward="adjusted", head_offset_m=0.15, config=config)  # noqa: E731
    q = torch.zeros(2, 6, 6)
    res = learn_baseline(q, *tables, task=task(TaskConfig()), **kw)
    assert 0 < res.agent_steps <= 2 * 4 * 10 and res.elapsed_s > 0 and q.abs().sum() > 0
    with pytest.raises(ValueError, match="reward bins and coefficients"):
        learn_baseline(torch.zeros(2, 6, 6), *tables, task=task(TaskConfig(ahead_bin_deg=20.0)), **kw)
    with pytest.raises(ValueError, match=r"posture-only \[B, n, n\]"):
        learn_baseline(torch.zeros(2, 18, 6), *tables, task=task(TaskConfig()), **kw)


def test_the_models_section_times_both_computed_models_and_refuses_an_empty_workload():
    import envs.transitions.learned as learned
    from benchmarks.models import run

    passes = learned._CHUNK_PAIRS
    out = run(experiments=1, n=4, repeats=1)
    assert out["pairs_per_call"] == 16
    assert out["quasi_static_pairs_per_s"] > 0 and out["learned_pairs_per_s"] > 0
    assert out["learned_over_quasi_static"] == pytest.approx(
        out["learned_pairs_per_s"] / out["quasi_static_pairs_per_s"], rel=1e-3, abs=1e-4)
    assert out["learned_passes_speedup"] == pytest.approx(
        out["learned_pairs_per_s"] / out["learned_one_pass_pairs_per_s"], rel=1e-3, abs=1e-3)
    assert learned._CHUNK_PAIRS == passes  # the one-pass setting is put back after its timing
    with pytest.raises(ValueError, match="experiments >= 1"):
        run(experiments=0)


def test_every_benchmark_run_records_its_host():
    """Figures compare only between runs on the same kind of machine: the run says which it was."""
    from benchmarks.host import SIMD_FLAGS, describe

    host = describe()
    assert host["cpus"] >= 1 and host["torch"] and host["python"]
    if host["simd"] is not None:  # Linux: /proc/cpuinfo's flags
        assert set(host["simd"]) == set(SIMD_FLAGS) and all(isinstance(v, bool) for v in host["simd"].values())
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipes"))
    import benchmark

    import pytest

    with pytest.raises(SystemExit):  # an unknown section is refused before any work, host or not
        benchmark.main(["--only", "nope"])


def test_the_episodes_section_times_both_ways_and_checks_they_agree():
    from benchmarks.episodes import run

    out = run(experiments=2, steps=3, repeats=1)
    assert out["episodes_per_call"] == 2 and out["same_results"] is True
    assert out["here_physics_steps"] == out["workers2_physics_steps"] > 0
    assert out["workers2_speedup"] == pytest.approx(
        out["workers2_episodes_per_s"] / out["here_episodes_per_s"], rel=1e-2, abs=1e-2)
    with pytest.raises(ValueError, match="experiments, steps and repeats must be >= 1"):
        run(steps=0)
