"""One QDSEGA generation: GA on the postures, then Q-table restructuring.

In QDSEGA the ``n`` individuals (postures) are both the states and the actions
of the Q-table ``[n, n]`` (rows: current state, columns: action = next
posture). After the GA replaces some individuals, the Q-values learned among
the surviving ones are kept and everything that involves a new one restarts
at 0::

    old population  A B C D        new population  A C x y      (x, y new)
    parent_index                                   0 2 -1 -1

             A  B  C  D                      A  C  x  y
        A [ aa ab ac ad ]               A [ aa ac  0  0 ]
        B [ ba bb bc bd ]      ->       C [ ca cc  0  0 ]
        C [ ca cb cc cd ]               x [  0  0  0  0 ]
        D [ da db dc dd ]               y [  0  0  0  0 ]

With the target-aware state [ours] the table is ``[S*n, n]``: ``S`` blocks of ``n`` rows, one
per target sector (row ``sector * n + posture``); each block is restructured as above, so a
survivor keeps its values in every sector.

All functions are pure and batched over leading "many experiments" dims.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch

from envs.util.checks import check_choice
from envs.posture import NUM_LEGS, NUM_POSTURES, posture_index

from .fitness import FitnessConfig, FitnessFn, qdsega_fitness
from .operators import (
    CROSSOVER_METHODS,
    DUPLICATE_MODES,
    MUTATION_MODES,
    SELECTION_METHODS,
    CrossoverInfo,
    _as_population,
    check_int,
    check_probability,
    crossover,
    deduplicate,
    mutate,
    select_parents,
)

__all__ = [
    "Diversity",
    "GAConfig",
    "GAStepResult",
    "GenerationInfo",
    "diversity",
    "ga_step",
    "match_survivors",
    "next_generation",
    "restructure_q_table",
]


@dataclass
class GAConfig:
    """GA parameters of QDSEGA (defaults: the paper's values where it gives them)."""

    population_size: int = 50
    """Number of individuals ``n`` (states = actions of the Q-table), ``2..4**12``."""
    pc: float = 0.5
    """Crossover probability per individual, in ``[0, 1]``."""
    pm: float = 0.2
    """Mutation probability (per individual or per gene, see ``mutation``), in ``[0, 1]``."""
    k_sim: int = 4
    """Minimum number of equal genes at the same loci for a neighboring mate, ``0..12``."""
    crossover: str = "neighboring"
    """``"neighboring"`` (the paper's proposal) or ``"uniform"`` (conventional QDSEGA)."""
    elites: int = 2
    """Number of fittest individuals that survive unchanged (placed first), ``0..population_size``.
    Not given by the paper; a small number keeps the best postures and their Q-values."""
    selection: str = "tournament"
    """Parent selection: ``"tournament"``, ``"roulette"`` or ``"random"``."""
    tournament_size: int = 2
    """Contestants per tournament, ``>= 1``."""
    mutation: str = "individual"
    """``"individual"``: with probability ``pm`` one random leg's gene changes;
    ``"gene"``: each gene changes with probability ``pm``."""
    fresh_q_table: bool = False
    """If True, the whole Q-table restarts at 0 after each generation."""
    duplicates: str = "random"
    """What replaces a duplicate offspring [ours]: ``"random"`` (a random posture not in the
    population) or ``"mutate"`` (a one-gene mutant of it; see ``operators.deduplicate``)."""
    keep_greedy_path: bool = False
    """[ours] If True, every individual the greedy controller used (usage > 0) survives unchanged,
    as an elite, besides the ``elites`` fittest: the learned gait is never taken apart."""
    keep_start: bool = False
    """[ours] If True, the start individual (the one every trial starts from: the individual most
    like the start posture, ``qdsega.start_individual``) survives unchanged, as an elite, so the
    trial's first state and its Q-values carry over. Off, the paper's GA may replace it (it did in
    194 of 232 measured generation transitions); docs/algorithm.md, "The start individual"."""

    def validate(self) -> "GAConfig":
        """Raise a ValueError naming the bad option, its value and what is allowed."""
        check_int("GAConfig.population_size", self.population_size, 2, NUM_POSTURES)
        check_probability("GAConfig.pc", self.pc)
        check_probability("GAConfig.pm", self.pm)
        check_int("GAConfig.k_sim", self.k_sim, 0, NUM_LEGS)
        check_choice("GAConfig.crossover", self.crossover, CROSSOVER_METHODS)
        check_int("GAConfig.elites", self.elites, 0, self.population_size)
        check_choice("GAConfig.selection", self.selection, SELECTION_METHODS)
        check_int("GAConfig.tournament_size", self.tournament_size, 1)
        check_choice("GAConfig.mutation", self.mutation, MUTATION_MODES)
        check_choice("GAConfig.duplicates", self.duplicates, DUPLICATE_MODES)
        for name in ("fresh_q_table", "keep_greedy_path", "keep_start"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"GAConfig.{name} must be a bool, got {getattr(self, name)!r}")
        return self


class GenerationInfo(NamedTuple):
    """Details of :func:`next_generation`, for logging."""

    elite_index: torch.Tensor
    """``[..., elites]`` old indices of the elites (fittest first)."""
    selected: torch.Tensor
    """``[..., size - elites]`` old indices of the selected parents."""
    crossover: CrossoverInfo
    """What the crossover did among the selected parents."""
    replaced: torch.Tensor
    """``[..., size]`` bool: rows replaced by deduplication."""


def match_survivors(new_population: torch.Tensor, old_population: torch.Tensor) -> torch.Tensor:
    """``[..., m]`` index of the old individual with the same posture, or -1.

    Matching is by posture id, so an offspring identical to any old individual
    counts as a survivor of it. With duplicates in the old population, the
    first occurrence is used.
    """
    new_ids = posture_index(new_population)
    old_ids = posture_index(old_population)
    same = new_ids.unsqueeze(-1) == old_ids.unsqueeze(-2)  # [..., m, n]
    if same.shape[-1] == 0:
        return torch.full_like(new_ids, -1)
    first = same.to(torch.uint8).argmax(-1)
    return torch.where(same.any(-1), first, torch.full_like(first, -1))


def next_generation(
    population: torch.Tensor,
    fitness: torch.Tensor,
    config: GAConfig,
    *,
    generator: torch.Generator | None = None,
    return_info: bool = False,
    keep: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor] | tuple[torch.Tensor, torch.Tensor, GenerationInfo]:
    """One GA generation.

    ::

        old [n] --top fitness--> elites ---------------------------+--> dedup --> new [size]
                \\--select--> parents --crossover--> mutate -------/   (elites protected)

    The ``config.elites`` fittest individuals are kept unchanged and placed
    first (fittest first); the remaining ``config.population_size - elites``
    rows are offspring of selected parents (crossover among the selected
    parents, then mutation). Deduplication then makes the population distinct,
    never touching the elites (given a distinct old population).

    Args:
        population: ``[..., n, 12]`` genes.
        fitness: ``[..., n]`` fitness of each individual.
        config: GA parameters (validated here).
        generator: source of randomness.
        return_info: also return a :class:`GenerationInfo`.
        keep: optional bool ``[..., n]``: individuals that must survive unchanged. They become
            elites (fittest first, ahead of the other elites); the number of elites becomes
            ``max(config.elites, most kept in any experiment of the batch)``, at most ``n`` and
            at most ``population_size``.

    Returns:
        ``new_population [..., population_size, 12]`` int64 and
        ``parent_index [..., population_size]``: the index in the old
        population of the individual a row is an unchanged survivor of
        (matched by posture), or -1 for a new individual.
    """
    config.validate()
    population = _as_population(population, "population")
    fitness = torch.as_tensor(fitness, device=population.device)
    n = population.shape[-2]
    if fitness.shape != population.shape[:-1]:
        raise ValueError(
            f"fitness must have shape {tuple(population.shape[:-1])} (one value per individual), "
            f"got {tuple(fitness.shape)}"
        )
    if config.elites > n:
        raise ValueError(f"GAConfig.elites ({config.elites}) exceeds the population's {n} individuals")
    size, n_elites = config.population_size, config.elites

    ranked = torch.nan_to_num(fitness.to(torch.promote_types(fitness.dtype, torch.float32)), nan=-torch.inf)
    if keep is not None:
        keep = torch.as_tensor(keep, device=population.device).to(torch.bool)
        if keep.shape != population.shape[:-1]:
            raise ValueError(f"keep must have shape {tuple(population.shape[:-1])}, got {tuple(keep.shape)}")
        most = int(keep.sum(-1).max()) if keep.numel() else 0
        n_elites = min(max(n_elites, most), n, max(size - 1, config.elites))  # leave room for offspring
        # kept rows rank above every other row, in fitness order among themselves: rank by
        # (kept, fitness) through the fitness's ordinal rank (exact, unlike adding a big number)
        ordinal = ranked.argsort(dim=-1, stable=True).argsort(dim=-1).to(ranked.dtype)  # 0 = least fit
        ranked = ordinal + keep.to(ranked.dtype) * n
    elite_index = ranked.topk(n_elites, dim=-1).indices
    selected = select_parents(
        fitness,
        num=size - n_elites,
        method=config.selection,
        tournament_size=config.tournament_size,
        generator=generator,
    )
    gather = lambda idx: population.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, NUM_LEGS))  # noqa: E731
    offspring, cross_info = crossover(
        gather(selected),
        method=config.crossover,
        pc=config.pc,
        k_sim=config.k_sim,
        generator=generator,
        return_info=True,
    )
    offspring = mutate(offspring, pm=config.pm, per=config.mutation, generator=generator)

    candidates = torch.cat((gather(elite_index), offspring), dim=-2)
    is_elite = torch.arange(size, device=population.device) < n_elites
    new_population, replaced = deduplicate(
        candidates, generator=generator, protect=is_elite, return_replaced=True, replace=config.duplicates
    )

    parent_index = match_survivors(new_population, population)
    # Elites survive as themselves even if the old population had duplicates.
    parent_index[..., :n_elites] = torch.where(replaced[..., :n_elites], parent_index[..., :n_elites], elite_index)

    if return_info:
        info = GenerationInfo(elite_index=elite_index, selected=selected, crossover=cross_info, replaced=replaced)
        return new_population, parent_index, info
    return new_population, parent_index


