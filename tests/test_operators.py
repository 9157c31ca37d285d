"""Behaviour of the GA operators in qdsega_torch.ga.operators."""

import pytest
import torch

from envs.posture import genes_to_bits, posture_from_index, posture_index
from qdsega_torch.ga import operators
from qdsega_torch.ga.operators import (
    crossover,
    deduplicate,
    mutate,
    random_population,
    select_parents,
    similarity,
)


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def distinct(pop: torch.Tensor) -> bool:
    ids = posture_index(pop)
    return bool((ids.sort(-1).values.diff(dim=-1) != 0).all())


def near_population(n: int = 40, seed: int = 0) -> torch.Tensor:
    """Distinct postures close to one another, so similarities spread over 0..12."""
    g = gen(seed)
    base = torch.randint(0, 4, (1, 12), generator=g)
    noise = torch.randint(0, 4, (n, 12), generator=g)
    pop = torch.where(torch.rand(n, 12, generator=g) < 0.5, noise, base)
    return deduplicate(pop, generator=g)


# --------------------------------------------------------------------------- similarity


def test_similarity_hand_made():
    a = torch.zeros(12, dtype=torch.long)
    b = torch.tensor([0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3])
    c = torch.full((12,), 3)
    sim = similarity(torch.stack([a, b, c]))
    expected = torch.tensor([[12, 3, 0], [3, 12, 3], [0, 3, 12]])
    assert sim.dtype == torch.int64
    assert torch.equal(sim, expected)


def test_similarity_batched_matches_loop():
    pop = torch.randint(0, 4, (2, 3, 5, 12), generator=gen())
    sim = similarity(pop)
    assert sim.shape == (2, 3, 5, 5)
    for i in range(5):
        for j in range(5):
            assert torch.equal(sim[..., i, j], (pop[..., i, :] == pop[..., j, :]).sum(-1))


def test_similarity_rejects_bad_genes():
    with pytest.raises(ValueError, match="gene 4"):
        similarity(torch.full((3, 12), 4))


# --------------------------------------------------------------------------- crossover


@pytest.mark.parametrize("k_sim", [4, 7, 9])
def test_neighboring_never_mates_below_k_sim(k_sim):
    pop = near_population()
    out, info = crossover(pop, method="neighboring", pc=1.0, k_sim=k_sim, generator=gen(1), return_info=True)
    sim = similarity(pop)
    idx = torch.arange(pop.shape[0])
    mated = info.mate >= 0
    assert mated.any() and (sim < k_sim).any()  # the population has pairs on both sides of k_sim
    assert (sim[idx[mated], info.mate[mated]] >= k_sim).all()
    assert (info.mate[mated] != idx[mated]).all()
    # no mate exactly where no other individual is similar enough
    others_ok = ((sim >= k_sim) & ~torch.eye(len(pop), dtype=torch.bool)).any(-1)
    assert torch.equal(info.had_mate, others_ok)
    assert torch.equal(info.crossed, info.attempted & info.had_mate)
    assert torch.equal(out[~info.crossed], pop[~info.crossed])


def test_neighboring_k_sim_0_is_uniform():
    pop = random_population((), 30, generator=gen())
    a, ia = crossover(pop, method="uniform", pc=0.7, generator=gen(5), return_info=True)
    b, ib = crossover(pop, method="neighboring", pc=0.7, k_sim=0, generator=gen(5), return_info=True)
    assert torch.equal(a, b)
    assert torch.equal(ia.mate, ib.mate)
    assert ia.had_mate.all()
    assert not torch.equal(a, pop)


def test_neighboring_k_sim_12_distinct_population_no_crossover():
    pop = random_population((3,), 30, generator=gen())
    out, info = crossover(pop, method="neighboring", pc=1.0, k_sim=12, generator=gen(2), return_info=True)
    assert torch.equal(out, pop)
    assert not info.had_mate.any() and not info.crossed.any()
    assert (info.mate == -1).all()
    assert info.attempted.all()


