"""``--backend ray``: sharding helpers, shard merging, and local vs Ray giving the same results."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from qdsega_torch.runs.distributed import (
    RAY_MISSING, merge_records, merge_states, ray_init, shard_experiments, slice_state, train_shard,
)
from qdsega_torch.runs.training_loop import history_entry
from proc_helpers import cmdline, descendants

ROOT = Path(__file__).resolve().parents[1]
RAY_REASON = "Ray is not installed (pip install .[ray])"
TINY = ["--experiments", "2", "--generations", "2", "--population", "6", "--trials", "60", "--episodes", "1"]
MECHANICS = ["--model", "quasi-static", "--correction-rounds", "0"]
"""Where the subject is local vs Ray, not the physics: train on the quasi-static model (no PyBullet
measurement) and skip the in-context correction (it runs in the driver after training, the same code under
either backend); the final physics evaluation still runs. The physics model under Ray (shards measuring
their own pairs) stays covered by the shard-killing test below."""


def test_shard_experiments_contiguous_balanced():
    assert shard_experiments(5, 2) == [[0, 1, 2], [3, 4]]
    assert shard_experiments(2, 8) == [[0], [1]]
    assert shard_experiments(100, 3) == [list(range(34)), list(range(34, 67)), list(range(67, 100))]
    assert shard_experiments(1, 1) == [[0]]
    with pytest.raises(ValueError):
        shard_experiments(0, 2)


def test_ray_init_without_ray_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail
    with pytest.raises(ImportError, match=r"pip install \.\[ray\]"):
        ray_init(None)
    assert "pip install .[ray]" in RAY_MISSING


@pytest.mark.slow
def test_shards_merge_to_the_batched_run():
    """Training experiments [0] and [1] apart and merging equals training [0, 1] together (no Ray needed)."""
    from qdsega_torch.ga.generation import GAConfig
    from qdsega_torch.qdsega import QDSEGAConfig
    from qdsega_torch.learning.qlearning import QLearningConfig

    cfg = QDSEGAConfig(ga=GAConfig(population_size=6), qlearning=QLearningConfig(trials=40),
                       target="moving", reward="adjusted", generations=2).to_dict()
    together = train_shard([0, 1], config=cfg, seed=3)
    apart = [train_shard([b], config=cfg, seed=3) for b in (0, 1)]
    for i, rec in enumerate(together["records"]):
        merged = merge_records([a["records"][i] for a in apart])
        entry, expected = history_entry(merged), history_entry(rec)
        entry.pop("pairs_measured"), expected.pop("pairs_measured")  # depends on what the cache held
        assert entry == expected
        assert torch.equal(merged.q_values, rec.q_values)
    state = merge_states([a["state"] for a in apart])
    assert torch.equal(state["population"], together["state"]["population"])
    assert torch.equal(state["q_table"], together["state"]["q_table"])
    assert state["experiment_ids"] == [0, 1]
    again = slice_state(state, [1])
    assert torch.equal(again["population"], apart[1]["state"]["population"])


def _run(out, *extra, recipe="moving_target.py", sizes=TINY):
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # always a fresh local instance
    cmd = [sys.executable, str(ROOT / "recipes" / recipe), "--preset", "smoke", *sizes,
           "--out", str(out), "--cache-dir", "", "--workers", "1", *extra]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900, env=env)
    assert proc.returncode == 0, f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return json.loads((Path(out) / "results.json").read_text())


@pytest.mark.slow
def test_ray_backend_gives_the_local_results(tmp_path, moving_mechanics_run):
    pytest.importorskip("ray", reason=RAY_REASON)
    local = json.loads((moving_mechanics_run / "results.json").read_text())
    # the recipe starts a local Ray instance (all cores) and shuts it down when it ends
    remote = _run(tmp_path / "ray", *MECHANICS, "--backend", "ray")  # MOVING_MECHANICS' options: the configs compare
    assert local["model"] == remote["model"] == "quasi-static"
    assert remote["run"]["backend"] == "ray"
    assert all(r for r in remote["run"]["ray"].values())  # every configuration trained on Ray
    local.pop("run"), remote.pop("run")
    assert remote == local


@pytest.mark.slow
def test_fixed_target_ray_backend_gives_the_local_results(tmp_path):
    pytest.importorskip("ray", reason=RAY_REASON)
    sizes = TINY[:-2]  # fixed_target has no --episodes
    local = _run(tmp_path / "local", *MECHANICS, recipe="fixed_target.py", sizes=sizes)
    remote = _run(tmp_path / "ray", *MECHANICS, "--backend", "ray", recipe="fixed_target.py", sizes=sizes)
    assert local["model"] == remote["model"] == "quasi-static"
    assert local["run"]["backend"] == "local" and remote["run"]["backend"] == "ray"
    assert all(remote["run"]["ray"].values())  # both methods trained on Ray
    local.pop("run"), remote.pop("run")
    assert remote == local
    assert len(local["methods"]["proposed"]["gain_curve"]) == 2


def _shard_processes(root: int) -> list[int]:
    """The pids of the Ray shard actors (``ray::ShardRunner`` in their command line) that the run ``root``
    started (its Ray instance's raylet is its child): another run's shards, a parallel test's, are not its."""
    return [pid for pid in descendants(root) if _is_shard(pid)]


def _is_shard(pid: int) -> bool:
    return cmdline(pid).startswith("ray::ShardRunner")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the Ray workers through /proc (Linux)")
def test_a_shard_killed_mid_run_costs_one_generation_and_the_results_are_the_local_ones(tmp_path):
    """SIGKILL to one shard's process after the first checkpointed generation: the driver rebuilds the
    shards from that checkpoint and reruns the lost generation only; results.json equals the local run's."""
    import signal
    import time

    pytest.importorskip("ray", reason=RAY_REASON)
    # measured in physics with no cache, so each generation takes seconds: the kill lands mid-run
    sizes = ["--experiments", "2", "--generations", "4", "--population", "6", "--trials", "60",
             "--model", "physics", "--correction-rounds", "0"]
    local = _run(tmp_path / "local", recipe="fixed_target.py", sizes=sizes)
    out = tmp_path / "ray"
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    cmd = [sys.executable, str(ROOT / "recipes" / "fixed_target.py"), "--preset", "smoke", *sizes, "--out", str(out),
           "--cache-dir", "", "--workers", "1", "--backend", "ray"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    killed, deadline = None, time.monotonic() + 600
    try:
        while killed is None and proc.poll() is None and time.monotonic() < deadline:
            shards = _shard_processes(proc.pid)
            if shards and (out / "checkpoint.pt").exists():  # generation 1 is saved
                killed = shards[0]
                os.kill(killed, signal.SIGKILL)
            time.sleep(0.05)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "the run ended before a shard could be killed"
    assert proc.returncode == 0, f"{stdout[-3000:]}\n{stderr[-3000:]}"
    remote = json.loads((out / "results.json").read_text())
    restarts = [r for calls in remote["run"]["ray"].values() for call in calls for r in call["restarts"]]
    assert len(restarts) == 1 and restarts[0]["generation"] >= 2  # one generation lost, not the configuration
    assert not _is_shard(killed)  # it stayed dead: Ray restarted the shard elsewhere
    local.pop("run"), remote.pop("run")
    assert remote == local


@pytest.mark.slow
def test_map_shards_keeps_order():
    ray = pytest.importorskip("ray", reason=RAY_REASON)
    from qdsega_torch.runs.distributed import map_shards, ray_shutdown

    ray_init(None, num_cpus=2)
    try:
        assert map_shards(lambda shard, k: k * sum(shard), [[1, 2], [3], [4, 5, 6]], k=1) == [3, 3, 15]
    finally:
        ray_shutdown()
        assert not ray.is_initialized()
