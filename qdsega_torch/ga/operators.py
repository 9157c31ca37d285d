"""GA operators for QDSEGA as pure tensor functions.

Every operator takes tensors first and keyword-only options after, works on
any number of leading "many experiments" dims, draws its randomness from an
explicit ``generator`` (``None`` = torch's global RNG) and creates tensors on
the input's device. A population is ``[..., n, 12]`` int genes in ``0..3``
(see :mod:`envs.posture`); results are int64.

Randomness is drawn in a fixed order and amount that depends only on shapes,
never on the values drawn, so a seeded generator reproduces results exactly.
"""

from __future__ import annotations

from typing import Literal, NamedTuple, Sequence

import torch

from envs.util.checks import check_choice
from envs.posture import (
    NUM_GENE_VALUES,
    NUM_LEGS,
    NUM_POSTURES,
    bits_to_genes,
    genes_to_bits,
    posture_from_index,
    posture_index,
    validate_genes,
)

__all__ = [
    "CROSSOVER_METHODS",
    "DUPLICATE_MODES",
    "MUTATION_MODES",
    "SELECTION_METHODS",
    "CrossoverInfo",
    "crossover",
    "deduplicate",
    "mutate",
    "random_population",
    "seed_population",
    "select_parents",
    "similarity",
]

CrossoverMethod = Literal["uniform", "neighboring"]
MutationMode = Literal["individual", "gene"]
SelectionMethod = Literal["tournament", "roulette", "random"]

CROSSOVER_METHODS: tuple[str, ...] = ("uniform", "neighboring")
MUTATION_MODES: tuple[str, ...] = ("individual", "gene")
SELECTION_METHODS: tuple[str, ...] = ("tournament", "roulette", "random")
DUPLICATE_MODES: tuple[str, ...] = ("random", "mutate")

# Random rounds before deduplicate falls back to deterministic free ids; a
# collision per round has probability ~ n**2 / 4**12, so this is never hit in
# practice but bounds the loop.
_DEDUP_RANDOM_ROUNDS = 8


# --------------------------------------------------------------------------- #
# validation helpers
# --------------------------------------------------------------------------- #


def _as_population(genomes: torch.Tensor, name: str = "genomes") -> torch.Tensor:
    """Check ``[..., n, 12]`` genes in 0..3 and return them as int64."""
    if not isinstance(genomes, torch.Tensor):
        genomes = torch.as_tensor(genomes)
    if genomes.ndim < 2:
        raise ValueError(f"{name} must have shape [..., n, {NUM_LEGS}], got shape {tuple(genomes.shape)}")
    return validate_genes(genomes, what=name)


def check_probability(name: str, value: float) -> float:
    """Raise a ValueError naming ``name`` unless ``0 <= value <= 1``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return float(value)


def check_int(name: str, value: int, low: int, high: int | None = None) -> int:
    """Raise a ValueError naming ``name`` unless ``value`` is an int in ``low..high``."""
    ok = isinstance(value, int) and not isinstance(value, bool)
    ok = ok and value >= low and (high is None or value <= high)
    if not ok:
        allowed = f"{low}..{high}" if high is not None else f">= {low}"
        raise ValueError(f"{name} must be an integer in {allowed}, got {value!r}")
    return value


def _rand(shape: Sequence[int], generator: torch.Generator | None, device: torch.device) -> torch.Tensor:
    return torch.rand(tuple(shape), generator=generator, device=device)


def _gather_rows(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``x [..., n, d]``, ``index [..., m]`` -> ``x[..., index, :]`` as ``[..., m, d]``."""
    return x.gather(-2, index.unsqueeze(-1).expand(*index.shape, x.shape[-1]))


# --------------------------------------------------------------------------- #
# similarity
# --------------------------------------------------------------------------- #


