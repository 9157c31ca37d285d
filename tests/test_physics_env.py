"""LeggedRobotEnv: TorchRL compatibility, determinism and input errors (real PyBullet)."""

import pytest
import torch
from torchrl.envs import ParallelEnv, RewardSum, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

from envs import LeggedRobotEnv, RobotConfig, Task, forward_cycle


def gait_policy(td):
    step = int(td["step_index"].reshape(-1)[0])
    td["action"] = forward_cycle()[step % 4].expand(*td.batch_size, 12).clone()
    return td


def make_env(**kw):
    return LeggedRobotEnv(target="moving", reward="adjusted", max_steps=6, **kw)


def test_check_env_specs_and_keys():
    env = make_env(seed=0)
    check_env_specs(env)
    td = env.rollout(6, gait_policy)
    assert td.batch_size == (6,)
    for key in ("posture", "pose", "target_distance", "target_bearing", "stuck"):
        assert key in td.keys()
    assert td["next", "reward"].shape == (6, 1) and td["next", "reward"].dtype == torch.float32
    assert td["action"].dtype == torch.int64
    assert td["next", "truncated"][-1].item() and not td["next", "terminated"].any()
    assert td["target_distance"][0].item() == pytest.approx(40.0, abs=0.2)  # after the settle
    env.close()


def test_same_seed_same_trajectory():
    a = make_env(seed=3).rollout(6, gait_policy)
    b = make_env(seed=3).rollout(6, gait_policy)
    assert torch.equal(a["next", "pose"], b["next", "pose"])
    assert torch.equal(a["next", "reward"], b["next", "reward"])


def test_transforms_and_serial_env():
    env = TransformedEnv(SerialEnv(2, make_env), StepCounter())
    env.append_transform(RewardSum())
    td = env.rollout(4, gait_policy)
    assert td.batch_size == (2, 4)
    assert td["next", "step_count"][:, -1].squeeze(-1).tolist() == [4, 4]
    assert torch.allclose(td["next", "episode_reward"][:, -1], td["next", "reward"].sum(1))
    env.close()


@pytest.mark.slow
def test_parallel_env_matches_single():
    penv = ParallelEnv(2, make_env)
    td = penv.rollout(4, gait_policy)
    single = make_env().rollout(4, gait_policy)
    assert torch.allclose(td["next", "pose"][0], single["next", "pose"])
    penv.close()


def test_collector_runs():
    from torchrl.collectors import Collector

    env = make_env(seed=0)
    collector = Collector(env, policy=None, frames_per_batch=6, total_frames=12)
    batches = [b for b in collector]
    assert len(batches) == 2 and batches[0].numel() == 6
    collector.shutdown()


def test_bad_inputs_are_clear_and_env_stays_usable():
    env = make_env(seed=0)
    td = env.reset()
    td["action"] = torch.tensor([0] * 5 + [7] + [0] * 6)
    with pytest.raises(ValueError, match="leg 5 has gene 7"):
        env.step(td)
    td["action"] = torch.zeros(11, dtype=torch.int64)
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        env.step(td)
    td["action"] = forward_cycle()[0]
    out = env.step(td)
    assert out["next", "step_index"].item() == 1
    with pytest.raises(ValueError, match="fixed, moving"):
        LeggedRobotEnv(target="circle")
    with pytest.raises(ValueError, match="progress, adjusted"):
        LeggedRobotEnv(reward="dense")
    with pytest.raises(ValueError, match="max_steps"):
        LeggedRobotEnv(max_steps=0)
    with pytest.raises(ValueError, match="start_posture"):
        LeggedRobotEnv(start_posture=[0] * 3)
    task = Task.for_robot(RobotConfig(), target="moving", reward="adjusted")
    with pytest.raises(ValueError, match="pass either task or target, task_config, not both"):
        LeggedRobotEnv(task=task, target="moving", task_config=task.config)
    with pytest.raises(ValueError, match="task must be an envs.task.Task"):
        LeggedRobotEnv(task=task.config)
    env = LeggedRobotEnv(task=task)
    assert env.task is task and env.head_offset_m == RobotConfig().head_offset
    env.close()


def test_render_rgb_array():
    env = LeggedRobotEnv(render_mode="rgb_array")
    env.reset()
    frame = env.render(width=64, height=48)
    assert frame.shape == (48, 64, 3) and frame.dtype.name == "uint8" and frame.std() > 0
