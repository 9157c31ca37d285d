"""QDSEGA's batched Q-learning: fast C kernel vs torch reference, batch independence,
learning on a toy table, the greedy trial, the temperature schedule and validation."""

import math

import pytest
import torch

from envs.task import Task, TaskConfig, observe_target, target_position
from qdsega_torch.learning.qlearning import (
    QLearningConfig,
    fast_backend_available,
    greedy_trial,
    learn,
)

TASK = TaskConfig()
HEAD = 0.15
FIXED = Task(target="fixed", reward="progress", config=TASK, head_offset_m=HEAD)
UNIT = TASK.unit_m

needs_fast = pytest.mark.skipif(not fast_backend_available(), reason="no working C compiler")


def random_tables(B, n, seed=0, p_stuck=0.05, p_fall=0.01, forward=0.3):
    """Random transition tables with a forward bias of ``forward`` paper units per step."""
    g = torch.Generator().manual_seed(seed)
    delta = torch.empty(B, n, n, 3)
    delta[..., 0] = (torch.randn(B, n, n, generator=g) * 0.4 + forward) * UNIT
    delta[..., 1] = torch.randn(B, n, n, generator=g) * 0.2 * UNIT
    delta[..., 2] = torch.randn(B, n, n, generator=g) * 0.1
    stuck = torch.rand(B, n, n, generator=g) < p_stuck
    fallen = torch.rand(B, n, n, generator=g) < p_fall
    start = torch.randint(0, n, (B,), generator=g)
    return delta, stuck, fallen, start


def gens(B, seed=100, offset=0):
    return [torch.Generator().manual_seed(seed + offset + b) for b in range(B)]


def run(tables, cfg, backend, target="fixed", reward="progress", q=None, generators=None, **kw):
    delta, stuck, fallen, start = tables
    B, n = delta.shape[:2]
    q = torch.zeros(B, n, n) if q is None else q
    return learn(
        q, delta, stuck, fallen, start, config=cfg,
        task=Task(target=target, reward=reward, config=TASK, head_offset_m=HEAD),
        generators=gens(B) if generators is None else generators, backend=backend, **kw,
    )


def select(tables, b):
    return tuple(t[b : b + 1] for t in tables)


# --------------------------------------------------------------------------- config
def test_default_config_is_the_papers():
    cfg = QLearningConfig().validate()
    assert (cfg.trials, cfg.steps, cfg.alpha, cfg.gamma) == (3000, 100, 0.7, 0.7)
    assert (cfg.temperature0, cfg.temperature_decay) == (150.0, 0.002)


def test_temperature_schedule():
    cfg = QLearningConfig()
    assert cfg.temperature(0) == pytest.approx(150.0 * math.e)
    assert cfg.temperature(500) == pytest.approx(150.0)
    assert cfg.temperature(3000) == pytest.approx(150.0 * math.exp(-5.0))
    assert cfg.temperature(1) < cfg.temperature(0)


@pytest.mark.parametrize("cfg", [QLearningConfig(), QLearningConfig(temperature_decay=0.002 * 3000 / 7),
                                 QLearningConfig(temperature0=3, temperature_decay=0), QLearningConfig(temperature_decay=0.5)])