def similarity(genomes: torch.Tensor) -> torch.Tensor:
    """Number of equal genes at the same loci, for every pair of individuals.

    ::

        i: 0 1 2 3 0 0 1 1 2 2 3 3
        j: 0 1 3 3 1 0 1 2 2 0 3 1
           = =   =   = =   =   =      -> similarity[i, j] = 7

    Args:
        genomes: ``[..., n, 12]`` genes.

    Returns:
        ``[..., n, n]`` int64, symmetric, 12 on the diagonal.
    """
    genomes = _as_population(genomes)
    return (genomes.unsqueeze(-2) == genomes.unsqueeze(-3)).sum(-1)


# --------------------------------------------------------------------------- #
# crossover
# --------------------------------------------------------------------------- #


class CrossoverInfo(NamedTuple):
    """What :func:`crossover` did, per individual (all ``[..., n]``).

    The share of crossovers that found an eligible mate is
    ``crossed.sum() / attempted.sum()``.
    """

    attempted: torch.Tensor
    """bool: the individual drew a crossover (probability ``pc``)."""
    had_mate: torch.Tensor
    """bool: at least one other individual was eligible as its mate."""
    crossed: torch.Tensor
    """bool: ``attempted & had_mate``, the individual was actually crossed."""
    mate: torch.Tensor
    """int64: index of the drawn mate among the parents, -1 where none was eligible."""


def crossover(
    parents: torch.Tensor,
    *,
    method: CrossoverMethod = "neighboring",
    pc: float,
    k_sim: int = 4,
    swap_prob: float = 0.5,
    generator: torch.Generator | None = None,
    return_info: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, CrossoverInfo]:
    """One offspring per parent: parent ``i`` crossed with a mate, or unchanged.

    Each individual undergoes crossover with probability ``pc``. Its mate is
    drawn uniformly among the *eligible* other individuals:

    - ``"uniform"`` (conventional QDSEGA, Ito & Matsuno 2002): every other
      individual is eligible.
    - ``"neighboring"`` (the paper's proposal): only the others that share at
      least ``k_sim`` genes at the same loci (:func:`similarity`). With no
      eligible mate, the individual is left unchanged. The paper says "more
      than k_sim"; we read it as ``>= k_sim`` so ``k_sim=0`` is the
      conventional crossover and ``k_sim=12`` only mates identical postures.

    The exchange is a uniform crossover on the 24-bit view
    (:func:`envs.posture.genes_to_bits`): each bit comes from the mate with
    probability ``swap_prob``::

        parent i : 0 1 1 0 1 0 0 1 ...   (24 bits)
        mate     : 1 1 0 0 0 0 1 1 ...
        coin     : . M M . M . . . ...   (M: bit taken from the mate)
        offspring: 0 1 0 0 0 0 0 1 ...

    Only row ``i`` is written (one child per parent); the mate is not changed.
    Mates are drawn as tensor ops: i.i.d. random keys, masked by eligibility,
    argmax per row.

    Args:
        parents: ``[..., n, 12]`` genes.
        method: ``"uniform"`` or ``"neighboring"``.
        pc: crossover probability per individual, in ``[0, 1]``.
        k_sim: minimum similarity of a neighboring mate, in ``0..12``.
        swap_prob: probability that a bit comes from the mate, in ``[0, 1]``.
        generator: source of randomness.
        return_info: also return a :class:`CrossoverInfo`.

    Returns:
        ``[..., n, 12]`` int64 offspring, and the info if ``return_info``.
    """
    check_choice("crossover method", method, CROSSOVER_METHODS)
    pc = check_probability("pc", pc)
    k_sim = check_int("k_sim", k_sim, 0, NUM_LEGS)
    swap_prob = check_probability("swap_prob", swap_prob)
    parents = _as_population(parents, "parents")
    *batch, n, _ = parents.shape
    device = parents.device

    # Fixed draws (independent of method and values) keep seeded runs comparable:
    # uniform and neighboring with k_sim=0 give identical results.
    attempted = _rand((*batch, n), generator, device) < pc
    keys = _rand((*batch, n, n), generator, device)
    coins = _rand((*batch, n, 2 * NUM_LEGS), generator, device) < swap_prob

    eligible = ~torch.eye(n, dtype=torch.bool, device=device)
    if method == "neighboring":
        eligible = eligible & (similarity(parents) >= k_sim)
    else:
        eligible = eligible.expand(*batch, n, n)
    had_mate = eligible.any(-1)
    if n > 0:
        # keys are in [0, 1), so -1 never wins over an eligible entry.
        drawn = torch.where(eligible, keys, torch.full_like(keys, -1.0)).argmax(-1)
    else:
        drawn = torch.zeros((*batch, 0), dtype=torch.int64, device=device)
    mate = torch.where(had_mate, drawn, torch.full_like(drawn, -1))
    crossed = attempted & had_mate

    own_bits = genes_to_bits(parents)
    mate_bits = genes_to_bits(_gather_rows(parents, mate.clamp(min=0)))
    take = coins & crossed.unsqueeze(-1)
    offspring = bits_to_genes(torch.where(take, mate_bits, own_bits))

    if return_info:
        return offspring, CrossoverInfo(attempted=attempted, had_mate=had_mate, crossed=crossed, mate=mate)
    return offspring


