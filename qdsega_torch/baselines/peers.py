"""Peers of QDSEGA on its two tasks, each given a budget of full-physics steps: Stable-Baselines3's
PPO on the Gymnasium env, and an EvoTorch GA over open-loop posture cycles.

Both act on :mod:`envs.gym`'s ``qdsega/LeggedRobot-v0`` in full physics (``model="physics"``) on
one of :data:`TASKS`, and both are scored by the task's measure:

- ``"fixed"``: the fixed target with the progress reward (Fig. 2's task), scored by
  :func:`episode_gain`, the distance closed toward the target in one episode of at most 100 steps
  (paper units; 40 = the fastest gait found);
- ``"moving"``: the moving target with the adjusted reward (Tables 1-2's task), scored by
  :func:`moving_target_score` on evaluation episodes that training never saw: the target's bearing
  Left / Ahead / Right % after it starts to move and the max gain, as
  :mod:`qdsega_torch.evaluation.measures` scores QDSEGA's controllers.

Their cost is counted, not assumed: every env step goes through a :class:`PhysicsStepCounter`,
training and evaluation alike. Our code is only the
adapter, this glue and the budget: the learners are the libraries' own, at their documented
defaults unless an argument below says otherwise (each such argument is stated in the results).

Needs the ``gym`` extra (gymnasium, stable-baselines3) and, for the GA, ``evotorch``.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Sequence

import gymnasium
import numpy as np
import torch

from envs.gym import ENV_ID
from envs.posture import NUM_GENE_VALUES, NUM_LEGS
from envs.task import experiment_side

TASKS = {"fixed": {"target": "fixed", "reward": "progress"}, "moving": {"target": "moving", "reward": "adjusted"}}
"""The tasks the peers are trained and scored on (the keyword options of ``gymnasium.make``): Fig. 2's
and Tables 1-2's, each with the reward the paper proposes for it."""
TASK = TASKS["fixed"]
"""The fixed-target task (the default of every function here)."""
EVALUATION_EPISODES = 10
"""Moving-target evaluation episodes per controller (as ``recipes/torchrl_ppo.py``'s ``--episodes``)."""
CYCLE_LENGTHS = (2, 3, 4, 5, 6)
"""The GA's default cycle lengths k (postures per open-loop cycle)."""


class PhysicsStepCounter(gymnasium.Wrapper):
    """An env that counts the steps taken through it (``.steps``): the one currency of the
    comparison. A reset's settle is not a step (as in QDSEGA's cost: steps and measured pairs)."""

    def __init__(self, env):
        super().__init__(env)
        self.steps = 0

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


def physics_env(max_steps: int = 100, task: str = "fixed") -> PhysicsStepCounter:
    """``qdsega/LeggedRobot-v0`` in full physics on ``TASKS[task]``, its steps counted."""
    if task not in TASKS:
        raise ValueError(f"task {task!r} is unknown; choose from {', '.join(TASKS)}")
    return PhysicsStepCounter(gymnasium.make(ENV_ID, model="physics", max_steps=max_steps, **TASKS[task]))


def episode_gain(env, act: Callable[[dict], np.ndarray], *, seed: int = 0) -> float:
    """One episode of ``act`` (observation -> 12 genes) from ``env.reset(seed=seed)``: the gain
    ``d(0) - d(end)`` toward the target (paper units), as Fig. 2's physics replay measures it."""
    obs, _ = env.reset(seed=seed)
    start = float(obs["target_distance"][0])
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(act(obs))
        done = terminated or truncated
    return start - float(obs["target_distance"][0])


def episode_log(env, act: Callable[[dict], np.ndarray], *, seed: int, side: int | None = None,
                start_yaw_deg: float = 0.0):
    """One episode of ``act`` from ``env.reset(seed=seed)`` with the target's ``side`` (+1 left, -1
    right; ``None``: the env's seeded draw) and the robot turned by ``start_yaw_deg``, as the
    :class:`~qdsega_torch.evaluation.measures.EpisodeLog` that the QDSEGA evaluation scores."""
    from qdsega_torch.evaluation.measures import EpisodeLog

    options = {"start_yaw": math.radians(start_yaw_deg)}
    if side is not None:
        options["target_side"] = side
    obs, _ = env.reset(seed=seed, options=options)
    trace, rewards, done = [obs], [], False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(act(obs))
        trace.append(obs)
        rewards.append(reward)
        done = terminated or truncated
    column = lambda key: torch.tensor(np.stack([o[key] for o in trace]), dtype=torch.float64)  # noqa: E731
    return EpisodeLog(poses=column("pose"), targets=column("target_position"),
                      distances=column("target_distance").reshape(-1), bearings=column("target_bearing").reshape(-1),
                      rewards=torch.tensor(rewards, dtype=torch.float64), side=int(trace[0]["target_side"][0]))


