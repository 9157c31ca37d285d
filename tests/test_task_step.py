"""One task step everywhere: PostureModelEnv and QDSEGA's greedy trial, rolled on the same
transition tables, walk the same trajectory and earn the same rewards."""

import pytest
import torch

from envs import PostureModelEnv, RobotConfig
from envs.task import Task, TaskConfig, task_step
from qdsega_torch.learning.qlearning import greedy_trial

N = 6


class TableModel:
    """A stand-in for PostureTransitionModel: ``n`` postures with a hand-made transition table."""

    def __init__(self, population, delta, belly, fallen):
        self.config = RobotConfig()
        self.population, self.delta, self.belly, self.fallen = population, delta, belly, fallen

    def index(self, genes):
        match = (genes[:, None, :] == self.population[None]).all(-1)  # [B, n]
        assert bool(match.any(-1).all()), "a posture outside the population was commanded"
        return match.to(torch.int64).argmax(-1)

    def __call__(self, src, dst):
        s, a = self.index(src), self.index(dst)
        return {"delta": self.delta[s, a], "belly_contact": self.belly[s, a], "fallen": self.fallen[s, a]}


def tables(seed):
    g = torch.Generator().manual_seed(seed)
    unit = TaskConfig().unit_m
    delta = torch.empty(N, N, 3)
    delta[..., 0] = (torch.randn(N, N, generator=g) * 0.3 + 0.5) * unit
    delta[..., 1] = torch.randn(N, N, generator=g) * 0.3 * unit
    delta[..., 2] = torch.randn(N, N, generator=g) * 0.15
    belly = torch.rand(N, N, generator=g) < 0.1
    population = torch.stack([torch.full((12,), i % 4) for i in range(4)] + [
        torch.tensor([0, 1] * 6), torch.tensor([2, 3] * 6)])
    return population, delta, belly, torch.zeros(N, N, dtype=torch.bool)


@pytest.mark.parametrize("target, reward, side", [("fixed", "progress", 1), ("moving", "adjusted", 1),
                                                  ("moving", "adjusted", -1)])
def test_model_env_and_greedy_trial_agree(target, reward, side):
    population, delta, belly, fallen = tables(seed=3 if side > 0 else 4)
    model = TableModel(population, delta, belly, fallen)
    q = torch.randn(1, N, N, generator=torch.Generator().manual_seed(7))
    start = 2
    steps = 60
    head = model.config.head_offset
    greedy = greedy_trial(q, delta[None], (belly | fallen)[None], fallen[None], torch.tensor([start]), steps=steps,
                          task=Task(target=target, reward=reward, head_offset_m=head), side=side)

    env = PostureModelEnv(1, model=model, target=target, reward=reward, max_steps=steps,
                          start_posture=tuple(population[start].tolist()))

    def policy(td):
        s = model.index(td["posture"])
        td["action"] = population[q[0, s].argmax(-1)]
        return td

    from tensordict import TensorDict

    td = env.reset(TensorDict({"target_side": torch.tensor([[side]])}, [1]))
    roll = env.rollout(steps, policy, auto_reset=False, tensordict=td)
    taken = int(greedy.steps_taken[0])
    assert roll.shape[-1] == taken  # the same step ends the episode
    env_actions = model.index(roll["action"][0])
    assert env_actions.tolist() == greedy.actions[0, :taken].tolist()
    torch.testing.assert_close(roll["next", "pose"][0].double(), greedy.poses[0, 1 : taken + 1],
                               rtol=0, atol=1e-5)
    torch.testing.assert_close(roll["next", "reward"][0, :, 0].double(), greedy.rewards[0, :taken],
                               rtol=1e-4, atol=2e-3)
    torch.testing.assert_close(roll["next", "target_distance"][0, :, 0].double(), greedy.distances[0, 1 : taken + 1],
                               rtol=0, atol=1e-4)
    assert bool(roll["next", "terminated"][0, -1]) == bool(greedy.terminated[0])
    assert taken > 5


def test_task_step_composes_or_takes_the_pose_after():
    cfg = TaskConfig()
    pose = torch.tensor([[0.1, 0.2, 0.3]], dtype=torch.float64)
    delta = torch.tensor([[0.02, -0.01, 0.1]], dtype=torch.float64)
    target = torch.tensor([[0.5, 0.3]], dtype=torch.float64)
    no = torch.zeros(1, dtype=torch.bool)
    moved = task_step(pose, target, torch.tensor([20.0]), no, no, delta=delta, task=Task(reward="adjusted", config=cfg,
                      head_offset_m=0.1))
    after = task_step(moved.pose, target, torch.tensor([20.0]), no, no, task=Task(reward="adjusted", config=cfg,
                      head_offset_m=0.1))
    assert torch.equal(moved.pose, after.pose) and torch.equal(moved.reward, after.reward)
    assert moved.pose.dtype == moved.distance.dtype == moved.reward.dtype == torch.float64
    assert moved.terminated.dtype == torch.bool and moved.distance.shape == (1,)
    with pytest.raises(ValueError, match="progress, adjusted"):
        task_step(pose, target, torch.tensor([20.0]), no, no, task=Task(reward="shaped", config=cfg, head_offset_m=0.1))
