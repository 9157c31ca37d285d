"""Where a fast model's controllers lose their gain in physics: the pairs, or the context.

A controller learned on a fast model (learned, quasi-static) keeps part of its model gain when it is
replayed in full physics. Two things can take the rest:

- **pair error**: the model is wrong about the steps the controller takes, each measured alone (from a
  settled posture, as the physics-measured model measures every pair), so measuring those pairs fixes it
  (active measurement does);
- **context error**: each step is right alone, but in the controller's gait the robot arrives at a posture
  moving, not settled, and moves differently; only physics in context fixes it (the in-context correction).

:func:`pair_exact_gains` splits the replay so, for ``B`` controllers at once::

    model gain      greedy trial on the model's tables                          G_model
    pair-exact gain the same controller on the same tables with every pair it   G_pairs
                    takes measured alone in physics (iterated until its path
                    takes no unmeasured pair: a path that changes meets new ones)
    physics gain    the controller replayed in full physics (the caller's)      G_physics

    G_physics / G_model  =  (G_pairs / G_model)  x  (G_physics / G_pairs)
                             pair factor            context factor

A posture-only controller's path is the argmax of its Q-table row by row, so it does not depend on the
tables; the pair-exact trial then walks the same postures (up to an earlier stop where a measured pair
is stuck or fallen) and differs only in how far each step goes.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from envs.task import Task
from envs.transitions.protocol import TransitionModel

from ..active_measurement import greedy_paths
from ..learning.qlearning import greedy_trial

__all__ = ["PairExactGains", "pair_exact_gains", "replay_factors"]

TABLE_KEYS = ("delta", "stuck", "fallen")


@dataclass(frozen=True)
class PairExactGains:
    """What :func:`pair_exact_gains` measured, per experiment."""

    model_gain: torch.Tensor        # [B] float64 greedy gain on the model's tables
    pair_exact_gain: torch.Tensor   # [B] float64 the same controller with its pairs measured in physics
    pairs: torch.Tensor             # [B] int64 distinct pairs of its path, measured (all rounds)
    rounds: int                     # trials until no path took an unmeasured pair (1 = the path never changed)


def _visited(result, B: int) -> list[set[tuple[int, int]]]:
    return [{(int(i), int(j)) for i, j in path.tolist()} for path in greedy_paths([result])[:B]]


def pair_exact_gains(population: torch.Tensor, q_table: torch.Tensor, start: torch.Tensor, *, model: TransitionModel,
                     truth: TransitionModel, task: Task, steps: int, side: int | torch.Tensor | None = None,
                     max_rounds: int = 8) -> PairExactGains:
    """The greedy controllers ``q_table`` ``[B, S*n, n]`` of populations ``[B, n, 12]`` (trials from ``start``
    ``[B]``) on ``model``'s tables, and on the same tables with every pair they take answered by ``truth``
    (physics: a :class:`~envs.transitions.measured_model.PostureTransitionModel`). ``side``: the moving
    target's (:func:`~qdsega_torch.learning.qlearning.greedy_trial`). Raises ``RuntimeError`` if the
    paths still meet unmeasured pairs after ``max_rounds`` trials."""
    population = population.to(torch.int64).cpu()
    B = population.shape[0]
    tables = model.table(population)
    base = {k: tables[k].clone() for k in TABLE_KEYS}
    first = greedy_trial(q_table, base["delta"], base["stuck"], base["fallen"], start, steps=steps, task=task, side=side)
    patched = {k: v.clone() for k, v in base.items()}
    measured: list[set[tuple[int, int]]] = [set() for _ in range(B)]
    result = first
    for rounds in range(1, max_rounds + 1):
        new = [v - m for v, m in zip(_visited(result, B), measured)]
        if not any(new):
            return PairExactGains(first.gain.cpu().to(torch.float64), result.gain.cpu().to(torch.float64),
                                  torch.tensor([len(m) for m in measured], dtype=torch.int64), rounds)
        owner = [(b, i, j) for b, pairs in enumerate(new) for i, j in sorted(pairs)]
        src = torch.stack([population[b, i] for b, i, _ in owner])
        dst = torch.stack([population[b, j] for b, _, j in owner])
        truth.prefetch(src, dst)
        out = truth(src, dst)
        for row, (b, i, j) in enumerate(owner):
            for k in TABLE_KEYS:
                patched[k][b, i, j] = out[k][row].to(patched[k].dtype)
            measured[b].add((i, j))
        result = greedy_trial(q_table, patched["delta"], patched["stuck"], patched["fallen"], start, steps=steps,
                              task=task, side=side)
    raise RuntimeError(f"the greedy paths still took unmeasured pairs after {max_rounds} trials")


def replay_factors(model_gain, pair_exact_gain, physics_gain, *, floor: float = 1e-6) -> dict[str, list[float | None]]:
    """Per experiment: the replay ratio ``physics / model`` and its two factors, ``pairs / model`` (the pair
    error) and ``physics / pairs`` (the context error); None where a denominator is below ``floor``."""
    def ratio(a, b):
        return [None if abs(float(y)) < floor else float(x) / float(y) for x, y in zip(a, b)]

    return {"replay": ratio(physics_gain, model_gain), "pair_factor": ratio(pair_exact_gain, model_gain),
            "context_factor": ratio(physics_gain, pair_exact_gain)}
