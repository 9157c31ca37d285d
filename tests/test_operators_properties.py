"""Properties of the GA operators (hypothesis), each checked against a plain-Python reference.

The references redraw the operator's random numbers from a generator seeded alike, in the order
the module documents ("a fixed order and amount that depends only on shapes"), and then apply
the documented rule element by element; so these tests pin both what the operators compute and
that a seeded run reproduces. Written from the surviving mutants of ``scripts/mutation.sh
operators`` (docs/testing.md)."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from envs.util.checks import check_choice
from envs.posture import NUM_POSTURES, genes_to_bits, posture_from_index, posture_index
from qdsega_torch.ga import operators
from qdsega_torch.ga.operators import (
    check_int,
    check_probability,
    crossover,
    deduplicate,
    mutate,
    random_population,
    select_parents,
    similarity,
)

# deterministic in CI: derandomized examples, no example database
PROPS = settings(max_examples=40, derandomize=True, deadline=None, database=None)

seeds = st.integers(0, 2**31 - 1)
probabilities = st.sampled_from([0.0, 0.3, 0.5, 0.8, 1.0])


@st.composite
def populations(draw, min_n=1, max_n=7, alphabet=(0, 1, 2, 3)):
    """[n, 12] genes; a small alphabet makes similar and equal rows likely."""
    n = draw(st.integers(min_n, max_n))
    genes = st.lists(st.sampled_from(alphabet), min_size=12, max_size=12)
    return torch.tensor(draw(st.lists(genes, min_size=n, max_size=n)), dtype=torch.int64).view(n, 12)


any_population = st.one_of(populations(), populations(alphabet=(0, 1)), populations(alphabet=(2,)))


def gen(seed):
    return torch.Generator().manual_seed(seed)


def ids_of(pop):
    return [int(i) for i in posture_index(pop)]


# --------------------------------------------------------------------------- similarity


@PROPS
@given(any_population)
def test_similarity_counts_equal_genes_pairwise(pop):
    sim = similarity(pop)
    n = pop.shape[0]
    assert sim.dtype == torch.int64 and sim.shape == (n, n)
    for i in range(n):
        for j in range(n):
            assert int(sim[i, j]) == sum(int(a) == int(b) for a, b in zip(pop[i], pop[j]))


# --------------------------------------------------------------------------- crossover


def reference_crossover(parents, method, pc, k_sim, swap_prob, seed):
    """Loop version of crossover's documented rule, with its draws in its order."""
    g = gen(seed)
    n = parents.shape[0]
    attempted = torch.rand(n, generator=g) < pc
    keys = torch.rand(n, n, generator=g)
    coins = torch.rand(n, 24, generator=g) < swap_prob
    bits = genes_to_bits(parents)
    out_bits, mates = bits.clone(), []
    for i in range(n):
        eligible = [j for j in range(n) if j != i and (method == "uniform"
                    or sum(int(a) == int(b) for a, b in zip(parents[i], parents[j])) >= k_sim)]
        mate = max(eligible, key=lambda j: float(keys[i, j])) if eligible else -1
        mates.append(mate)
        if attempted[i] and mate >= 0:
            out_bits[i] = torch.where(coins[i], bits[mate], bits[i])
    mate = torch.tensor(mates, dtype=torch.int64)
    return out_bits, attempted, mate


@PROPS
@given(any_population, st.sampled_from(["neighboring", "uniform"]), probabilities, st.integers(0, 12),
       probabilities, seeds)
def test_crossover_is_its_reference(parents, method, pc, k_sim, swap_prob, seed):
    offspring, info = crossover(parents, method=method, pc=pc, k_sim=k_sim, swap_prob=swap_prob,
                                generator=gen(seed), return_info=True)
    want_bits, attempted, mate = reference_crossover(parents, method, pc, k_sim, swap_prob, seed)
    assert offspring.dtype == torch.int64
    assert torch.equal(genes_to_bits(offspring), want_bits)
    assert torch.equal(info.attempted, attempted)
    assert torch.equal(info.mate, mate)
    assert torch.equal(info.had_mate, mate >= 0)
    assert torch.equal(info.crossed, attempted & (mate >= 0))
    # and the same draws without the info
    assert torch.equal(crossover(parents, method=method, pc=pc, k_sim=k_sim, swap_prob=swap_prob,
                                 generator=gen(seed)), offspring)


