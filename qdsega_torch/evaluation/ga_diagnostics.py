"""Why the GA does not climb: the four measurements of ``recipes/ga_diagnostics.py`` (docs/algorithm.md
section 9), each on a transition model at the paper's settings on the fixed target.

- :func:`trajectories`: what limits a generation-1 controller (speed, end point, heading).
- :func:`luck`: how much of a generation's gain is one Q-learning run's luck.
- :func:`with_gait`: whether Q-learning uses a better gait when the population holds one.
- :func:`ga_steps`: what a GA step does to the greedy controller's postures and gain.

Their intervals are :func:`qdsega_torch.stats.resampling.mean_ci` (a leaf module: numpy, scipy, torch).
"""

from __future__ import annotations

import torch

from envs.gaits import GAITS
from envs.posture import posture_index

from ..ga.generation import GAConfig
from ..ga.operators import deduplicate
from ..learning.qlearning import QLearningConfig, greedy_trial
from envs.posture import start_individual

from ..qdsega import QDSEGA, QDSEGAConfig, relearn_gain
from ..stats.resampling import mean_ci

__all__ = ["config", "trajectories", "luck", "with_gait", "ga_steps"]


def config(**qlearning) -> QDSEGAConfig:
    """The paper's QDSEGA with the conventional crossover for one generation (``qlearning``: its Q-learning options)."""
    return QDSEGAConfig(ga=GAConfig(crossover="uniform"), qlearning=QLearningConfig(**qlearning), generations=1)


def trajectories(model, *, experiments: int, seed: int) -> dict:
    """1. Each experiment's generation-1 greedy trajectory: its gain, speed, end point and heading."""
    runner = QDSEGA(config(), model, experiments=experiments, seed=seed)
    tables = runner.transition_tables()
    runner.step(evolve=False)
    greedy = runner.greedy(tables)
    unit = runner.task.config.unit_m
    end = greedy.poses[:, -1]
    steps = greedy.steps_taken.clamp_min(1).double()
    return {
        "gain": mean_ci(greedy.gain.tolist()),
        "speed_units_per_step": mean_ci((end[:, 0] / unit / steps).tolist()),
        "final_distance": [round(float(d), 2) for d in greedy.distances[:, -1]],
        "final_lateral_units": [round(float(y), 2) for y in end[:, 1] / unit],
        "final_yaw_deg": [round(float(a), 1) for a in torch.rad2deg(end[:, 2])],
        "reached": int(greedy.terminated.sum()),
    }


def luck(model, *, experiments: int, seed: int, repeats: int) -> dict:
    """2. The same populations relearned with ``repeats`` random streams: the spread of the greedy gain."""
    population = QDSEGA(config(), model, experiments=experiments, seed=seed).population
    gains = relearn_gain(population, model, config(), seed=seed + 1, repeats=repeats)  # [B, R]
    return {"per_population_mean": [round(float(g), 2) for g in gains.mean(1)],
            "per_population_std": [round(float(s), 2) for s in gains.std(1)],
            "mean_std": round(float(gains.std(1).mean()), 2),
            "std_of_population_means": round(float(gains.mean(1).std()), 2)}


def with_gait(model, gamma: float, gait: str = "forward", *, experiments: int, seed: int) -> dict:
    """3. The named gait put into the populations: the gain and the share of greedy steps that use it."""
    runner = QDSEGA(config(gamma=gamma), model, experiments=experiments, seed=seed)
    population = runner.population.clone()
    cycle = GAITS[gait]()
    k = cycle.shape[0]
    population[:, 1:k + 1] = cycle
    protect = torch.arange(population.shape[1]) < k + 1
    runner.population = torch.stack([deduplicate(p, generator=torch.Generator().manual_seed(b), protect=protect)
                                     for b, p in enumerate(population)])
    tables = runner.transition_tables()
    record = runner.step(evolve=False)
    greedy = runner.greedy(tables)
    used = (greedy.states[:, 1:] >= 1) & (greedy.states[:, 1:] <= k)
    return {"gait": gait, "gamma": gamma, "gain": mean_ci(record.gain.tolist()),
            "gait_share_of_steps": [round(float(s), 2) for s in used.double().mean(1)]}


def ga_steps(model, *, experiments: int, seed: int, generations: int) -> dict:
    """4. ``generations`` GA steps: the greedy path's postures that survive each, and how often the gain falls."""
    runner = QDSEGA(QDSEGAConfig(ga=GAConfig(crossover="uniform"), generations=generations + 1), model,
                    experiments=experiments, seed=seed)
    survived, gains = [], []
    for _ in range(generations):
        before = runner.population.clone()
        tables = runner.transition_tables()
        record = runner.step()
        gains.append(record.gain)
        # the greedy path of the controller just learned (record.q_values on `before`)
        path = greedy_trial(record.q_values, tables["delta"], tables["stuck"], tables["fallen"],
                            start_individual(before, torch.tensor(runner.config.start_posture)), steps=runner.config.qlearning.steps,
                            task=runner.task)
        for b in range(experiments):
            used = set(posture_index(before[b, path.states[b, : int(path.steps_taken[b]) + 1]]).tolist())
            kept = used & set(posture_index(runner.population[b]).tolist())
            survived.append(len(kept) / len(used))
    gains = torch.stack(gains)  # [G, B]
    falls = (gains[1:] < gains[:-1]).double().mean()
    return {"path_postures_surviving_a_ga_step": mean_ci(survived),
            "share_of_ga_steps_after_which_the_gain_fell": round(float(falls), 3),
            "gain_by_generation": [round(float(g), 2) for g in gains.mean(1)]}