# --------------------------------------------------------------------------- #
# mutation
# --------------------------------------------------------------------------- #


def mutate(
    genomes: torch.Tensor,
    *,
    pm: float,
    per: MutationMode = "individual",
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Replace genes by a *different* random gene value.

    - ``per="individual"`` (default): each individual is mutated with
      probability ``pm``; a mutated individual gets one uniformly chosen leg's
      gene replaced by one of the 3 other values, so it always changes, by
      exactly one gene (one leg moves: a small change, in the spirit of the
      neighboring crossover).
    - ``per="gene"``: each of the 12 genes is replaced independently with
      probability ``pm``, again by one of the 3 other values.

    ::

        before: 0 1 2 3 0 1 2 3 0 1 2 3
                      ^ leg 3 drawn, offset 2 -> (3 + 2) % 4 = 1
        after : 0 1 2 1 0 1 2 3 0 1 2 3

    Args:
        genomes: ``[..., n, 12]`` genes.
        pm: mutation probability (per individual or per gene), in ``[0, 1]``.
        per: ``"individual"`` or ``"gene"``.
        generator: source of randomness.

    Returns:
        ``[..., n, 12]`` int64 genes.
    """
    pm = check_probability("pm", pm)
    check_choice("mutation mode (per)", per, MUTATION_MODES)
    genomes = _as_population(genomes)
    *batch, n, legs = genomes.shape
    device = genomes.device

    if per == "individual":
        hit = _rand((*batch, n), generator, device) < pm
        leg = torch.randint(0, legs, (*batch, n), generator=generator, device=device)
        offset = torch.randint(1, NUM_GENE_VALUES, (*batch, n), generator=generator, device=device)
        at_leg = torch.arange(legs, device=device) == leg.unsqueeze(-1)
        where = hit.unsqueeze(-1) & at_leg
        offset = offset.unsqueeze(-1)
    else:
        where = _rand((*batch, n, legs), generator, device) < pm
        offset = torch.randint(1, NUM_GENE_VALUES, (*batch, n, legs), generator=generator, device=device)
    # An offset in 1..3 modulo 4 is a uniform draw among the other 3 values.
    return torch.where(where, (genomes + offset) % NUM_GENE_VALUES, genomes)


# --------------------------------------------------------------------------- #
# selection
# --------------------------------------------------------------------------- #


def select_parents(
    fitness: torch.Tensor,
    *,
    num: int,
    method: SelectionMethod = "tournament",
    tournament_size: int = 2,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Indices of ``num`` parents drawn (with replacement) by fitness.

    - ``"tournament"`` (default): ``tournament_size`` contestants drawn
      uniformly with replacement, the fittest wins (first contestant on ties)::

          fitness:   [3.0, 9.0, 1.0, 5.0]
          contest:   (2, 3) -> 3     (0, 1) -> 1     (2, 2) -> 2

    - ``"roulette"``: probability proportional to ``fitness - min(fitness)``
      (fitness may be negative); the worst is never drawn unless all are
      equal, in which case the draw is uniform.
    - ``"random"``: uniform, ignoring fitness.

    NaN fitness counts as the worst.

    Args:
        fitness: ``[..., n]`` floats.
        num: number of parents to draw, ``>= 0``.
        method: ``"tournament"``, ``"roulette"`` or ``"random"``.
        tournament_size: contestants per tournament, ``>= 1``.
        generator: source of randomness.

    Returns:
        ``[..., num]`` int64 indices into the ``n`` individuals.
    """
    check_choice("selection method", method, SELECTION_METHODS)
    num = check_int("num", num, 0)
    tournament_size = check_int("tournament_size", tournament_size, 1)
    fitness = torch.as_tensor(fitness)
    if fitness.ndim < 1 or fitness.shape[-1] < 1:
        raise ValueError(f"fitness must have shape [..., n] with n >= 1, got shape {tuple(fitness.shape)}")
    fitness = fitness.to(torch.promote_types(fitness.dtype, torch.float32))
    fitness = torch.nan_to_num(fitness, nan=-torch.inf)
    *batch, n = fitness.shape
    device = fitness.device

    if method == "tournament":
        contestants = torch.randint(0, n, (*batch, num, tournament_size), generator=generator, device=device)
        scores = fitness.gather(-1, contestants.flatten(-2)).view(*batch, num, tournament_size)
        winner = scores.argmax(-1, keepdim=True)  # first maximum on ties
        return contestants.gather(-1, winner).squeeze(-1)
    if method == "random":
        return torch.randint(0, n, (*batch, num), generator=generator, device=device)
    # roulette: multinomial is 1-D/2-D only, so flatten the experiment dims.
    finite = torch.where(torch.isfinite(fitness), fitness, torch.full_like(fitness, torch.inf))
    weights = torch.where(torch.isfinite(fitness), fitness - finite.amin(-1, keepdim=True), torch.zeros_like(fitness))
    total = weights.sum(-1, keepdim=True)
    weights = torch.where(total > 0, weights, torch.ones_like(weights))
    if num == 0:
        return torch.zeros((*batch, 0), dtype=torch.int64, device=device)
    drawn = torch.multinomial(weights.reshape(-1, n), num, replacement=True, generator=generator)
    return drawn.reshape(*batch, num)


# --------------------------------------------------------------------------- #
# deduplication and random populations
# --------------------------------------------------------------------------- #


def _duplicates(ids: torch.Tensor, priority: torch.Tensor) -> torch.Tensor:
    """bool ``[..., n]``: rows whose id also belongs to a row of lower priority.

    Priorities are distinct, so exactly one row per id (the lowest priority)
    is not a duplicate. Sort-based, O(n log n).
    """
    n = ids.shape[-1]
    key = ids * (3 * n) + priority  # priority < 3n; fits int64 easily
    order = key.argsort(-1)
    sorted_ids = ids.gather(-1, order)
    dup_sorted = torch.zeros_like(sorted_ids, dtype=torch.bool)
    dup_sorted[..., 1:] = sorted_ids[..., 1:] == sorted_ids[..., :-1]
    return torch.zeros_like(dup_sorted).scatter(-1, order, dup_sorted)


def _kth_free_id(ids: torch.Tensor, taken: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """The ``k``-th (0-based) posture id not among ``ids[taken]``, per experiment.

    With the taken ids sorted as ``s_0 < s_1 < ...``, ``s_i - i`` counts the
    free ids below ``s_i``, so the k-th free id is ``k + #{i: s_i - i <= k}``.
    """
    n = ids.shape[-1]
    pos = torch.arange(n, device=ids.device)
    # Untaken rows become sentinels far above every id (and every valid k).
    s = torch.where(taken, ids, 2 * NUM_POSTURES + pos).sort(-1).values
    below = (s - pos).contiguous()
    return k + torch.searchsorted(below, k.contiguous(), right=True)


def deduplicate(
    genomes: torch.Tensor,
    *,
    generator: torch.Generator | None = None,
    protect: torch.Tensor | None = None,
    return_replaced: bool = False,
    replace: str = "random",
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Replace duplicate individuals by postures not in the population.

    Of each group of equal postures, one row is kept: a protected row if the
    group has one (elites), else the first occurrence. The others get
    uniformly random postures that are not in the population::

        row:      0  1  2  3  4             (posture ids)
        before:   A  B  A  C  B
        after:    A  B  x  C  y             x, y random, distinct, not in {A, B, C}

    With ``replace="mutate"`` a duplicate first becomes a one-gene mutant of
    itself (one leg drawn, its gene moved to one of the 3 other values; up to
    ``_DEDUP_MUTATION_ROUNDS`` rounds while it still collides), so a copy of a
    good posture turns into a neighbour of it instead of a random posture; only
    what still collides after that gets random postures as above::

        before:   A  B  A  C  B
        after:    A  B  A' C  B'            A' = A with one gene changed

    Replacements are drawn in at most a few random rounds (a new posture can
    only collide with another new one); should collisions remain after that,
    the rest get the smallest free ids, deterministically. The result is
    always distinct.

    Args:
        genomes: ``[..., n, 12]`` genes, ``n <= 4**12``.
        generator: source of randomness.
        protect: bool, broadcastable to ``[..., n]``: rows kept in preference
            to unprotected equal rows. Protected rows are never replaced unless
            two protected rows are equal (then the later one is).
        return_replaced: also return the bool ``[..., n]`` mask of replaced rows.
        replace: ``"random"`` (default) or ``"mutate"`` (see above). [ours]

    Returns:
        ``[..., n, 12]`` int64 distinct genes, and the mask if ``return_replaced``.
    """
    if isinstance(genomes, torch.Tensor) and genomes.ndim >= 2 and genomes.shape[-2] > NUM_POSTURES:
        raise ValueError(f"cannot have {genomes.shape[-2]} distinct postures; there are only {NUM_POSTURES}")
    check_choice("deduplicate replace", replace, DUPLICATE_MODES)
    genomes = _as_population(genomes)
    n = genomes.shape[-2]
    device = genomes.device
    pos = torch.arange(n, device=device).expand(genomes.shape[:-1])
    if protect is None:
        protected = torch.zeros(genomes.shape[:-1], dtype=torch.bool, device=device)
    else:
        protected = torch.as_tensor(protect, device=device).to(torch.bool).expand(genomes.shape[:-1])

    replaced = torch.zeros(genomes.shape[:-1], dtype=torch.bool, device=device)
    if replace == "mutate":
        genomes, replaced = _mutate_duplicates(genomes, pos, protected, generator)
    ids = posture_index(genomes)
    # Keeper of a group: protected < unprotected original < replaced row, then position.
    for round_ in range(_DEDUP_RANDOM_ROUNDS + 1):
        band = torch.where(replaced, 2, torch.where(protected, 0, 1))
        dup = _duplicates(ids, pos + n * band)  # distinct priorities < 3n
        if n == 0 or not bool(dup.any()):
            break
        taken = ~dup
        free = NUM_POSTURES - taken.sum(-1, keepdim=True)
        if round_ < _DEDUP_RANDOM_ROUNDS:
            raw = torch.randint(0, 2**48, ids.shape, generator=generator, device=device)
            k = raw % free  # bias < 4**12 / 2**48, negligible
        else:
            k = dup.long().cumsum(-1) - 1  # distinct k per duplicate -> distinct ids
        ids = torch.where(dup, _kth_free_id(ids, taken, k), ids)
        replaced = replaced | dup

    out = posture_from_index(ids)
    if return_replaced:
        return out, replaced
    return out


_DEDUP_MUTATION_ROUNDS = 4
"""Rounds of one-gene mutation of still-colliding duplicates before ``replace="mutate"`` falls back
to random postures (a mutant collides with probability ~ n / 36, so 4 rounds leave ~1e-4)."""


def _mutate_duplicates(genomes, pos, protected, generator):
    """Turn every non-keeper duplicate into a one-gene mutant of itself, in a few rounds.

    Each round draws one leg and one offset for *every* row (a fixed amount of randomness), and
    applies them to the rows that still duplicate a higher-priority row."""
    *batch, n, legs = genomes.shape
    device = genomes.device
    changed = torch.zeros(genomes.shape[:-1], dtype=torch.bool, device=device)
    for _ in range(_DEDUP_MUTATION_ROUNDS):
        ids = posture_index(genomes)
        dup = _duplicates(ids, pos + n * torch.where(protected, 0, 1))
        if not bool(dup.any()):
            break
        leg = torch.randint(0, legs, (*batch, n), generator=generator, device=device)
        offset = torch.randint(1, NUM_GENE_VALUES, (*batch, n), generator=generator, device=device)
        at_leg = (torch.arange(legs, device=device) == leg.unsqueeze(-1)) & dup.unsqueeze(-1)
        genomes = torch.where(at_leg, (genomes + offset.unsqueeze(-1)) % NUM_GENE_VALUES, genomes)
        changed = changed | dup
    return genomes, changed


def random_population(
    batch_shape: int | Sequence[int],
    n: int,
    *,
    generator: torch.Generator | None = None,
    device: torch.device | str | None = None,
) -> torch.Tensor:
    """``[*batch_shape, n, 12]`` int64 uniformly random, distinct postures.

    ``device`` defaults to the generator's device (CPU without a generator).
    """
    if isinstance(batch_shape, int):
        batch_shape = (batch_shape,)
    batch_shape = tuple(check_int("batch_shape entry", b, 0) for b in batch_shape)
    n = check_int("n", n, 0, NUM_POSTURES)
    if device is None:
        device = generator.device if generator is not None else torch.device("cpu")
    ids = torch.randint(0, NUM_POSTURES, (*batch_shape, n), generator=generator, device=device)
    return deduplicate(posture_from_index(ids), generator=generator)


def seed_population(population: torch.Tensor, seeds: torch.Tensor, *, generator: torch.Generator | None = None) -> torch.Tensor:
    """``population`` ``[..., n, 12]`` with its first ``k`` rows replaced by the ``seeds`` ``[k, 12]``
    (the same seeds in every experiment), then made distinct again with the seeds protected::

        population:  r0 r1 r2 r3 r4 r5        (random postures)
        seeds:       S0 S1                    k = 2
        result:      S0 S1 r2 r3 r4 r5        an r equal to a seed is redrawn (deduplicate)

    [ours] A start population that holds given postures (``QDSEGAConfig.start_population``), e.g.
    the named gaits' cycles, to measure whether a learner that has the turning postures uses them.

    Raises ``ValueError`` when the seeds repeat a posture or do not fit (``k > n``).
    """
    population = _as_population(population)
    seeds = torch.as_tensor(seeds, dtype=torch.int64, device=population.device)
    if seeds.ndim != 2 or seeds.shape[-1] != NUM_LEGS:
        raise ValueError(f"seeds must be [k, {NUM_LEGS}] genes, got shape {tuple(seeds.shape)}")
    validate_genes(seeds, what="seeds")
    k, n = seeds.shape[0], population.shape[-2]
    if k > n:
        raise ValueError(f"{k} seed postures do not fit a population of n = {n}; use n >= {k}")
    if int(posture_index(seeds).unique().numel()) != k:
        raise ValueError("seed postures must be distinct")
    out = population.clone()
    out[..., :k, :] = seeds
    protect = torch.arange(n, device=population.device) < k
    return deduplicate(out, generator=generator, protect=protect)
