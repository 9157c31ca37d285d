"""What both Q-learning backends share: the pre-drawn random numbers, the target table and the
statistics they fill (:class:`LearnOutputs`).

Kept apart so that :mod:`qdsega_torch.learning.qlearning_reference` and :mod:`qdsega_torch.learning.qlearning_fast`
provably read the same numbers (the randomness contract is in :mod:`qdsega_torch.learning.qlearning`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Sequence

import torch

from envs.task import Task, sample_target_side


def draw_block(
    generators: Sequence[torch.Generator], trials: int, steps: int, moving: bool,
    u_out: torch.Tensor, side_out: torch.Tensor, sides: torch.Tensor | None = None,
) -> None:
    """Fill ``u_out [B, >=trials, steps]`` and ``side_out [B, >=trials]`` from each experiment's
    generator: ``rand(trials, steps, float64)``, then (moving) ``sample_target_side((trials,))``.

    ``sides`` (``[B]`` int64, +1 / -1, or None): each experiment's one side (``target_side =
    "per-experiment"``), written to every trial of ``side_out``; the per-trial sides are drawn all
    the same and discarded, so the generators advance as with ``sides=None`` and the uniforms are
    the same numbers under both (common random numbers)."""
    for b, g in enumerate(generators):
        dst = u_out[b, :trials]  # contiguous
        if dst.device == g.device:  # straight into the buffer (the same numbers, no copy)
            torch.rand(trials, steps, generator=g, dtype=torch.float64, out=dst)
        else:
            dst.copy_(torch.rand(trials, steps, generator=g, dtype=torch.float64, device=g.device))
        if moving:
            drawn = sample_target_side((trials,), g, device=g.device)
            if sides is None:
                side_out[b, :trials].copy_(drawn)
            else:
                side_out[b, :trials].fill_(int(sides[b]))
        else:
            side_out[b, :trials].fill_(1)


def target_table(steps: int, task: Task) -> torch.Tensor:
    """``[2, steps+1, 2]`` float64: ``task.target_at(t, side)`` for side -1, +1 and t = 0..steps.

    Computed once per call and shared by both backends, so that they see bit-identical targets
    (torch's vectorised and scalar cos/sin may differ in the last ulp)."""
    t = torch.arange(steps + 1)
    rows = [task.target_at(t, torch.full_like(t, side)) for side in (-1, 1)]
    return torch.stack(rows).to(torch.float64).contiguous()


@dataclass
class LearnOutputs:
    """The per-trial and per-state statistics a backend fills in place (``B`` experiments, ``N``
    trials, ``S*n`` Q-table rows, ``n`` actions); the fields of the same names of
    :class:`~qdsega_torch.learning.qlearning.LearnResult`."""

    trial_return: torch.Tensor
    """``[B, N]`` float64: undiscounted sum of rewards of each trial."""
    trial_steps: torch.Tensor
    """``[B, N]`` int64: steps taken in each trial."""
    trial_gain: torch.Tensor
    """``[B, N]`` float64: ``d(0) - d(end)`` of each trial (paper units)."""
    trial_terminated: torch.Tensor
    """``[B, N]`` bool: the trial ended by termination."""
    action_counts: torch.Tensor
    """``[B, S*n, n]`` int64: how often action ``a`` was taken in row ``x``."""
    bearing_counts: torch.Tensor
    """``[B, 3]`` int64: steps whose bearing after the step was left / ahead / right."""

    @classmethod
    def zeros(cls, B: int, trials: int, rows: int, n: int, device: torch.device) -> "LearnOutputs":
        """All statistics zero, on ``device``."""
        f64, i64 = torch.float64, torch.int64
        return cls(
            trial_return=torch.zeros(B, trials, dtype=f64, device=device),
            trial_steps=torch.zeros(B, trials, dtype=i64, device=device),
            trial_gain=torch.zeros(B, trials, dtype=f64, device=device),
            trial_terminated=torch.zeros(B, trials, dtype=torch.bool, device=device),
            action_counts=torch.zeros(B, rows, n, dtype=i64, device=device),
            bearing_counts=torch.zeros(B, 3, dtype=i64, device=device),
        )

    def to(self, device: torch.device) -> "LearnOutputs":
        """The same statistics on ``device`` (no copy where they are there already)."""
        return LearnOutputs(**{name: tensor.to(device) for name, tensor in self.items()})

    def items(self) -> list[tuple[str, torch.Tensor]]:
        """``(field name, tensor)`` pairs, in field order."""
        return [(f.name, getattr(self, f.name)) for f in fields(self)]
