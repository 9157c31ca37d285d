"""Behaviour of the QDSEGA fitness reconstruction."""

import functools

import pytest
import torch

from qdsega_torch.ga.fitness import FitnessConfig, qdsega_fitness


def test_hand_computed_3x3():
    # rows: states, cols: actions
    q = torch.tensor(
        [
            [10.0, -20.0, 0.0],
            [-5.0, 5.0, 30.0],
            [2.0, -1.0, -40.0],
        ]
    )
    usage = torch.tensor([0.5, 0.25, 0.0])
    # Q~ (p = 0.1): col0 [10, -0.5, 2], col1 [-2, 5, -0.1], col2 [0, 30, -4]
    # best / worst per column: (10, -0.5), (5, -2), (30, -4)
    expected = torch.tensor(
        [
            0.6 * 10 + 0.4 * -0.5 + 200 * 0.5,  # 105.8
            0.6 * 5 + 0.4 * -2 + 200 * 0.25,  # 52.2
            0.6 * 30 + 0.4 * -4 + 0.0,  # 16.4
        ]
    )
    got = qdsega_fitness(q, usage, FitnessConfig())
    torch.testing.assert_close(got, expected)
    torch.testing.assert_close(qdsega_fitness(q, usage), expected)  # defaults


def test_penalty_ratio_and_k_f():
    q = torch.tensor([[-10.0], [-10.0]])
    usage = torch.tensor([1.0])
    cfg = FitnessConfig(k_f=0.0, p=0.5)
    torch.testing.assert_close(qdsega_fitness(q, usage, cfg), torch.tensor([-5.0]))
    cfg = FitnessConfig(k_f=3.0, p=0.0)
    torch.testing.assert_close(qdsega_fitness(q, usage, cfg), torch.tensor([3.0]))


def test_weights_helper():
    cfg = FitnessConfig()
    torch.testing.assert_close(cfg.weights(4), torch.tensor([0.6, 0.0, 0.0, 0.4]))
    torch.testing.assert_close(cfg.weights(1), torch.tensor([1.0]))
    full = FitnessConfig(full_weights=(0.5, 0.3, 0.2))
    torch.testing.assert_close(full.weights(3, dtype=torch.float64), torch.tensor([0.5, 0.3, 0.2], dtype=torch.float64))
    with pytest.raises(ValueError, match="full_weights"):
        full.weights(4)


def test_full_weights_change_fitness():
    q = torch.tensor([[3.0], [2.0], [1.0]])
    cfg = FitnessConfig(k_f=0.0, full_weights=(0.0, 1.0, 0.0))  # the median state
    torch.testing.assert_close(qdsega_fitness(q, torch.zeros(1), cfg), torch.tensor([2.0]))


def test_batched_equals_per_experiment():
    g = torch.Generator().manual_seed(0)
    q = torch.randn(2, 3, 6, 6, generator=g) * 50
    usage = torch.rand(2, 3, 6, generator=g)
    out = qdsega_fitness(q, usage)
    assert out.shape == (2, 3, 6)
    for i in range(2):
        for j in range(3):
            torch.testing.assert_close(out[i, j], qdsega_fitness(q[i, j], usage[i, j]))


def test_swappable_with_partial():
    cfg = FitnessConfig(k_f=1.0)
    fn = functools.partial(qdsega_fitness, config=cfg)
    q, usage = torch.zeros(2, 2), torch.tensor([0.25, 0.75])
    torch.testing.assert_close(fn(q, usage), usage)


def test_validation():
    with pytest.raises(ValueError, match="usage"):
        qdsega_fitness(torch.zeros(3, 3), torch.zeros(4))
    with pytest.raises(ValueError, match=r"p must be >= 0.*-1"):
        qdsega_fitness(torch.zeros(2, 2), torch.zeros(2), FitnessConfig(p=-1.0))
    with pytest.raises(ValueError, match="q_table"):
        qdsega_fitness(torch.zeros(3), torch.zeros(3))
