"""QDSEGA with the target out of reach (``recipes/gait_search.py``, part 2): with "stop at the target"
gone, what gait does it learn?

:func:`qdsega_far_target` runs the paper's QDSEGA on a transition model with the fixed target beyond
any 100-step walk, replays each final greedy controller's posture sequence in full physics (from its
start individual) and walks the cycle its path ends in (:func:`envs.searches.gait_search.periodic_part`) like
a searched gait, in physics and on both transition models.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import torch

from envs.searches.gait_search import both_models, measure_cycle, measure_sequence, periodic_part
from envs.robot import LeggedRobot
from envs.task import TaskConfig

from ..ga.generation import GAConfig
from ..learning.qlearning import QLearningConfig
from ..qdsega import QDSEGA, QDSEGAConfig

__all__ = ["qdsega_far_target"]


def qdsega_far_target(model, measured, quasi, robot: LeggedRobot, log: Callable[[str], None], *, population: int,
                      crossover: str, trials: int, generations: int, experiments: int, target_m: float,
                      unit_m: float, seed: int, steps: int) -> dict:
    """QDSEGA (``experiments`` runs of ``generations`` on ``model``) with the fixed target ``target_m``
    ahead in the unit ``unit_m``; each final greedy controller replayed in physics on ``robot`` and
    the cycle its path ends in walked ``steps`` steps from the start posture (physics, and the
    physics-measured ``measured`` and quasi-static ``quasi`` models)."""
    cfg = QDSEGAConfig(ga=GAConfig(population_size=population, crossover=crossover),
                       qlearning=QLearningConfig(trials=trials), target="fixed", reward="progress",
                       generations=generations)
    task = TaskConfig(target_distance_m=target_m, unit_length_m=unit_m)
    runner = QDSEGA(cfg, model, experiments=experiments, seed=seed, task_config=task)
    gains = []
    t0 = time.perf_counter()
    for gen in range(generations):
        record = runner.step(evolve=gen < generations - 1)
        gains.append([round(float(g), 2) for g in record.gain])
        log(f"qdsega generation {gen + 1}/{generations}: gain {gains[-1]} "
            f"({record.pairs_measured} pairs measured, {time.perf_counter() - t0:.0f} s)")
    greedy = runner.greedy(runner.transition_tables())
    out = []
    for b in range(runner.experiments):
        n = int(greedy.steps_taken[b])
        states = greedy.states[b, : n + 1].tolist()
        postures = runner.population[b, states].cpu()  # [n + 1, 12], row 0 the start individual
        start, period = periodic_part(states)
        entry = {
            "experiment": b, "model_gain_units": round(float(greedy.gain[b]), 2), "steps": n,
            "model_distance_m": float(torch.linalg.vector_norm(greedy.poses[b, n, :2])),
            "start_individual": postures[0].tolist(),
            "replay": measure_sequence(postures[1:], start=postures[0].tolist(), robot=robot),
            "periodic_from_step": start, "period": period,
        }
        entry["replay"]["gain_units"] = None  # filled below: distance closed toward the target
        if period:
            cycle = postures[start: start + period]
            entry["cycle"] = cycle.tolist()
            entry["cycle_physics"] = measure_cycle(cycle, steps, robot=robot)
            entry.update(both_models(cycle, measured, quasi, steps))
        entry["replay"]["gain_units"] = round(entry["replay"]["forward_m"] / task.unit_m, 2)
        out.append(entry)
        log(f"qdsega {b}: model {entry['model_gain_units']} units, replay {entry['replay']['distance_m']:.3f} m "
            f"(yaw {entry['replay']['yaw_deg']:+.1f} deg); its {period}-cycle "
            + (f"{entry['cycle_physics']['distance_m']:.3f} m" if period else "-"))
    return {"config": cfg.to_dict(), "task": {**dataclasses.asdict(task), "unit_m": task.unit_m,
                                              "calibration": task.calibration},
            "model": model.kind, "gain_by_generation": gains, "experiments": out,
            "seconds": time.perf_counter() - t0}
