"""Properties of one GA generation and of the Q-table restructuring (hypothesis), each checked
against a plain-Python reference: restructuring per target sector, survivor matching, diversity,
and ``next_generation`` as the documented composition of the operators with every
``GAConfig`` field passed on. Written from the surviving mutants of ``scripts/mutation.sh ga``
(docs/testing.md)."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from envs.posture import posture_index
from qdsega_torch.ga.generation import (
    GAConfig,
    diversity,
    ga_step,
    match_survivors,
    next_generation,
    restructure_q_table,
)
from qdsega_torch.ga.operators import crossover, deduplicate, mutate, random_population, select_parents

PROPS = settings(max_examples=30, derandomize=True, deadline=None, database=None)
seeds = st.integers(0, 2**31 - 1)


def gen(seed):
    return torch.Generator().manual_seed(seed)


@st.composite
def populations(draw, min_n=0, max_n=6):
    n = draw(st.integers(min_n, max_n))
    alphabet = draw(st.sampled_from([(0, 1, 2, 3), (0, 1), (3,)]))
    genes = st.lists(st.sampled_from(alphabet), min_size=12, max_size=12)
    return torch.tensor(draw(st.lists(genes, min_size=n, max_size=n)), dtype=torch.int64).view(n, 12)


# --------------------------------------------------------------------------- restructuring


@PROPS
@given(st.integers(1, 5), st.sampled_from([1, 2, 3]), st.integers(0, 5), st.integers(0, 2), seeds,
       st.sampled_from([torch.float32, torch.float64, torch.int64]))
def test_restructure_is_its_reference_in_every_sector(n, sectors, m, batch, seed, dtype):
    g = gen(seed)
    q = (torch.randint(1, 1000, (batch, sectors * n, n), generator=g)).to(dtype)  # no zero entry
    survivor = torch.randint(-1, n, (batch, m), generator=g)
    new = restructure_q_table(q, survivor)
    assert new.shape == (batch, sectors * m, m) and new.dtype == dtype
    for b in range(batch):
        for k in range(sectors):
            for i in range(m):
                for j in range(m):
                    si, sj = int(survivor[b, i]), int(survivor[b, j])
                    want = q[b, k * n + si, sj] if si >= 0 and sj >= 0 else 0
                    assert new[b, k * m + i, j] == want
    fresh = restructure_q_table(q, survivor, fresh=True)
    assert fresh.shape == new.shape and fresh.dtype == dtype and not fresh.any()


def test_restructure_unbatched_sector_table():
    q = torch.arange(1.0, 19.0).view(2 * 3, 3)  # S = 2 sectors of n = 3
    new = restructure_q_table(q, torch.tensor([2, -1]))
    assert torch.equal(new, torch.tensor([[q[2, 2], 0.0], [0.0, 0.0], [q[5, 2], 0.0], [0.0, 0.0]]))


@pytest.mark.parametrize(
    "shape, survivor, pattern",
    [
        ((3,), [0], r"q_table must have shape \[\.\.\., S\*n, n\], got \(3,\)"),
        ((3, 0), [0], r"q_table must have shape \[\.\.\., S\*n, n\], got \(3, 0\)"),
        ((5, 2), [0], r"q_table must have shape \[\.\.\., S\*n, n\], got \(5, 2\)"),
        ((2, 4, 2), [0, 1], r"survivor_index must have shape \[2, m\], got \(2,\)"),
        ((2, 2), [-2], r"survivor_index entries must be -1 or an old index in 0\.\.1$"),
        ((2, 2), [2], r"survivor_index entries must be -1 or an old index in 0\.\.1$"),
    ],
)
def test_restructure_validation_messages(shape, survivor, pattern):
    with pytest.raises(ValueError, match=pattern):
        restructure_q_table(torch.zeros(shape), torch.tensor(survivor))


def test_restructure_accepts_the_extreme_indices():
    q = torch.arange(1.0, 5.0).view(2, 2)
    assert torch.equal(restructure_q_table(q, torch.tensor([-1, 1, 0])),
                       torch.tensor([[0.0, 0.0, 0.0], [0.0, 4.0, 3.0], [0.0, 2.0, 1.0]]))


# --------------------------------------------------------------------------- survivors and diversity


@PROPS
@given(populations(), populations())
def test_match_survivors_finds_the_first_equal_old_individual(new, old):
    got = match_survivors(new, old)
    old_ids = posture_index(old).tolist()
    want = [old_ids.index(x) if x in old_ids else -1 for x in posture_index(new).tolist()]
    assert got.dtype == torch.int64 and got.tolist() == want


@PROPS
@given(populations())
def test_diversity_is_its_reference(pop):
    d = diversity(pop)
    n = pop.shape[0]
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    hamming = sum(int((pop[i] != pop[j]).sum()) for i, j in pairs)
    want = hamming / len(pairs) if pairs else 0.0
    assert d.mean_hamming.dtype == torch.float32
    assert abs(float(d.mean_hamming) - want) < 1e-5
    assert int(d.unique) == len(set(posture_index(pop).tolist()))


def test_diversity_batched():
    a = torch.zeros(3, 12, dtype=torch.int64)
    b = a.clone()
    b[1, :3] = 1
    d = diversity(torch.stack((a, b)))
    assert d.unique.tolist() == [1, 2]
    assert torch.allclose(d.mean_hamming, torch.tensor([0.0, 12 / 6]))


# --------------------------------------------------------------------------- one generation


@st.composite
def configs(draw):
    size = draw(st.integers(2, 8))
    return GAConfig(
        population_size=size,
        pc=draw(st.sampled_from([0.0, 0.5, 1.0])),
        pm=draw(st.sampled_from([0.0, 0.3, 1.0])),
        k_sim=draw(st.sampled_from([0, 3, 6, 12])),
        crossover=draw(st.sampled_from(["neighboring", "uniform"])),
        elites=draw(st.integers(0, min(size, 3))),
        selection=draw(st.sampled_from(["tournament", "roulette", "random"])),
        tournament_size=draw(st.integers(1, 3)),
        mutation=draw(st.sampled_from(["individual", "gene"])),
        duplicates=draw(st.sampled_from(["random", "mutate"])),
    )


def reference_generation(pop, fitness, cfg, seed):
    """next_generation's documented pipeline, operator by operator, with one generator."""
    g = gen(seed)
    ranked = torch.nan_to_num(fitness.float(), nan=-torch.inf)
    order = sorted(range(len(ranked)), key=lambda i: -float(ranked[i]))
    elites = torch.tensor(order[: cfg.elites], dtype=torch.int64)
    assert torch.equal(ranked[elites], ranked.topk(cfg.elites).values)  # ties aside, the fittest
    elites = ranked.topk(cfg.elites).indices
    selected = select_parents(fitness, num=cfg.population_size - cfg.elites, method=cfg.selection,
                              tournament_size=cfg.tournament_size, generator=g)
    offspring = crossover(pop[selected], method=cfg.crossover, pc=cfg.pc, k_sim=cfg.k_sim, generator=g)
    offspring = mutate(offspring, pm=cfg.pm, per=cfg.mutation, generator=g)
    is_elite = torch.arange(cfg.population_size) < cfg.elites
    new, replaced = deduplicate(torch.cat((pop[elites], offspring)), protect=is_elite, replace=cfg.duplicates,
                                return_replaced=True, generator=g)
    return new, elites, selected, replaced