@PROPS
@given(any_population, any_population, probabilities, st.integers(0, 12), seeds)
def test_crossover_batched_is_per_experiment(a, b, pc, k_sim, seed):
    n = min(a.shape[0], b.shape[0])
    batch = torch.stack((a[:n], b[:n]))
    out, info = crossover(batch, pc=pc, k_sim=k_sim, generator=gen(seed), return_info=True)
    g = gen(seed)  # the batch draws [2, n], [2, n, n], [2, n, 24] at once: redraw them as one
    attempted = torch.rand(2, n, generator=g) < pc
    keys = torch.rand(2, n, n, generator=g)
    coins = torch.rand(2, n, 24, generator=g) < swap_default()
    for e, pop in enumerate((a[:n], b[:n])):
        sim = similarity(pop)
        for i in range(n):
            eligible = [j for j in range(n) if j != i and int(sim[i, j]) >= k_sim]
            mate = max(eligible, key=lambda j: float(keys[e, i, j])) if eligible else -1
            assert int(info.mate[e, i]) == mate
            want = pop[i]
            if attempted[e, i] and mate >= 0:
                bits = torch.where(coins[e, i], genes_to_bits(pop[mate]), genes_to_bits(pop[i]))
                want = operators.bits_to_genes(bits)
            assert torch.equal(out[e, i], want)


def swap_default():
    return 0.5


def test_crossover_with_no_individuals():
    out, info = crossover(torch.zeros(3, 0, 12, dtype=torch.int64), pc=1.0, return_info=True)
    assert out.shape == (3, 0, 12) and info.mate.shape == (3, 0) and info.mate.dtype == torch.int64


# --------------------------------------------------------------------------- mutation


@PROPS
@given(any_population, probabilities, st.sampled_from(["individual", "gene"]), seeds)
def test_mutate_is_its_reference(pop, pm, per, seed):
    out = mutate(pop, pm=pm, per=per, generator=gen(seed))
    g = gen(seed)
    n = pop.shape[0]
    want = pop.clone()
    if per == "individual":
        hit = torch.rand(n, generator=g) < pm
        leg = torch.randint(0, 12, (n,), generator=g)
        offset = torch.randint(1, 4, (n,), generator=g)
        for i in range(n):
            if hit[i]:
                want[i, leg[i]] = (pop[i, leg[i]] + offset[i]) % 4
        assert ((out != pop).sum(-1) == hit.long()).all()  # exactly one gene where hit
    else:
        where = torch.rand(n, 12, generator=g) < pm
        offset = torch.randint(1, 4, (n, 12), generator=g)
        want = torch.where(where, (pop + offset) % 4, pop)
        assert torch.equal(out != pop, where)  # a drawn gene always changes
    assert out.dtype == torch.int64 and torch.equal(out, want)


# --------------------------------------------------------------------------- selection

fitness_values = st.sampled_from([-3.0, -1.0, 0.0, 0.5, 2.0, 2.0, 7.0, float("nan")])


@PROPS
@given(st.lists(fitness_values, min_size=1, max_size=6), st.integers(0, 6), st.integers(1, 4), seeds)
def test_tournament_is_its_reference(fitness, num, size, seed):
    got = select_parents(torch.tensor(fitness), num=num, method="tournament", tournament_size=size,
                         generator=gen(seed))
    contestants = torch.randint(0, len(fitness), (num, size), generator=gen(seed))
    score = [float("-inf") if f != f else f for f in fitness]
    want = []
    for row in contestants.tolist():
        best = row[0]
        for c in row[1:]:
            if score[c] > score[best]:  # first contestant on ties
                best = c
        want.append(best)
    assert got.dtype == torch.int64 and got.tolist() == want


@PROPS
@given(st.lists(fitness_values, min_size=1, max_size=6), st.integers(0, 6), seeds)
def test_random_selection_ignores_fitness(fitness, num, seed):
    got = select_parents(torch.tensor(fitness), num=num, method="random", generator=gen(seed))
    assert got.tolist() == torch.randint(0, len(fitness), (num,), generator=gen(seed)).tolist()


@PROPS
@given(st.lists(fitness_values, min_size=1, max_size=6), st.integers(0, 6), seeds)
def test_roulette_is_its_reference(fitness, num, seed):
    got = select_parents(torch.tensor(fitness), num=num, method="roulette", generator=gen(seed))
    finite = [f for f in fitness if f == f]
    low = min(finite) if finite else 0.0
    weights = [f - low if f == f else 0.0 for f in fitness]
    if sum(weights) <= 0:
        weights = [1.0] * len(fitness)
    assert got.shape == (num,) and got.dtype == torch.int64
    if num:
        want = torch.multinomial(torch.tensor(weights), num, replacement=True, generator=gen(seed))
        assert got.tolist() == want.tolist()
        # never a NaN, never the worst unless all weigh the same
        assert all(weights[i] > 0 for i in got.tolist())