def restructure_q_table(
    q_table: torch.Tensor,
    survivor_index: torch.Tensor,
    *,
    fresh: bool = False,
) -> torch.Tensor:
    """Carry the Q-values of surviving individuals over to the new population.

    ``new[k*m + i, j] = old[k*n + src_i, src_j]`` in every target sector ``k`` when both
    ``src_i = survivor_index[i]`` and ``src_j = survivor_index[j]`` are ``>= 0``; every entry
    involving a new individual (``-1``) is 0. ``fresh=True`` zeros the whole table.

    Args:
        q_table: ``[..., S*n, n]`` old Q-table (rows: states ``sector * n + posture``, cols:
            actions); ``S = 1`` is the paper's ``[..., n, n]``.
        survivor_index: ``[..., m]`` old index per new individual, or -1.
        fresh: restart every Q-value at 0.

    Returns:
        ``[..., S*m, m]`` new Q-table, same dtype and device.
    """
    q_table = torch.as_tensor(q_table)
    survivor_index = torch.as_tensor(survivor_index, device=q_table.device).long()
    n = q_table.shape[-1] if q_table.ndim >= 2 else 0
    if q_table.ndim < 2 or n == 0 or q_table.shape[-2] % n:
        raise ValueError(f"q_table must have shape [..., S*n, n], got {tuple(q_table.shape)}")
    sectors = q_table.shape[-2] // n
    if survivor_index.shape[:-1] != q_table.shape[:-2]:
        raise ValueError(
            f"survivor_index must have shape [{', '.join(map(str, q_table.shape[:-2]))}, m], "
            f"got {tuple(survivor_index.shape)}"
        )
    m = survivor_index.shape[-1]
    if bool(((survivor_index < -1) | (survivor_index >= n)).any()):
        raise ValueError(f"survivor_index entries must be -1 or an old index in 0..{n - 1}")
    batch = q_table.shape[:-2]
    if fresh:
        return q_table.new_zeros((*batch, sectors * m, m))
    blocks = q_table.reshape(*batch, sectors, n, n)  # one [n, n] block per target sector
    src = survivor_index.clamp(min=0).unsqueeze(-2).expand(*batch, sectors, m)  # [..., S, m]
    rows = blocks.gather(-2, src.unsqueeze(-1).expand(*src.shape, n))  # [..., S, m, n]
    both = rows.gather(-1, src.unsqueeze(-2).expand(*batch, sectors, m, m))  # [..., S, m, m]
    alive = survivor_index >= 0
    keep = (alive.unsqueeze(-1) & alive.unsqueeze(-2)).unsqueeze(-3)  # [..., 1, m, m]
    return torch.where(keep, both, torch.zeros_like(both)).reshape(*batch, sectors * m, m)


