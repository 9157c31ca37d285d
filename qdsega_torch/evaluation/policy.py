"""A TorchRL policy from a QDSEGA population and its Q-table.

The policy reads the robot's ``"posture"``, finds its state (the individual with that posture,
or the most similar one when the robot is in a posture outside the population) and writes the
chosen individual's genes to ``"action"``: greedy (argmax Q, ties to the lowest index) or
Boltzmann at a temperature. It runs on :class:`envs.LeggedRobotEnv` (full physics) and
:class:`envs.PostureModelEnv` alike::

    policy = qtable_policy(population, q_table)
    LeggedRobotEnv(start_posture=population[start]).rollout(100, policy)

A target-aware Q-table ``[S*n, n]`` (``QDSEGAConfig.state="posture+target"``, [ours]) also reads
the env's ``"target_bearing"`` observation: the state's row is ``sector * n + posture`` with the
sector of :func:`envs.task.target_sector` (the bearing observed before the action, as in training)::

    posture [..., 12] --most similar individual--> s      \\
    target_bearing [..., 1] --target_sector-------> k      >-- Q[k * n + s, :] --argmax--> action
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from envs.posture import validate_genes
from envs.task import SECTOR_COUNTS, TaskConfig, target_sector


class QTableActor(nn.Module):
    """``posture [..., 12] (, target_bearing [..., 1]) -> action [..., 12]`` through a population's
    Q-table ``[S*n, n]`` (``S`` target sectors; 1: posture only, the bearing is not needed)."""

    def __init__(
        self, population: torch.Tensor, q_table: torch.Tensor, *, temperature: float | None = None,
        generator: torch.Generator | None = None, task: TaskConfig = TaskConfig(),
    ):
        super().__init__()
        population = validate_genes(population, what="population")
        n = population.shape[-2]
        rows = q_table.shape[0] if q_table.ndim == 2 else 0
        shaped = population.ndim == 2 and q_table.ndim == 2 and q_table.shape[1] == n
        if not (shaped and rows % n == 0 and rows // n in SECTOR_COUNTS):
            raise ValueError(
                f"need population [n, 12] and q_table [S*n, n] with S in {', '.join(map(str, SECTOR_COUNTS))}, "
                f"got {tuple(population.shape)} and {tuple(q_table.shape)}"
            )
        if temperature is not None and temperature <= 0:
            raise ValueError(f"temperature must be > 0 (or None for greedy), got {temperature}")
        self.register_buffer("population", population.clone())
        self.register_buffer("q_table", q_table.detach().clone().float())
        self.num_sectors = rows // n
        self.task = task
        self.temperature = temperature
        self.generator = generator

    def state_of(self, posture: torch.Tensor) -> torch.Tensor:
        """Index of the individual with the most genes equal to ``posture`` (exact match first)."""
        same = (posture.unsqueeze(-2) == self.population.to(posture.device)).sum(-1)
        return same.argmax(-1)

    def row_of(self, posture: torch.Tensor, target_bearing: torch.Tensor | None = None) -> torch.Tensor:
        """The Q-table row of the state: ``sector * n + posture index`` (``[...]`` int64)."""
        state = self.state_of(posture)
        if self.num_sectors == 1:
            return state
        if target_bearing is None:
            raise ValueError("a target-aware Q-table needs the target_bearing observation")
        bearing = target_bearing.reshape(state.shape).to(torch.float64)
        sector = target_sector(bearing, self.task, sectors=self.num_sectors)
        return sector * self.population.shape[0] + state

    def forward(self, posture: torch.Tensor, target_bearing: torch.Tensor | None = None) -> torch.Tensor:
        row = self.row_of(posture, target_bearing)
        q = self.q_table.to(posture.device)[row]
        if self.temperature is None:
            action = q.argmax(-1)
        else:
            probs = torch.softmax(q / self.temperature, dim=-1)
            flat = probs.reshape(-1, probs.shape[-1]).cpu()
            action = torch.multinomial(flat, 1, generator=self.generator).reshape(row.shape).to(posture.device)
        return self.population.to(posture.device)[action]


def qtable_policy(
    population: torch.Tensor, q_table: torch.Tensor, *, temperature: float | None = None,
    generator: torch.Generator | None = None, task: TaskConfig = TaskConfig(),
) -> TensorDictModule:
    """A ``TensorDictModule`` reading ``"posture"`` (and ``"target_bearing"`` for a target-aware
    ``[S*n, n]`` table; sectors from ``task``'s bins) and writing ``"action"`` (greedy by default)."""
    actor = QTableActor(population, q_table, temperature=temperature, generator=generator, task=task)
    in_keys = ["posture"] if actor.num_sectors == 1 else ["posture", "target_bearing"]
    return TensorDictModule(actor, in_keys=in_keys, out_keys=["action"])
