"""PostureModelEnv: specs, TorchRL compatibility, agreement with the model and the physics env."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import RewardSum, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel, forward_cycle
from envs.frames import compose


@pytest.fixture(scope="module")
def model():
    m = PostureTransitionModel(workers=1)
    yield m
    m.close()


def gait_policy(td):
    td["action"] = forward_cycle()[td["step_index"].reshape(-1) % 4].reshape(*td.batch_size, 12)
    return td


def test_specs_match_physics_env(model):
    env = PostureModelEnv(3, model=model, target="moving", reward="adjusted", max_steps=5)
    check_env_specs(env)
    phys = LeggedRobotEnv(target="moving", reward="adjusted", max_steps=5)
    assert set(env.observation_spec.keys()) == set(phys.observation_spec.keys())
    assert env.action_spec.shape == (3, 12) and phys.action_spec.shape == (12,)
    for key in env.observation_spec.keys():
        assert env.observation_spec[key].dtype == phys.observation_spec[key].dtype, key
    phys.close()


def test_step_composes_measured_deltas(model):
    env = PostureModelEnv(2, model=model, max_steps=4)
    td = env.rollout(4, gait_policy)
    cycle = forward_cycle()
    src = torch.cat([torch.zeros(1, 12, dtype=torch.int64), cycle[:3]])
    deltas = model(src, cycle)["delta"].double()
    pose = torch.zeros(3, dtype=torch.float64)
    for delta in deltas:
        pose = compose(pose, delta)
    assert torch.allclose(td["next", "pose"][0, -1].double(), pose, atol=1e-5)
    assert torch.equal(td["next", "pose"][0], td["next", "pose"][1])  # both robots walk the same
    assert td["next", "reward"].shape == (2, 4, 1)


def test_transforms_collector_and_partial_reset(model):
    from torchrl.collectors import Collector

    env = TransformedEnv(PostureModelEnv(4, model=model, target="moving", max_steps=3), StepCounter())
    env.append_transform(RewardSum())
    collector = Collector(env, policy=gait_policy, frames_per_batch=24, total_frames=24)
    batch = next(iter(collector))
    assert batch.numel() == 24 and (batch["next", "step_count"] <= 3).all()
    collector.shutdown()
    # explicit target sides on reset
    base = PostureModelEnv(2, model=model, target="moving")
    out = base.reset(TensorDict({"target_side": torch.tensor([[1], [-1]])}, [2]))
    assert out["target_side"].reshape(-1).tolist() == [1, -1]


def test_bad_action_names_the_leg(model):
    env = PostureModelEnv(2, model=model)
    td = env.reset()
    td["action"] = torch.zeros(2, 12, dtype=torch.int64)
    td["action"][1, 3] = 5
    with pytest.raises(ValueError, match="leg 3 has gene 5"):
        env.step(td)
    with pytest.raises(ValueError, match="batch_size"):
        PostureModelEnv(0, model=model)


@pytest.mark.slow
def test_model_env_tracks_physics_on_the_forward_gait(model):
    """The model env and the physics env agree on the canonical gait within the fidelity target."""
    phys = LeggedRobotEnv(max_steps=100).rollout(100, gait_policy)
    modl = PostureModelEnv(1, model=model, max_steps=100).rollout(100, gait_policy)
    p_end, m_end = phys["next", "pose"][-1].double(), modl["next", "pose"][0, -1].double()
    travelled = torch.linalg.vector_norm(p_end[:2]).item()
    assert torch.linalg.vector_norm(p_end[:2] - m_end[:2]).item() <= 0.10 * travelled
    assert abs(math.degrees((p_end[2] - m_end[2]).item())) <= 10.0


def test_the_task_given_as_one_value_is_the_task_of_the_keywords():
    from envs.task import Task, TaskConfig
    from envs.transitions.quasi_static import QuasiStaticModel

    quasi = QuasiStaticModel()
    task = Task.for_robot(quasi.config, target="moving", reward="adjusted", config=TaskConfig.for_moving_path("arc"))
    by_value = PostureModelEnv(2, model=quasi, task=task, max_steps=8, seed=1)
    by_keywords = PostureModelEnv(2, model=quasi, target="moving", reward="adjusted",
                                  task_config=TaskConfig.for_moving_path("arc"), max_steps=8, seed=1)
    assert by_value.task == by_keywords.task == task and by_value.task_config == task.config
    a, b = by_value.rollout(8, gait_policy), by_keywords.rollout(8, gait_policy)
    assert (a == b).all()
    with pytest.raises(ValueError, match="pass either task or reward, not both"):
        PostureModelEnv(1, model=quasi, task=task, reward="progress")
    with pytest.raises(ValueError, match="head_offset"):
        PostureModelEnv(1, model=quasi, task=Task(head_offset_m=quasi.config.head_offset + 0.01))