@PROPS
@given(configs(), st.integers(3, 8), seeds)
def test_next_generation_is_the_composition_of_the_operators(cfg, n, seed):
    cfg.elites = min(cfg.elites, n)
    pop = random_population((), n, generator=gen(seed + 1))
    fitness = torch.randn(n, generator=gen(seed + 2))
    new, parent, info = next_generation(pop, fitness, cfg, generator=gen(seed), return_info=True)
    want, elites, selected, replaced = reference_generation(pop, fitness, cfg, seed)
    assert torch.equal(new, want)
    assert torch.equal(info.elite_index, elites) and torch.equal(info.selected, selected)
    assert torch.equal(info.replaced, replaced)
    assert torch.equal(new[: cfg.elites], pop[elites])  # elites first, unchanged, fittest first
    assert parent.tolist() == match_survivors(new, pop).tolist()
    assert info.crossover.attempted.shape == (cfg.population_size - cfg.elites,)


def test_next_generation_elites_keep_their_index_despite_old_duplicates():
    a = torch.zeros(12, dtype=torch.int64)
    b = a.clone()
    b[0] = 1
    pop = torch.stack((a, b, a))  # rows 0 and 2 equal
    fitness = torch.tensor([0.0, 1.0, 5.0])
    cfg = GAConfig(population_size=3, elites=2, pc=0.0, pm=0.0)
    new, parent = next_generation(pop, fitness, cfg, generator=gen(0))
    # elite 0 is old row 2 (the fittest), not the first equal row 0
    assert parent[:2].tolist() == [2, 1] and torch.equal(new[:2], pop[[2, 1]])


