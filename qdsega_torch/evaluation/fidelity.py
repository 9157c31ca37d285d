"""The fidelity report with random walks over a random GA population.

:func:`envs.transitions.fidelity_report.fidelity_report` compares both transition models with
full physics on the canonical and speed gaits and on any posture sequences it is given; here
those sequences are random walks over one random population of the GA
(:func:`qdsega_torch.ga.operators.random_population`), the postures QDSEGA starts from
(``recipes/fidelity.py`` prints the report).
"""

from __future__ import annotations

import torch

from envs.robot import RobotConfig
from envs.transitions.fidelity_report import fidelity_report as sequences_report

from ..ga.operators import random_population

__all__ = ["RANDOM_POPULATION", "random_walks", "fidelity_report"]

RANDOM_POPULATION = 50
"""Individuals of the random population the random walks pick from."""


def random_walks(count: int, steps: int, seed: int = 0, population: int = RANDOM_POPULATION) -> dict[str, torch.Tensor]:
    """``count`` walks of ``steps`` postures, each picking uniformly random individuals of one random
    ``population``-individual population (``random_population`` with a seeded generator):
    ``{"random_walk_<i>": [steps, 12]}``."""
    gen = torch.Generator().manual_seed(seed)
    pop = random_population((), population, generator=gen)  # [population, 12]
    return {f"random_walk_{i}": pop[torch.randint(0, pop.shape[0], (steps,), generator=gen)] for i in range(count)}


def fidelity_report(steps: int = 100, walks: int = 5, seed: int = 0, config: RobotConfig | None = None, *,
                    workers: int = 1, cache_dir: str | None = None) -> dict:
    """The report written by ``recipes/fidelity.py --json``: the measured and the quasi-static model
    per canonical gait, speed gait and each of ``walks`` random walks of ``steps`` postures (seeded
    by ``seed``); see :func:`envs.transitions.fidelity_report.fidelity_report`."""
    return sequences_report(steps, random_walks(walks, steps, seed), config, workers=workers, cache_dir=cache_dir,
                            walks_info={"population": RANDOM_POPULATION, "seed": seed})