def test_block_temperatures_are_the_per_trial_ones_bit_for_bit(cfg):
    """The fast path takes a block's temperatures in one call (QLearningConfig.temperatures)."""
    per_trial = torch.tensor([cfg.temperature(k) for k in range(3000)], dtype=torch.float64)
    assert torch.equal(cfg.temperatures(0, 3000).view(torch.int64), per_trial.view(torch.int64))
    assert torch.equal(cfg.temperatures(17, 5).view(torch.int64), per_trial[17:22].view(torch.int64))


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"trials": 0}, r"trials.*>= 1.*0"),
        ({"steps": 2.5}, r"steps.*integer.*2\.5"),
        ({"block_trials": True}, r"block_trials"),
        ({"alpha": 0.0}, r"alpha.*\(0, 1\].*0\.0"),
        ({"gamma": 1.5}, r"gamma.*\[0, 1\].*1\.5"),
        ({"temperature0": -1.0}, r"temperature0.*> 0.*-1\.0"),
        ({"temperature_decay": float("nan")}, r"temperature_decay.*nan"),
    ],
)
def test_config_validation(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        QLearningConfig(**kwargs).validate()


def test_learn_argument_validation():
    tables = random_tables(2, 4)
    cfg = QLearningConfig(trials=1, steps=3)
    with pytest.raises(ValueError, match=r"target.*'ahead'.*fixed, moving"):
        run(tables, cfg, "reference", target="ahead")
    with pytest.raises(ValueError, match=r"reward.*'linear'.*progress, adjusted"):
        run(tables, cfg, "reference", reward="linear")
    with pytest.raises(ValueError, match=r"backend.*'gpu'.*auto, fast, reference"):
        run(tables, cfg, "gpu")
    with pytest.raises(ValueError, match=r"one torch.Generator per experiment \(2\), got 1"):
        run(tables, cfg, "reference", generators=gens(1))
    with pytest.raises(ValueError, match=r"q_table must be float32"):
        run(tables, cfg, "reference", q=torch.zeros(2, 4, 4, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"delta must be"):
        run((tables[0][:, :3],) + tables[1:], cfg, "reference")
    with pytest.raises(ValueError, match=r"start must be in 0\.\.3"):
        run(tables[:3] + (torch.tensor([0, 4]),), cfg, "reference")
    with pytest.raises(ValueError, match=r"trials"):
        run(tables, QLearningConfig(trials=0), "reference")


# --------------------------------------------------------------------------- fast vs reference
@needs_fast
@pytest.mark.parametrize("target", ["fixed", "moving"])
@pytest.mark.parametrize("reward", ["progress", "adjusted"])
def test_fast_matches_reference(target, reward):
    # 20 trials in blocks of 8 (8 + 8 + 4): exercises the block-wise random draws; a fast
    # temperature decay reaches the near-greedy regime where Q-values matter for sampling
    tables = random_tables(3, 6, seed=1)
    cfg = QLearningConfig(trials=20, steps=30, temperature_decay=0.25, block_trials=8)
    q0 = torch.randn(3, 6, 6, generator=torch.Generator().manual_seed(5)) * 10
    fast = run(tables, cfg, "fast", target, reward, q=q0.clone())
    ref = run(tables, cfg, "reference", target, reward, q=q0.clone())
    assert (fast.backend, ref.backend) == ("fast", "reference")
    assert torch.equal(fast.action_counts, ref.action_counts)
    assert torch.equal(fast.trial_steps, ref.trial_steps)
    assert torch.equal(fast.trial_terminated, ref.trial_terminated)
    assert torch.equal(fast.bearing_counts, ref.bearing_counts)
    # same operations in the same order, and exp/cos/sin from envs.util.fpmath on both sides: the same bits
    assert torch.equal(fast.q_table, ref.q_table)
    assert torch.equal(fast.trial_return, ref.trial_return)
    assert torch.equal(fast.trial_gain, ref.trial_gain)
    assert int(fast.action_counts.sum()) == int(fast.trial_steps.sum()) == int(fast.bearing_counts.sum())
    assert fast.agent_steps > 0 and (fast.q_table != q0).any()


@needs_fast
def test_scalar_kernel_path_gives_the_same_run_as_the_vector_path_and_the_reference():
    """The scalar approximate-weights path is what a CPU without AVX2 runs; forced here so that it
    runs on every CPU, at a temperature where the draws depend on the Q-values."""
    from qdsega_torch.learning.qlearning_fast import use_vector_path

    tables = random_tables(4, 13, seed=3)
    cfg = QLearningConfig(trials=40, steps=25, temperature0=5.0, temperature_decay=0.05, block_trials=16)
    q0 = torch.randn(4, 13, 13, generator=torch.Generator().manual_seed(8)) * 10
    had_vector = use_vector_path(True)
    try:
        assert not use_vector_path(False)
        scalar = run(tables, cfg, "fast", "moving", "adjusted", q=q0.clone())
    finally:
        assert use_vector_path(True) == had_vector
    vector = run(tables, cfg, "fast", "moving", "adjusted", q=q0.clone())
    ref = run(tables, cfg, "reference", "moving", "adjusted", q=q0.clone())
    for other in (vector, ref):
        assert torch.equal(scalar.q_table, other.q_table)
        assert torch.equal(scalar.action_counts, other.action_counts)
        assert torch.equal(scalar.trial_return, other.trial_return)
    assert len(torch.unique(scalar.action_counts.sum(1))) > 1  # the draws were not all alike


@needs_fast
def test_fast_result_does_not_depend_on_threads():
    tables = random_tables(5, 8, seed=2)
    cfg = QLearningConfig(trials=20, steps=50)
    one = run(tables, cfg, "fast", "moving", "adjusted", num_threads=1)
    three = run(tables, cfg, "fast", "moving", "adjusted", num_threads=3)
    assert torch.equal(one.q_table, three.q_table)
    assert torch.equal(one.action_counts, three.action_counts)


# --------------------------------------------------------------------------- batch independence
@needs_fast
def test_fast_experiment_alone_equals_inside_batch_of_64():
    tables = random_tables(64, 10, seed=3)
    cfg = QLearningConfig(trials=60, steps=100, temperature_decay=0.05, block_trials=25)
    batch = run(tables, cfg, "fast", "moving", "adjusted")
    for b in (0, 37, 63):
        alone = run(select(tables, b), cfg, "fast", "moving", "adjusted", generators=gens(1, offset=b))
        assert torch.equal(alone.q_table[0], batch.q_table[b])
        assert torch.equal(alone.action_counts[0], batch.action_counts[b])
        assert torch.equal(alone.trial_return[0], batch.trial_return[b])
        assert torch.equal(alone.bearing_counts[0], batch.bearing_counts[b])


def test_reference_experiment_alone_equals_inside_batch():
    tables = random_tables(5, 6, seed=4)
    cfg = QLearningConfig(trials=6, steps=25, block_trials=4)
    batch = run(tables, cfg, "reference", "moving", "progress")
    alone = run(select(tables, 3), cfg, "reference", "moving", "progress", generators=gens(1, offset=3))
    assert torch.equal(alone.q_table[0], batch.q_table[3])
    assert torch.equal(alone.action_counts[0], batch.action_counts[3])
    assert torch.equal(alone.trial_steps[0], batch.trial_steps[3])


def test_q_table_updated_in_place_and_stats_shapes():
    tables = random_tables(2, 5, seed=6)
    cfg = QLearningConfig(trials=7, steps=10, block_trials=3)
    q = torch.zeros(2, 5, 5)
    res = run(tables, cfg, "auto", q=q)
    assert res.q_table is q and (q != 0).any()
    assert res.trial_return.shape == res.trial_steps.shape == res.trial_gain.shape == (2, 7)
    assert res.action_counts.shape == (2, 5, 5) and res.state_visits.shape == (2, 5)
    assert torch.equal(res.state_visits.sum(-1), res.trial_steps.sum(-1))
    torch.testing.assert_close(res.bearing_shares.sum(-1), torch.ones(2, dtype=torch.float64))
    assert res.block_mean(block=3).shape == (2, 3)
    assert res.steps_per_s == pytest.approx(res.agent_steps / res.elapsed_s) and res.agent_steps == int(res.trial_steps.sum())
    assert 0 < res.elapsed_s < 60


# --------------------------------------------------------------------------- learning
def forward_cycle_tables(B=4, n=6, step_units=0.5):
    """States 0 -> 1 -> 2 -> 0 walk straight forward ``step_units`` per step; every other
    transition steps back a little; start in state 4 (off the cycle)."""
    delta = torch.zeros(B, n, n, 3)
    delta[..., 0] = -0.2 * UNIT
    for s in range(3):
        delta[:, s, (s + 1) % 3] = torch.tensor([step_units * UNIT, 0.0, 0.0])
    stuck = torch.zeros(B, n, n, dtype=torch.bool)
    fallen = torch.zeros(B, n, n, dtype=torch.bool)
    start = torch.full((B,), 4, dtype=torch.int64)
    return delta, stuck, fallen, start


def test_learning_finds_the_forward_cycle():
    tables = forward_cycle_tables()
    delta, stuck, fallen, start = tables
    cfg = QLearningConfig(trials=300, steps=100, temperature_decay=0.02)
    res = run(tables, cfg, "auto")
    greedy = greedy_trial(res.q_table, delta, stuck, fallen, start, steps=100, task=FIXED)
    g = torch.Generator().manual_seed(0)
    random_q = torch.rand(64, 6, 6, generator=g)
    rand = greedy_trial(random_q, *(t[:1].expand(64, *t.shape[1:]) for t in tables), steps=100, task=FIXED)
    assert (greedy.gain > 35).all() and bool(greedy.terminated.all())
    assert greedy.gain.min() > rand.gain.mean() + 20
    assert (greedy.usage[:, :3].sum(-1) > 0.95).all()
    late, early = res.block_mean(block=50)[:, -1], res.block_mean(block=50)[:, 0]
    assert (late > early).all()


# --------------------------------------------------------------------------- greedy trial
def straight_tables(B=2, n=4, step_units=0.45):
    delta = torch.zeros(B, n, n, 3)
    delta[..., 0] = step_units * UNIT
    return delta, torch.zeros(B, n, n, dtype=torch.bool), torch.zeros(B, n, n, dtype=torch.bool), torch.tensor([3, 1])


def test_greedy_ties_go_to_the_lowest_index():
    delta, stuck, fallen, start = straight_tables()
    q = torch.zeros(2, 4, 4)
    q[1, 1, 2] = q[1, 1, 3] = 5.0  # experiment 1 in state 1: tie between 2 and 3 -> 2
    res = greedy_trial(q, delta, stuck, fallen, start, steps=5, task=FIXED)
    assert res.actions[0].tolist() == [0, 0, 0, 0, 0]
    assert res.actions[1].tolist() == [2, 0, 0, 0, 0]
    assert res.states[1].tolist() == [1, 2, 0, 0, 0, 0]
    torch.testing.assert_close(res.usage.sum(-1), torch.ones(2, dtype=torch.float64))
    torch.testing.assert_close(res.usage[1], torch.tensor([0.8, 0.0, 0.2, 0.0], dtype=torch.float64))


def test_greedy_gain_termination_and_padding():
    delta, stuck, fallen, start = straight_tables(step_units=0.45)
    res = greedy_trial(torch.zeros(2, 4, 4), delta, stuck, fallen, start, steps=100, task=FIXED)
    # d(t) = 40 - 0.45 t <= 1 first at t = 87
    assert res.steps_taken.tolist() == [87, 87] and bool(res.terminated.all())
    torch.testing.assert_close(res.gain, torch.full((2,), 0.45 * 87, dtype=torch.float64), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(res.distances[:, 0], torch.full((2,), 40.0, dtype=torch.float64), rtol=1e-6, atol=1e-5)
    assert res.poses.shape == (2, 101, 3) and res.targets.shape == (2, 101, 2)
    assert torch.equal(res.poses[:, 87:], res.poses[:, 87:88].expand(-1, 14, -1))
    assert (res.actions[:, 87:] == -1).all() and (res.actions[:, :87] == 0).all()
    assert (res.rewards[:, 87:] == 0).all()
    expected = torch.full((2, 87), 45.0, dtype=torch.float64)
    torch.testing.assert_close(res.rewards[:, :87], expected, rtol=1e-4, atol=1e-3)
    torch.testing.assert_close(res.episode_return, res.rewards.sum(-1))
    torch.testing.assert_close(res.episode_return, 100 * res.gain)
    torch.testing.assert_close(res.bearing_shares, torch.tensor([[0.0, 1.0, 0.0]] * 2, dtype=torch.float64))
    # observation consistent with envs.task
    tgt = target_position(torch.full((2,), 50), torch.ones(2), HEAD, TASK, kind="fixed")
    d, _ = observe_target(res.poses[:, 50], tgt, HEAD, TASK)
    torch.testing.assert_close(d, res.distances[:, 50])


def test_greedy_moving_target_sides_mirror():
    delta, stuck, fallen, start = straight_tables(step_units=0.3)
    kw = dict(steps=100, task=Task(target="moving", reward="adjusted", config=TASK, head_offset_m=HEAD))
    left = greedy_trial(torch.zeros(2, 4, 4), delta, stuck, fallen, start, side=1, **kw)
    right = greedy_trial(torch.zeros(2, 4, 4), delta, stuck, fallen, start, side=torch.tensor([-1, -1]), **kw)
    torch.testing.assert_close(left.bearings, -right.bearings, rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(left.gain, right.gain)
    assert (left.bearings[:, -1] > 15).all()  # the target went left of a robot walking straight
    assert left.bearing_shares[0, 0] > 0 and left.bearing_shares[0, 2] == 0
    with pytest.raises(ValueError, match="side"):
        greedy_trial(torch.zeros(2, 4, 4), delta, stuck, fallen, start, side=0, **kw)


def test_auto_falls_back_to_reference_and_warns_once(tmp_path):
    import subprocess
    import sys

    code = """
import warnings, torch
from envs.task import Task, TaskConfig
from qdsega_torch.learning.qlearning import QLearningConfig, learn
args = (torch.zeros(1, 3, 3), torch.zeros(1, 3, 3, 3), torch.zeros(1, 3, 3, dtype=torch.bool),
        torch.zeros(1, 3, 3, dtype=torch.bool), torch.zeros(1, dtype=torch.long))
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    for _ in range(2):
        res = learn(*args, config=QLearningConfig(trials=2, steps=3), task=Task(head_offset_m=0.1),
                    generators=[torch.Generator()])
        assert res.backend == "reference", res.backend
mine = [w for w in caught if "fast backend unavailable" in str(w.message)]
assert len(mine) == 1, [str(w.message) for w in caught]
print("ok")
"""
    env = dict(__import__("os").environ, QDSEGA_NO_KERNELS="1", QDSEGA_CACHE=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr[-2000:]


@needs_fast
def test_fast_matches_reference_with_an_odd_n_and_changing_row_maxima():
    # n = 17 (no multiple of any vector width); a random start Q and a quick temperature decay
    # make row maxima change often, which the kernel's kept Boltzmann weights must follow
    tables = random_tables(2, 17, seed=21, p_stuck=0.1, forward=0.2)
    cfg = QLearningConfig(trials=30, steps=40, temperature_decay=0.15, block_trials=7)
    q0 = torch.randn(2, 17, 17, generator=torch.Generator().manual_seed(8)) * 30
    fast = run(tables, cfg, "fast", "moving", "adjusted", q=q0.clone())
    ref = run(tables, cfg, "reference", "moving", "adjusted", q=q0.clone())
    assert torch.equal(fast.action_counts, ref.action_counts)
    assert torch.equal(fast.bearing_counts, ref.bearing_counts)
    assert torch.equal(fast.trial_steps, ref.trial_steps)
    assert torch.equal(fast.q_table, ref.q_table) and torch.equal(fast.trial_return, ref.trial_return)


@needs_fast
def test_measure_rate_runs_the_kernel_and_checks_its_options():
    from qdsega_torch.learning.qlearning import measure_rate

    # agent-steps per second: more than the plain-torch reference could do (~1e4 on a CPU for B = 2),
    # less than one step per clock cycle
    assert 1e4 < measure_rate(n=8, experiments=2, seconds=0.05, steps=10) < 1e10
    with pytest.raises(ValueError, match=r"kernel.*'gpu'.*fast, reference"):
        measure_rate(kernel="gpu")
    with pytest.raises(ValueError, match=r"schedule.*'late'"):
        measure_rate(schedule="late")


def test_measure_rate_does_not_time_the_kernels_first_load():
    """On a fresh machine the first call compiles the kernel (seconds): the rate must come from
    calls after it, or a recipe's dry run prints a cost a thousand times too high."""
    from types import SimpleNamespace

    from qdsega_torch.learning.qlearning import measure_rate

    calls = []

    def fake_learn(q, *tables, config, **kwargs):
        calls.append(config.trials)
        if len(calls) == 1:  # the load: slow, and its rate is not the kernel's
            return SimpleNamespace(steps_per_s=1.0, elapsed_s=10.0)
        return SimpleNamespace(steps_per_s=5e6, elapsed_s=1.0)

    assert measure_rate(n=4, experiments=1, seconds=0.1, steps=5, learn_fn=fake_learn) == 5e6
    assert len(calls) == 2 and calls[0] == 1


def test_learn_result_is_built_from_the_named_outputs_the_backends_fill():
    import dataclasses

    from qdsega_torch.learning.qlearning import LearnOutputs, LearnResult

    names = [f.name for f in dataclasses.fields(LearnOutputs)]
    assert [f.name for f in dataclasses.fields(LearnResult)][1:1 + len(names)] == names
    tables = random_tables(2, 4, seed=3)
    res = run(tables, QLearningConfig(trials=3, steps=4), "reference")
    out = LearnOutputs.zeros(2, 3, 4, 4, torch.device("cpu"))
    for name, tensor in out.items():
        got = getattr(res, name)
        assert got.shape == tensor.shape and got.dtype == tensor.dtype, name
