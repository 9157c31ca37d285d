"""Peers of QDSEGA on the fixed target, each given a budget of full-physics steps: Stable-Baselines3's
PPO on the Gymnasium env, and an EvoTorch GA over open-loop posture cycles.

Both act on :mod:`envs.gym`'s ``qdsega/LeggedRobot-v0`` in full physics (``model="physics"``), the
fixed target with the progress reward (Fig. 2's task), and both are scored by the same measure,
:func:`episode_gain`: the distance closed toward the target in one episode of at most 100 steps
(paper units; 40 = the fastest gait found). Their cost is counted, not assumed: every env step
goes through a :class:`PhysicsStepCounter`, training and evaluation alike. Our code is only the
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

TASK = {"target": "fixed", "reward": "progress"}
"""The task every peer here is trained and scored on (the keyword options of ``gymnasium.make``)."""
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


def physics_env(max_steps: int = 100) -> PhysicsStepCounter:
    """``qdsega/LeggedRobot-v0`` in full physics on :data:`TASK`, its steps counted."""
    return PhysicsStepCounter(gymnasium.make(ENV_ID, model="physics", max_steps=max_steps, **TASK))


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


def cycle_policy(cycle: torch.Tensor) -> Callable[[dict], np.ndarray]:
    """The open-loop controller of a ``[k, 12]`` posture cycle: posture ``t mod k`` at step ``t``
    (as :func:`envs.gaits.gait_sequence` cycles a gait)."""
    postures = cycle.numpy()
    return lambda obs: postures[int(obs["step_index"][0]) % len(postures)]


def decode_cycle(values: torch.Tensor, k: int) -> torch.Tensor:
    """A GA solution (``12 k`` reals in ``[0, 4)``) as a ``[k, 12]`` cycle of genes (each value floored)."""
    return values.detach().floor().clamp(0, NUM_GENE_VALUES - 1).to(torch.int64).reshape(k, NUM_LEGS)


def train_sb3_ppo(physics_steps: int, seed: int, *, n_steps: int = 2048, batch_size: int = 64,
                  max_steps: int = 100) -> dict:
    """SB3's ``PPO("MultiInputPolicy")`` trained in full physics, then its greedy (deterministic)
    controller's :func:`episode_gain`, all within ``physics_steps`` env steps.

    The evaluation episode's ``max_steps`` come out of the budget first; PPO trains for whole
    rollouts of ``n_steps`` in the rest (SB3 always finishes a rollout, so ``total_timesteps`` is
    rounded down to a multiple of it). ``n_steps`` and ``batch_size`` are SB3's defaults (2048, 64),
    each cut to the budget when it is smaller.
    """
    from stable_baselines3 import PPO

    training = physics_steps - max_steps
    if training < 1:
        raise ValueError(f"physics_steps {physics_steps} leave nothing to train on after the {max_steps}-step "
                         f"evaluation episode: give more than {max_steps}")
    n_steps = min(n_steps, training)
    batch_size = min(batch_size, n_steps)
    env, evaluation = physics_env(max_steps), physics_env(max_steps)
    start = time.perf_counter()
    model = PPO("MultiInputPolicy", env, seed=seed, n_steps=n_steps, batch_size=batch_size, device="cpu", verbose=0)
    model.learn(total_timesteps=training // n_steps * n_steps)
    gain = episode_gain(evaluation, lambda obs: model.predict(obs, deterministic=True)[0], seed=seed)
    result = {
        "method": "sb3-ppo", "seed": seed, "gain_units": round(gain, 4),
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


def evotorch_cycle_search(physics_steps: int, seed: int, *, cycle_lengths: Sequence[int] = CYCLE_LENGTHS,
                          popsize: int = 16, max_steps: int = 100) -> dict:
    """EvoTorch's ``GeneticAlgorithm`` searching open-loop cycles of k postures for each k of
    ``cycle_lengths``, each candidate scored by its :func:`episode_gain` in full physics.

    The budget is split equally over the k; a GA runs generations while the next one's
    evaluations (each at most ``max_steps`` steps) fit its share. A solution is ``12 k`` reals in
    ``[0, 4)`` floored to genes (:func:`decode_cycle`), so EvoTorch's real-valued operators apply:
    ``OnePointCrossOver`` (tournaments of 4) and ``GaussianMutation`` (stdev 1 gene, each value with
    probability ``1 / 12k``). Physics is deterministic, so parents are not re-evaluated
    (``re_evaluate=False``). Returns the best cycle of each k and over all.
    """
    from evotorch import Problem
    from evotorch.algorithms import GeneticAlgorithm
    from evotorch.operators import GaussianMutation, OnePointCrossOver

    share = check_ga_budget(physics_steps, cycle_lengths, popsize, max_steps)
    start = time.perf_counter()
    per_k, steps = [], 0
    for k in cycle_lengths:
        env = physics_env(max_steps)

        def fitness(values: torch.Tensor, k=k, env=env) -> float:
            return episode_gain(env, cycle_policy(decode_cycle(values, k)), seed=seed)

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
        per_k.append({"k": k, "gain_units": round(float(best.evals[0]), 4), "cycle": cycle.tolist(),
                      "generations": generations, "physics_steps": env.steps})
        steps += env.steps
        env.close()
    winner = max(per_k, key=lambda r: r["gain_units"])
    return {
        "method": "evotorch-ga", "seed": seed, "gain_units": winner["gain_units"], "best_k": winner["k"],
        "physics_steps": steps, "wall_s": round(time.perf_counter() - start, 1), "by_cycle_length": per_k,
        "settings": {"popsize": popsize, "crossover": "OnePointCrossOver(tournament_size=4)",
                     "mutation": "GaussianMutation(stdev=1.0, mutation_probability=1/(12k))",
                     "re_evaluate": False, "encoding": "12k reals in [0, 4), floored"},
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


__all__ = ["TASK", "CYCLE_LENGTHS", "PhysicsStepCounter", "physics_env", "episode_gain", "cycle_policy",
           "decode_cycle", "train_sb3_ppo", "check_ga_budget", "evotorch_cycle_search", "reference_gains"]