@PROPS
@given(st.integers(4, 8), st.integers(0, 3), st.lists(st.booleans(), min_size=8, max_size=8), seeds)
def test_kept_individuals_become_elites_fittest_first(n, elites, keep_list, seed):
    pop = random_population((), n, generator=gen(seed))
    fitness = torch.randperm(n, generator=gen(seed + 1)).float()  # distinct
    keep = torch.tensor(keep_list[:n])
    cfg = GAConfig(population_size=n, elites=min(elites, n), pc=1.0, pm=1.0)
    new, parent, info = next_generation(pop, fitness, cfg, generator=gen(seed + 2), keep=keep,
                                        return_info=True)
    kept = sorted(torch.nonzero(keep).flatten().tolist(), key=lambda i: -float(fitness[i]))
    rest = sorted(torch.nonzero(~keep).flatten().tolist(), key=lambda i: -float(fitness[i]))
    n_elites = min(max(cfg.elites, len(kept)), n, max(n - 1, cfg.elites))
    assert info.elite_index.tolist() == (kept + rest)[:n_elites]
    assert parent[:n_elites].tolist() == (kept + rest)[:n_elites]


def test_keep_with_a_batch_uses_the_most_kept_and_leaves_room_for_offspring():
    pop = random_population((2,), 5, generator=gen(0))
    fitness = torch.arange(10.0).view(2, 5)
    keep = torch.tensor([[True, True, True, True, True], [True, False, False, False, False]])
    _, _, info = next_generation(pop, fitness, GAConfig(population_size=5, elites=1), generator=gen(1),
                                 keep=keep, return_info=True)
    assert info.elite_index.tolist() == [[4, 3, 2, 1], [0, 4, 3, 2]]  # 4 = size - 1: one offspring
    _, _, info = next_generation(pop, fitness, GAConfig(population_size=5, elites=1), generator=gen(1),
                                 keep=torch.zeros(2, 5, dtype=torch.bool), return_info=True)
    assert info.elite_index.tolist() == [[4], [4]]


def test_next_generation_error_messages():
    pop = random_population((), 4, generator=gen(0))
    with pytest.raises(ValueError, match=r"fitness must have shape \(4,\) \(one value per individual\), got \(3,\)"):
        next_generation(pop, torch.zeros(3), GAConfig(population_size=4))
    with pytest.raises(ValueError, match=r"GAConfig.elites \(3\) exceeds the population's 2 individuals"):
        next_generation(pop[:2], torch.zeros(2), GAConfig(population_size=4, elites=3))
    with pytest.raises(ValueError, match=r"keep must have shape \(4,\), got \(2,\)"):
        next_generation(pop, torch.zeros(4), GAConfig(population_size=4), keep=torch.ones(2, dtype=torch.bool))