def test_roulette_batched_is_per_experiment():
    fitness = torch.tensor([[0.0, 1.0, 3.0], [5.0, 5.0, 5.0]])
    got = select_parents(fitness, num=400, method="roulette", generator=gen(3))
    assert got.shape == (2, 400)
    counts = [torch.bincount(row, minlength=3).tolist() for row in got]
    assert counts[0][0] == 0 and 70 < counts[0][1] < 130  # weights 0 : 1 : 3
    assert all(100 < c < 170 for c in counts[1])  # equal: uniform
    assert select_parents(fitness, num=0, method="roulette").shape == (2, 0)


def test_tournament_and_random_batched_shapes():
    fitness = torch.tensor([[0.0, 1.0, 3.0], [5.0, 4.0, 2.0]])
    for method in ("tournament", "random"):
        got = select_parents(fitness, num=5, method=method, tournament_size=3, generator=gen(1))
        assert got.shape == (2, 5) and bool(((got >= 0) & (got < 3)).all())
    # a tournament of the whole population nearly always has the best in it
    best = select_parents(fitness, num=50, tournament_size=12, generator=gen(2))
    assert (best[0] == 2).float().mean() > 0.9 and (best[1] == 0).float().mean() > 0.9


# --------------------------------------------------------------------------- deduplication


def keepers(ids, protected):
    """Index of the row kept for each id: a protected row first, else the first occurrence."""
    keep = {}
    for rank in (True, False):
        for i, x in enumerate(ids):
            if bool(protected[i]) == rank and x not in keep:
                keep[x] = i
    return keep


@PROPS
@given(any_population, st.lists(st.booleans(), min_size=7, max_size=7), st.sampled_from(["random", "mutate"]),
       seeds)
def test_deduplicate_keeps_one_of_each_and_replaces_the_rest(pop, protect, replace, seed):
    n = pop.shape[0]
    protected = torch.tensor(protect[:n])
    out, replaced = deduplicate(pop, protect=protected, return_replaced=True, replace=replace,
                                generator=gen(seed))
    ids, new_ids = ids_of(pop), ids_of(out)
    assert out.dtype == torch.int64 and len(set(new_ids)) == n  # distinct
    kept = keepers(ids, protected)
    for i in range(n):
        if kept[ids[i]] == i:  # the keeper stays itself and is not marked replaced
            assert new_ids[i] == ids[i] and not replaced[i]
        else:  # every other copy is replaced by a posture no keeper has
            assert replaced[i] and new_ids[i] not in kept
    if replace == "mutate":  # a replaced copy is almost always a one-gene neighbour of itself
        changed = [int((out[i] != pop[i]).sum()) for i in range(n) if replaced[i]]
        assert sum(c == 1 for c in changed) >= len(changed) - 1


@PROPS
@given(populations(min_n=2, alphabet=(1,)), seeds)
def test_deduplicate_random_replacements_are_uniform_free_ids(pop, seed):
    # all rows equal: row 0 is kept; the k-th replacement is the k drawn (mod free) free id
    out, replaced = deduplicate(pop, generator=gen(seed), return_replaced=True)
    n = pop.shape[0]
    kept = int(posture_index(pop[0]))
    raw = torch.randint(0, 2**48, (n,), generator=gen(seed))
    want = [kept] + [int(k) + (int(k) >= kept) for k in (raw % (NUM_POSTURES - 1))[1:]]
    if len(set(want)) == n:  # no collision among the draws: one round
        assert ids_of(out) == want
    assert replaced.tolist() == [False] + [True] * (n - 1)


def test_deduplicate_protected_copies_keep_the_first_protected():
    a = torch.zeros(12, dtype=torch.int64)
    pop = torch.stack((a, a, a, a))
    out, replaced = deduplicate(pop, protect=torch.tensor([False, True, True, False]), return_replaced=True,
                                generator=gen(0))
    assert torch.equal(out[1], a) and replaced.tolist() == [True, False, True, True]
    # protect broadcasts over experiments
    out, replaced = deduplicate(pop.expand(2, 4, 12), protect=torch.tensor([False, False, True, False]),
                                return_replaced=True, generator=gen(0))
    assert replaced.tolist() == [[True, True, False, True]] * 2


