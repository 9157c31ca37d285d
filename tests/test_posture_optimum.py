"""The posture-only optimum [ours] (a search over compositions of named gaits) and issue 26's path
criteria, on the quasi-static model (cheap; the physics numbers come from
``recipes/calibrate_target.py --posture-optimum``)."""

import dataclasses

import pytest
import torch
from tensordict import TensorDict

from envs import PostureModelEnv
from envs.gaits import GAITS, gait_sequence
from envs.task import TaskConfig
from envs.transitions.quasi_static import QuasiStaticModel
from qdsega_torch.evaluation.measures import (
    Episode, EpisodeLog, beyond_side_bin_share, episode_measures, evaluate_policy, evaluation_episodes, summarize,
)
from qdsega_torch.evaluation.references import (
    ORACLE_GAITS, POSTURE_OPTIMUM_K2S, POSTURE_OPTIMUM_KS, POSTURE_OPTIMUM_WALKS, PostureOptimumActor, best_candidate, evaluate_references, gait_composition,
    posture_only_optimum, posture_optimum_candidates, posture_optimum_policy, posture_optimum_summary,
)
from qdsega_torch.evaluation.target_paths import (
    CRITERIA, MAX_IDLE_AHEAD, MIN_IDLE_BEYOND, MIN_ORACLE_AHEAD, MIN_POSTURE_OPTIMUM_AHEAD, path_criteria,
)

CANONICAL = ("turn_left", "forward", "turn_right")  # the gaits the quasi-static model turns and walks with
STEPS = 60


@pytest.fixture(scope="module")
def quasi():
    return QuasiStaticModel()


def factory(quasi, task=None, steps=STEPS):
    return lambda batch, start: PostureModelEnv(batch, model=quasi, target="moving", reward="adjusted",
                                                start_posture=start.tolist(), max_steps=steps, task_config=task)


# ---------------------------------------------------------------- compositions and the actor
def test_a_composition_plays_each_gait_from_its_phase_0_and_cycles_the_last():
    seq = gait_composition([("spin_left", 6), ("fastest", None)], 20)
    assert torch.equal(seq[:6], gait_sequence("spin_left", 6))
    assert torch.equal(seq[6:], gait_sequence("fastest", 14))
    assert torch.equal(gait_composition([("spin_left", 0), ("fastest", None)], 9), gait_sequence("fastest", 9))
    with pytest.raises(ValueError, match="choose one of"):
        gait_composition([("nope", 3), ("fastest", None)], 5)
    with pytest.raises(ValueError, match="must be None"):
        gait_composition([("spin_left", 3), ("fastest", 4)], 5)
    with pytest.raises(ValueError, match="int >= 0"):
        gait_composition([("spin_left", -1), ("fastest", None)], 5)


def test_the_actor_replays_each_sides_sequence_whatever_else_it_sees():
    left = [["spin_left", 8], ["fastest", None]]
    right = [["spin_right", 4], ["fastest", 3], ["spin_right", 2], ["fastest", None]]
    policy = posture_optimum_policy({1: left, -1: right})
    steps = 30
    td = TensorDict({"target_side": torch.tensor([[1]] * steps + [[-1]] * steps),
                     "step_index": torch.arange(steps).repeat(2).reshape(-1, 1),
                     "target_bearing": torch.randn(2 * steps, 1) * 90,
                     "posture": torch.randint(0, 4, (2 * steps, 12))}, [2 * steps])
    action = policy(td)["action"]
    assert torch.equal(action[:steps], gait_composition(left, steps))
    assert torch.equal(action[steps:], gait_composition(right, steps))
    with pytest.raises(ValueError, match=r"no posture sequence for side\(s\) \[-1\]"):
        PostureOptimumActor({1: left})(torch.tensor([[-1]]), torch.tensor([[0]]))
    with pytest.raises(ValueError, match=r"side must be \+1 \(left\) or -1 \(right\)"):
        PostureOptimumActor({2: left})