def test_offspring_bits_come_from_parent_or_mate():
    pop = random_population((), 40, generator=gen())
    out, info = crossover(pop, method="uniform", pc=1.0, generator=gen(3), return_info=True)
    own, child = genes_to_bits(pop), genes_to_bits(out)
    mate = genes_to_bits(pop[info.mate])
    assert ((child == own) | (child == mate)).all()
    # with swap_prob 0.5 both sources appear
    assert ((child != own) & (child == mate)).any()
    assert ((child == own) & (child != mate)).any()


def test_swap_prob_one_copies_mate():
    pop = random_population((), 20, generator=gen())
    out, info = crossover(pop, method="uniform", pc=1.0, swap_prob=1.0, generator=gen(), return_info=True)
    assert torch.equal(out, pop[info.mate])


def test_pc_zero_is_identity():
    pop = random_population((2,), 25, generator=gen())
    out, info = crossover(pop, method="uniform", pc=0.0, generator=gen(4), return_info=True)
    assert torch.equal(out, pop)
    assert not info.attempted.any()


def test_crossover_rate_follows_pc():
    pop = random_population((50,), 40, generator=gen())
    _, info = crossover(pop, method="uniform", pc=0.5, generator=gen(7), return_info=True)
    assert abs(info.crossed.float().mean().item() - 0.5) < 0.05


def test_crossover_deterministic_with_seed():
    pop = random_population((2,), 30, generator=gen())
    a = crossover(pop, method="neighboring", pc=0.5, generator=gen(9))
    b = crossover(pop, method="neighboring", pc=0.5, generator=gen(9))
    c = crossover(pop, method="neighboring", pc=0.5, generator=gen(10))
    assert torch.equal(a, b)
    assert not torch.equal(a, c)


def test_crossover_batched_shapes_and_per_experiment_mates():
    pop = random_population((2, 3), 20, generator=gen())
    # make experiment [1, 2] a near population so neighboring finds mates there
    pop[1, 2] = near_population(20, seed=3)
    out, info = crossover(pop, method="neighboring", pc=1.0, k_sim=6, generator=gen(1), return_info=True)
    assert out.shape == pop.shape and out.dtype == torch.int64
    assert info.mate.shape == info.crossed.shape == (2, 3, 20)
    sim = similarity(pop)
    mated = info.mate >= 0
    assert mated[1, 2].any()
    # mates index within their own experiment and respect k_sim there
    got = sim.gather(-1, info.mate.clamp(min=0).unsqueeze(-1)).squeeze(-1)
    assert (got[mated] >= 6).all()


def test_crossover_validation():
    pop = random_population((), 5, generator=gen())
    with pytest.raises(ValueError, match="valid choices: uniform, neighboring"):
        crossover(pop, method="onepoint", pc=0.5)
    with pytest.raises(ValueError, match=r"k_sim.*13"):
        crossover(pop, pc=0.5, k_sim=13)
    with pytest.raises(ValueError, match=r"k_sim.*-1"):
        crossover(pop, pc=0.5, k_sim=-1)
    with pytest.raises(ValueError, match=r"pc.*1\.5"):
        crossover(pop, pc=1.5)
    with pytest.raises(ValueError, match=r"pc.*-0\.1"):
        crossover(pop, pc=-0.1)
    with pytest.raises(ValueError, match="swap_prob"):
        crossover(pop, pc=0.5, swap_prob=2.0)


def test_crossover_single_individual_has_no_mate():
    pop = random_population((), 1, generator=gen())
    out, info = crossover(pop, method="uniform", pc=1.0, generator=gen(), return_info=True)
    assert torch.equal(out, pop) and not info.had_mate.any()


# --------------------------------------------------------------------------- mutation


def test_mutate_per_individual_pm1_changes_exactly_one_gene_each():
    pop = random_population((3,), 50, generator=gen())
    out = mutate(pop, pm=1.0, generator=gen(1))
    assert torch.equal((out != pop).sum(-1), torch.ones(3, 50, dtype=torch.long))
    assert ((out >= 0) & (out <= 3)).all()


