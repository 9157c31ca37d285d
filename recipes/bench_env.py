"""Physics env speed: PyBullet substeps/s, env steps/s, the share of a step spent outside PyBullet,
and ``ParallelEnv(2)`` against one env. Part of ``recipes/benchmark.py``."""

from __future__ import annotations

import time

import numpy as np
import torch


def _gait_policy(td):
    from envs import forward_cycle

    step = td["step_index"].reshape(-1)
    td["action"] = forward_cycle()[step % 4].reshape(*td.batch_size, 12)
    return td


def _make_env():
    from envs import LeggedRobotEnv

    return LeggedRobotEnv(target="fixed", max_steps=10_000)


def physics_substeps_per_s(seconds: float = 2.0) -> float:
    """Raw ``stepSimulation`` rate of one robot standing on the ground."""
    from envs.robot import LeggedRobot

    robot = LeggedRobot()
    robot.reset(np.zeros(12, dtype=np.int64))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            robot.client.stepSimulation()
        n += 100
    rate = n / (time.perf_counter() - t0)
    robot.close()
    return rate


def env_steps_per_s(steps: int = 100) -> tuple[float, float]:
    """(env steps/s of one LeggedRobotEnv, share of a step's time spent outside ``stepSimulation``)."""
    env = _make_env()
    env.rollout(4, _gait_policy)  # warm up
    robot = env.robot
    inner = {"t": 0.0}
    original = robot.client.stepSimulation

    def timed_step():
        t = time.perf_counter()
        original()
        inner["t"] += time.perf_counter() - t

    robot.client.stepSimulation = timed_step  # instance attribute: this benchmark's env only
    t0 = time.perf_counter()
    env.rollout(steps, _gait_policy, break_when_any_done=False)
    total = time.perf_counter() - t0
    env.close()
    return steps / total, 1.0 - inner["t"] / total


def parallel2_speedup(steps: int = 60, **parallel_kwargs) -> float:
    """Frames/s of ``ParallelEnv(2)`` over one env, both stepping the forward gait.

    TorchRL's ParallelEnv with shared buffers (its default) spin-polls its workers from the main
    process; on a 2-core machine that spinning takes one of the two cores. ``use_buffers=False``
    waits on pipes instead (``parallel2_speedup_pipes``)."""
    from torchrl.envs import ParallelEnv

    env = _make_env()
    env.rollout(2, _gait_policy)
    t0 = time.perf_counter()
    env.rollout(steps, _gait_policy, break_when_any_done=False)
    single = steps / (time.perf_counter() - t0)
    env.close()
    penv = ParallelEnv(2, _make_env, **parallel_kwargs)
    penv.rollout(2, _gait_policy)
    t0 = time.perf_counter()
    penv.rollout(steps, _gait_policy, break_when_any_done=False)
    parallel = 2 * steps / (time.perf_counter() - t0)
    penv.close()
    return parallel / single


def run() -> dict:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one env, one core: what a ParallelEnv worker gets
    try:
        steps_per_s, outside = env_steps_per_s()
        return {
            "physics_substeps_per_s": round(physics_substeps_per_s(), 1),
            "env_steps_per_s": round(steps_per_s, 2),
            "outside_pybullet_share": round(outside, 4),
            "parallel2_speedup": round(parallel2_speedup(), 3),
            "parallel2_speedup_pipes": round(parallel2_speedup(use_buffers=False), 3),
        }
    finally:
        torch.set_num_threads(threads)


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
