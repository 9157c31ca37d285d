"""The QDSEGA driver's small pieces without physics: the best-controller survival rule
(``QDSEGA._keep_best``), the start individual and the per-experiment seeding. Written from the
surviving mutants of ``scripts/mutation.sh qdsega`` (docs/testing.md)."""

import torch

from envs.robot import RobotConfig
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig, experiment_generators, start_individual


class _NoModel:
    """What QDSEGA.__init__ reads of a transition model; nothing here measures transitions."""

    config = RobotConfig()


def runner(experiments=3, n=4):
    cfg = QDSEGAConfig(ga=GAConfig(population_size=n), survival="best-controller")
    return QDSEGA(cfg, _NoModel(), experiments=experiments, seed=5)


def state(q, value):
    """Give experiment b's population and Q-table the recognisable value ``value + b``."""
    b = torch.arange(q.experiments)
    q.population = (b.view(-1, 1, 1) + value).remainder(4).expand(-1, *q.population.shape[1:]).clone()
    q.q_table = (b.view(-1, 1, 1) + value * 10.0).expand(-1, *q.q_table.shape[1:]).clone()
    return q.population.clone(), q.q_table.clone()


def test_keep_best_holds_the_best_state_per_experiment_and_prefers_the_newer_on_ties():
    q = runner()
    pop0, tab0 = state(q, 0)
    usage0 = torch.full((3, 4), 0.25)
    gain, usage = q._keep_best(torch.tensor([1.0, 2.0, 3.0]), usage0)
    assert gain.tolist() == [1.0, 2.0, 3.0] and torch.equal(usage, usage0)  # the first is the best so far
    assert torch.equal(q.population, pop0) and torch.equal(q.q_table, tab0)

    pop1, tab1 = state(q, 1)
    usage1 = torch.eye(4)[[0, 1, 2]]
    gain, usage = q._keep_best(torch.tensor([0.5, 2.0, 4.0]), usage1)  # worse, tie, better
    assert gain.tolist() == [1.0, 2.0, 4.0]
    assert torch.equal(usage, torch.stack((usage0[0], usage1[1], usage1[2])))
    assert torch.equal(q.population, torch.stack((pop0[0], pop1[1], pop1[2])))  # back to the best
    assert torch.equal(q.q_table, torch.stack((tab0[0], tab1[1], tab1[2])))
    assert q.q_table.is_contiguous()

    # what it holds is a copy: changing the runner's tensors in place does not change it
    q.population.fill_(3)
    q.q_table.fill_(-1.0)
    gain.fill_(0.0)
    usage.fill_(0.0)
    assert q.best["gain"].tolist() == [1.0, 2.0, 4.0]
    assert torch.equal(q.best["population"], torch.stack((pop0[0], pop1[1], pop1[2])))
    assert torch.equal(q.best["q_table"], torch.stack((tab0[0], tab1[1], tab1[2])))
    assert torch.equal(q.best["usage"], torch.stack((usage0[0], usage1[1], usage1[2])))
    gain, _ = q._keep_best(torch.tensor([0.0, 0.0, 0.0]), usage0)
    assert gain.tolist() == [1.0, 2.0, 4.0]
    assert torch.equal(q.population, torch.stack((pop0[0], pop1[1], pop1[2])))


def test_start_individual_is_the_most_similar_first_on_ties():
    start = torch.zeros(12, dtype=torch.int64)
    pop = torch.tensor([[1] * 12, [0] * 6 + [1] * 6, [0] * 8 + [1] * 4, [0] * 8 + [2] * 4])
    assert int(start_individual(pop, start)) == 2  # 8 equal genes, first of the two
    assert start_individual(torch.stack((pop, pop.flip(0))), start).tolist() == [2, 0]
    other = torch.ones(12, dtype=torch.int64)
    assert int(start_individual(pop, other)) == 0


def test_experiment_generators_depend_on_seed_and_id_only():
    def first(g):
        return torch.rand(3, generator=g).tolist()

    gens = experiment_generators(7, 3)
    assert len(gens) == 3
    assert [g.initial_seed() for g in gens] == [7 * 1_000_003 + b * 7_919 + 1 for b in range(3)]
    alone = experiment_generators(7, [2])
    assert len(alone) == 1 and first(alone[0]) == first(experiment_generators(7, 3)[2])
    assert experiment_generators(0, [0])[0].initial_seed() == 1
    assert experiment_generators(3, 0) == []
