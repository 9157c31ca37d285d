"""Greedy physics episodes on every core [ours]: the in-context correction's and the final replays' physics.

A greedy episode is one controller (``population [n, 12]``, ``q_table [n, n]``) walked in full physics from
its start individual, to a side, the robot turned by a start yaw (:func:`physics_episode`).
Episodes are independent, and each starts from the env's canonical reset (``envs.robot.LeggedRobot.reset``:
its outcome depends on the posture and pose alone), so they can run in any process and any order::

    jobs [(population, q_table, start, side, yaw), ...]
        workers = 1:   this process, one env, in order
        workers = k:   k processes, one env each      --> [(gain, steps), ...] in the jobs' order,
                                                          the same bits either way (tests)

The pool is the transition measurement's kind (``envs.transitions.measurement.pool_context``: forkserver
where there is one; the workers end with the run, ``envs.transitions.lifeline``); it starts on first
need and :meth:`PhysicsEpisodes.close` ends it.
"""

from __future__ import annotations

import concurrent.futures as _cf
import os
import signal
from collections.abc import Sequence
from concurrent.futures.process import BrokenProcessPool

import torch

from envs import LeggedRobotEnv
from envs.robot import RobotConfig
from envs.transitions.lifeline import arm_worker, process_start_time
from envs.transitions.measurement import pool_context, unguarded_main_line
from envs.transitions.on_policy import steps_from_rollout

from .measures import rollout_physics
from .policy import qtable_policy

__all__ = ["EpisodeJob", "physics_episode", "PhysicsEpisodes"]

EpisodeJob = tuple  # (population [n, 12] int64, q_table [n, n], start: int, side: int, start_yaw_deg: float)
"""One greedy episode to run: the arguments of :func:`physics_episode` after its env."""


def physics_episode(env: LeggedRobotEnv, population: torch.Tensor, q_table: torch.Tensor, start: int,
                    side: int, start_yaw_deg: float = 0.0) -> tuple[float, dict]:
    """One greedy episode of a controller in ``env`` (its task) from individual ``start``, the robot turned
    by ``start_yaw_deg``: (gain ``d(0) - d(end)`` in paper units, its steps)."""
    config = env.task.config
    td = rollout_physics(env, qtable_policy(population, q_table, task=config), population[start], side,
                         start_yaw_deg=start_yaw_deg)
    gain = float(td[0]["target_distance"]) - float(td[-1]["next", "target_distance"])
    return gain, steps_from_rollout(td, reach_radius=config.reach_radius)


def _run_episode(env: LeggedRobotEnv, job: EpisodeJob) -> tuple[float, dict]:
    population, q_table, start, side, yaw = job
    return physics_episode(env, population, q_table, int(start), int(side), float(yaw))


_WORKER_ENV: LeggedRobotEnv | None = None


def _worker_init(task, robot_config: RobotConfig, max_steps: int, heading_frame: str, run_pid: int,
                 run_start_time: str | None) -> None:
    global _WORKER_ENV
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run decides when to stop (as the measurement workers)
    arm_worker(run_pid, run_start_time)
    torch.set_num_threads(1)  # one core a worker: the pool is the parallelism
    _WORKER_ENV = LeggedRobotEnv(task=task, robot_config=robot_config, max_steps=max_steps,
                                 heading_frame=heading_frame)


def _worker_episodes(jobs: list) -> list:
    assert _WORKER_ENV is not None, "episode worker was not initialised"
    return [_run_episode(_WORKER_ENV, job) for job in jobs]


class PhysicsEpisodes:
    """Runs greedy physics episodes of one task, in this process (``workers=1``) or in ``workers``
    processes with an env each (see the module's docstring). Use as a context manager or call
    :meth:`close`.

    Args:
        task: the episodes' task (an ``envs.task.Task``; the runner's own).
        robot_config: the robot (default ``RobotConfig()``).
        max_steps: steps an episode may take (the controllers' trial length).
        workers: processes (``>= 1``); more than the jobs of a call is no faster.
        heading_frame: the robot's (``envs.robot.LeggedRobot``'s) heading frame.
    """

    def __init__(self, task, robot_config: RobotConfig | None = None, *, max_steps: int, workers: int = 1,
                 heading_frame: str = "world"):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
        self.task, self.robot_config = task, robot_config or RobotConfig()
        self.max_steps, self.workers, self.heading_frame = int(max_steps), workers, heading_frame
        self._env: LeggedRobotEnv | None = None
        self._pool: _cf.ProcessPoolExecutor | None = None

    def run(self, jobs: Sequence[EpisodeJob]) -> list[tuple[float, dict]]:
        """``(gain, steps)`` of every job, in the jobs' order."""
        jobs = list(jobs)
        if self.workers == 1 or len(jobs) < 2:
            env = self._local_env()
            return [_run_episode(env, job) for job in jobs]
        pool = self._get_pool()
        # contiguous pieces, a few per worker: the episodes' lengths differ (a fall or the target reached ends one)
        pieces = min(len(jobs), 4 * self.workers)
        bounds = [round(i * len(jobs) / pieces) for i in range(pieces + 1)]
        try:
            futures = [pool.submit(_worker_episodes, jobs[a:b]) for a, b in zip(bounds, bounds[1:])]
            return [result for f in futures for result in f.result()]
        except BrokenProcessPool as exc:
            self._pool = None
            raise RuntimeError("a physics-episode worker process died; check that the script's top-level code "
                               "is under `if __name__ == \"__main__\":` (the workers re-run the main script), "
                               "or use workers=1") from exc

    def close(self) -> None:
        """End the pool and free the in-process env. Idempotent."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._env is not None:
            self._env.close()
            self._env = None

    def __enter__(self) -> "PhysicsEpisodes":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _local_env(self) -> LeggedRobotEnv:
        if self._env is None:
            self._env = LeggedRobotEnv(task=self.task, robot_config=self.robot_config, max_steps=self.max_steps,
                                       heading_frame=self.heading_frame)
        return self._env

    def _get_pool(self) -> _cf.ProcessPoolExecutor:
        if self._pool is None:
            where = unguarded_main_line()
            if where is not None:
                script, line = where
                raise RuntimeError(
                    f"PhysicsEpisodes(workers={self.workers}) starts worker processes, which re-run the main "
                    f"script {script}; the call at line {line} is not under `if __name__ == \"__main__\":`. "
                    "Put the script's top-level code under it, or use workers=1.")
            self._pool = _cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=pool_context(), initializer=_worker_init,
                initargs=(self.task, self.robot_config, self.max_steps, self.heading_frame, os.getpid(),
                          process_start_time(os.getpid())))
        return self._pool
