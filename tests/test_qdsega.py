"""The QDSEGA driver: per-experiment determinism, restructuring across generations, the policy."""

import pytest
import torch

from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.evaluation.policy import qtable_policy
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig, start_individual
from qdsega_torch.learning.qlearning import QLearningConfig


def small_config(**kw):
    return QDSEGAConfig(ga=GAConfig(population_size=5), qlearning=QLearningConfig(trials=30, steps=20),
                        generations=2, **kw)


@pytest.fixture(scope="module")
def model():
    m = PostureTransitionModel(workers=1)
    yield m
    m.close()


def run(model, experiments, seed=0, **kw):
    q = QDSEGA(small_config(**kw), model, experiments=experiments, seed=seed)
    records = [q.step(evolve=True), q.step(evolve=False)]
    return q, records


@pytest.mark.slow
def test_experiment_alone_equals_inside_a_batch(model):
    batch, batch_records = run(model, 6, target="moving", reward="adjusted")
    alone, alone_records = run(model, [4], target="moving", reward="adjusted")
    assert torch.equal(batch.population[4], alone.population[0])
    assert torch.equal(batch.q_table[4], alone.q_table[0])
    for rb, ra in zip(batch_records, alone_records):
        assert rb.gain[4].item() == ra.gain[0].item()
        assert torch.equal(rb.fitness[4], ra.fitness[0])


def test_same_seed_same_run_and_other_seed_differs(model):
    a, ra = run(model, 2, seed=1)
    b, rb = run(model, 2, seed=1)
    assert torch.equal(a.population, b.population) and torch.equal(a.q_table, b.q_table)
    c, _ = run(model, 2, seed=2)
    assert not torch.equal(a.population, c.population)


def test_generation_keeps_population_distinct_and_restructures(model):
    q = QDSEGA(small_config(), model, experiments=2, seed=3)
    old = q.population.clone()
    q.step(evolve=True)
    learned = q.q_table
    for b in range(2):
        ids = {tuple(p) for p in q.population[b].tolist()}
        assert len(ids) == 5
        # elites survive in front; new individuals start at 0 (the carried values: the test below)
        old_rows = [old[b].tolist().index(p) if p in old[b].tolist() else -1 for p in q.population[b].tolist()]
        assert old_rows[0] >= 0 and old_rows[1] >= 0
        for i, oi in enumerate(old_rows):
            if oi < 0:
                assert (learned[b, i] == 0).all() and (learned[b, :, i] == 0).all()


@pytest.mark.parametrize("state", ["posture", "posture+target"])
def test_survivors_carry_their_learned_q_values_into_the_next_generation(model, state):
    """After the GA, entry (i, j) of every sector block is the learned value of the survivors' old
    indices (matched by posture), and 0 where a new individual is involved: the learning of one
    generation is not thrown away (a zero table handed to ``ga_step`` would make every entry 0)."""
    q = QDSEGA(small_config(state=state), model, experiments=2, seed=3)
    old = q.population.clone()
    record = q.step(evolve=True)
    learned, new, n = record.q_values, q.q_table, 5
    sectors = learned.shape[1] // n
    carried = 0
    for b in range(2):
        old_ids = old[b].tolist()
        src = [old_ids.index(p) if p in old_ids else -1 for p in q.population[b].tolist()]
        assert sum(s >= 0 for s in src) >= 2  # the elites at least
        for k in range(sectors):
            for i, si in enumerate(src):
                for j, sj in enumerate(src):
                    want = learned[b, k * n + si, sj].item() if si >= 0 and sj >= 0 else 0.0
                    assert new[b, k * n + i, j].item() == want, (b, k, i, j)
                    carried += want != 0.0
    assert carried > 0  # the check above compared real learned values, not only zeros


def test_start_individual_ties_to_lowest_index():
    pop = torch.tensor([[1] * 12, [0] * 6 + [1] * 6, [1] * 6 + [0] * 6])
    assert start_individual(pop, torch.zeros(12, dtype=torch.int64)).item() == 1
    assert start_individual(pop[None], torch.zeros(12, dtype=torch.int64)).tolist() == [1]


