"""Fitness of the QDSEGA individuals, from their Q-table and greedy usage.

The paper (neighboring crossover for QDSEGA) gives only the parameters of the
fitness of Ito & Matsuno's QDSEGA: ``k_f = 200``, "ratio of reward to penalty"
``p = 0.1`` and weights ``w_1 = 0.6``, ``w_i = 0`` (``i = 2..N_s - 1``),
``w_Ns = 0.4``. The formula below is OUR reconstruction from those
parameters, not a formula printed in the paper:

    Q~(s, a) = Q(s, a)        if Q(s, a) >= 0
             = p * Q(s, a)    if Q(s, a) <  0          (penalties count p times)

    Q~_(1)(a) >= Q~_(2)(a) >= ... >= Q~_(Ns)(a)        Q~(., a) sorted over states

    F(a) = sum_i w_i * Q~_(i)(a) + k_f * u(a)

with ``u(a)`` the fraction of the greedy trial's steps that chose action
(individual) ``a``. With the default weights, ``F(a)`` mixes the best and the
worst Q-value of the action over all states, plus a bonus for being used.

The states are the rows of the table: ``N_s = n`` for the paper's posture-only
Q-table ``[n, n]``, ``N_s = S * n`` for the target-aware one ``[S*n, n]`` [ours]
(state = (target sector, posture)); ``Q~(., a)`` is then sorted over all
``S * n`` rows of column ``a`` and the weights are ``FitnessConfig.weights(S * n)``.

Any callable ``(q_table, usage) -> fitness`` can replace it in the GA step
(use ``functools.partial(qdsega_fitness, config=...)`` for other parameters).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import torch

__all__ = ["FitnessConfig", "FitnessFn", "qdsega_fitness"]

FitnessFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""``(q_table [..., N_s, n], usage [..., n]) -> fitness [..., n]`` (``N_s = n`` or ``S * n`` states)."""


@dataclass(frozen=True)
class FitnessConfig:
    """Parameters of :func:`qdsega_fitness` (defaults: the paper's values)."""

    k_f: float = 200.0
    """Weight of the usage term ``u(a)`` (the paper's ``k_f``)."""
    p: float = 0.1
    """Factor applied to negative Q-values (the paper's "ratio of reward to penalty"), ``>= 0``."""
    w_first: float = 0.6
    """Weight ``w_1`` of the largest ``Q~(., a)`` over states."""
    w_last: float = 0.4
    """Weight ``w_Ns`` of the smallest ``Q~(., a)`` over states."""
    full_weights: Sequence[float] | None = field(default=None)
    """Optional full weight vector ``w_1..w_Ns`` (descending-order ranks);
    overrides ``w_first``/``w_last`` and must have one weight per state."""

    def validate(self) -> "FitnessConfig":
        """Raise a ValueError naming the bad option and value."""
        for name in ("k_f", "p", "w_first", "w_last"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
                raise ValueError(f"FitnessConfig.{name} must be a real number, got {value!r}")
        if self.p < 0:
            raise ValueError(f"FitnessConfig.p must be >= 0 (a ratio), got {self.p!r}")
        return self

    def weights(
        self,
        n: int,
        *,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str | None = None,
    ) -> torch.Tensor:
        """``[n]`` weights of the states' Q~ values sorted in descending order.

        ``[w_first, 0, ..., 0, w_last]``; for ``n == 1`` the single state is
        both first and last and gets ``w_first + w_last``. ``full_weights``,
        if given, is returned as is (its length must be ``n``).
        """
        if self.full_weights is not None:
            w = torch.as_tensor(self.full_weights, dtype=dtype, device=device)
            if w.ndim != 1 or w.shape[0] != n:
                raise ValueError(
                    f"FitnessConfig.full_weights must have one weight per state ({n}), got shape {tuple(w.shape)}"
                )
            return w
        w = torch.zeros(n, dtype=dtype, device=device)
        if n > 0:
            w[0] += self.w_first
            w[-1] += self.w_last
        return w


def qdsega_fitness(
    q_table: torch.Tensor,
    usage: torch.Tensor,
    config: FitnessConfig | None = None,
) -> torch.Tensor:
    """Fitness of each individual used as an action (our reconstruction, see module doc).

    ::

        Q (rows: states, cols: actions)      Q~ (p = 0.1)      sorted desc per column
        [[ 10, -20],                         [[10, -2],        [[10,  5],   <- w_first
         [ -5,   5]]                          [-.5,  5]]        [-.5, -2]]  <- w_last

        F = 0.6 * [10, 5] + 0.4 * [-0.5, -2] + k_f * u

    Args:
        q_table: ``[..., n_states, n_actions]`` Q-values (in QDSEGA the
            actions are the ``n`` individuals and the states the ``n``
            individuals, or ``S * n`` (target sector, individual) pairs).
        usage: ``[..., n_actions]`` fraction of the greedy trial's steps that
            chose each action.
        config: parameters, :class:`FitnessConfig` defaults if ``None``.

    Returns:
        ``[..., n_actions]`` fitness, floating point.
    """
    config = (config or FitnessConfig()).validate()
    q_table = torch.as_tensor(q_table)
    if q_table.ndim < 2:
        raise ValueError(f"q_table must have shape [..., n_states, n_actions], got shape {tuple(q_table.shape)}")
    q_table = q_table.to(torch.promote_types(q_table.dtype, torch.float32))
    usage = torch.as_tensor(usage, device=q_table.device).to(q_table.dtype)
    if usage.shape[-1:] != q_table.shape[-1:]:
        raise ValueError(
            f"usage must have shape [..., n_actions] = [..., {q_table.shape[-1]}], got shape {tuple(usage.shape)}"
        )
    q_tilde = torch.where(q_table >= 0, q_table, config.p * q_table)
    ranked = q_tilde.sort(dim=-2, descending=True).values
    w = config.weights(q_table.shape[-2], dtype=q_table.dtype, device=q_table.device)
    return (w.unsqueeze(-1) * ranked).sum(-2) + config.k_f * usage
