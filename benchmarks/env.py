"""Physics env speed: PyBullet substeps/s, env steps/s, the share of a step spent outside PyBullet,
and ``ParallelEnv(2)`` against one env, in TorchRL's default configuration and in the fastest one
(``FASTEST_PARALLEL``). Part of ``recipes/benchmark.py``."""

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


# TorchRL's default: workers write into shared-memory buffers and raise a shared-memory done flag,
# which the main process waits for by spin-polling in Python (ParallelEnv._wait_for_workers in
# torchrl/envs/batched_envs.py): the waiting main process keeps a core busy.
DEFAULT_PARALLEL: dict = {}
# The fastest supported (public-argument) configuration measured on 2 cores: results come back
# through the pipes, and the main process waits for them in multiprocessing.connection.wait, asleep.
FASTEST_PARALLEL: dict = {"use_buffers": False}


def _rate(env, steps: int) -> float:
    t0 = time.perf_counter()
    env.rollout(steps, _gait_policy, break_when_any_done=False)
    return env.batch_size.numel() * steps / (time.perf_counter() - t0)


def parallel2_speedup(parallel_kwargs: dict, *, steps: int = 30, rounds: int = 3) -> dict:
    """``ParallelEnv(2, **parallel_kwargs)`` against one env in this process, both stepping the
    forward gait.

    Rollouts of the two alternate (single, parallel, single, ...) so that a change in the
    machine's load hits both; each parallel rollout is compared with the mean of the single ones
    beside it. Returns ``{"speedup": frames/s of the two over one (median over rounds),
    "main_cpu_share": CPU seconds of the main process per wall second in the parallel rollouts
    (median; a spin-polling main process shows about 1 on an idle machine), "single_steps_per_s":
    the one env's rate (median: how busy the machine was)}``."""
    from torchrl.envs import ParallelEnv

    single_env = _make_env()
    single_env.rollout(2, _gait_policy)
    penv = ParallelEnv(2, _make_env, **parallel_kwargs)
    penv.rollout(2, _gait_policy)
    singles, ratios, cpu_shares = [_rate(single_env, steps)], [], []
    for _ in range(rounds):
        c0, t0 = time.process_time(), time.perf_counter()
        penv.rollout(steps, _gait_policy, break_when_any_done=False)
        wall = time.perf_counter() - t0
        cpu_shares.append((time.process_time() - c0) / wall)
        singles.append(_rate(single_env, steps))
        ratios.append(2 * steps / wall / (0.5 * (singles[-2] + singles[-1])))
    penv.close()
    single_env.close()
    return {"speedup": round(float(np.median(ratios)), 3), "main_cpu_share": round(float(np.median(cpu_shares)), 3),
            "single_steps_per_s": round(float(np.median(singles)), 2)}


def run() -> dict:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one env, one core: what a ParallelEnv worker gets
    try:
        steps_per_s, outside = env_steps_per_s()
        return {
            "physics_substeps_per_s": round(physics_substeps_per_s(), 1),
            "env_steps_per_s": round(steps_per_s, 2),
            "outside_pybullet_share": round(outside, 4),
            **{f"parallel2_{k}": v for k, v in parallel2_speedup(DEFAULT_PARALLEL).items()},
            **{f"parallel2_{k}_fastest": v for k, v in parallel2_speedup(FASTEST_PARALLEL).items()},
            "parallel2_fastest_kwargs": FASTEST_PARALLEL,
        }
    finally:
        torch.set_num_threads(threads)


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
