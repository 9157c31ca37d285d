"""A TorchRL policy from a QDSEGA population and its Q-table.

The policy reads the robot's ``"posture"``, finds its state (the individual with that posture,
or the most similar one when the robot is in a posture outside the population) and writes the
chosen individual's genes to ``"action"``: greedy (argmax Q, ties to the lowest index) or
Boltzmann at a temperature. It runs on :class:`envs.LeggedRobotEnv` (full physics) and
:class:`envs.PostureModelEnv` alike::

    policy = qtable_policy(population, q_table)
    LeggedRobotEnv(start_posture=population[start]).rollout(100, policy)
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from envs.posture import validate_genes


class QTableActor(nn.Module):
    """``posture [..., 12] -> action [..., 12]`` through a population's Q-table."""

    def __init__(
        self, population: torch.Tensor, q_table: torch.Tensor, *, temperature: float | None = None,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        population = validate_genes(population, what="population")
        n = population.shape[-2]
        if population.ndim != 2 or tuple(q_table.shape) != (n, n):
            raise ValueError(
                f"need population [n, 12] and q_table [n, n], got {tuple(population.shape)} and {tuple(q_table.shape)}"
            )
        if temperature is not None and temperature <= 0:
            raise ValueError(f"temperature must be > 0 (or None for greedy), got {temperature}")
        self.register_buffer("population", population.clone())
        self.register_buffer("q_table", q_table.detach().clone().float())
        self.temperature = temperature
        self.generator = generator

    def state_of(self, posture: torch.Tensor) -> torch.Tensor:
        """Index of the individual with the most genes equal to ``posture`` (exact match first)."""
        same = (posture.unsqueeze(-2) == self.population.to(posture.device)).sum(-1)
        return same.argmax(-1)

    def forward(self, posture: torch.Tensor) -> torch.Tensor:
        state = self.state_of(posture)
        q = self.q_table.to(posture.device)[state]
        if self.temperature is None:
            action = q.argmax(-1)
        else:
            probs = torch.softmax(q / self.temperature, dim=-1)
            flat = probs.reshape(-1, probs.shape[-1]).cpu()
            action = torch.multinomial(flat, 1, generator=self.generator).reshape(state.shape).to(posture.device)
        return self.population.to(posture.device)[action]


def qtable_policy(
    population: torch.Tensor, q_table: torch.Tensor, *, temperature: float | None = None,
    generator: torch.Generator | None = None,
) -> TensorDictModule:
    """A ``TensorDictModule`` reading ``"posture"`` and writing ``"action"`` (greedy by default)."""
    return TensorDictModule(
        QTableActor(population, q_table, temperature=temperature, generator=generator),
        in_keys=["posture"], out_keys=["action"],
    )
