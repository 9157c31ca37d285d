"""The Gymnasium adapter (envs/gym.py): Gymnasium's checker, the documented spaces and seeding, the
same task as the TorchRL envs (same seed and actions -> same rewards and episode end), and
Stable-Baselines3's PPO learning on it."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

gymnasium = pytest.importorskip("gymnasium", reason='the gym extra: pip install -e ".[gym]"')
from gymnasium.utils.env_checker import check_env  # noqa: E402

import envs.gym  # noqa: E402  (registers qdsega/LeggedRobot-v0)
from envs import LeggedRobotEnv, PostureModelEnv, QuasiStaticModel, gait_sequence  # noqa: E402
from envs.gym import ENV_ID, OBSERVATION_KEYS, LeggedRobotGymEnv  # noqa: E402


def make(**kwargs):
    return gymnasium.make(ENV_ID, **kwargs)


def check_env_warnings(env) -> list[str]:
    """What ``check_env`` warns about ``env`` (it raises on every failure)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    return [str(w.message) for w in caught]


def assert_only_unbounded_warnings(messages):
    # positions and distances are unbounded, as the TorchRL specs say: the one warning allowed
    assert messages and all("infinity" in m for m in messages), messages


def test_check_env_passes_on_the_quasi_static_backend():
    env = make(target="moving", reward="adjusted", model="quasi-static")
    assert_only_unbounded_warnings(check_env_warnings(env))
    env.close()


def test_sb3s_own_checker_accepts_the_spaces():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker", reason='the gym extra')
    env = make(model="quasi-static")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


@pytest.mark.slow
def test_check_env_passes_in_physics_with_rendering():
    env = make(target="moving", reward="adjusted", render_mode="rgb_array")
    assert_only_unbounded_warnings(check_env_warnings(env))
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()


def test_make_passes_the_task_options_and_physics_is_the_default():
    env = make(target="moving", reward="adjusted", max_steps=7)
    inner = env.unwrapped
    assert isinstance(inner, LeggedRobotGymEnv) and inner.model == "physics"
    assert isinstance(inner.torchrl_env, LeggedRobotEnv)
    assert inner.task.target == "moving" and inner.task.reward == "adjusted"
    assert inner.observation_space["step_index"].high.item() == 7
    env.close()


def test_spaces_are_as_documented():
    env = make(model="quasi-static")
    assert env.action_space == gymnasium.spaces.MultiDiscrete([4] * 12)
    space = env.observation_space
    assert isinstance(space, gymnasium.spaces.Dict) and set(space.spaces) == set(OBSERVATION_KEYS)
    assert space["posture"] == gymnasium.spaces.MultiDiscrete([4] * 12)
    assert {k: space[k].shape for k in OBSERVATION_KEYS} == {
        "posture": (12,), "pose": (3,), "target_position": (2,), "target_distance": (1,),
        "target_bearing": (1,), "target_side": (1,), "stuck": (1,), "step_index": (1,)}
    obs, info = env.reset(seed=0)
    assert obs in space and info == {"model": "quasi-static"}
    assert obs["posture"].tolist() == [0] * 12 and obs["step_index"].item() == 0
    assert obs["target_distance"].item() == pytest.approx(40.0)  # the fixed target, 40 units ahead
    obs, reward, terminated, truncated, info = env.step(np.ones(12, dtype=np.int64))
    assert obs in space and obs["posture"].tolist() == [1] * 12 and obs["step_index"].item() == 1
    assert isinstance(reward, float) and (terminated, truncated) == (False, False)
    flat = gymnasium.wrappers.FlattenObservation(env)  # the flat Box option
    assert isinstance(flat.observation_space, gymnasium.spaces.Box)
    assert flat.reset(seed=0)[0] in flat.observation_space
    env.close()


def test_a_seeded_reset_draws_the_torchrl_envs_target_side():
    env = make(target="moving", model="quasi-static")
    sides = [int(env.reset(seed=seed)[0]["target_side"].item()) for seed in range(8)]
    expected = [int(PostureModelEnv(1, model=QuasiStaticModel(), target="moving", seed=seed).reset()["target_side"])
                for seed in range(8)]
    assert sides == expected and set(sides) == {-1, 1}
    again = [int(env.reset(seed=seed)[0]["target_side"].item()) for seed in range(8)]
    assert again == sides
    assert int(env.reset(options={"target_side": -1})[0]["target_side"].item()) == -1
    env.close()


