"""The Tables 1-2 measures on hand-made bearings and distances."""

import math

import pytest
import torch

from qdsega_torch.evaluation.measures import (
    EpisodeLog, alternating_sides, bearing_classes, episode_measures, max_gain_after, percentages,
    position_counts, summarize,
)
from qdsega_torch.stats.resampling import generations_to_reach, mean_ci, permutation_test


def test_bearing_classes_at_the_boundaries():
    b = torch.tensor([15.0001, 15.0, 0.0, -15.0, -15.0001, 170.0, -90.0])
    classes = bearing_classes(b).int().tolist()
    assert classes == [[1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 0, 1]]


def test_counts_percentages_and_validity_mask():
    b = torch.tensor([[20.0, 0.0, 0.0, -30.0], [5.0, 5.0, 5.0, 5.0]])
    valid = torch.tensor([[True, True, True, False], [True, True, False, False]])
    counts = position_counts(b, valid)
    assert counts.tolist() == [[1, 2, 0], [0, 2, 0]]
    pct = percentages(counts)
    assert pct[0].tolist() == pytest.approx([100 / 3, 200 / 3, 0.0]) and pct.sum(-1).tolist() == pytest.approx([100, 100])
    assert percentages(torch.zeros(3)).tolist() == [0.0, 0.0, 0.0]


def test_max_gain_after_the_target_starts_moving():
    d = torch.tensor([40.0, 39.0, 38.0, 36.0, 37.0, 35.5, 36.0])
    assert max_gain_after(d, 2).item() == pytest.approx(38.0 - 35.5)
    assert max_gain_after(torch.tensor([10.0, 11.0, 12.0]), 0).item() == 0.0  # never closer: 0
    valid = torch.tensor([True] * 5 + [False] * 2)
    assert max_gain_after(d, 2, valid).item() == pytest.approx(2.0)


def test_episode_measures_and_summary():
    steps = 6
    log = EpisodeLog(
        poses=torch.zeros(steps + 1, 3), targets=torch.zeros(steps + 1, 2),
        distances=torch.tensor([40.0, 39.0, 38.0, 37.0, 37.5, 36.0, 36.5]),
        bearings=torch.tensor([0.0, 0.0, 0.0, 20.0, -20.0, 0.0, 0.0]), rewards=torch.ones(steps), side=1,
    )
    m = episode_measures(log, hold_steps=2)
    assert m["counts"].tolist() == [1, 2, 1]  # steps 3..6: left, right, ahead, ahead
    assert m["max_gain"] == pytest.approx(2.0)
    s = summarize([m, m])
    assert (s["left"], s["ahead"], s["right"]) == (25.0, 50.0, 25.0) and s["episodes"] == 2
    with pytest.raises(ValueError):
        summarize([])
    assert alternating_sides(3) == [1, -1, 1]


def test_stats_helpers():
    gains = torch.tensor([[10.0, 39.0, 20.0], [1.0, 2.0, 3.0]])
    assert generations_to_reach(gains, 38.0) == [2, None]
    ci = mean_ci([1.0, 2.0, 3.0])
    assert ci["mean"] == 2.0 and ci["ci95"][0] < 2.0 < ci["ci95"][1]
    assert mean_ci([])["mean"] is None
    same = permutation_test([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], permutations=500)
    apart = permutation_test([1.0, 1.1, 0.9, 1.0, 1.05], [9.0, 9.1, 8.9, 9.0, 9.05], permutations=2000)
    assert same["p_value"] > 0.5 and apart["p_value"] < 0.05
    assert permutation_test([1.0], [2.0], seed=3) == permutation_test([1.0], [2.0], seed=3)


# --------------------------------------------------------------------------- distinct evaluation episodes
def test_evaluation_episodes_are_seeded_balanced_and_distinct():
    from qdsega_torch.evaluation.measures import EPISODE_YAW_DEG, evaluation_episodes

    eps = evaluation_episodes(6, seed=3, stream=1)
    assert [e.side for e in eps] == [1, -1, 1, -1, 1, -1]
    assert all(abs(e.start_yaw_deg) <= EPISODE_YAW_DEG for e in eps)
    assert len({e.start_yaw_deg for e in eps}) == 6
    assert eps == evaluation_episodes(6, seed=3, stream=1)  # the same generator, the same episodes
    assert eps != evaluation_episodes(6, seed=3, stream=2) and eps != evaluation_episodes(6, seed=4, stream=1)
    assert all(e.start_yaw_deg == 0.0 for e in evaluation_episodes(4, seed=3, yaw_deg=0.0))
    with pytest.raises(ValueError, match="episodes must be an int >= 1"):
        evaluation_episodes(0, seed=0)
    with pytest.raises(ValueError, match="yaw_deg"):
        evaluation_episodes(2, seed=0, yaw_deg=-1.0)


def test_summaries_count_distinct_episodes_and_a_start_yaw_makes_them_distinct():
    from envs import PostureModelEnv, QuasiStaticModel
    from qdsega_torch.evaluation.measures import evaluate_policy, evaluation_episodes
    from qdsega_torch.evaluation.references import reference_policy

    model = QuasiStaticModel()

    def factory(batch, start):
        return PostureModelEnv(batch, model=model, target="moving", reward="adjusted", start_posture=start.tolist(),
                               max_steps=30)

    start = torch.zeros(12, dtype=torch.int64)
    _, repeated, _, _ = evaluate_policy(reference_policy("straight"), start, physics_env=None, model_env_factory=factory,
                                        episodes=4, hold_steps=5)
    assert summarize(repeated)["episodes"] == 4 and summarize(repeated)["distinct_episodes"] == 2
    eps = evaluation_episodes(4, seed=0)
    _, varied, _, logs = evaluate_policy(reference_policy("straight"), start, physics_env=None,
                                         model_env_factory=factory, episodes=eps, hold_steps=5)
    assert summarize(varied)["distinct_episodes"] == 4
    for ep, log in zip(eps, logs):  # the model env starts each robot at its episode's yaw
        assert float(log.poses[0, 2]) == pytest.approx(math.radians(ep.start_yaw_deg), abs=1e-6)
        assert log.side == ep.side


@pytest.mark.slow
def test_the_physics_env_starts_at_the_start_yaw():
    from tensordict import TensorDict

    from envs import LeggedRobotEnv

    env = LeggedRobotEnv(target="moving", max_steps=3)
    straight = env.reset(TensorDict({"target_side": torch.tensor([1])}, []))
    turned = env.reset(TensorDict({"target_side": torch.tensor([1]), "start_yaw": torch.tensor([0.1])}, []))
    assert float(turned["pose"][2]) == pytest.approx(0.1, abs=0.01)
    # the target has not moved: turning the robot left puts it to the right (a smaller bearing)
    assert float(turned["target_bearing"]) < float(straight["target_bearing"]) - 5.0
    with pytest.raises(ValueError, match="start_yaw must be finite"):
        env.reset(TensorDict({"target_side": torch.tensor([1]), "start_yaw": torch.tensor([float("nan")])}, []))
    env.close()