def test_mutate_per_gene_pm1_changes_every_gene():
    pop = random_population((), 50, generator=gen())
    out = mutate(pop, pm=1.0, per="gene", generator=gen(1))
    assert (out != pop).all()


def test_mutate_pm0_identity_and_rate():
    pop = random_population((), 50, generator=gen())
    assert torch.equal(mutate(pop, pm=0.0, generator=gen()), pop)
    big = random_population((40,), 50, generator=gen())
    changed = (mutate(big, pm=0.2, generator=gen(2)) != big).any(-1).float().mean().item()
    assert abs(changed - 0.2) < 0.04


def test_mutate_new_values_uniform_over_other_three():
    pop = torch.zeros(3000, 12, dtype=torch.long)
    out = mutate(pop, pm=1.0, generator=gen())
    new = out[out != 0]
    counts = torch.bincount(new, minlength=4)
    assert counts[0] == 0 and len(new) == 3000
    assert (counts[1:] - 1000).abs().max() < 120


def test_mutate_validation():
    pop = random_population((), 5, generator=gen())
    with pytest.raises(ValueError, match=r"pm.*1\.2"):
        mutate(pop, pm=1.2)
    with pytest.raises(ValueError, match="valid choices: individual, gene"):
        mutate(pop, pm=0.1, per="leg")


# --------------------------------------------------------------------------- selection


def test_tournament_prefers_fitter():
    fitness = torch.arange(10.0).expand(200, 10)
    idx = select_parents(fitness, num=50, generator=gen())
    assert idx.shape == (200, 50) and idx.dtype == torch.int64
    # tournament of 2: P(best) = 1 - (9/10)**2 = 0.19 vs 0.01 for the worst
    share = torch.bincount(idx.flatten(), minlength=10).float() / idx.numel()
    assert share[9] > 0.15 and share[0] < 0.03


def test_tournament_size_one_is_uniform_and_large_is_greedy():
    fitness = torch.randn(10, generator=gen())
    greedy = select_parents(fitness, num=20, tournament_size=200, generator=gen())
    assert (greedy == fitness.argmax()).all()
    flat = select_parents(fitness.expand(500, 10), num=20, tournament_size=1, generator=gen())
    share = torch.bincount(flat.flatten(), minlength=10).float() / flat.numel()
    assert (share - 0.1).abs().max() < 0.02


def test_roulette_and_random_selection():
    fitness = torch.tensor([-5.0, -5.0, 5.0, -5.0])
    idx = select_parents(fitness, num=100, method="roulette", generator=gen())
    assert (idx == 2).all()
    idx = select_parents(torch.zeros(2, 4), num=400, method="random", generator=gen())
    assert idx.shape == (2, 400) and set(idx.flatten().tolist()) == {0, 1, 2, 3}


def test_selection_nan_is_worst():
    fitness = torch.tensor([float("nan"), 1.0])
    idx = select_parents(fitness, num=100, tournament_size=2, generator=gen())
    pairs_with_one = idx == 1
    assert pairs_with_one.float().mean() > 0.6


def test_selection_validation():
    with pytest.raises(ValueError, match="valid choices: tournament, roulette, random"):
        select_parents(torch.zeros(4), num=2, method="rank")
    with pytest.raises(ValueError, match=r"tournament_size.*0"):
        select_parents(torch.zeros(4), num=2, tournament_size=0)
    with pytest.raises(ValueError, match=r"num.*-1"):
        select_parents(torch.zeros(4), num=-1)


# --------------------------------------------------------------------------- dedup / random


