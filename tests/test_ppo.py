"""Unit tests of ``qdsega_torch.baselines.ppo``: features, the per-leg policy, exact resume, greedy evaluation."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import MultiCategorical
from torchrl.envs import ExplorationType, RewardSum, StepCounter, TransformedEnv, set_exploration_type
from torchrl.envs.custom.pendulum import PendulumEnv
from torchrl.envs.utils import RandomPolicy

from qdsega_torch.baselines.ppo import (
    LOGGED_LOSSES, PerLegCategorical, TaskFeatures, capture_rollout, greedy_batch_episodes, make_actor_critic,
    mean_of, ppo_epochs, restore_rollout, with_task_features,
)

GENES = MultiCategorical(nvec=[4] * 12, shape=(12,), dtype=torch.int64)


# ============================================================================ TaskFeatures
def _task_td(batch: int) -> TensorDict:
    g = torch.Generator().manual_seed(0)
    return TensorDict({
        "posture": torch.randint(0, 4, (batch, 12), generator=g),
        "target_distance": torch.tensor([[40.0], [20.0], [0.0]][:batch]),
        "target_bearing": torch.tensor([[90.0], [0.0], [-30.0]][:batch]),
        "step_index": torch.tensor([[0], [5], [10]][:batch]),
    }, batch_size=[batch])


def test_task_features_layout():
    td = _task_td(3)
    x = TaskFeatures(max_steps=10).features(td)
    assert x.shape == (3, TaskFeatures.SIZE) == (3, 52) and x.dtype == torch.float32
    onehot = x[:, :48].reshape(3, 12, 4)
    assert torch.equal(onehot.argmax(-1), td["posture"]) and torch.equal(onehot.sum(-1), torch.ones(3, 12))
    torch.testing.assert_close(x[:, 48], torch.tensor([1.0, 0.5, 0.0]))
    torch.testing.assert_close(x[:, 49], torch.tensor([1.0, 0.0, -0.5]), atol=1e-6, rtol=0)  # sin
    torch.testing.assert_close(x[:, 50], torch.tensor([0.0, 1.0, math.sqrt(3) / 2]), atol=1e-6, rtol=0)  # cos
    torch.testing.assert_close(x[:, 51], torch.tensor([0.0, 0.5, 1.0]))


def test_task_features_refuses_bad_max_steps():
    with pytest.raises(ValueError, match="max_steps"):
        TaskFeatures(max_steps=0)


# ============================================================================ policy
def test_per_leg_categorical_sums_over_legs():
    logits = torch.randn(5, 12, 4, generator=torch.Generator().manual_seed(1))
    dist = PerLegCategorical(logits)
    sample = dist.sample()
    assert sample.shape == (5, 12) and sample.dtype == torch.int64
    per_leg = torch.distributions.Categorical(logits=logits)
    torch.testing.assert_close(dist.log_prob(sample), per_leg.log_prob(sample).sum(-1))
    torch.testing.assert_close(dist.entropy(), per_leg.entropy().sum(-1))
    assert torch.equal(dist.deterministic_sample, logits.argmax(-1))
    uniform = PerLegCategorical(torch.zeros(2, 12, 4))
    torch.testing.assert_close(uniform.entropy(), torch.full((2,), 12 * math.log(4)))


def test_actor_critic_shapes_and_mode():
    torch.manual_seed(0)
    actor, critic = make_actor_critic(GENES, hidden=16)
    td = TensorDict({"observation": torch.randn(3, TaskFeatures.SIZE)}, batch_size=[3])
    out = actor(td.clone())
    assert out["logits"].shape == (3, 12, 4)
    assert out["action"].dtype == torch.int64 and out["action"].shape == (3, 12) and GENES.is_in(out["action"][0])
    assert out["action_log_prob"].shape == (3,)
    # small last-layer gain: the initial policy is near-uniform
    assert PerLegCategorical(out["logits"]).entropy().min() > 0.99 * 12 * math.log(4)
    assert critic(td.clone())["state_value"].shape == (3, 1)
    with set_exploration_type(ExplorationType.MODE):
        assert torch.equal(actor(td.clone())["action"], out["logits"].argmax(-1))
    with pytest.raises(ValueError, match="hidden"):
        make_actor_critic(GENES, hidden=0)


# ============================================================================ the update
def _update(seed: int):
    from torchrl.objectives import ClipPPOLoss

    torch.manual_seed(seed)
    actor, critic = make_actor_critic(GENES, hidden=8)
    with torch.no_grad():  # as a collector's batch
        batch = actor(TensorDict({"observation": torch.randn(4, 4, TaskFeatures.SIZE)}, batch_size=[4, 4]))
    batch["advantage"] = torch.randn(4, 4, 1)
    batch["value_target"] = torch.randn(4, 4, 1)
    loss = ClipPPOLoss(actor, critic, entropy_coeff=0.01)
    steps = []
    optim = torch.optim.SGD(loss.parameters(), lr=0.1)
    optim.register_step_post_hook(lambda *_: steps.append(1))
    before = [p.detach().clone() for p in loss.parameters()]
    means = ppo_epochs(batch, loss, optim, epochs=2, minibatch_size=5, max_grad_norm=0.5)
    moved = any(not torch.equal(a, b) for a, b in zip(before, loss.parameters()))
    return means, len(steps), moved


def test_ppo_epochs_steps_and_means():
    means, steps, moved = _update(0)
    assert steps == 2 * 4 and moved  # 16 samples in minibatches of 5: 4 per epoch
    assert list(means) == [*LOGGED_LOSSES, "grad_norm"] and all(isinstance(v, float) for v in means.values())
    assert means["grad_norm"] > 0 and 0.0 <= means["clip_fraction"] <= 1.0
    assert _update(0)[0] == means and _update(1)[0] != means  # its randomness is torch's seeded global RNG


# ============================================================================ exact resume
def _pendulum(seed: int) -> TransformedEnv:
    # stateless like PostureModelEnv, episodes of 5 steps: batches of 8 span resets (drawn from env.rng)
    env = TransformedEnv(PendulumEnv(seed=seed), StepCounter(max_steps=5))
    env.append_transform(RewardSum())
    return env


def _collector(env, total_frames: int) -> Collector:
    return Collector(env, RandomPolicy(env.action_spec), frames_per_batch=8, total_frames=total_frames)


def _without_ids(batch: TensorDictBase) -> TensorDictBase:
    return batch.exclude("collector")  # trajectory ids are numbered per collector


def test_torchrl_private_carrier_exists():
    """Breaks on a TorchRL release that renames or retypes ``Collector._carrier`` (read by
    ``qdsega_torch.baselines.ppo._carrier``, the one place that touches it)."""
    collector = _collector(_pendulum(0), 8)
    assert isinstance(getattr(collector, "_carrier", None), TensorDictBase)
    assert "episode_reward" in collector._carrier.keys()  # the transforms' accumulators live in it
    collector.shutdown()


def test_capture_restore_continues_exactly():
    torch.manual_seed(0)
    env = _pendulum(1)
    full = [_without_ids(b) for b in _collector(env, 24)]

    torch.manual_seed(0)
    env = _pendulum(1)
    first = _collector(env, 8)
    assert torch.equal(_without_ids(next(iter(first)))["th"], full[0]["th"])
    state = capture_rollout(first, env_generator=env.base_env.rng)
    first.shutdown()

    def resumed(restore: bool) -> list[TensorDictBase]:
        torch.manual_seed(123)  # another process: other RNG states, another env seed
        env = _pendulum(99)
        collector = _collector(env, 16)
        if restore:
            restore_rollout(state, collector, env_generator=env.base_env.rng)
        return [_without_ids(b) for b in collector]

    rest = resumed(True)
    for got, want in zip(rest, full[1:]):
        assert (got == want).all()
    assert not (resumed(False)[0] == full[1]).all()  # without the restore it differs


def test_restore_refuses_mismatched_parts():
    state = capture_rollout(None)
    assert state["carrier"] is None and state["env_rng"] is None and state["torch_rng"].dtype == torch.uint8
    with pytest.raises(ValueError, match="env_generator"):
        restore_rollout(state, env_generator=torch.Generator())
    restore_rollout(state)  # torch RNG only: fine


# ============================================================================ greedy evaluation
class _StraightModel:
    """A transition model stand-in: every step moves the robot 1 cm forward (no PyBullet)."""

    def __init__(self):
        from envs.robot import RobotConfig

        self.config = RobotConfig()

    def __call__(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        batch = src.shape[:-1]
        delta = torch.zeros(*batch, 3)
        delta[..., 0] = 0.01
        flags = torch.zeros(batch, dtype=torch.bool)
        return TensorDict({"delta": delta, "stuck": flags, "fallen": flags, "belly_contact": flags}, batch_size=batch)


def _model_env(batch: int, max_steps: int):
    from envs import PostureModelEnv

    env = PostureModelEnv(batch, model=_StraightModel(), target="moving", max_steps=max_steps, seed=3)
    return with_task_features(env, max_steps=max_steps)


def test_greedy_batch_episodes_cuts_rows_at_their_end():
    torch.manual_seed(0)
    actor, _ = make_actor_critic(GENES, hidden=8)
    exact = greedy_batch_episodes(_model_env(4, 6), actor, max_steps=6, hold_steps=2)
    # rolled past the episodes' end (the env resets): each row is cut at its first done
    longer = greedy_batch_episodes(_model_env(4, 6), actor, max_steps=9, hold_steps=2)
    assert exact == longer and exact["episodes"] == 4
    assert abs(exact["left"] + exact["ahead"] + exact["right"] - 100.0) < 0.05


# ============================================================================ seeds
def test_mean_of_nested_results():
    assert mean_of([{"a": 1, "b": {"c": 2.0, "d": None}}, {"a": 2, "b": {"c": 4.0, "d": 1}}]) == {
        "a": 1.5, "b": {"c": 3.0, "d": None}}
    assert mean_of([{"flag": True}, {"flag": False}]) == {"flag": None}
