"""The canonical gaits: an alternating two-group walk and its turning variants.

Group A = legs whose ``(k + side)`` is even (side 0 left, 1 right), group B the others.
The forward cycle (4 postures, repeated)::

    (A down-front, B up-back) -> (A down-back, B up-front)
      -> (A up-back, B down-front) -> (A up-front, B down-back) -> ...

Inverting the swing bit on the left legs makes the left side step backwards while the
right side steps forwards: the robot turns left (counter-clockwise). Inverting it on the
right legs turns it right. These gaits are also the physics and fidelity test fixtures.
"""

from __future__ import annotations

import torch

from .posture import DOWN_BACK, DOWN_FRONT, NUM_LEGS, UP_BACK, UP_FRONT

_GROUP_A = torch.tensor([(leg // 2 + leg % 2) % 2 == 0 for leg in range(NUM_LEGS)])
_LEFT = torch.tensor([leg % 2 == 0 for leg in range(NUM_LEGS)])

# (gene of group A, gene of group B) for the 4 phases of the forward cycle
_PHASES = ((DOWN_FRONT, UP_BACK), (DOWN_BACK, UP_FRONT), (UP_BACK, DOWN_FRONT), (UP_FRONT, DOWN_BACK))


def group_a_mask() -> torch.Tensor:
    """Bool ``[12]``: True for the legs of group A."""
    return _GROUP_A.clone()


def forward_cycle() -> torch.Tensor:
    """The 4 postures of the forward gait, ``[4, 12]`` int64."""
    return torch.stack([torch.where(_GROUP_A, a, b) for a, b in _PHASES]).to(torch.int64)


def _invert_swing(cycle: torch.Tensor, legs: torch.Tensor) -> torch.Tensor:
    return torch.where(legs, cycle ^ 1, cycle)


def turn_left_cycle() -> torch.Tensor:
    """Forward cycle with the swing bit inverted on the left legs: turns counter-clockwise."""
    return _invert_swing(forward_cycle(), _LEFT)


def turn_right_cycle() -> torch.Tensor:
    """Forward cycle with the swing bit inverted on the right legs: turns clockwise."""
    return _invert_swing(forward_cycle(), ~_LEFT)


GAITS = {"forward": forward_cycle, "turn_left": turn_left_cycle, "turn_right": turn_right_cycle}


def gait_sequence(name: str, steps: int) -> torch.Tensor:
    """``[steps, 12]`` postures of the named gait (``forward``, ``turn_left``, ``turn_right``), cycled."""
    if name not in GAITS:
        raise ValueError(f"unknown gait {name!r}; choose one of {sorted(GAITS)}")
    cycle = GAITS[name]()
    return cycle[torch.arange(steps) % cycle.shape[0]]