class Diversity(NamedTuple):
    """Population diversity, per experiment."""

    mean_hamming: torch.Tensor
    """``[...]`` float: mean number of differing genes over pairs ``i != j`` (0..12)."""
    unique: torch.Tensor
    """``[...]`` int64: number of distinct postures."""


def diversity(population: torch.Tensor) -> Diversity:
    """Mean pairwise Hamming distance over genes and number of unique postures.

    ::

        A: 0 0 0 ...      d(A, B) = 2, d(A, C) = 0, d(B, C) = 2
        B: 1 2 0 ...      mean_hamming = 4/3, unique = 2
        C: 0 0 0 ...
    """
    population = _as_population(population, "population")
    n = population.shape[-2]
    differing = (population.unsqueeze(-2) != population.unsqueeze(-3)).sum(-1)  # [..., n, n], 0 on diagonal
    pairs = max(n * (n - 1), 1)
    mean_hamming = differing.sum((-2, -1)).to(torch.float32) / pairs
    ids = posture_index(population).sort(-1).values
    unique = (ids[..., 1:] != ids[..., :-1]).sum(-1) + int(n > 0)
    return Diversity(mean_hamming=mean_hamming, unique=unique)


class GAStepResult(NamedTuple):
    """Result of :func:`ga_step`."""

    population: torch.Tensor
    """``[..., population_size, 12]`` new population."""
    q_table: torch.Tensor
    """``[..., S * population_size, population_size]`` restructured Q-table (``S`` target sectors)."""
    parent_index: torch.Tensor
    """``[..., population_size]`` old index of each survivor, -1 for new individuals."""
    fitness: torch.Tensor
    """``[..., n]`` fitness of the old population."""
    info: GenerationInfo


