"""``benchmarks.env``'s ParallelEnv configurations: public TorchRL arguments, same rollouts."""

from __future__ import annotations

import inspect

import pytest
import torch
from torchrl.envs import ParallelEnv

from benchmarks import env as bench


def test_fastest_parallel_uses_public_arguments_only():
    """"Supported" = ParallelEnv's public constructor arguments: fails if TorchRL drops or renames one."""
    public = {name for name in inspect.signature(ParallelEnv.__init__).parameters if not name.startswith("_")}
    for kwargs in (bench.DEFAULT_PARALLEL, bench.FASTEST_PARALLEL):
        assert set(kwargs) <= public, sorted(set(kwargs) - public)
    assert bench.FASTEST_PARALLEL["use_buffers"] is False  # the shared buffers' wait is the spin-poll


@pytest.mark.slow
def test_fastest_parallel_steps_like_the_default():
    rollouts = []
    for kwargs in (bench.DEFAULT_PARALLEL, bench.FASTEST_PARALLEL):
        env = ParallelEnv(2, bench._make_env, **kwargs)
        env.set_seed(0)
        rollouts.append(env.rollout(3, bench._gait_policy, break_when_any_done=False).to_dict())
        env.close()
    default, fastest = rollouts
    for key in ("pose", "posture", "target_distance"):
        torch.testing.assert_close(fastest["next"][key], default["next"][key], rtol=0, atol=0)
    assert not torch.equal(default["next"]["pose"][:, 0], default["next"]["pose"][:, -1])  # the robots moved
