"""Why the GA does not climb: the measurements behind docs/algorithm.md section 9.

On the quasi-static model (default; ``--model physics`` measures in PyBullet), at the paper's
settings (n = 50, 3,000 trials of 100 steps), the fixed target:

1. *What limits a generation-1 controller*: the greedy trajectory of each experiment's first
   controller: its speed (paper units per step), where it is after 100 steps (ahead / beside the
   target), its heading.
2. *How much of a generation's gain is luck*: the same populations, Q-learning run with
   ``--repeats`` different random streams: the spread of the greedy gain per population.
3. *Does Q-learning use a better gait when the population holds one*: the canonical forward gait
   (straight) put into the populations; the gain and the share of the greedy trial's steps that use
   the gait, with the paper's gamma = 0.7 and with 0.95; and the 3-phase wave ``wave3`` (the fastest
   gait the quasi-static model walks) at gamma = 0.7.
4. *What a GA step does to the greedy controller*: for ``--generations`` generations of the
   paper's GA, how many of the postures the greedy controller used are still in the next
   population, and how often the next generation's controller gains less.

    python recipes/ga_diagnostics.py                 # about a minute on 2 cores (quasi-static)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch

from envs.gaits import GAITS
from envs.transitions.models import make_transition_model
from envs.task import TaskConfig
from envs.posture import posture_index
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.ga.operators import deduplicate
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig, relearn_gain, start_individual
from qdsega_torch.learning.qlearning import QLearningConfig, greedy_trial
from qdsega_torch.runs.recipe_run import atomic_write_json, parse_dataclass_args
from qdsega_torch.stats.resampling import mean_ci


@dataclass
class Args:
    """Options of the diagnostics."""

    model: str = "quasi-static"
    """Transition model: ``quasi-static`` or ``physics``."""
    experiments: int = 8
    """Experiments (populations) per measurement."""
    repeats: int = 6
    """Q-learning random streams per population (measurement 2)."""
    generations: int = 10
    """Generations of the paper's GA (measurement 4)."""
    seed: int = 3
    """Base seed."""
    json: str | None = None
    """Also write the numbers to this JSON file."""


def config(**qlearning) -> QDSEGAConfig:
    return QDSEGAConfig(ga=GAConfig(crossover="uniform"), qlearning=QLearningConfig(**qlearning), generations=1)


def trajectories(model, args) -> dict:
    runner = QDSEGA(config(), model, experiments=args.experiments, seed=args.seed)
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


def luck(model, args) -> dict:
    population = QDSEGA(config(), model, experiments=args.experiments, seed=args.seed).population
    gains = relearn_gain(population, model, config(), seed=args.seed + 1, repeats=args.repeats)  # [B, R]
    return {"per_population_mean": [round(float(g), 2) for g in gains.mean(1)],
            "per_population_std": [round(float(s), 2) for s in gains.std(1)],
            "mean_std": round(float(gains.std(1).mean()), 2),
            "std_of_population_means": round(float(gains.mean(1).std()), 2)}


def with_gait(model, args, gamma: float, gait: str = "forward") -> dict:
    runner = QDSEGA(config(gamma=gamma), model, experiments=args.experiments, seed=args.seed)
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


def ga_steps(model, args) -> dict:
    runner = QDSEGA(QDSEGAConfig(ga=GAConfig(crossover="uniform"), generations=args.generations + 1), model,
                    experiments=args.experiments, seed=args.seed)
    survived, gains = [], []
    for _ in range(args.generations):
        before = runner.population.clone()
        tables = runner.transition_tables()
        record = runner.step()
        gains.append(record.gain)
        # the greedy path of the controller just learned (record.q_values on `before`)
        path = greedy_trial(record.q_values, tables["delta"], tables["stuck"], tables["fallen"],
                            start_individual(before, torch.tensor(runner.config.start_posture)), steps=runner.config.qlearning.steps,
                            task=runner.task)
        for b in range(args.experiments):
            used = set(posture_index(before[b, path.states[b, : int(path.steps_taken[b]) + 1]]).tolist())
            kept = used & set(posture_index(runner.population[b]).tolist())
            survived.append(len(kept) / len(used))
    gains = torch.stack(gains)  # [G, B]
    falls = (gains[1:] < gains[:-1]).double().mean()
    return {"path_postures_surviving_a_ga_step": mean_ci(survived),
            "share_of_ga_steps_after_which_the_gain_fell": round(float(falls), 3),
            "gain_by_generation": [round(float(g), 2) for g in gains.mean(1)]}


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    torch.set_num_threads(2)
    model = make_transition_model(args.model)
    out = {"model": args.model, "experiments": args.experiments, "seed": args.seed,
           "calibration": TaskConfig().calibration, "unit_m": TaskConfig().unit_m}
    for name, fn in (("1_trajectories", lambda: trajectories(model, args)), ("2_luck", lambda: luck(model, args)),
                     ("3_gait_gamma_0.7", lambda: with_gait(model, args, 0.7)),
                     ("3_gait_gamma_0.95", lambda: with_gait(model, args, 0.95)),
                     ("3_wave3_gamma_0.7", lambda: with_gait(model, args, 0.7, "wave3")),
                     ("4_ga_steps", lambda: ga_steps(model, args))):
        out[name] = fn()
        print(name, json.dumps(out[name]), flush=True)
    if args.json:
        atomic_write_json(Path(args.json), out)
    model.close()
    return out


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "ga_diagnostics")