def ga_step(
    population: torch.Tensor,
    q_table: torch.Tensor,
    usage: torch.Tensor,
    config: GAConfig,
    *,
    fitness_fn: FitnessFn | None = None,
    generator: torch.Generator | None = None,
    start: torch.Tensor | None = None,
) -> GAStepResult:
    """Fitness -> :func:`next_generation` -> :func:`restructure_q_table`.

    ``q_table``: ``[..., S*n, n]`` (``S`` target sectors, 1 for the paper's posture-only state);
    ``usage``: ``[..., n]``.

    ``fitness_fn(q_table, usage) -> [..., n]`` is any fitness;
    :func:`~qdsega_torch.ga.fitness.qdsega_fitness` with default
    :class:`~qdsega_torch.ga.fitness.FitnessConfig` if ``None``.

    ``start``: ``[...]`` int64 index of the start individual, required with ``config.keep_start``
    (which keeps it, as ``keep_greedy_path`` keeps the used ones).
    """
    if fitness_fn is None:
        fitness = qdsega_fitness(q_table, usage, FitnessConfig())
    else:
        fitness = fitness_fn(q_table, usage)
    keep = usage > 0 if config.keep_greedy_path else None
    if config.keep_start:
        if start is None:
            raise ValueError("GAConfig.keep_start needs ga_step(..., start=<index of the start individual>)")
        start = torch.as_tensor(start, device=population.device)
        is_start = torch.arange(population.shape[-2], device=population.device) == start.unsqueeze(-1)
        keep = is_start if keep is None else keep | is_start
    new_population, parent_index, info = next_generation(
        population, fitness, config, generator=generator, return_info=True, keep=keep
    )
    new_q = restructure_q_table(q_table, parent_index, fresh=config.fresh_q_table)
    return GAStepResult(new_population, new_q, parent_index, fitness, info)