@PROPS
@given(st.lists(st.integers(0, 40), min_size=0, max_size=8, unique=True), st.integers(0, 60))
def test_kth_free_id_counts_the_ids_not_taken(taken_ids, k):
    n = len(taken_ids) + 2  # two untaken rows as well, anywhere
    ids = torch.tensor(taken_ids[:1] + [7, 7] + taken_ids[1:], dtype=torch.int64)
    taken = torch.tensor([True] * min(1, len(taken_ids)) + [False, False] + [True] * (len(taken_ids) - 1))
    assert ids.shape == (n,)
    free = [x for x in range(200) if x not in taken_ids]
    got = operators._kth_free_id(ids, taken, torch.tensor([k]))
    assert got.tolist() == [free[k]]


@PROPS
@given(st.lists(st.integers(0, 3), min_size=1, max_size=8), seeds)
def test_duplicates_marks_all_but_the_lowest_priority(ids, seed):
    priority = torch.randperm(len(ids), generator=gen(seed))
    got = operators._duplicates(torch.tensor(ids), priority)
    for i, x in enumerate(ids):
        lowest = min(int(priority[j]) for j in range(len(ids)) if ids[j] == x)
        assert bool(got[i]) == (int(priority[i]) != lowest)


def test_deduplicate_fallback_gives_the_smallest_free_ids(monkeypatch):
    monkeypatch.setattr(operators, "_DEDUP_RANDOM_ROUNDS", 0)
    pop = posture_from_index(torch.tensor([1, 1, 0, 1, 3]))
    out, replaced = deduplicate(pop, return_replaced=True)
    assert ids_of(out) == [1, 2, 0, 4, 3] and replaced.tolist() == [False, True, False, True, False]


def test_deduplicate_mutate_falls_back_to_random_when_mutants_collide(monkeypatch):
    monkeypatch.setattr(operators, "_DEDUP_MUTATION_ROUNDS", 0)
    a = torch.zeros(12, dtype=torch.int64)
    out, replaced = deduplicate(torch.stack((a, a, a)), replace="mutate", return_replaced=True, generator=gen(0))
    assert len(set(ids_of(out))) == 3 and replaced.tolist() == [False, True, True]
    # with no mutation round, the copies get random postures: far from the original
    assert int((out[1] != a).sum()) > 1 or int((out[2] != a).sum()) > 1


# --------------------------------------------------------------------------- random populations


@PROPS
@given(st.integers(0, 3), st.integers(0, 6), seeds)
def test_random_population_is_distinct_and_seeded(batch, n, seed):
    pop = random_population(batch, n, generator=gen(seed))
    assert pop.shape == (batch, n, 12) and pop.dtype == torch.int64
    assert torch.equal(pop, random_population((batch,), n, generator=gen(seed)))
    ids = torch.randint(0, NUM_POSTURES, (batch, n), generator=gen(seed))
    for e in range(batch):
        assert len(set(ids_of(pop[e]))) == n
        if len(set(ids[e].tolist())) == n:  # no duplicate drawn: the draws themselves
            assert ids_of(pop[e]) == ids[e].tolist()


# --------------------------------------------------------------------------- validation helpers


@pytest.mark.parametrize("value", [0, 1, 0.0, 0.5, 1.0])
def test_check_probability_accepts(value):
    assert check_probability("pc", value) == float(value)


@pytest.mark.parametrize("value", [-0.01, 1.01, True, "0.5", None, float("nan")])
def test_check_probability_rejects_with_the_name(value):
    with pytest.raises(ValueError, match=r"^pc must be a probability in \[0, 1\], got "):
        check_probability("pc", value)


def test_check_int_bounds_and_message():
    assert check_int("k", 0, 0, 12) == 0 and check_int("k", 12, 0, 12) == 12 and check_int("k", 10**9, 1) == 10**9
    for bad, allowed in [(-1, "0..12"), (13, "0..12"), (True, "0..12"), (1.0, "0..12")]:
        with pytest.raises(ValueError, match=rf"^k must be an integer in {allowed}, got "):
            check_int("k", bad, 0, 12)
    with pytest.raises(ValueError, match=r"^k must be an integer in >= 1, got 0$"):
        check_int("k", 0, 1)