def test_the_actor_replays_its_sequence_on_the_model_env(quasi):
    segments = [["turn_left", 12], ["forward", None]]
    env = factory(quasi)(2, torch.zeros(12, dtype=torch.int64))
    reset = env.reset(TensorDict({"target_side": torch.tensor([[1], [1]])}, [2]))
    td = env.rollout(STEPS, posture_optimum_policy({1: segments}), auto_reset=False, tensordict=reset)
    assert torch.equal(td["action"], gait_composition(segments, STEPS).expand(2, STEPS, 12))


# ---------------------------------------------------------------- the search space
def test_the_candidates_are_the_documented_search_space_in_its_order():
    one = posture_optimum_candidates(1)
    assert (POSTURE_OPTIMUM_KS, POSTURE_OPTIMUM_WALKS, POSTURE_OPTIMUM_K2S) == (tuple(range(0, 33, 4)), (8, 16, 24),
                                                                               (16, 24, 32))
    assert len(one) == 9 + 9 * 3 * 3 and [c["k"] for c in one[:9]] == list(POSTURE_OPTIMUM_KS)
    assert one[2] == {"name": "spin_left 8 + fastest", "k": 8, "walk": None, "k2": None,
                      "segments": [["spin_left", 8], ["fastest", None]]}
    assert one[9]["segments"] == [["spin_left", 0], ["fastest", 8], ["spin_left", 16], ["fastest", None]]
    assert [c["name"] for c in posture_optimum_candidates(1, walks=(), k2s=())] == [c["name"] for c in one[:9]]
    two = posture_optimum_candidates(-1, ks=(0, 4), walks=(8,), k2s=(2, 6))
    assert [c["name"] for c in two] == [
        "spin_right 0 + fastest", "spin_right 4 + fastest",
        "spin_right 0 + fastest 8 + spin_right 2 + fastest", "spin_right 0 + fastest 8 + spin_right 6 + fastest",
        "spin_right 4 + fastest 8 + spin_right 2 + fastest", "spin_right 4 + fastest 8 + spin_right 6 + fastest"]
    assert two[-1]["segments"] == [["spin_right", 4], ["fastest", 8], ["spin_right", 6], ["fastest", None]]
    assert ORACLE_GAITS == ("spin_left", "fastest", "spin_right")


@pytest.mark.parametrize("kwargs, message", [
    ({"side": 0}, r"side must be \+1 \(left\) or -1 \(right\), got 0"),
    ({"ks": ()}, "ks must hold at least one"),
    ({"ks": (4, -4)}, r"ks must be ints >= 0, got \[4, -4\]"),
    ({"ks": (4, 4)}, "must not repeat"),
    ({"walks": (0,), "k2s": (4,)}, r"walks must be ints >= 1"),
    ({"walks": (4,), "k2s": ()}, "walks and k2s go together"),
    ({"gaits": ("spin_left", "walk", "spin_right")}, r"gaits must be 3 names.*choose from \[.*'fastest'"),
])
def test_search_option_errors_name_the_allowed_values(kwargs, message):
    kwargs = {"side": 1, **kwargs}
    with pytest.raises(ValueError, match=message):
        posture_optimum_candidates(kwargs.pop("side"), **kwargs)


def test_the_best_candidate_is_the_most_ahead_then_the_largest_gain_then_the_first():
    rows = [{"ahead": 30.0, "max_gain": 5.0}, {"ahead": 40.0, "max_gain": 1.0}, {"ahead": 40.0, "max_gain": 2.0},
            {"ahead": 40.0, "max_gain": 2.0}, {"ahead": 39.9, "max_gain": 9.0}]
    assert best_candidate(rows) == 2
    assert best_candidate(rows[:2]) == 1 and best_candidate(rows[:1]) == 0
    with pytest.raises(ValueError, match="no candidates"):
        best_candidate([])


