"""The peers' tables say what their JSON says: on made-up peer results beside the committed QDSEGA
runs, the winner named is the learner with the most Ahead (or gain), its test is the permutation
test of the values shown, and QDSEGA's per-experiment values are the ones its Tables 1-2 pool."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from qdsega_torch.reports.fragments import peers
from qdsega_torch.stats.resampling import mean_ci, permutation_test

ROOT = Path(__file__).resolve().parents[1]


def _committed(path: str) -> dict:
    return json.loads((ROOT / path).read_text())


def _peers(task: str, values: dict[str, list[float]]) -> dict:
    """A ``recipes/peers.py`` results.json of ``task``: per method, one result a seed."""
    results = []
    for method, per_seed in values.items():
        for seed, v in enumerate(per_seed):
            score = {"gain_units": v} if task == "fixed" else {"ahead_pct": v, "max_gain": v / 10}
            results.append({"task": task, "method": method, "seed": seed, "physics_steps": 20_000, **score})
    return {"budget_physics_steps": 20_000, "options": {"episodes": 10},
            "references": {"fastest": {"gain_units": 39.2, "physics_steps": 100}},
            "results": results,
            "run": {"unit_wall_s": [{"task": r["task"], "method": r["method"], "seed": r["seed"], "wall_s": 60.0}
                                    for r in results]}}


def _torchrl(ahead: list[float]) -> dict:
    return {"seeds": {str(i): {"env_steps": 19_968, "physics": {"episodes": 10, "ahead": a, "max_gain": 1.0}}
                      for i, a in enumerate(ahead)}}


def _torchrl_fixed(gains: list[float]) -> dict:
    return {"seeds": {str(i): {"env_steps": 19_712, "physics": {"gain_units": g, "steps": 100}}
                      for i, g in enumerate(gains)},
            "run": {"seeds": {str(i): {"seconds": {"total": 240.0}} for i in range(len(gains))}}}


def _moving_run(counts: list, correction_steps: int, model: str = "physics", misses: int = 500) -> dict:
    """A QDSEGA moving-target results.json, only the parts its cost reads: one configuration per
    ``counts`` entry (``[experiment][episode][L, A, R]``), each corrected in ``correction_steps``."""
    entries = [{"per_episode": {"physics": {"counts": c}}, "correction": {"physics_steps": correction_steps}}
               for c in counts]
    return {"model": model, "config": {"task": {"hold_steps": 5}},
            "run": {"transitions": {"misses": misses}},
            "configs": {"conventional": {"without_adjustment": entries[0]}},
            "extension": {"proposed/with_adjustment/target-aware": entries[1]}}


def test_the_moving_cost_counts_every_physics_step_of_the_run():
    full, cut = [60, 30, 5], [10, 5, 0]  # 95 counted steps after the 5-step hold; an episode ended at 20
    run = _moving_run([[[full, cut]], [[full], [full]]], correction_steps=300)
    assert peers.moving_physics_steps(run) == {
        "pairs": 500, "evaluation": (100 + 20) + 100 + 100, "correction": 2 * 300,
        "total": 500 + 320 + 600, "learners": 3}
    quasi = peers.moving_physics_steps(_moving_run([[[full]], [[full]]], 0, model="quasi-static"))
    assert quasi["pairs"] == 0 and quasi["total"] == 200  # a model measures nothing: the evaluation only


def test_the_moving_cost_of_the_main_job_is_its_pairs_evaluation_and_correction():
    run = _committed(peers.QDSEGA_MOVING)
    steps = peers.moving_physics_steps(run)
    configurations = 5
    assert steps["learners"] == configurations * run["config"]["experiments"]
    assert steps["evaluation"] == steps["learners"] * run["config"]["evaluation"]["episodes"] * 100
    assert steps["pairs"] == run["run"]["transitions"]["misses"] > 0
    assert f"= {steps['total']:,} for the run" in peers._moving_cost(run)


def test_torchrl_ppo_can_be_the_best_fixed_peer():
    text = peers.peers_fixed(_peers("fixed", {"sb3-ppo": [3.0, 4.0, 5.0, 4.0]}), _torchrl_fixed([30.0, 31.0, 29.0, 30.0]),
                             _committed(peers.QDSEGA_LEARNED), _committed(peers.QDSEGA_MEASURED))
    assert "the best peer is the TorchRL PPO (30.00 units)" in text


def test_qdsega_rows_say_how_each_run_drew_the_target_side():
    text = peers.peers_moving(_peers("moving", {"sb3-ppo": [1.0, 2.0, 1.5, 2.5]}), _torchrl([1.0, 1.0, 2.0, 2.0]),
                              _committed(peers.QDSEGA_MOVING), _committed(peers.QDSEGA_MOVING_16))
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| QDSEGA")}
    assert all("| per trial |" in r for n, r in rows.items() if "16 x 100" in n and "target-aware" not in n)
    assert all("| one per experiment |" in r for n, r in rows.items() if "main job" in n and "target-aware" not in n)


def test_qdsega_per_experiment_values_pool_to_its_table_entry():
    run = _committed(peers.QDSEGA_MOVING_16)
    entry = run["configs"]["proposed"]["with_adjustment"]
    ahead, gains = peers._per_experiment(entry)
    assert len(ahead) == run["config"]["experiments"]
    assert mean_ci(ahead)["mean"] == pytest.approx(entry["ahead"], abs=0.01)
    assert mean_ci(gains)["mean"] == pytest.approx(entry["max_gain"], abs=0.001)


@pytest.mark.parametrize("winner", ["sb3-ppo", "evotorch-ga"])
def test_the_moving_winner_is_the_learner_with_most_ahead_and_its_test_is_computed(winner):
    high, low = [90.0, 92.0, 91.0, 93.0], [40.0, 42.0, 41.0, 43.0]
    values = {"sb3-ppo": high if winner == "sb3-ppo" else low, "evotorch-ga": low if winner == "sb3-ppo" else high}
    text = peers.peers_moving(_peers("moving", values), _torchrl([50.0, 60.0, 55.0, 65.0]),
                              _committed(peers.QDSEGA_MOVING), _committed(peers.QDSEGA_MOVING_16))
    name = peers.PEER_NAMES[winner]
    assert f"Most Ahead: {name} (91.5 %), then TorchRL PPO (57.5 %)" in text
    p = permutation_test(high, [50.0, 60.0, 55.0, 65.0])["p_value"]
    assert f"+34.0 points, two-sample permutation test p = {p:.4f} (4 against 4 seeds or experiments)" in text
    assert "| 91.5 [" in text and "moving_target" not in text  # every row an interval; no path leaks


def test_a_qdsega_configuration_that_keeps_the_target_ahead_most_is_named():
    run = _committed(peers.QDSEGA_MOVING_16)
    text = peers.peers_moving(_peers("moving", {"sb3-ppo": [1.0, 2.0, 1.5, 2.5]}), _torchrl([1.0, 1.0, 2.0, 2.0]),
                              _committed(peers.QDSEGA_MOVING), run)
    best = text.split("Most Ahead: ")[1].split(" (")[0]
    assert best.startswith("QDSEGA ")


def test_the_fixed_winner_and_qdsega_cost_follow_the_counts():
    learned = _committed(peers.QDSEGA_LEARNED)
    text = peers.peers_fixed(_peers("fixed", {"sb3-ppo": [3.0, 4.0, 5.0, 4.0], "evotorch-ga": [15.0, 16.0, 17.0, 16.0]}),
                             _torchrl_fixed([1.0, 2.0, 3.0, 2.0]), learned, _committed(peers.QDSEGA_MEASURED))
    assert "the best peer is the EvoTorch GA, open-loop cycles k = 2..6 (16.00 units)" in text
    assert "| TorchRL PPO (`recipes/torchrl_ppo.py --target fixed --env physics`) | 4 | 19,812 a seed | 4.0 min" in text
    pairs = learned["run"]["transitions"]["pairs"]
    experiments = sum(m["experiments"] for m in learned["methods"].values())
    assert f"{pairs / experiments + peers.EVALUATION_STEPS:,.0f} physics steps an experiment" in text
    assert "| Stable-Baselines3 PPO | 4 | 20,000 a seed (budget 20,000) | 1.0 min a seed | 4.00 [" in text


def test_the_default_path_block_refuses_a_peers_run_on_another_path_and_names_the_posture_optimum():
    values = {"sb3-ppo": [20.0, 22.0, 21.0, 23.0], "evotorch-ga": [60.0, 70.0, 65.0, 75.0]}
    run_60 = _peers("moving", values) | {"task_config": {"sweep_deg": 60.0}}
    text = peers.peers_moving_sweep60(run_60, _committed(peers.QDSEGA_MOVING_60), _committed(peers.QDSEGA_MOVING_16_60))
    assert "TorchRL PPO (" not in text and "reference: posture-only optimum [ours]" in text
    assert text.split("Most Ahead: ")[1].startswith(peers.PEER_NAMES["evotorch-ga"])
    with pytest.raises(ValueError, match=r"sweep-60 path; its runs have sweeps \[45.0, 60.0\]"):
        peers.peers_moving_sweep60(_peers("moving", values), _committed(peers.QDSEGA_MOVING_60),
                                   _committed(peers.QDSEGA_MOVING_16_60))  # recorded no task: the sweep-45 default