def test_check_choice_message_lists_the_choices():
    assert check_choice("mode", "a", ("a", "b")) == "a"
    with pytest.raises(ValueError, match=r"^unknown mode 'c'; valid choices: a, b$"):
        check_choice("mode", "c", ("a", "b"))


def test_population_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"^parents must have shape \[\.\.\., n, 12\], got shape \(12,\)$"):
        crossover(torch.zeros(12, dtype=torch.int64), pc=0.5)
    with pytest.raises(ValueError, match=r"fitness must have shape \[\.\.\., n\] with n >= 1"):
        select_parents(torch.zeros(0), num=1)
    with pytest.raises(ValueError, match=r"cannot have \d+ distinct postures; there are only 16777216"):
        deduplicate(torch.zeros(1, 12, dtype=torch.int64).expand(NUM_POSTURES + 1, 12))  # a view: no memory


# --------------------------------------------------------------------------- defaults, batches, inputs
# (from the second reading of the survivors: defaults never exercised, batch-only code paths)


def test_documented_defaults():
    pop = random_population((), 30, generator=gen(0))
    assert torch.equal(crossover(pop, pc=1.0, generator=gen(1)),
                       crossover(pop, method="neighboring", pc=1.0, k_sim=4, swap_prob=0.5, generator=gen(1)))
    fitness = torch.randn(30, generator=gen(2))
    assert torch.equal(select_parents(fitness, num=20, generator=gen(3)),
                       select_parents(fitness, num=20, method="tournament", tournament_size=2, generator=gen(3)))
    assert torch.equal(mutate(pop, pm=0.5, generator=gen(4)), mutate(pop, pm=0.5, per="individual", generator=gen(4)))


def test_uniform_crossover_info_is_per_experiment():
    pop = random_population((3,), 5, generator=gen(0))
    _, info = crossover(pop, method="uniform", pc=0.5, generator=gen(1), return_info=True)
    assert info.had_mate.shape == info.crossed.shape == info.mate.shape == (3, 5)
    assert bool(info.had_mate.all())


def test_operators_take_nested_lists_and_name_their_argument():
    rows = [[0] * 12, [1] * 12, [0] * 11 + [1]]
    assert similarity(rows).tolist() == [[12, 0, 11], [0, 12, 1], [11, 1, 12]]
    assert mutate(rows, pm=0.0).tolist() == rows
    with pytest.raises(ValueError, match=r"^parents: leg 3 has gene 7"):
        crossover([[0, 0, 0, 7] + [0] * 8], pc=0.5)
    with pytest.raises(ValueError, match=r"^genomes: leg 0 has gene 4"):
        deduplicate([[4] + [0] * 11])


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda p: crossover(p, pc=1.5), r"^pc must be a probability"),
        (lambda p: crossover(p, pc=0.5, swap_prob=-1.0), r"^swap_prob must be a probability"),
        (lambda p: crossover(p, pc=0.5, k_sim=13), r"^k_sim must be an integer in 0\.\.12"),
        (lambda p: crossover(p, pc=0.5, method="two-point"), r"^unknown crossover method 'two-point'; valid"),
        (lambda p: mutate(p, pm=2.0), r"^pm must be a probability"),
        (lambda p: mutate(p, pm=0.5, per="leg"), r"^unknown mutation mode \(per\) 'leg'; valid"),
        (lambda p: select_parents(torch.zeros(3), num=-1), r"^num must be an integer in >= 0, got -1"),
        (lambda p: select_parents(torch.zeros(3), num=1, tournament_size=0), r"^tournament_size must be an integer"),
        (lambda p: select_parents(torch.zeros(3), num=1, method="rank"), r"^unknown selection method 'rank'"),
        (lambda p: select_parents(torch.zeros(()), num=1), r"^fitness must have shape \[\.\.\., n\] .* got shape \(\)$"),
        (lambda p: deduplicate(p, replace="keep"), r"^unknown deduplicate replace 'keep'"),
        (lambda p: random_population((2, -1), 3), r"^batch_shape entry must be an integer in >= 0, got -1"),
        (lambda p: random_population(2, -1), r"^n must be an integer in 0\.\.16777216, got -1"),
    ],
)
def test_each_operator_names_its_bad_argument(call, pattern):
    with pytest.raises(ValueError, match=pattern):
        call(torch.zeros(2, 12, dtype=torch.int64))


