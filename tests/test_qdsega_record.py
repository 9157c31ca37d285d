"""What one ``QDSEGA.step`` reports and hands to the GA, on the quasi-static model (fast): every
field of its GenerationRecord, the generation counter, and that the GA gets the driver's own
fitness, usage and Q-learning backend. Written from the surviving mutants of
``scripts/mutation.sh qdsega`` (docs/testing.md): the fast tests asserted none of these."""

import pytest
import torch

from envs.transitions.quasi_static import QuasiStaticModel
from qdsega_torch import qdsega as qdsega_module
from qdsega_torch.ga.generation import GAConfig, diversity
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
from qdsega_torch.learning.qlearning import QLearningConfig


class CountingModel(QuasiStaticModel):
    """The quasi-static model, counting every table entry as a measured pair as well, from
    nonzero counters (so a difference of counters is told apart from a counter)."""

    def __init__(self):
        super().__init__()
        self.hits, self.misses = 5, 11

    def table(self, population):
        self.misses += population.shape[-2] ** 2 * population.shape[0]
        return super().table(population)


def make(n=6, experiments=2, model=None, **ga):
    cfg = QDSEGAConfig(ga=GAConfig(population_size=n, **ga), qlearning=QLearningConfig(trials=40, steps=30),
                       generations=3)
    return QDSEGA(cfg, model or CountingModel(), experiments=experiments, seed=3)


def test_record_fields_describe_the_generation():
    runner = make()
    before = runner.population.clone()
    hits, misses = runner.model.hits, runner.model.misses
    record = runner.step(evolve=False)
    hits = runner.model.hits - hits  # before the calls below count more
    assert record.generation == 1 and runner.generation == 1
    div = diversity(before)
    assert torch.equal(record.mean_hamming, div.mean_hamming) and torch.equal(record.unique, div.unique)
    assert torch.equal(record.q_values, runner.q_table)  # evolve=False: the learned table, kept
    usage = runner.evaluate_greedy(runner.transition_tables())[1]  # greedy on the same table: same usage
    assert torch.equal(record.fitness, runner.fitness_fn(record.q_values, usage))
    assert record.fitness.shape == (2, 6) and record.gain.shape == record.proposal_gain.shape == (2,)
    assert record.bearing_shares.shape == (2, 3) and torch.allclose(record.bearing_shares.sum(-1).float(), torch.ones(2))
    assert record.mean_return.shape == (2,) and torch.isfinite(record.mean_return).all()
    qcfg = runner.config.qlearning
    assert record.temperature_last == qcfg.temperature(qcfg.trials - 1)
    assert record.temperature_last != qcfg.temperature(qcfg.trials - 2)
    assert record.pairs_measured == 2 * 36 and record.pairs_looked_up == hits + 2 * 36 and hits > 0
    assert 0.0 < record.elapsed_s < 60.0 and record.learn_steps_per_s > 0.0
    # without evolution the crossover counters stay zero, as int64 per experiment
    assert record.crossover_attempted.tolist() == [0, 0] and record.crossover_attempted.dtype == torch.int64
    assert record.crossover_crossed.tolist() == [0, 0] and record.crossover_crossed.dtype == torch.int64


def test_generation_counter_and_crossover_counts_across_steps():
    runner = make(pc=1.0, crossover="uniform", elites=2)
    for g in (1, 2, 3):
        record = runner.step(evolve=True)
        assert record.generation == g == runner.generation
        # pc = 1: every non-elite offspring attempts; uniform: every one finds a mate
        assert record.crossover_attempted.tolist() == [4, 4] == record.crossover_crossed.tolist()
        assert record.crossover_attempted.dtype == record.crossover_crossed.dtype == torch.int64


def test_the_ga_ranks_by_the_drivers_fitness_function():
    model = CountingModel()
    cfg = QDSEGAConfig(ga=GAConfig(population_size=6, elites=2), qlearning=QLearningConfig(trials=20, steps=20))
    ranks = torch.tensor([[0.0, 5.0, 1.0, 4.0, 2.0, 3.0], [3.0, 2.0, 1.0, 0.0, 5.0, 4.0]])
    runner = QDSEGA(cfg, model, experiments=2, seed=1, fitness_fn=lambda q, u: ranks)
    old = runner.population.clone()
    record = runner.step(evolve=True)
    assert torch.equal(record.fitness, ranks)
    assert torch.equal(runner.population[0, :2], old[0, [1, 3]])  # the two best of ranks, fittest first
    assert torch.equal(runner.population[1, :2], old[1, [4, 5]])


def test_the_ga_gets_the_greedy_usage_and_keeps_the_greedy_path(monkeypatch):
    seen = {}
    evaluate, ga_step = QDSEGA.evaluate_greedy, qdsega_module.ga_step

    def spy_evaluate(self, tables):
        seen["usage"] = evaluate(self, tables)[1]
        return evaluate(self, tables)

    def spy_ga_step(population, q_table, usage, config, **kwargs):
        seen.setdefault("ga_usage", []).append(usage)
        return ga_step(population, q_table, usage, config, **kwargs)

    monkeypatch.setattr(QDSEGA, "evaluate_greedy", spy_evaluate)
    monkeypatch.setattr(qdsega_module, "ga_step", spy_ga_step)
    runner = make(n=8, keep_greedy_path=True, pc=1.0, pm=1.0, elites=0)
    old = runner.population.clone()
    runner.step(evolve=True)
    assert torch.equal(torch.stack(seen["ga_usage"]), seen["usage"].float())
    for b in range(2):
        used = [tuple(old[b, i].tolist()) for i in range(8) if seen["usage"][b, i] > 0]
        assert used and set(used) <= {tuple(row.tolist()) for row in runner.population[b]}


def test_the_driver_passes_its_backend_to_q_learning(monkeypatch):
    seen = []
    learn = qdsega_module.learn

    def spy(*args, **kwargs):
        seen.append(kwargs.get("backend"))
        return learn(*args, **kwargs)

    monkeypatch.setattr(qdsega_module, "learn", spy)
    cfg = QDSEGAConfig(ga=GAConfig(population_size=4), qlearning=QLearningConfig(trials=5, steps=5))
    QDSEGA(cfg, CountingModel(), experiments=1, backend="reference").step(evolve=False)
    assert seen == ["reference"]


@pytest.mark.parametrize("evolve", [False, True])
def test_step_keeps_tables_float32_and_contiguous(evolve):
    runner = make()
    runner.step(evolve=evolve)
    assert runner.q_table.dtype == torch.float32 and runner.q_table.is_contiguous()
    assert runner.q_table.shape == (2, 6, 6) and runner.population.shape == (2, 6, 12)


def test_step_evolves_by_default():
    runner = make(pc=1.0, pm=1.0, elites=0)
    old = runner.population.clone()
    record = runner.step()
    assert record.crossover_attempted.tolist() == [6, 6] and not torch.equal(runner.population, old)
