"""What both Q-learning backends consume: the pre-drawn random numbers and the target table.

Kept apart so that :mod:`qdsega_torch.learning.qlearning_reference` and :mod:`qdsega_torch.learning.qlearning_fast`
provably read the same numbers (the randomness contract is in :mod:`qdsega_torch.learning.qlearning`).
"""

from __future__ import annotations

from typing import Sequence

import torch

from envs.task import TaskConfig, sample_target_side, target_position


def draw_block(
    generators: Sequence[torch.Generator], trials: int, steps: int, moving: bool,
    u_out: torch.Tensor, side_out: torch.Tensor,
) -> None:
    """Fill ``u_out [B, >=trials, steps]`` and ``side_out [B, >=trials]`` from each experiment's
    generator: ``rand(trials, steps, float64)``, then (moving) ``sample_target_side((trials,))``."""
    for b, g in enumerate(generators):
        dst = u_out[b, :trials]  # contiguous
        if dst.device == g.device:  # straight into the buffer (the same numbers, no copy)
            torch.rand(trials, steps, generator=g, dtype=torch.float64, out=dst)
        else:
            dst.copy_(torch.rand(trials, steps, generator=g, dtype=torch.float64, device=g.device))
        if moving:
            side_out[b, :trials].copy_(sample_target_side((trials,), g, device=g.device))
        else:
            side_out[b, :trials].fill_(1)


def target_table(steps: int, task: TaskConfig, target: str, head_offset_m: float) -> torch.Tensor:
    """``[2, steps+1, 2]`` float64: ``target_position(t, side)`` for side -1, +1 and t = 0..steps.

    Computed once per call and shared by both backends, so that they see bit-identical targets
    (torch's vectorised and scalar cos/sin may differ in the last ulp)."""
    t = torch.arange(steps + 1)
    rows = [target_position(t, torch.full_like(t, side), head_offset_m, task, kind=target) for side in (-1, 1)]
    return torch.stack(rows).to(torch.float64).contiguous()
