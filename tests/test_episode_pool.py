"""Physics episodes in worker processes (qdsega_torch.evaluation.episode_pool): the same bits as in this
process, in the jobs' order, and the correction on a pool repeats the correction in this process."""

import pytest
import torch

from envs.transitions.quasi_static import QuasiStaticModel


def _runner(steps: int, *, target: str = "fixed", experiments: int = 2):
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig

    data = QDSEGAConfig().to_dict()
    data["ga"]["population_size"] = 6
    data["qlearning"]["trials"] = 20
    data["qlearning"]["steps"] = steps
    data["target"] = target
    runner = QDSEGA(QDSEGAConfig.from_dict(data), QuasiStaticModel(), experiments=experiments, seed=1)
    runner.step(evolve=False)
    return runner


def _same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for (gain_a, steps_a), (gain_b, steps_b) in zip(a, b):
        assert gain_a == gain_b
        assert steps_a.keys() == steps_b.keys()
        for key in steps_a:
            assert torch.equal(steps_a[key], steps_b[key]), key


def test_workers_give_the_episodes_of_this_process_in_the_jobs_order():
    from qdsega_torch.evaluation.episode_pool import PhysicsEpisodes

    runner = _runner(6, target="moving")
    population, q, starts = runner.population, runner.q_table, runner.start_index()
    jobs = [(population[b], q[b], int(starts[b]), side, yaw) for b in range(2) for side, yaw in
            ((1, 0.0), (-1, 0.0), (1, 30.0))]
    with PhysicsEpisodes(runner.task, max_steps=6) as here:
        local = here.run(jobs)
    with PhysicsEpisodes(runner.task, max_steps=6, workers=2) as pool:
        pooled = pool.run(jobs)
        again = pool.run(jobs[::-1])  # a second call on the same workers: their envs carry nothing over
    _same(local, pooled)
    _same(local[::-1], again)
    assert len({g for g, _ in local}) > 1  # the jobs differ, so the order is checked


def test_bad_workers_are_refused():
    from qdsega_torch.evaluation.episode_pool import PhysicsEpisodes

    runner = _runner(2)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="workers must be an int >= 1"):
            PhysicsEpisodes(runner.task, max_steps=2, workers=bad)


@pytest.mark.slow
def test_the_correction_on_two_workers_repeats_the_correction_here():
    from qdsega_torch.evaluation.correction import correct_in_physics

    results = [correct_in_physics(_runner(8), rounds=1, report=1, seed=3, workers=w) for w in (1, 2)]
    for field in ("model_gain", "selection_gain", "report_gain", "kept_round", "observed_pairs"):
        assert torch.equal(getattr(results[0], field), getattr(results[1], field)), field
    assert results[0].physics_steps == results[1].physics_steps > 0
