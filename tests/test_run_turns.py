"""The turn ratio of a moving-target run's final controllers (``recipes/controller_turns.py``,
:mod:`qdsega_torch.evaluation.run_turns`): real physics episodes of a tiny run's controllers, each step beside
the training model's motion for the same pair."""

from __future__ import annotations

import dataclasses
import math

import pytest

from envs.task import default_task
from qdsega_torch.evaluation.run_turns import frame_comparison, net_yaw_ratio, run_turns
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.learning.qlearning import QLearningConfig
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
from recipe_helpers import load_recipe
from synthetic_models import tiny_fit

NAME = "conventional/with_adjustment"


def tiny_moving_run(model):
    """A 2-experiment moving-target run's results.json and checkpoint state, as the recipe writes them."""
    cfg = QDSEGAConfig(ga=GAConfig(population_size=6), qlearning=QLearningConfig(trials=20, steps=15), generations=1,
                       target="moving", reward="adjusted", target_side="per-experiment")
    task = default_task("moving")
    runner = QDSEGA(cfg, model, experiments=2, seed=3, task_config=task)
    runner.step(evolve=False)
    results = {"config": {"task": dataclasses.asdict(task), "qdsega": {NAME: cfg.to_dict()}},
               "run": {"transitions": {"digest": model.digest}}, "configs": {}, "references": {}}
    return results, {"configs": {NAME: {"qdsega": runner.state_dict()}}}


def test_each_step_is_set_beside_the_training_models_motion_and_the_ratio_sums_them():
    model = tiny_fit()
    results, state = tiny_moving_run(model)
    report = run_turns(results, state, model=model)
    r = report["configs"][NAME]
    sides = QDSEGAConfig.from_dict(results["config"]["qdsega"][NAME]).experiment_sides([0, 1])
    assert [(e["experiment"], e["side"]) for e in r["episodes"]] == [(0, sides[0]), (1, sides[1])]  # one side each
    assert r["table"]["all"]["steps"] == sum(e["steps"] for e in r["episodes"]) >= 2
    for e in r["episodes"]:
        assert math.isfinite(e["yaw_physics_deg"]) and math.isfinite(e["yaw_model_deg"])
    assert r["turn_ratio"] == r["table"]["all"]["turn_ratio"] and r["net_yaw_ratio"] == net_yaw_ratio(r["episodes"])
    assert report["model"]["digest"] == model.digest


def test_it_refuses_another_model_a_fixed_target_run_and_an_active_run_without_its_truth():
    model = tiny_fit()
    results, state = tiny_moving_run(model)
    with pytest.raises(ValueError, match="pass the weights it ran on"):
        run_turns({**results, "run": {"transitions": {"digest": "0" * 16}}}, state, model=model)
    with pytest.raises(ValueError, match="not a moving-target run"):
        run_turns({k: v for k, v in results.items() if k != "references"}, state, model=model)
    active = {"configs": {NAME: {**state["configs"][NAME], "active": {"config": {"every": 1}}}}}
    with pytest.raises(ValueError, match="pass the physics truth"):
        run_turns(results, active, model=model)


def test_the_recipe_needs_a_finished_runs_folder(tmp_path):
    with pytest.raises(SystemExit, match="no results.json"):
        load_recipe("controller_turns").main(["--run", str(tmp_path)])


def test_the_net_yaw_ratio_follows_the_heading_not_the_rocking():
    episodes = [{"yaw_physics_deg": 10.0, "yaw_model_deg": 60.0}, {"yaw_physics_deg": -30.0, "yaw_model_deg": -40.0}]
    assert net_yaw_ratio(episodes) == pytest.approx((10.0 + 30.0) / 100.0)
    assert net_yaw_ratio([{"yaw_physics_deg": 5.0, "yaw_model_deg": -20.0}]) == pytest.approx(-0.25)  # turned the other way
    assert net_yaw_ratio([{"yaw_physics_deg": 5.0, "yaw_model_deg": 0.5}]) is None


def test_the_body_frame_walks_the_same_episodes_and_an_unknown_frame_is_refused():
    model = tiny_fit()
    results, state = tiny_moving_run(model)
    world = run_turns(results, state, model=model)
    body = run_turns(results, state, model=model, heading_frame="body")
    assert world["heading_frame"] == "world" and body["heading_frame"] == "body"
    keys = [(e["experiment"], e["side"]) for e in world["configs"][NAME]["episodes"]]
    assert keys == [(e["experiment"], e["side"]) for e in body["configs"][NAME]["episodes"]]
    with pytest.raises(ValueError, match="heading_frame must be one of"):
        run_turns(results, state, model=model, heading_frame="sim")
    with pytest.raises(SystemExit, match="--heading-frame must be one of"):
        load_recipe("controller_turns").main(["--run", "x", "--heading-frame", "sim"])


def _report(frame, yaws):
    """A run_turns-shaped report of one configuration whose episodes have the given (physics, model) net yaws."""
    episodes = [{"experiment": i, "side": 1, "yaw_physics_deg": p, "yaw_model_deg": m} for i, (p, m) in enumerate(yaws)]
    return {"model": {"kind": "learned", "digest": "d"}, "heading_frame": frame,
            "configs": {NAME: {"episodes": episodes, "net_yaw_ratio": net_yaw_ratio(episodes), "turn_ratio": 0.5,
                               "table": {"all": {"forward_ratio": 0.9}}}}}


def test_frame_comparison_pairs_each_episode_with_its_twin_and_tests_the_net_yaw_ratio():
    world = _report("world", [(10.0, 50.0), (-8.0, -40.0), (12.0, 60.0), (-9.0, -45.0), (11.0, 55.0), (10.0, 50.0)])
    body = _report("body", [(40.0, 50.0), (-30.0, -40.0), (50.0, 60.0), (-36.0, -45.0), (45.0, 55.0), (41.0, 50.0)])
    c = frame_comparison(world, body)["configs"][NAME]
    assert c["episodes"] == 6 and c["world"]["net_yaw_ratio"] == pytest.approx(0.2)
    d = c["net_yaw_ratio_difference"]
    assert d["difference"] == pytest.approx(c["body"]["net_yaw_ratio"] - 0.2, abs=1e-4) and d["difference"] > 0.5
    assert d["ci"][0] > 0.5 and d["p_value"] == pytest.approx(2 / 64, abs=1e-4) and d["verdict"] == "holds"
    same = frame_comparison(world, {**world, "heading_frame": "body"})["configs"][NAME]["net_yaw_ratio_difference"]
    assert same["difference"] == 0 and same["verdict"] != "holds"
    with pytest.raises(ValueError, match="a world-frame and a body-frame report"):
        frame_comparison(body, world)
    shuffled = _report("body", [(40.0, 50.0)] * 6)
    shuffled["configs"][NAME]["episodes"][0]["side"] = -1
    with pytest.raises(ValueError, match="episodes differ"):
        frame_comparison(world, shuffled)