def test_ga_step_keeps_exactly_the_used_individuals():
    pop = random_population((), 6, generator=gen(4))
    usage = torch.tensor([0.0, 0.5, 0.0, 0.5, 0.0, 0.0])
    fitness = torch.tensor([5.0, 0.0, 4.0, 1.0, 3.0, 2.0])
    cfg = GAConfig(population_size=6, elites=0, pc=1.0, pm=1.0, keep_greedy_path=True)
    out = ga_step(pop, torch.zeros(6, 6), usage, cfg, fitness_fn=lambda q, u: fitness, generator=gen(5))
    assert out.info.elite_index.tolist() == [3, 1]
    assert torch.equal(out.fitness, fitness)


def test_ga_step_default_fitness_and_fresh_table():
    pop = random_population((), 4, generator=gen(6))
    q = torch.arange(1.0, 17.0).view(4, 4)
    usage = torch.tensor([0.0, 1.0, 0.0, 0.0])
    cfg = GAConfig(population_size=4, elites=4)
    out = ga_step(pop, q, usage, cfg, generator=gen(7))
    # default fitness: 0.6 max + 0.4 min over the column + 200 usage -> row 1 first
    assert out.info.elite_index.tolist() == [1, 3, 2, 0]
    assert torch.equal(out.q_table, q[[1, 3, 2, 0]][:, [1, 3, 2, 0]])
    fresh = ga_step(pop, q, usage, GAConfig(population_size=4, elites=4, fresh_q_table=True), generator=gen(7))
    assert torch.equal(fresh.population, out.population) and not fresh.q_table.any()


# --------------------------------------------------------------------------- second reading of the survivors


def test_ga_step_is_fitness_then_next_generation_then_restructure():
    pop = random_population((), 6, generator=gen(8))
    q = torch.randn(6, 6, generator=gen(9))
    usage = torch.tensor([0.0, 0.5, 0.0, 0.25, 0.25, 0.0])
    cfg = GAConfig(population_size=6, elites=1)
    seen = []

    def fitness_fn(q_, u_):
        seen.append((q_, u_))
        return q_.sum(0) + 10 * u_

    out = ga_step(pop, q, usage, cfg, fitness_fn=fitness_fn, generator=gen(10))
    assert len(seen) == 1 and seen[0][0] is q and seen[0][1] is usage
    assert torch.equal(out.fitness, q.sum(0) + 10 * usage)
    new, parent, info = next_generation(pop, out.fitness, cfg, generator=gen(10), return_info=True)
    assert torch.equal(out.population, new) and torch.equal(out.parent_index, parent)
    assert torch.equal(out.info.selected, info.selected) and torch.equal(out.info.replaced, info.replaced)
    assert torch.equal(out.q_table, restructure_q_table(q, parent))


def test_keep_counts_the_most_kept_in_one_experiment_not_the_total():
    pop = random_population((2,), 6, generator=gen(0))
    fitness = torch.arange(12.0).view(2, 6)
    keep = torch.zeros(2, 6, dtype=torch.bool)
    keep[0, 1] = keep[1, 2] = True  # one each: 1 elite, not 2
    _, _, info = next_generation(pop, fitness, GAConfig(population_size=6, elites=0), generator=gen(1),
                                 keep=keep, return_info=True)
    assert info.elite_index.tolist() == [[1], [2]]


