"""The posture encoding shared by the robot, the envs and the GA.

Legs are numbered 0..11: leg ``2k`` is the k-th left leg and leg ``2k + 1`` the
k-th right leg, k = 0 at the front. A leg's gene is an int in {0, 1, 2, 3}::

    gene = swing | (lift << 1)      swing: 0 front, 1 back   lift: 0 down, 1 up

    0 = down-front   1 = down-back   2 = up-front   3 = up-back

A posture is 12 genes. Its bit view has 24 bits, bit ``2l`` the swing of leg l
and bit ``2l + 1`` the lift of leg l, so the bit view is the genes written
least-significant bit first, leg by leg.
"""

from __future__ import annotations

import torch

NUM_LEGS = 12
LEGS_PER_SIDE = 6
NUM_GENE_VALUES = 4
NUM_POSTURES = NUM_GENE_VALUES**NUM_LEGS  # 16,777,216 distinct postures

DOWN_FRONT, DOWN_BACK, UP_FRONT, UP_BACK = 0, 1, 2, 3


def leg_side(leg: int) -> int:
    """0 for a left leg, 1 for a right leg."""
    return leg % 2


def leg_row(leg: int) -> int:
    """k, the leg's position along the body (0 at the front)."""
    return leg // 2


def genes_to_bits(genes: torch.Tensor) -> torch.Tensor:
    """``[..., 12]`` genes in {0..3} -> ``[..., 24]`` bits (same dtype)."""
    swing = genes & 1
    lift = (genes >> 1) & 1
    return torch.stack((swing, lift), dim=-1).flatten(-2)


def bits_to_genes(bits: torch.Tensor) -> torch.Tensor:
    """``[..., 24]`` bits in {0, 1} -> ``[..., 12]`` genes (same dtype)."""
    pairs = bits.unflatten(-1, (NUM_LEGS, 2))
    return pairs[..., 0] | (pairs[..., 1] << 1)


def lift_bits(genes: torch.Tensor) -> torch.Tensor:
    """1 where a leg is lifted."""
    return (genes >> 1) & 1


def posture_index(genes: torch.Tensor) -> torch.Tensor:
    """A unique int64 id in [0, 4**12) for each posture (leg 0 least significant)."""
    weights = NUM_GENE_VALUES ** torch.arange(NUM_LEGS, device=genes.device, dtype=torch.int64)
    return (genes.to(torch.int64) * weights).sum(-1)


def posture_from_index(index: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`posture_index`: ``[...]`` ids -> ``[..., 12]`` int64 genes."""
    weights = NUM_GENE_VALUES ** torch.arange(NUM_LEGS, device=index.device, dtype=torch.int64)
    return (index.to(torch.int64).unsqueeze(-1) // weights) % NUM_GENE_VALUES


def validate_genes(genes: torch.Tensor, *, what: str = "posture") -> torch.Tensor:
    """Check a ``[..., 12]`` integer gene tensor; raise a ValueError that names the bad leg.

    Returns the genes as int64.
    """
    if not isinstance(genes, torch.Tensor):
        genes = torch.as_tensor(genes)
    if genes.dtype.is_floating_point or genes.dtype == torch.bool or genes.is_complex():
        raise ValueError(f"{what} must be an integer tensor of genes in 0..3, got dtype {genes.dtype}")
    if genes.ndim == 0 or genes.shape[-1] != NUM_LEGS:
        raise ValueError(f"{what} must have shape [..., {NUM_LEGS}] (one gene per leg), got shape {tuple(genes.shape)}")
    bad = (genes < 0) | (genes >= NUM_GENE_VALUES)
    if bool(bad.any()):
        where = bad.nonzero()[0].tolist()
        leg = where[-1]
        value = int(genes[tuple(where)])
        raise ValueError(
            f"{what}: leg {leg} has gene {value}; a gene must be in 0..3 "
            "(0 down-front, 1 down-back, 2 up-front, 3 up-back)"
        )
    return genes.to(torch.int64)


def start_individual(population: torch.Tensor, start_posture: torch.Tensor) -> torch.Tensor:
    """``[...]`` index of the individual sharing the most genes with ``start_posture``.

    Ties go to the lowest index (the GA puts elites first, so the fittest of the tied ones).
    """
    same = (population == start_posture.to(population.device)).sum(-1)  # [..., n]
    return same.argmax(-1)  # argmax returns the first maximum
