"""What the learned-model tests share: a synthetic world where the quasi-static model with another slip
(``displacement_scale=0.62``) stands in for physics, and a tiny ensemble fitted to the plain quasi-static
model's pairs (another world than that truth; the shipped weights are not used)."""

from __future__ import annotations

import torch

from envs.posture import NUM_POSTURES, posture_from_index
from envs.transitions.learned_training import TrainingConfig, pairs_from_model, train_model
from envs.transitions.quasi_static import QuasiStaticConfig, QuasiStaticModel

TINY = TrainingConfig(members=3, hidden=32, layers=2, epochs=3, batch_size=256, lr=3e-3, seed=0)


def random_pairs(count: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` uniformly random ``(src, dst)`` posture pairs ``[count, 12]`` from a generator seeded ``seed``."""
    g = torch.Generator().manual_seed(seed)
    return (posture_from_index(torch.randint(0, NUM_POSTURES, (count,), generator=g)),
            posture_from_index(torch.randint(0, NUM_POSTURES, (count,), generator=g)))


def stand_in_truth() -> QuasiStaticModel:
    """The physics stand-in: the quasi-static model with another slip."""
    return QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=0.62))


def tiny_fit():
    """A tiny ensemble trained briefly on the quasi-static model's pairs (deterministic: the same digest each call)."""
    return train_model(pairs_from_model(QuasiStaticModel(), *random_pairs(1500, 1)), TINY)