def test_deduplicate_keeps_first_occurrence_and_is_distinct():
    ids = torch.tensor([[5, 7, 5, 9, 7, 7], [1, 1, 1, 1, 1, 1]])
    pop = posture_from_index(ids)
    out, replaced = deduplicate(pop, generator=gen(), return_replaced=True)
    assert distinct(out)
    expected = torch.tensor([[False, False, True, False, True, True], [False, True, True, True, True, True]])
    assert torch.equal(replaced, expected)
    assert torch.equal(out[~replaced], pop[~replaced])
    new_ids = posture_index(out)
    # replacements are not any of the original postures
    assert not torch.isin(new_ids[0][replaced[0]], ids[0]).any()


def test_deduplicate_protect_wins_over_earlier_row():
    pop = posture_from_index(torch.tensor([3, 8, 3, 8]))
    protect = torch.tensor([False, False, True, True])
    out, replaced = deduplicate(pop, generator=gen(), protect=protect, return_replaced=True)
    assert torch.equal(replaced, torch.tensor([True, True, False, False]))
    assert torch.equal(out[2:], pop[2:])
    assert distinct(out)


def test_deduplicate_leaves_distinct_population_alone():
    pop = random_population((4,), 30, generator=gen())
    assert torch.equal(deduplicate(pop, generator=gen(1)), pop)


def test_deduplicate_fallback_is_distinct_and_deterministic(monkeypatch):
    monkeypatch.setattr(operators, "_DEDUP_RANDOM_ROUNDS", 0)
    pop = posture_from_index(torch.tensor([[2, 2, 0, 2, 5, 0], [0, 0, 0, 0, 0, 0]]))
    out = deduplicate(pop)
    assert distinct(out)
    # smallest free ids, in row order
    assert torch.equal(posture_index(out), torch.tensor([[2, 1, 0, 3, 5, 4], [0, 1, 2, 3, 4, 5]]))


def test_deduplicate_rejects_too_many():
    with pytest.raises(ValueError, match="distinct"):
        deduplicate(torch.zeros(1, 12, dtype=torch.long).expand(4**12 + 1, 12))


def test_random_population_shapes_distinct_and_seeded():
    a = random_population((2, 3), 50, generator=gen(4))
    assert a.shape == (2, 3, 50, 12) and a.dtype == torch.int64
    assert distinct(a)
    assert ((a >= 0) & (a <= 3)).all()
    assert torch.equal(a, random_population((2, 3), 50, generator=gen(4)))
    assert not torch.equal(a, random_population((2, 3), 50, generator=gen(5)))
    assert random_population(4, 7, generator=gen()).shape == (4, 7, 12)
    with pytest.raises(ValueError, match="n must be"):
        random_population((), 4**12 + 1)


def test_deduplicate_mutate_turns_copies_into_one_gene_neighbours():
    base = random_population((), 3, generator=gen(4))
    pop = base[[0, 1, 0, 2, 0, 1]]  # rows 2, 4 copy row 0; row 5 copies row 1
    out, replaced = deduplicate(pop, generator=gen(), return_replaced=True, replace="mutate")
    assert bool((posture_index(out).sort().values.diff() != 0).all())
    assert replaced.tolist() == [False, False, True, False, True, True]
    assert torch.equal(out[[0, 1, 3]], pop[[0, 1, 3]])
    for row in (2, 4, 5):  # a one-gene neighbour of the posture it copied (a random one differs in ~9)
        assert int((out[row] != pop[row]).sum()) == 1
    assert torch.equal(out, deduplicate(pop, generator=gen(), replace="mutate"))


def test_deduplicate_mutate_mostly_single_gene_changes():
    g = gen(7)
    changed = []
    for _ in range(20):
        base = random_population((), 4, generator=g)
        pop = base[torch.tensor([0, 0, 1, 1, 2, 3])]
        out = deduplicate(pop, generator=g, replace="mutate")
        changed += [int((out[1] != pop[1]).sum()), int((out[3] != pop[3]).sum())]
    assert sum(c == 1 for c in changed) >= 0.9 * len(changed)


def test_deduplicate_replace_is_validated():
    with pytest.raises(ValueError, match="replace.*'nearest'.*valid choices: random, mutate"):
        deduplicate(random_population((), 3, generator=gen()), replace="nearest")