def test_policy_replays_in_physics_and_on_the_model(model):
    q, _ = run(model, 1)
    pop, table = q.population[0], q.q_table[0]
    start = int(start_individual(pop, torch.zeros(12, dtype=torch.int64)))
    policy = qtable_policy(pop, table)
    phys = LeggedRobotEnv(start_posture=pop[start].tolist(), max_steps=5).rollout(5, policy)
    modl = PostureModelEnv(1, model=model, start_posture=pop[start].tolist(), max_steps=5).rollout(5, policy)
    expected = pop[table[start].argmax()]
    assert torch.equal(phys["action"][0], expected) and torch.equal(modl["action"][0, 0], expected)
    assert torch.equal(phys["action"], modl["action"][0])  # the same greedy decisions
    boltzmann = qtable_policy(pop, table, temperature=50.0, generator=torch.Generator().manual_seed(0))
    td = PostureModelEnv(3, model=model, max_steps=5).rollout(5, boltzmann)
    assert td["action"].shape == (3, 5, 12)
    with pytest.raises(ValueError, match="temperature"):
        qtable_policy(pop, table, temperature=0.0)


@pytest.mark.slow
def test_qlearning_finds_the_gait_when_the_population_holds_it(model):
    """With the canonical forward cycle among 8 individuals, one generation of Q-learning on the
    measured transitions yields a greedy controller that walks it: the gait walks 0.544 m in 100
    physics steps, 14.6 units of the default (fastest-gait) calibration; random postures gain ~0."""
    from envs import forward_cycle

    cfg = QDSEGAConfig(ga=GAConfig(population_size=8), qlearning=QLearningConfig(trials=300), generations=1)
    q = QDSEGA(cfg, model, experiments=1, seed=0)
    pop = q.population.clone()
    pop[0, 0] = 0
    pop[0, 1:5] = forward_cycle()
    q.population = pop
    record = q.step(evolve=False)
    assert record.gain.item() > 12.0


def _qs_runner(survival, experiments=4, seed=1):
    from envs.transitions.quasi_static import QuasiStaticModel

    cfg = QDSEGAConfig(ga=GAConfig(population_size=12), qlearning=QLearningConfig(trials=200, steps=60),
                       generations=8, survival=survival)
    return QDSEGA(cfg, QuasiStaticModel(), experiments=experiments, seed=seed)


def test_best_controller_survival_never_loses_gain_and_returns_to_the_best():
    runner = _qs_runner("best-controller")
    held, proposals = [], []
    for g in range(8):
        record = runner.step(evolve=g < 7)
        held.append(record.gain)
        proposals.append(record.proposal_gain)
    held, proposals = torch.stack(held), torch.stack(proposals)
    assert bool((held.diff(dim=0) >= 0).all())  # the held controller never gets worse
    assert torch.equal(held, proposals.cummax(0).values)  # ... and is the best proposal so far
    assert bool((proposals.diff(dim=0) < 0).any())  # some proposals were worse (and rejected)
    # the final controller is the best one: its greedy gain on its own population is the held gain
    final = runner.greedy(runner.transition_tables())
    assert torch.allclose(final.gain, held[-1].double())


def test_best_controller_survival_checkpoints_its_best():
    a, b = _qs_runner("best-controller"), _qs_runner("best-controller")
    for _ in range(3):
        a.step()
    b.load_state_dict(a.state_dict())
    ra, rb = a.step(), b.step()
    assert torch.equal(ra.gain, rb.gain) and torch.equal(a.population, b.population)


def test_generational_survival_reports_the_proposal():
    runner = _qs_runner("generational")
    record = runner.step()
    assert torch.equal(record.gain, record.proposal_gain)
    with pytest.raises(ValueError, match="survival.*'best'.*generational"):
        QDSEGAConfig(survival="best").validate()
