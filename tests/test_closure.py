"""The closure of a finished run's final controllers (``recipes/close_controllers.py``,
:mod:`qdsega_torch.evaluation.closure`): a tiny fit trains, a quasi-static model with another slip stands
in for physics (measuring and replaying), so a closed controller's model gain must equal its replay."""

from __future__ import annotations

import json

import pytest
import torch

from envs.task import Task
from qdsega_torch.evaluation.closure import close_fixed_target_run, replay_summary
from qdsega_torch.learning.qlearning import greedy_trial
from qdsega_torch.runs.checkpoint import load_checkpoint
from recipe_helpers import load_recipe
from synthetic_models import stand_in_truth, tiny_fit


def stand_in_replay(truth, steps: int = 15):
    """The fixed target's greedy trial on the stand-in truth's tables: its "physics" replay."""
    task = Task.for_robot(truth.config, target="fixed", reward="progress")

    def replay(population, q_table):
        from envs.posture import start_individual

        tables = truth.table(population)
        start = start_individual(population, torch.zeros(12, dtype=torch.int64))
        return greedy_trial(q_table, tables["delta"], tables["stuck"], tables["fallen"], start, steps=steps,
                            task=task).gain.double().tolist()
    return replay


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A small fixed-target run on the tiny fit, its physics replay real (results.json and checkpoint)."""
    from qdsega_torch.runs import configuration

    out = tmp_path_factory.mktemp("closure") / "run"
    run_model = tiny_fit()
    monkey = pytest.MonkeyPatch()
    monkey.setattr(configuration, "make_transition_model", lambda kind, **kw: run_model)
    try:
        load_recipe("fixed_target").main(["--preset", "smoke", "--model", "learned", "--experiments", "3",
                                          "--generations", "2", "--population", "6", "--trials", "20",
                                          "--correction-rounds", "0", "--out", str(out)])
    finally:
        monkey.undo()
    return json.loads((out / "results.json").read_text()), load_checkpoint(out / "checkpoint.pt",
                                                                           config_fingerprint=None)


def test_a_closed_controllers_model_gain_is_its_gain_on_the_truth(finished_run):
    results, state = finished_run
    truth = stand_in_truth()
    report = close_fixed_target_run(results, state, model=tiny_fit(), truth=truth, rounds=8,
                                    replay=stand_in_replay(truth, steps=results["config"]["qdsega"]["conventional"]
                                                           ["qlearning"]["steps"]))
    closed = [n == 0 for r in report["methods"].values() for n in r["closure"]["open_pairs"]]
    assert sum(closed) >= 3, closed  # most close in 8 rounds: the equality below is checked on them
    for method, r in report["methods"].items():
        assert r["experiments"] == 3 and r["model_gain_before"] == results["methods"][method]["final_model_gain"]
        assert r["physics_gain_before"] == results["methods"][method]["final_physics_gain"]
        assert r["first_measure"]["physics_pairs"] >= 1 and 1 <= len(r["closure"]["rounds"]) <= 8
        for b, open_pairs in enumerate(r["closure"]["open_pairs"]):
            if open_pairs == 0:  # closed: every pair its path takes is measured, so the model is the truth there
                assert r["model_gain"][b] == pytest.approx(r["physics_gain"][b], abs=1e-3)
        assert r["physics_change"]["n"] == 3 and "p_value" in r["physics_change"]["test"]
        assert r["replay"]["ratio"] == replay_summary(r["physics_gain"], r["model_gain"])["ratio"]


def test_the_closure_refuses_another_model_and_an_actively_measured_run(finished_run):
    results, state = finished_run
    from envs.transitions.overlay import MeasuredOverlay
    from envs.transitions.learned_training import pairs_from_model
    from synthetic_models import random_pairs

    truth = stand_in_truth()
    other = MeasuredOverlay(tiny_fit(), pairs_from_model(truth, *random_pairs(3, 9)))
    with pytest.raises(ValueError, match="pass the weights it ran on"):
        close_fixed_target_run(results, state, model=other, truth=truth, rounds=2)
    active = {**state, "configs": {m: {**p, "active": {"config": {"every": 1}}} for m, p in state["configs"].items()}}
    with pytest.raises(ValueError, match="close it in the run"):
        close_fixed_target_run(results, active, model=tiny_fit(), truth=truth, rounds=2)


def test_replay_summary_leaves_out_controllers_without_model_gain():
    s = replay_summary([9.0, 5.0, 1.0], [10.0, 10.0, 0.0])
    assert s["ratio"] == [0.9, 0.5, None] and s["lowest"] == 0.5 and s["mean_ci"]["n"] == 2
    assert replay_summary([1.0], [0.0]) == {"ratio": [None]}


def test_the_recipe_needs_a_finished_runs_folder(tmp_path):
    recipe = load_recipe("close_controllers")
    with pytest.raises(SystemExit, match="no results.json"):
        recipe.main(["--run", str(tmp_path)])
    with pytest.raises(SystemExit, match="--rounds must be >= 1"):
        recipe.main(["--run", str(tmp_path), "--rounds", "0"])