def test_bad_options_name_the_allowed_values():
    with pytest.raises(ValueError, match="physics, quasi-static"):
        LeggedRobotGymEnv(model="pybullet")
    with pytest.raises(ValueError, match=r"reset\(seed=...\)"):
        LeggedRobotGymEnv(model="quasi-static", seed=0)
    with pytest.raises(ValueError, match="needs model='physics'"):
        LeggedRobotGymEnv(model="quasi-static", render_mode="rgb_array")
    env = LeggedRobotGymEnv(model="quasi-static", target="moving")
    with pytest.raises(ValueError, match="valid options: target_side, start_posture, start_yaw"):
        env.reset(options={"side": 1})
    with pytest.raises(ValueError, match="target_side must be"):
        env.reset(options={"target_side": 0})
    with pytest.raises(RuntimeError, match="reset"):
        LeggedRobotGymEnv(model="quasi-static").step(np.zeros(12, dtype=np.int64))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="gene"):
        env.step(np.full(12, 4))
    env.close()


def episode_actions(steps: int) -> torch.Tensor:
    """The forward gait with a seeded random posture every third step: bearings to both sides,
    stuck steps, the adjusted reward's every branch."""
    actions = gait_sequence("forward", steps).clone()
    rng = torch.Generator().manual_seed(0)
    actions[::3] = torch.randint(0, 4, actions[::3].shape, generator=rng)
    return actions


def gym_episode(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    observations, rewards, ends = [obs], [], []
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(action.numpy())
        observations.append(obs)
        rewards.append(reward)
        ends.append((terminated, truncated))
        if terminated or truncated:
            break
    return observations, rewards, ends


def torchrl_episode(env, actions):
    """The same episode by TorchRL's own rollout (no code shared with the adapter)."""
    feed = iter(actions)

    def policy(td):
        return td.set("action", next(feed).reshape(*td.batch_size, 12))

    return env.rollout(len(actions), policy, break_when_any_done=True)


def assert_same_episode(gym_env, torchrl_env, seed, actions):
    observations, rewards, ends = gym_episode(gym_env, seed, actions)
    rollout = torchrl_episode(torchrl_env, actions).reshape(-1)  # [T] (the model env's batch of 1 folded)
    assert len(rewards) == rollout.shape[0]
    assert rewards == rollout["next", "reward"].reshape(-1).tolist()  # float32 -> float: equal, not close
    assert [t for t, _ in ends] == rollout["next", "terminated"].reshape(-1).tolist()
    assert [t for _, t in ends] == rollout["next", "truncated"].reshape(-1).tolist()
    for key in OBSERVATION_KEYS:
        want = torch.cat([rollout[key][:1], rollout["next", key]]).reshape(len(observations), -1)
        got = np.stack([obs[key] for obs in observations])
        assert np.array_equal(got, want.numpy().astype(got.dtype)), key


@pytest.mark.parametrize("target, reward", [("moving", "adjusted"), ("fixed", "progress")])
def test_the_quasi_static_backend_is_the_model_envs_task(target, reward):
    actions = episode_actions(100)
    gym_env = make(target=target, reward=reward, model="quasi-static")
    for seed in (0, 5):  # both target sides for the moving target
        torchrl_env = PostureModelEnv(1, model=QuasiStaticModel(), target=target, reward=reward, seed=seed)
        assert_same_episode(gym_env, torchrl_env, seed, actions)
    gym_env.close()


@pytest.mark.slow
def test_the_physics_backend_is_the_physics_envs_task():
    actions = episode_actions(100)
    gym_env = make(target="moving", reward="adjusted")
    for seed in (0, 5):
        torchrl_env = LeggedRobotEnv(target="moving", reward="adjusted", seed=seed)
        assert_same_episode(gym_env, torchrl_env, seed, actions)
        torchrl_env.close()
    gym_env.close()


def mean_return(env, act, seeds) -> float:
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += reward
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


@pytest.fixture
def one_torch_thread():
    """SB3's small networks run fastest on one thread (two contend on a busy 2-core machine: twice as slow)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.slow
def test_sb3_ppo_learns_on_the_quasi_static_backend(one_torch_thread):
    """SB3's PPO, documented defaults but a rollout of 256 steps, 1,024 steps in all (about 15 s
    on a busy 2-core machine): its greedy return on the fixed target with the progress reward beats a seeded random
    policy's (which falls onto its belly, -100 a step, about -1,600 an episode)."""
    ppo_module = pytest.importorskip("stable_baselines3", reason='the gym extra: pip install -e ".[gym]"')
    env = make(target="fixed", reward="progress", model="quasi-static")
    seeds = (1000, 1001, 1002)
    env.action_space.seed(0)
    random_return = mean_return(env, lambda obs: env.action_space.sample(), seeds)
    model = ppo_module.PPO("MultiInputPolicy", env, seed=0, n_steps=256, batch_size=64, device="cpu")
    model.learn(total_timesteps=1024)
    ppo_return = mean_return(env, lambda obs: model.predict(obs, deterministic=True)[0], seeds)
    assert ppo_return > random_return + 100.0, (ppo_return, random_return)
    env.close()