# ---------------------------------------------------------------- the search on a tiny case
def test_the_search_returns_the_argmax_over_every_recorded_candidate(quasi):
    episodes = evaluation_episodes(2, seed=3, side=1)
    kw = dict(ks=(0, 8, 16, 24, 32), walks=(8,), k2s=(8,), gaits=CANONICAL, episodes=episodes)
    result = posture_only_optimum(1, factory(quasi), **kw)
    names = [c["name"] for c in posture_optimum_candidates(1, ks=kw["ks"], walks=(8,), k2s=(8,), gaits=CANONICAL)]
    assert [c["name"] for c in result["candidates"]] == names  # every candidate, in the search order
    scores = [(c["ahead"], c["max_gain"]) for c in result["candidates"]]
    assert (result["best"]["ahead"], result["best"]["max_gain"]) == max(scores)
    assert result["best"] == result["candidates"][scores.index(max(scores))]
    assert result["k"] == result["best"]["k"] and result["side"] == 1 and result["hold_steps"] == 5
    assert result["episodes"] == [[1, ep.start_yaw_deg] for ep in episodes]
    assert len({s for s in scores}) > 2  # the spin length matters on this model: the search has something to choose
    assert result["best"]["ahead"] > result["candidates"][0]["ahead"]  # turning beats walking straight
    # each candidate's record is its own sequence's Tables measures
    best = result["best"]
    phys, model, _, _ = evaluate_policy(posture_optimum_policy({1: best["segments"]}), torch.zeros(12, dtype=torch.int64),
                                        physics_env=None, model_env_factory=factory(quasi), episodes=episodes,
                                        hold_steps=5)
    assert not phys and summarize(model)["ahead"] == best["ahead"] and summarize(model)["max_gain"] == best["max_gain"]
    assert sum(best["counts"]) == 2 * (STEPS - 5) and best["episodes"] == 2
    # deterministic; the other side turns the other way (the same start yaws, so not its mirror image)
    assert posture_only_optimum(1, factory(quasi), **kw) == result
    right = posture_only_optimum(-1, factory(quasi), **{**kw, "episodes": evaluation_episodes(2, seed=3, side=-1)})
    assert right["best"]["name"].startswith("turn_right") and right["best"]["ahead"] > right["candidates"][0]["ahead"]
    pooled = posture_optimum_summary([result, right])
    assert pooled["k"] == {"left": result["k"], "right": right["k"]} and pooled["episodes"] == 4
    assert pooled["ahead"] == pytest.approx((result["best"]["ahead"] + right["best"]["ahead"]) / 2, abs=0.01)


def test_the_search_refuses_episodes_of_the_other_side(quasi):
    with pytest.raises(ValueError, match=r"all to side \+1"):
        posture_only_optimum(1, factory(quasi), ks=(0,), walks=(), k2s=(), episodes=[Episode(-1, 0.0)])


# ---------------------------------------------------------------- beyond the side bins (eq. 6)
def test_the_share_beyond_the_side_bins_counts_the_measured_steps_past_45_deg():
    bearings = torch.tensor([0.0, 60.0, 10.0, 46.0, -46.0, 45.0, -45.0, 90.0], dtype=torch.float64)
    n = bearings.shape[0]
    log = EpisodeLog(poses=torch.zeros(n, 3), targets=torch.zeros(n, 2), distances=torch.zeros(n),
                     bearings=bearings, rewards=torch.zeros(n - 1), side=1)
    m = episode_measures(log, hold_steps=1)  # measured: bearings[2:] (60 deg at step 1 is before)
    assert m["beyond"] == 3 and int(m["counts"].sum()) == 6
    assert beyond_side_bin_share([m, m]) == 50.0
    assert "beyond" not in summarize([m])  # the Tables' summaries are unchanged


