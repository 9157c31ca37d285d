"""Targets and the paper's reward equations (1)-(6), at and around their boundaries."""

import math

import pytest
import torch

from envs.frames import compose, relative
from envs.task import (
    TaskConfig, adjusted_reward, is_stuck, is_terminated, observe_target, progress_reward, reward_function,
    target_position,
)

T = torch.tensor


def adj(bearing, gain, stuck=False):
    d_prev = T([10.0], dtype=torch.float64)
    return adjusted_reward(d_prev, d_prev - gain, T([bearing], dtype=torch.float64), T([stuck])).item()


@pytest.mark.parametrize("bearing", [-45.0, -30.0, -15.000001, 15.000001, 30.0, 45.0])
def test_side_band_approaching_and_receding(bearing):
    assert adj(bearing, 0.5) == pytest.approx(50 * 0.5)          # eqs (1), (3)
    assert adj(bearing, -0.5) == pytest.approx(200 * -0.5)       # eqs (2), (4)
    assert adj(bearing, 0.0) == pytest.approx(0.0)               # d(t-1) - d(t) >= 0 branch


@pytest.mark.parametrize("bearing", [-15.0, -5.0, 0.0, 5.0, 15.0])
def test_ahead_band(bearing):
    assert adj(bearing, 0.5) == pytest.approx(100 * 0.5)         # eq (5), both boundaries inclusive
    assert adj(bearing, -0.5) == pytest.approx(100 * -0.5)


@pytest.mark.parametrize("bearing", [-45.000001, -90.0, 45.000001, 179.0])
def test_outside_is_penalised(bearing):
    assert adj(bearing, 0.5) == -100.0                           # eq (6)


@pytest.mark.parametrize("bearing", [0.0, 30.0, 90.0])
def test_stuck_overrides(bearing):
    assert adj(bearing, 0.5, stuck=True) == -100.0


def test_progress_reward_ignores_bearing():
    d_prev = T([10.0])
    for bearing in (-170.0, -30.0, 0.0, 60.0):
        r = progress_reward(d_prev, T([9.5]), T([bearing]), T([False])).item()
        assert r == pytest.approx(50.0)
    assert progress_reward(d_prev, T([9.5]), T([0.0]), T([True])).item() == -100.0


def test_reward_lookup_names_choices():
    assert reward_function("adjusted") is adjusted_reward
    with pytest.raises(ValueError, match="progress, adjusted"):
        reward_function("shaped")


def test_bearing_sign_and_distance_units():
    cfg = TaskConfig()
    pose = T([0.0, 0.0, 0.0], dtype=torch.float64)
    head = 0.25
    left = T([head + 0.1, 0.1], dtype=torch.float64)  # 45 deg to the left of the head
    d, b = observe_target(pose, left, head, cfg)
    assert b.item() == pytest.approx(45.0)
    assert d.item() == pytest.approx(math.hypot(0.1, 0.1) / cfg.unit_m)
    right = T([head + 0.1, -0.1], dtype=torch.float64)
    assert observe_target(pose, right, head, cfg)[1].item() == pytest.approx(-45.0)


def test_fixed_target_starts_40_units_ahead():
    cfg = TaskConfig()
    xy = target_position(T(0), T(1), 0.25, cfg, kind="fixed")
    d, b = observe_target(torch.zeros(3, dtype=torch.float64), xy.double(), 0.25, cfg)
    assert d.item() == pytest.approx(40.0, rel=1e-5) and b.item() == pytest.approx(0.0, abs=1e-6)


def test_moving_target_holds_then_moves_to_its_side():
    cfg = TaskConfig(hold_steps=5, target_speed=1.0)
    steps = torch.arange(0, 30)
    left = target_position(steps, torch.ones(30, dtype=torch.int64), 0.25, cfg, kind="moving")
    right = target_position(steps, -torch.ones(30, dtype=torch.int64), 0.25, cfg, kind="moving")
    assert torch.allclose(left[:6], left[0].expand(6, 2))              # holds for hold_steps
    assert left[29, 1] > 0 and right[29, 1] < 0                          # moves laterally to its side
    step_len = torch.linalg.vector_norm(left[10] - left[9]).item() / cfg.unit_m
    assert step_len == pytest.approx(1.0, rel=1e-3)                      # at target_speed units/step
    radius = torch.linalg.vector_norm(left, dim=-1)
    assert torch.allclose(radius, radius[0].expand_as(radius))          # along a circle


def test_stuck_and_terminated():
    assert is_stuck(T([True, False, False]), T([False, True, False])).tolist() == [True, True, False]
    cfg = TaskConfig()
    assert is_terminated(T([0.5, 5.0, 5.0]), T([False, False, True]), cfg).tolist() == [True, False, True]


def test_compose_forward_after_quarter_turn():
    pose = T([1.0, 2.0, 0.0], dtype=torch.float64)
    turned = compose(pose, T([0.0, 0.0, math.pi / 2], dtype=torch.float64))
    moved = compose(turned, T([0.1, 0.0, 0.0], dtype=torch.float64))
    assert moved[0].item() == pytest.approx(1.0) and moved[1].item() == pytest.approx(2.1)
    assert torch.allclose(relative(pose, moved), T([0.1, 0.0, math.pi / 2], dtype=torch.float64).new_tensor(
        [0.0, 0.1, math.pi / 2]))