def moving_target_score(env, act: Callable[[dict], np.ndarray], episodes, *, seed: int) -> dict:
    """``act`` on the moving-target ``episodes`` (a list of
    :class:`~qdsega_torch.evaluation.measures.Episode`: side and start yaw), scored as QDSEGA's
    controllers are: :func:`~qdsega_torch.evaluation.measures.summarize` of the episodes' measures
    (``Left`` / ``Ahead`` / ``Right`` %, ``max_gain`` mean, ...) and each episode's ``counts`` and
    ``max_gain`` (``"episodes"``)."""
    from qdsega_torch.evaluation.measures import episode_measures, summarize

    hold = env.unwrapped.task.config.hold_steps
    measures = [episode_measures(episode_log(env, act, seed=seed, side=e.side, start_yaw_deg=e.start_yaw_deg), hold)
                for e in episodes]
    return {**summarize(measures),
            "per_episode": [{"side": e.side, "start_yaw_deg": e.start_yaw_deg, "counts": m["counts"].tolist(),
                             "max_gain": round(m["max_gain"], 4)} for e, m in zip(episodes, measures)]}


def _moving_episodes(seed: int, count: int, side: int | None):
    """The evaluation episodes of one seed: stream ``PEERS_STREAM`` (no QDSEGA evaluation reads it),
    both sides alternating (``side=None``) or all to ``side``."""
    from qdsega_torch.evaluation.measures import evaluation_episodes

    return evaluation_episodes(count, seed=seed, stream=PEERS_STREAM, side=side)


PEERS_STREAM = 7_000_003
"""The evaluation episodes' stream of :func:`~qdsega_torch.evaluation.measures.evaluation_episodes` [ours]:
apart from the experiments' streams (``0 .. B-1``) and the correction's (negative)."""


def cycle_policy(cycle: torch.Tensor) -> Callable[[dict], np.ndarray]:
    """The open-loop controller of a ``[k, 12]`` posture cycle: posture ``t mod k`` at step ``t``
    (as :func:`envs.gaits.gait_sequence` cycles a gait)."""
    postures = cycle.numpy()
    return lambda obs: postures[int(obs["step_index"][0]) % len(postures)]


def decode_cycle(values: torch.Tensor, k: int) -> torch.Tensor:
    """A GA solution (``12 k`` reals in ``[0, 4)``) as a ``[k, 12]`` cycle of genes (each value floored)."""
    return values.detach().floor().clamp(0, NUM_GENE_VALUES - 1).to(torch.int64).reshape(k, NUM_LEGS)


def evaluation_steps(task: str, max_steps: int = 100, episodes: int = EVALUATION_EPISODES) -> int:
    """The physics steps a peer's final evaluation may take, reserved out of its budget first: one
    episode on the fixed target (physics is deterministic from the start posture), ``episodes`` on
    the moving one."""
    return max_steps if task == "fixed" else episodes * max_steps


def _score(task: str, env, act, *, seed: int, episodes: int, side: int | None) -> dict:
    """The task's measure of ``act``: ``{"gain_units"}`` (fixed), or the moving-target summary with
    ``ahead_pct`` and ``max_gain`` on the seed's evaluation episodes (moving)."""
    if task == "fixed":
        return {"gain_units": round(episode_gain(env, act, seed=seed), 4)}
    score = moving_target_score(env, act, _moving_episodes(seed, episodes, side), seed=seed)
    return {"ahead_pct": score["ahead"], "max_gain": score["max_gain"], "evaluation": score}