def test_selection_of_integer_fitness():
    fitness = torch.tensor([1, 2, 3])
    roulette = select_parents(fitness, num=50, method="roulette", generator=gen(0))
    assert roulette.dtype == torch.int64 and 0 not in roulette.tolist()
    assert select_parents(fitness, num=5, tournament_size=50, generator=gen(0)).tolist() == [2] * 5


def test_random_population_without_a_generator():
    pop = random_population(2, 5)
    assert pop.shape == (2, 5, 12) and pop.device.type == "cpu"
    assert all(len(set(ids_of(p))) == 5 for p in pop)
    assert random_population((), 3, device="cpu").shape == (3, 12)


def test_deduplicate_fallback_is_per_experiment(monkeypatch):
    monkeypatch.setattr(operators, "_DEDUP_RANDOM_ROUNDS", 0)
    pop = posture_from_index(torch.tensor([[1, 1, 0, 1], [5, 0, 5, 5]]))
    out, replaced = deduplicate(pop, return_replaced=True)
    assert posture_index(out).tolist() == [[1, 2, 0, 3], [5, 0, 1, 2]]
    assert replaced.tolist() == [[False, True, False, True], [False, False, True, True]]


def reference_mutate_round(pop, dup_rows, seed):
    """One round of replace="mutate": a leg and an offset drawn for every row, applied to dups."""
    g = gen(seed)
    *batch, n, _ = pop.shape
    leg = torch.randint(0, 12, (*batch, n), generator=g)
    offset = torch.randint(1, 4, (*batch, n), generator=g)
    out = pop.clone()
    for index in dup_rows:
        out[index + (leg[index],)] = (pop[index + (leg[index],)] + offset[index]) % 4
    return out


@pytest.mark.parametrize("seed", range(6))
def test_deduplicate_mutate_is_one_round_of_one_gene_mutants(seed):
    base = random_population((2,), 4, generator=gen(100 + seed))
    pop = base.clone()
    pop[0, 2] = pop[0, 0]  # experiment 0: row 2 copies row 0
    pop[1, 1] = pop[1, 3]  # experiment 1: row 1 copies row 3, which is protected
    protect = torch.tensor([[False] * 4, [False, False, False, True]])
    out, replaced = deduplicate(pop, protect=protect, replace="mutate", return_replaced=True, generator=gen(seed))
    want = reference_mutate_round(pop, [(0, 2), (1, 1)], seed)
    if all(len(set(ids_of(w))) == 4 for w in want):  # the mutants collide with nothing: one round
        assert torch.equal(out, want)
    assert replaced.tolist() == [[False, False, True, False], [False, True, False, False]]


# --------------------------------------------------------------------------- third reading: batch-wide vs per experiment


def test_roulette_takes_each_experiments_own_minimum():
    fitness = torch.tensor([[0.0, 1.0, 3.0], [5.0, 6.0, 8.0]])  # the same weights 0 : 1 : 3 in both
    got = select_parents(fitness, num=300, method="roulette", generator=gen(0))
    assert 0 not in got[0].tolist() and 0 not in got[1].tolist()


def test_deduplicate_counts_free_ids_per_experiment():
    # experiment 0 keeps 1 id, experiment 1 keeps 2: k is drawn modulo each one's own free count
    pop = posture_from_index(torch.tensor([[9, 9, 9], [4, 7, 4]]))
    out = deduplicate(pop, generator=gen(5))
    raw = torch.randint(0, 2**48, (2, 3), generator=gen(5))
    k0 = (raw[0] % (NUM_POSTURES - 1)).tolist()
    k1 = int(raw[1, 2] % (NUM_POSTURES - 2))
    free0 = [k + (k >= 9) for k in k0[1:]]
    free1 = k1 + (k1 >= 4) + (k1 + (k1 >= 4) >= 7)
    if len(set(free0)) == 2:
        assert posture_index(out).tolist() == [[9, *free0], [4, 7, free1]]


def test_random_population_resolves_drawn_duplicates_with_its_generator():
    # seed 1 draws the same posture twice among 3000: the replacement comes from the generator too
    ids = torch.randint(0, NUM_POSTURES, (1, 3000), generator=gen(1))
    assert ids.unique().numel() < 3000
    a = random_population(1, 3000, generator=gen(1))
    torch.manual_seed(0)
    b = random_population(1, 3000, generator=gen(1))
    torch.manual_seed(1)
    c = random_population(1, 3000, generator=gen(1))
    assert torch.equal(a, b) and torch.equal(b, c) and len(set(ids_of(a[0]))) == 3000
