"""The peers recipe (recipes/peers.py) and its library (qdsega_torch/baselines/peers.py): the GA's
encoding and budget, the open-loop controller, and a smoke run of both peers in full physics."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("gymnasium", reason='the gym extra: pip install -e ".[gym]"')

from envs import fastest_cycle, gait_sequence  # noqa: E402
from qdsega_torch.baselines.peers import check_ga_budget, cycle_policy, decode_cycle  # noqa: E402
from recipe_helpers import run_recipe  # noqa: E402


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
    (["--physics-steps", "100", "--methods", "sb3-ppo"], "must exceed its 100-step evaluation"),
    (["--physics-steps", "1000"], "give at least 16000 physics steps"),
    (["--references", "moonwalk"], "unknown gait"),
])
def test_bad_options_are_one_line_before_any_work(args, message, tmp_path):
    proc = run_recipe("peers.py", *args, "--out", tmp_path / "run", check=False, timeout=120)
    assert proc.returncode == 1 and message in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_smoke_run_counts_each_peers_physics_steps_within_the_budget(tmp_path):
    pytest.importorskip("evotorch", reason='the peers extra: pip install -e ".[peers]"')
    out = tmp_path / "run"
    proc = run_recipe("peers.py", "--physics-steps", "400", "--cycle-lengths", "2", "--ga-popsize", "2",
                      "--ppo-n-steps", "64", "--out", out)
    results = json.loads((out / "results.json").read_text())
    assert results["budget_physics_steps"] == 400 and results["task"]["model"] == "physics"
    ppo, ga = results["results"]
    assert ppo["method"] == "sb3-ppo" and ga["method"] == "evotorch-ga"
    # PPO: 4 rollouts of 64 in the 300 steps left after its 100-step greedy episode
    assert (ppo["physics_steps_training"], ppo["physics_steps_evaluation"]) == (256, 100)
    assert ga["physics_steps"] <= 400 and ga["by_cycle_length"][0]["k"] == 2
    assert len(ga["by_cycle_length"][0]["cycle"]) == 2
    assert -40 < ppo["gain_units"] < 40 and -40 < ga["gain_units"] < 40
    # the fastest gait closes 39.2 of the 40 units (it reaches the target in 98 steps)
    assert results["references"]["fastest"]["gain_units"] == pytest.approx(39.2, abs=0.05)
    assert "wrote" in proc.stdout and (out / "options.json").exists()