def train_sb3_ppo(physics_steps: int, seed: int, *, task: str = "fixed", episodes: int = EVALUATION_EPISODES,
                  n_steps: int = 2048, batch_size: int = 64, max_steps: int = 100) -> dict:
    """SB3's ``PPO("MultiInputPolicy")`` trained in full physics on ``TASKS[task]``, then its greedy
    (deterministic) controller scored (:func:`_score`), all within ``physics_steps`` env steps.

    The evaluation's steps (:func:`evaluation_steps`) come out of the budget first; PPO trains for
    whole rollouts of ``n_steps`` in the rest (SB3 always finishes a rollout, so ``total_timesteps``
    is rounded down to a multiple of it). ``n_steps`` and ``batch_size`` are SB3's defaults (2048,
    64), each cut to the budget when it is smaller. On the moving target the policy sees the
    target (its bearing, distance and side are in the observation) and trains on both sides (the
    env's seeded draw per episode), so it is scored on both, alternating.
    """
    from stable_baselines3 import PPO

    reserved = evaluation_steps(task, max_steps, episodes)
    training = physics_steps - reserved
    if training < 1:
        raise ValueError(f"physics_steps {physics_steps} leave nothing to train on after the {reserved}-step "
                         f"evaluation: give more than {reserved}")
    n_steps = min(n_steps, training)
    batch_size = min(batch_size, n_steps)
    env, evaluation = physics_env(max_steps, task), physics_env(max_steps, task)
    start = time.perf_counter()
    model = PPO("MultiInputPolicy", env, seed=seed, n_steps=n_steps, batch_size=batch_size, device="cpu", verbose=0)
    model.learn(total_timesteps=training // n_steps * n_steps)
    score = _score(task, evaluation, lambda obs: model.predict(obs, deterministic=True)[0], seed=seed,
                   episodes=episodes, side=None)
    result = {
        "method": "sb3-ppo", "task": task, "seed": seed, **score,
        "physics_steps": env.steps + evaluation.steps, "physics_steps_training": env.steps,
        "physics_steps_evaluation": evaluation.steps, "wall_s": round(time.perf_counter() - start, 1),
        "settings": {"policy": "MultiInputPolicy", "n_steps": n_steps, "batch_size": batch_size,
                     "other": "SB3 defaults"},
    }
    env.close()
    evaluation.close()
    return result


def check_ga_budget(physics_steps: int, cycle_lengths: Sequence[int], popsize: int, max_steps: int = 100) -> int:
    """The physics steps of each cycle length's GA (an equal share), or a ValueError saying what the
    first generation needs: it scores the parents and their children, ``2 popsize`` episodes."""
    if not cycle_lengths or any(not isinstance(k, int) or k < 1 for k in cycle_lengths):
        raise ValueError(f"cycle_lengths must be positive ints, got {tuple(cycle_lengths)}")
    if popsize < 2:
        raise ValueError(f"popsize must be >= 2 (a crossover needs two parents), got {popsize}")
    share = physics_steps // len(cycle_lengths)
    first = 2 * popsize * max_steps
    if share < first:
        raise ValueError(f"physics_steps {physics_steps} leave {share} per cycle length; the GA's first "
                         f"generation needs {first} (2 x popsize {popsize} x {max_steps} steps): give at least "
                         f"{first * len(cycle_lengths)} physics steps, or a smaller popsize")
    return share


def evotorch_cycle_search(physics_steps: int, seed: int, *, task: str = "fixed", episodes: int = EVALUATION_EPISODES,
                          cycle_lengths: Sequence[int] = CYCLE_LENGTHS, popsize: int = 16, max_steps: int = 100) -> dict:
    """EvoTorch's ``GeneticAlgorithm`` searching open-loop cycles of k postures for each k of
    ``cycle_lengths``, each candidate scored by one episode in full physics on ``TASKS[task]``.

    - ``"fixed"``: a candidate's fitness is its :func:`episode_gain`; physics is deterministic from
      the start posture, so the best candidate's fitness is its gain, reported as is.
    - ``"moving"``: an open-loop cycle cannot see the target, so, as QDSEGA's posture-only state
      under ``target_side="per-experiment"``, seed ``s`` has one side, :func:`envs.task.experiment_side`
      (``s`` even: left); a candidate's fitness is its episode's return (the adjusted reward) from
      the start yaw 0, and the best of all k is then scored on the seed's evaluation episodes of that
      side (start yaws the search never saw; their steps are reserved out of the budget first).

    The rest of the budget is split equally over the k; a GA runs generations while the next one's
    evaluations (each at most ``max_steps`` steps) fit its share. A solution is ``12 k`` reals in
    ``[0, 4)`` floored to genes (:func:`decode_cycle`), so EvoTorch's real-valued operators apply:
    ``OnePointCrossOver`` (tournaments of 4) and ``GaussianMutation`` (stdev 1 gene, each value with
    probability ``1 / 12k``). Physics is deterministic, so parents are not re-evaluated
    (``re_evaluate=False``). Returns the best cycle of each k and over all.
    """
    from evotorch import Problem
    from evotorch.algorithms import GeneticAlgorithm
    from evotorch.operators import GaussianMutation, OnePointCrossOver

    reserved = 0 if task == "fixed" else evaluation_steps(task, max_steps, episodes)
    share = check_ga_budget(physics_steps - reserved, cycle_lengths, popsize, max_steps)
    side = None if task == "fixed" else experiment_side(seed)
    start = time.perf_counter()
    per_k, steps = [], 0
    for k in cycle_lengths:
        env = physics_env(max_steps, task)

        def fitness(values: torch.Tensor, k=k, env=env) -> float:
            act = cycle_policy(decode_cycle(values, k))
            if task == "fixed":
                return episode_gain(env, act, seed=seed)
            return float(episode_log(env, act, seed=seed, side=side).rewards.sum())

        problem = Problem("max", fitness, solution_length=NUM_LEGS * k, initial_bounds=(0.0, NUM_GENE_VALUES),
                          bounds=(0.0, math.nextafter(NUM_GENE_VALUES, 0.0)), dtype=torch.float64,
                          seed=seed * 1000 + k, device="cpu")
        ga = GeneticAlgorithm(problem, popsize=popsize, re_evaluate=False, operators=[
            OnePointCrossOver(problem, tournament_size=4),
            GaussianMutation(problem, stdev=1.0, mutation_probability=1.0 / (NUM_LEGS * k)),
        ])
        generations = 0
        while env.steps + (2 if generations == 0 else 1) * popsize * max_steps <= share:
            ga.step()
            generations += 1
        best = ga.status["best"]
        cycle = decode_cycle(best.values, k)
        per_k.append({"k": k, ("gain_units" if task == "fixed" else "fitness_return"): round(float(best.evals[0]), 4),
                      "cycle": cycle.tolist(), "generations": generations, "physics_steps": env.steps})
        steps += env.steps
        env.close()
    key = "gain_units" if task == "fixed" else "fitness_return"
    winner = max(per_k, key=lambda r: r[key])
    if task == "fixed":
        score = {"gain_units": winner["gain_units"]}
    else:
        env = physics_env(max_steps, task)
        score = {**_score(task, env, cycle_policy(torch.tensor(winner["cycle"])), seed=seed, episodes=episodes,
                          side=side), "side": side}
        steps += env.steps
        env.close()
    return {
        "method": "evotorch-ga", "task": task, "seed": seed, **score, "best_k": winner["k"],
        "physics_steps": steps, "wall_s": round(time.perf_counter() - start, 1), "by_cycle_length": per_k,
        "settings": {"popsize": popsize, "crossover": "OnePointCrossOver(tournament_size=4)",
                     "mutation": "GaussianMutation(stdev=1.0, mutation_probability=1/(12k))",
                     "re_evaluate": False, "encoding": "12k reals in [0, 4), floored",
                     "fitness": "gain" if task == "fixed" else "episode return, start yaw 0"},
    }


def reference_gains(names: Sequence[str] = ("fastest", "wave3"), max_steps: int = 100) -> dict:
    """The named gaits of :data:`envs.gaits.GAITS` scored as the peers are (:func:`episode_gain`),
    each with the physics steps it took: what a search could at least find."""
    from envs.gaits import GAITS

    out = {}
    for name in names:
        env = physics_env(max_steps)
        gain = episode_gain(env, cycle_policy(GAITS[name]()))
        out[name] = {"gain_units": round(gain, 4), "physics_steps": env.steps}
        env.close()
    return out


__all__ = ["TASKS", "TASK", "CYCLE_LENGTHS", "EVALUATION_EPISODES", "PEERS_STREAM", "PhysicsStepCounter", "physics_env",
           "episode_gain", "episode_log", "moving_target_score", "cycle_policy", "decode_cycle", "evaluation_steps",
           "train_sb3_ppo", "check_ga_budget", "evotorch_cycle_search", "reference_gains"]