def test_a_stationary_robot_sees_the_target_beyond_45_deg_only_where_the_sweep_passes_it(quasi):
    shares = {}
    for sweep in (30.0, 60.0):
        task = dataclasses.replace(TaskConfig(), sweep_deg=sweep)
        out = evaluate_references(physics_env=None, model_env_factory=factory(quasi, task, steps=100), episodes=2,
                                  hold_steps=task.hold_steps, names=("stationary",), side_bin_share=True)
        shares[sweep] = out["stationary"]["model"]["beyond_side_bin"]
    assert shares[30.0] == 0.0
    # 0.5 units/step along a 40-unit radius: past 45 deg after 5 + 62.8 steps, so steps 68..100 of 6..100
    assert shares[60.0] == pytest.approx(100 * 33 / 95, abs=1.1)


# ---------------------------------------------------------------- the path criteria
def row(stationary_beyond=30.0, stationary_ahead=20.0, straight_ahead=20.0, optimum_ahead=70.0, oracle_ahead=90.0):
    return {"physics": {"stationary": {"ahead": stationary_ahead, "beyond_side_bin": stationary_beyond},
                        "straight": {"ahead": straight_ahead}, "posture_optimum": {"ahead": optimum_ahead},
                        "oracle": {"ahead": oracle_ahead}}}


def test_the_criteria_are_the_issues_thresholds():
    assert (MIN_IDLE_BEYOND, MAX_IDLE_AHEAD, MIN_POSTURE_OPTIMUM_AHEAD, MIN_ORACLE_AHEAD) == (25.0, 35.0, 60.0, 80.0)
    out = path_criteria(row())
    assert list(out) == [c[0] for c in CRITERIA] + ["all"] and out["all"] is True
    assert out["posture_optimum_ahead"] == {"controller": "posture_optimum", "measure": "ahead", "value": 70.0,
                                            "op": ">=", "threshold": 60.0, "pass": True, "source": "issue 26"}


@pytest.mark.parametrize("field, name, at, past", [
    ("stationary_beyond", "stationary_beyond_side_bin", 25.0, 24.99),
    ("stationary_ahead", "stationary_ahead", 35.0, 35.01),
    ("straight_ahead", "straight_ahead", 35.0, 35.01),
    ("optimum_ahead", "posture_optimum_ahead", 60.0, 59.99),
    ("oracle_ahead", "oracle_ahead", 80.0, 79.99),
])
def test_each_criterion_passes_at_its_threshold_and_fails_past_it(field, name, at, past):
    assert path_criteria(row(**{field: at}))[name]["pass"] is True and path_criteria(row(**{field: at}))["all"] is True
    failed = path_criteria(row(**{field: past}))
    assert failed[name]["pass"] is False and failed["all"] is False
    assert [n for n, c in failed.items() if n != "all" and not c["pass"]] == [name]


def test_an_unmeasured_criterion_is_none_and_a_failure_still_fails():
    r = row()
    del r["physics"]["posture_optimum"]
    out = path_criteria(r)
    assert out["posture_optimum_ahead"]["value"] is None and out["posture_optimum_ahead"]["pass"] is None
    assert out["all"] is None
    r["physics"]["oracle"]["ahead"] = 10.0
    assert path_criteria(r)["all"] is False
    assert path_criteria({"model": row()["physics"]}, where="model")["all"] is True
    assert set(GAITS) >= set(CANONICAL)


def test_the_recipes_step_lists_name_what_they_allow():
    import argparse
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "recipes" / "calibrate_target.py"
    spec = importlib.util.spec_from_file_location("calibrate_target_recipe", path)
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    assert recipe.step_list("--ks", 0)("0,4, 8") == (0, 4, 8) and recipe.step_list("--walks", 1)("") == ()
    for text in ("1,-2", "a"):
        with pytest.raises(argparse.ArgumentTypeError, match="--ks must be comma-separated ints >= 0"):
            recipe.step_list("--ks", 0)(text)
    with pytest.raises(argparse.ArgumentTypeError, match="--k2s must be comma-separated ints >= 1"):
        recipe.step_list("--k2s", 1)("0")