def test_nan_fitness_is_never_an_elite_and_integer_fitness_ranks():
    pop = random_population((), 4, generator=gen(0))
    cfg = GAConfig(population_size=4, elites=2, pc=0.0, pm=0.0)
    _, _, info = next_generation(pop, torch.tensor([float("nan"), -1.0, float("nan"), -2.0]), cfg,
                                 generator=gen(1), return_info=True)
    assert info.elite_index.tolist() == [1, 3]  # NaN is the worst, below any negative fitness
    _, _, info = next_generation(pop, torch.tensor([3, 1, 4, 2]), cfg, generator=gen(1), return_info=True)
    assert info.elite_index.tolist() == [2, 0]
    _, _, info = next_generation(pop, torch.tensor([3, 1, 4, 2]), cfg, generator=gen(1), return_info=True,
                                 keep=torch.tensor([False, True, False, False]))
    assert info.elite_index.tolist() == [1, 2]


def test_all_individuals_may_be_elites():
    pop = random_population((), 3, generator=gen(0))
    new, parent = next_generation(pop, torch.tensor([1.0, 3.0, 2.0]), GAConfig(population_size=3, elites=3),
                                  generator=gen(1))
    assert parent.tolist() == [1, 2, 0] and torch.equal(new, pop[[1, 2, 0]])


def test_restructure_rejects_a_scalar_and_ga_config_names_duplicates():
    with pytest.raises(ValueError, match=r"q_table must have shape \[\.\.\., S\*n, n\], got \(\)"):
        restructure_q_table(torch.tensor(1.0), torch.tensor([0]))
    with pytest.raises(ValueError, match=r"^unknown GAConfig.duplicates 'copy'"):
        GAConfig(duplicates="copy").validate()


def test_match_survivors_batched_with_no_old_individual():
    new = random_population((2,), 3, generator=gen(0))
    assert match_survivors(new, new[:, :0]).tolist() == [[-1] * 3] * 2
    assert match_survivors(new, new.flip(1)).tolist() == [[2, 1, 0]] * 2


def test_errors_name_the_population_and_the_batch_shape():
    pop = random_population((2,), 4, generator=gen(0))
    with pytest.raises(ValueError, match=r"fitness must have shape \(2, 4\) \(one value per individual\), got \(3,\)"):
        next_generation(pop, torch.zeros(3), GAConfig(population_size=4))
    with pytest.raises(ValueError, match=r"keep must have shape \(2, 4\), got \(4,\)"):
        next_generation(pop, torch.zeros(2, 4), GAConfig(population_size=4), keep=torch.ones(4, dtype=torch.bool))
    bad = pop.clone()
    bad[1, 2, 5] = 9
    with pytest.raises(ValueError, match=r"^population: leg 5 has gene 9"):
        next_generation(bad, torch.zeros(2, 4), GAConfig(population_size=4))
    with pytest.raises(ValueError, match=r"^population: leg 5 has gene 9"):
        diversity(bad)
    with pytest.raises(ValueError, match=r"survivor_index must have shape \[2, 3, m\], got \(2, 4\)"):
        restructure_q_table(torch.zeros(2, 3, 4, 4), torch.zeros(2, 4, dtype=torch.int64))


def test_an_empty_batch_of_experiments_with_keep():
    pop = random_population((0,), 4)
    new, parent = next_generation(pop, torch.zeros(0, 4), GAConfig(population_size=4),
                                  keep=torch.zeros(0, 4, dtype=torch.bool))
    assert new.shape == (0, 4, 12) and parent.shape == (0, 4)


def test_next_generation_uses_the_configured_crossover_method():
    pop = random_population((), 12, generator=gen(3))  # distinct postures
    for method in ("uniform", "neighboring"):
        cfg = GAConfig(population_size=12, elites=2, pc=1.0, pm=0.0, k_sim=12, crossover=method)
        _, _, info = next_generation(pop, torch.arange(12.0), cfg, generator=gen(4), return_info=True)
        sel = info.selected.tolist()
        # k_sim = 12: a neighbouring mate must be the same posture, i.e. a parent selected twice
        twice = [sel.count(i) > 1 for i in sel]
        want = [True] * 10 if method == "uniform" else twice
        assert info.crossover.crossed.tolist() == want
    assert not all(twice)
