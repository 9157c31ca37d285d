"""Behaviour of one QDSEGA generation and the Q-table restructuring."""

import pytest
import torch

from envs.posture import posture_from_index, posture_index
from qdsega_torch.ga.fitness import qdsega_fitness
from qdsega_torch.ga.generation import (
    GAConfig,
    diversity,
    ga_step,
    match_survivors,
    next_generation,
    restructure_q_table,
)
from qdsega_torch.ga.operators import random_population


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def distinct(pop: torch.Tensor) -> bool:
    return bool((posture_index(pop).sort(-1).values.diff(dim=-1) != 0).all())


# --------------------------------------------------------------------------- config


def test_default_config_is_valid_and_paper_values():
    cfg = GAConfig().validate()
    assert (cfg.population_size, cfg.pc, cfg.pm, cfg.k_sim, cfg.crossover) == (50, 0.5, 0.2, 4, "neighboring")


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"k_sim": 13}, r"k_sim.*0\.\.12.*13"),
        ({"pc": 1.1}, r"pc.*\[0, 1\].*1\.1"),
        ({"pm": -0.2}, r"pm.*-0\.2"),
        ({"population_size": 1}, r"population_size.*2\.\.16777216.*1"),
        ({"population_size": 4**12 + 1}, r"population_size"),
        ({"crossover": "onepoint"}, r"crossover.*'onepoint'.*uniform, neighboring"),
        ({"selection": "rank"}, r"selection.*'rank'.*tournament, roulette"),
        ({"mutation": "leg"}, r"mutation.*individual, gene"),
        ({"elites": 51}, r"elites.*0\.\.50.*51"),
        ({"tournament_size": 0}, r"tournament_size"),
        ({"fresh_q_table": "yes"}, r"fresh_q_table"),
        # the messages name the option as GAConfig.<field> and the allowed values in full
        ({"population_size": 1}, r"GAConfig.population_size must be an integer in 2\.\.16777216, got 1"),
        ({"pc": 1.5}, r"GAConfig.pc must be a probability"),
        ({"pm": -0.1}, r"GAConfig.pm must be a probability"),
        ({"k_sim": 13}, r"GAConfig.k_sim must be an integer in 0\.\.12"),
        ({"crossover": "x"}, r"unknown GAConfig.crossover 'x'"),
        ({"population_size": 4, "elites": 5}, r"GAConfig.elites must be an integer in 0\.\.4, got 5"),
        ({"selection": "x"}, r"unknown GAConfig.selection 'x'"),
        ({"tournament_size": 0}, r"GAConfig.tournament_size must be an integer in >= 1"),
        ({"mutation": "x"}, r"unknown GAConfig.mutation 'x'"),
        ({"fresh_q_table": 0}, r"GAConfig.fresh_q_table must be a bool, got 0"),
    ],
)
def test_config_validation(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        GAConfig(**kwargs).validate()
    assert GAConfig().validate() == GAConfig()


# --------------------------------------------------------------------------- next_generation


def test_elites_first_unchanged_and_population_distinct():
    cfg = GAConfig(population_size=20, elites=3)
    pop = random_population((4,), 20, generator=gen())
    fitness = torch.randn(4, 20, generator=gen(1))
    new, parent = next_generation(pop, fitness, cfg, generator=gen(2))
    assert new.shape == (4, 20, 12) and parent.shape == (4, 20)
    assert distinct(new)
    top = fitness.topk(3, dim=-1).indices
    assert torch.equal(parent[:, :3], top)
    assert torch.equal(new[:, :3], pop.gather(-2, top.unsqueeze(-1).expand(4, 3, 12)))


def test_parent_index_matches_postures():
    cfg = GAConfig(population_size=30, pc=0.5, pm=0.2)
    pop = random_population((3,), 30, generator=gen())
    fitness = torch.randn(3, 30, generator=gen(1))
    new, parent = next_generation(pop, fitness, cfg, generator=gen(2))
    new_ids, old_ids = posture_index(new), posture_index(pop)
    survived = parent >= 0
    assert survived.any() and (~survived).any()
    assert torch.equal(new_ids[survived], old_ids.gather(-1, parent.clamp(min=0))[survived])
    # a row marked -1 is not any old posture
    is_old = (new_ids.unsqueeze(-1) == old_ids.unsqueeze(-2)).any(-1)
    assert torch.equal(is_old, survived)


def test_no_variation_means_all_survive():
    # no crossover, no mutation: offspring are copies; dedup turns repeats into new ones
    cfg = GAConfig(population_size=10, pc=0.0, pm=0.0, elites=2)
    pop = random_population((), 10, generator=gen())
    new, parent, info = next_generation(pop, torch.arange(10.0), cfg, generator=gen(1), return_info=True)
    assert info.replaced.any()  # tournament picks repeats
    assert (parent[~info.replaced] >= 0).all()
    assert (parent[info.replaced] == -1).all()
    assert not info.crossover.crossed.any()


def test_offspring_identical_to_other_old_individual_counts_as_survivor():
    old = posture_from_index(torch.tensor([10, 20, 30]))
    new = posture_from_index(torch.tensor([30, 99, 10]))
    assert torch.equal(match_survivors(new, old), torch.tensor([2, -1, 0]))


def test_next_generation_deterministic_and_info():
    cfg = GAConfig(population_size=16, k_sim=0)
    pop = random_population((2,), 16, generator=gen())
    fit = torch.randn(2, 16, generator=gen(1))
    a = next_generation(pop, fit, cfg, generator=gen(3), return_info=True)
    b = next_generation(pop, fit, cfg, generator=gen(3), return_info=True)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    info = a[2]
    assert info.selected.shape == (2, 14) and info.elite_index.shape == (2, 2)
    assert info.crossover.had_mate.all()  # k_sim = 0: everybody has a mate


def test_next_generation_resizes():
    cfg = GAConfig(population_size=8, elites=2)
    pop = random_population((), 5, generator=gen())
    new, parent = next_generation(pop, torch.randn(5, generator=gen()), cfg, generator=gen())
    assert new.shape == (8, 12) and parent.shape == (8,) and distinct(new)


def test_next_generation_input_errors():
    pop = random_population((), 4, generator=gen())
    with pytest.raises(ValueError, match="fitness must have shape"):
        next_generation(pop, torch.zeros(5), GAConfig(population_size=4))
    with pytest.raises(ValueError, match="elites"):
        next_generation(pop, torch.zeros(4), GAConfig(population_size=10, elites=6))
    with pytest.raises(ValueError, match="k_sim"):
        next_generation(pop, torch.zeros(4), GAConfig(population_size=4, k_sim=20))


# --------------------------------------------------------------------------- restructure


def test_restructure_keeps_survivors_and_zeros_new():
    q = torch.arange(16.0).reshape(4, 4) + 1  # all nonzero
    survivor = torch.tensor([0, 2, -1, 3])
    new = restructure_q_table(q, survivor)
    expected = torch.tensor(
        [
            [q[0, 0], q[0, 2], 0, q[0, 3]],
            [q[2, 0], q[2, 2], 0, q[2, 3]],
            [0, 0, 0, 0],
            [q[3, 0], q[3, 2], 0, q[3, 3]],
        ]
    )
    assert torch.equal(new, expected)
    assert torch.equal(restructure_q_table(q, survivor, fresh=True), torch.zeros(4, 4))


def test_restructure_batched_and_resized():
    q = torch.randn(2, 3, 5, 5, generator=gen())
    survivor = torch.tensor([[4, -1, 0], [1, 2, 3]]).expand(3, 2, 3).transpose(0, 1)
    new = restructure_q_table(q, survivor)
    assert new.shape == (2, 3, 3, 3)
    for b in range(2):
        for e in range(3):
            s = survivor[b, e]
            for i in range(3):
                for j in range(3):
                    want = q[b, e, s[i], s[j]] if s[i] >= 0 and s[j] >= 0 else 0.0
                    assert new[b, e, i, j] == want


def test_restructure_validation():
    with pytest.raises(ValueError, match="survivor_index entries"):
        restructure_q_table(torch.zeros(3, 3), torch.tensor([0, 3, -1]))
    with pytest.raises(ValueError, match="q_table"):
        restructure_q_table(torch.zeros(3, 4), torch.tensor([0, 1, 2]))


# --------------------------------------------------------------------------- diversity and the full step


def test_diversity_hand_made():
    a = torch.zeros(12, dtype=torch.long)
    b = a.clone()
    b[:2] = torch.tensor([1, 2])
    d = diversity(torch.stack([a, b, a]))
    torch.testing.assert_close(d.mean_hamming, torch.tensor(4.0 / 3.0))
    assert d.unique.item() == 2
    batched = diversity(random_population((3,), 10, generator=gen()))
    assert batched.unique.tolist() == [10, 10, 10] and batched.mean_hamming.shape == (3,)


def test_ga_step_end_to_end():
    cfg = GAConfig(population_size=12, elites=2)
    pop = random_population((2,), 12, generator=gen())
    q = torch.randn(2, 12, 12, generator=gen(1)) * 10
    usage = torch.softmax(torch.randn(2, 12, generator=gen(2)), -1)
    res = ga_step(pop, q, usage, cfg, generator=gen(3))
    torch.testing.assert_close(res.fitness, qdsega_fitness(q, usage))
    assert res.population.shape == (2, 12, 12) and res.q_table.shape == (2, 12, 12)
    assert torch.equal(res.q_table, restructure_q_table(q, res.parent_index))
    # custom fitness callable: prefer individual 5
    fn = lambda q_, u_: torch.nn.functional.one_hot(torch.tensor(5), 12).float().expand(2, 12)  # noqa: E731
    res = ga_step(pop, q, usage, cfg, fitness_fn=fn, generator=gen(3))
    assert torch.equal(res.population[:, 0], pop[:, 5])
    fresh = ga_step(pop, q, usage, GAConfig(population_size=12, fresh_q_table=True), generator=gen(3))
    assert (fresh.q_table == 0).all()


def test_keep_greedy_path_survives_unchanged_and_first():
    pop = random_population((), 12, generator=gen(2))
    fitness = torch.arange(12, dtype=torch.float32)  # 11 fittest
    usage = torch.zeros(12)
    usage[[0, 3, 5, 7]] = 0.25  # the greedy path: low fitness rows
    cfg = GAConfig(population_size=12, elites=2, pc=1.0, pm=1.0, keep_greedy_path=True)
    out = ga_step(pop, torch.zeros(12, 12), usage, cfg, fitness_fn=lambda q, u: fitness, generator=gen())
    kept = out.population[:4]
    assert torch.equal(kept, pop[[7, 5, 3, 0]])  # the path, fittest first, ahead of other elites
    assert out.parent_index[:4].tolist() == [7, 5, 3, 0]
    plain = ga_step(pop, torch.zeros(12, 12), usage, GAConfig(population_size=12, elites=2, pc=1.0, pm=1.0),
                    fitness_fn=lambda q, u: fitness, generator=gen())
    assert plain.parent_index[:2].tolist() == [11, 10]


def test_keep_validates_shape():
    pop = random_population((), 6, generator=gen())
    with pytest.raises(ValueError, match="keep must have shape"):
        next_generation(pop, torch.zeros(6), GAConfig(population_size=6), generator=gen(), keep=torch.ones(5, dtype=torch.bool))


def test_new_ga_options_validated():
    with pytest.raises(ValueError, match="GAConfig.duplicates.*random, mutate"):
        GAConfig(duplicates="copy").validate()
    with pytest.raises(ValueError, match="keep_greedy_path must be a bool"):
        GAConfig(keep_greedy_path=1).validate()


def test_keep_start_keeps_the_start_individual_and_its_q_values():
    pop = random_population((), 12, generator=gen(4))
    fitness = torch.arange(12, dtype=torch.float32)  # row 0 is the least fit: the GA would drop it
    q = torch.randn(12, 12, generator=gen(5))
    cfg = GAConfig(population_size=12, elites=0, pc=1.0, pm=1.0, keep_start=True)
    out = ga_step(pop, q, torch.zeros(12), cfg, fitness_fn=lambda q_, u: fitness, generator=gen(), start=0)
    assert torch.equal(out.population[0], pop[0]) and out.parent_index[0] == 0
    assert torch.equal(out.q_table[0, 0], q[0, 0])  # its Q-value to itself carries over
    # batched: each experiment keeps its own start
    pops = torch.stack([pop, pop.flip(0)])
    both = ga_step(pops, torch.stack([q, q]), torch.zeros(2, 12), cfg, fitness_fn=lambda q_, u: fitness.expand(2, 12),
                   generator=gen(), start=torch.tensor([0, 5]))
    assert torch.equal(both.population[0, 0], pop[0]) and torch.equal(both.population[1, 0], pop.flip(0)[5])
    off = ga_step(pop, q, torch.zeros(12), GAConfig(population_size=12, elites=0, pc=1.0, pm=1.0),
                  fitness_fn=lambda q_, u: fitness, generator=gen(), start=0)
    assert 0 not in off.parent_index.tolist()  # without the option the least fit start is gone
    with pytest.raises(ValueError, match="keep_start needs ga_step"):
        ga_step(pop, q, torch.zeros(12), cfg, fitness_fn=lambda q_, u: fitness, generator=gen())
    with pytest.raises(ValueError, match="keep_start must be a bool"):
        GAConfig(keep_start="yes").validate()


def test_qdsega_with_keep_start_never_loses_the_start_individual():
    from envs.transitions.quasi_static import QuasiStaticModel
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
    from qdsega_torch.learning.qlearning import QLearningConfig

    cfg = QDSEGAConfig(ga=GAConfig(population_size=8, pc=1.0, pm=1.0, keep_start=True),
                       qlearning=QLearningConfig(trials=30), generations=6)
    runner = QDSEGA(cfg, QuasiStaticModel(), experiments=3, seed=2)
    for _ in range(5):
        start = runner.population[torch.arange(3), runner.start_index()].clone()
        runner.step(evolve=True)
        assert ((runner.population == start[:, None]).all(-1).any(-1)).all()
