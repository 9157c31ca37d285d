"""The peers recipe (recipes/peers.py) and its library (qdsega_torch/baselines/peers.py): the GA's
encoding and budget, the open-loop controller, and a smoke run of both peers in full physics."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("gymnasium", reason='the gym extra: pip install -e ".[gym]"')

from envs import fastest_cycle, gait_sequence  # noqa: E402
from envs.task import TaskConfig  # noqa: E402
from qdsega_torch.baselines.peers import check_ga_budget, cycle_policy, decode_cycle  # noqa: E402
from recipe_helpers import run_in_process, run_recipe  # noqa: E402


def test_a_solution_decodes_to_a_cycle_of_genes():
    values = torch.tensor([0.0, 0.999, 1.0, 2.5, 3.999999] + [3.0] * 19, dtype=torch.float64)
    cycle = decode_cycle(values, 2)
    assert cycle.shape == (2, 12) and cycle.dtype == torch.int64
    assert cycle[0, :5].tolist() == [0, 0, 1, 2, 3] and cycle[1].tolist() == [3] * 12


def test_the_open_loop_controller_cycles_as_gait_sequence_does():
    act = cycle_policy(fastest_cycle())
    played = np.stack([act({"step_index": np.array([t])}) for t in range(10)])
    assert np.array_equal(played, gait_sequence("fastest", 10).numpy())


def test_the_ga_budget_is_split_and_checked_before_any_physics():
    assert check_ga_budget(16_000, (2, 3, 4, 5, 6), 16) == 3_200
    with pytest.raises(ValueError, match="give at least 16000 physics steps"):
        check_ga_budget(15_999, (2, 3, 4, 5, 6), 16)
    with pytest.raises(ValueError, match="popsize must be >= 2"):
        check_ga_budget(10_000, (2,), 1)
    with pytest.raises(ValueError, match="cycle_lengths must be positive"):
        check_ga_budget(10_000, (0, 2), 4)


@pytest.mark.parametrize("args, message", [
    (["--methods", "cma"], "choose from sb3-ppo, evotorch-ga"),
    (["--tasks", "walk"], "choose from fixed, moving"),
    (["--physics-steps", "100", "--methods", "sb3-ppo"], "must exceed its 100-step evaluation on the fixed target"),
    (["--physics-steps", "1000", "--methods", "sb3-ppo"], "must exceed its 1000-step evaluation on the moving target"),
    (["--physics-steps", "1000", "--tasks", "fixed"], "give at least 16000 physics steps"),
    (["--episodes", "0"], "--episodes must be >= 1"),
    (["--references", "moonwalk"], "unknown gait"),
])
def test_bad_options_are_one_line_before_any_work(args, message, tmp_path):
    proc = run_in_process("peers.py", *args, "--out", tmp_path / "run")
    assert proc.returncode == 1 and message in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_smoke_run_counts_each_peers_physics_steps_within_the_budget(tmp_path):
    pytest.importorskip("evotorch", reason='the peers extra: pip install -e ".[peers]"')
    out = tmp_path / "run"
    proc = run_recipe("peers.py", "--physics-steps", "500", "--cycle-lengths", "2", "--ga-popsize", "2",
                      "--ppo-n-steps", "64", "--episodes", "1", "--out", out)
    results = json.loads((out / "results.json").read_text())
    assert results["budget_physics_steps"] == 500 and results["tasks"]["fixed"]["model"] == "physics"
    assert results["task_config"]["sweep_deg"] == TaskConfig().sweep_deg  # the moving target's path, named
    assert [(r["task"], r["method"]) for r in results["results"]] == [
        ("fixed", "sb3-ppo"), ("fixed", "evotorch-ga"), ("moving", "sb3-ppo"), ("moving", "evotorch-ga")]
    ppo, ga, moving_ppo, moving_ga = results["results"]
    # PPO: 6 rollouts of 64 in the 400 steps left after its 100-step greedy episode
    assert (ppo["physics_steps_training"], ppo["physics_steps_evaluation"]) == (384, 100)
    assert ga["physics_steps"] <= 500 and ga["by_cycle_length"][0]["k"] == 2
    assert len(ga["by_cycle_length"][0]["cycle"]) == 2
    assert -40 < ppo["gain_units"] < 40 and -40 < ga["gain_units"] < 40
    # the moving target: scored on one evaluation episode each, within the same budget
    for r in (moving_ppo, moving_ga):
        assert r["physics_steps"] <= 500 and 0.0 <= r["ahead_pct"] <= 100.0 and r["max_gain"] >= 0.0
        assert r["evaluation"]["episodes"] == 1 and sum(r["evaluation"]["per_episode"][0]["counts"]) > 0
    # the open-loop GA has seed 0's one side (left), and its evaluation episode goes that way
    assert moving_ga["side"] == 1 and moving_ga["evaluation"]["per_episode"][0]["side"] == 1
    # the fastest gait closes 39.2 of the 40 units (it reaches the target in 98 steps)
    assert results["references"]["fastest"]["gain_units"] == pytest.approx(39.2, abs=0.05)
    assert "wrote" in proc.stdout and (out / "options.json").exists()


@pytest.mark.slow
def test_a_resumed_run_runs_only_the_units_left_and_ends_with_the_same_results(tmp_path):
    pytest.importorskip("evotorch", reason='the peers extra: pip install -e ".[peers]"')
    from qdsega_torch.runs.checkpoint import load_checkpoint, save_checkpoint
    from recipe_helpers import without_run

    out = tmp_path / "run"
    options = ["--tasks", "fixed", "--methods", "evotorch-ga", "--seeds", "2", "--physics-steps", "400",
               "--cycle-lengths", "2", "--ga-popsize", "2"]
    run_recipe("peers.py", *options, "--out", out)
    whole = without_run(out / "results.json")
    # stopped after its first unit: the checkpoint holds seed 0 only, and no results.json
    ckpt = out / "checkpoint.pt"
    header = json.loads(ckpt.read_bytes().partition(b"\n")[0])
    state = load_checkpoint(ckpt, config_fingerprint=None)
    save_checkpoint(ckpt, {**state, "results": state["results"][:1]}, config_fingerprint=header["config"])
    (out / "results.json").unlink()
    proc = run_recipe("peers.py", "--resume", out)
    assert "1 of 2 units done; 1 to run" in proc.stdout and "seed 0:" not in proc.stdout
    assert without_run(out / "results.json") == whole
    refused = run_in_process("peers.py", "--resume", out, "--physics-steps", "500")
    assert refused.returncode == 1 and "disagrees" in refused.stderr
