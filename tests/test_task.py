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


def _paths(cfg, steps=120, head=0.25):
    t = torch.arange(0, steps)
    left = target_position(t, torch.ones(steps, dtype=torch.int64), head, cfg, kind="moving").double()
    right = target_position(t, -torch.ones(steps, dtype=torch.int64), head, cfg, kind="moving").double()
    return left, right


def test_sweep_target_holds_then_circles_the_heads_start_and_stops():
    cfg = TaskConfig()
    assert (cfg.moving_path, cfg.hold_steps, cfg.target_speed, cfg.sweep_deg) == ("sweep", 5, 0.5, 60.0)
    head = 0.25
    left, right = _paths(cfg, head=head)
    start = torch.tensor([head + cfg.target_distance_m, 0.0], dtype=torch.float64)
    assert torch.allclose(left[:6], start.expand(6, 2), atol=1e-7)              # holds for hold_steps
    step_len = torch.linalg.vector_norm(left[6:60].diff(dim=0), dim=-1) / cfg.unit_m
    assert torch.allclose(step_len, torch.full_like(step_len, 0.5), rtol=1e-3)   # at target_speed units/step
    from_head = left - torch.tensor([head, 0.0], dtype=torch.float64)
    radius = torch.linalg.vector_norm(from_head, dim=-1) / cfg.unit_m
    assert torch.allclose(radius, torch.full_like(radius, 40.0), rtol=1e-5)      # D0 from the head's start
    angle = torch.rad2deg(torch.atan2(from_head[:, 1], from_head[:, 0]))
    stop = cfg.hold_steps + math.ceil(math.radians(60.0) * 40.0 / 0.5)           # step 89
    assert angle[stop - 1] < 60.0 and torch.allclose(angle[stop:], torch.full_like(angle[stop:], 60.0), atol=1e-4)
    assert (angle[6:].diff() >= 0).all() and angle[6] > 0                        # to its side (left = +y)
    assert torch.equal(left[:, 0], right[:, 0]) and torch.equal(left[:, 1], -right[:, 1])  # mirror sides


def test_sweep_target_leaves_a_still_robots_ahead_bin_and_keeps_its_distance():
    cfg = TaskConfig()
    left, _ = _paths(cfg, steps=101)
    d, bearing = observe_target(torch.zeros(101, 3, dtype=torch.float64), left, 0.25, cfg)
    assert torch.allclose(d, torch.full_like(d, 40.0), rtol=1e-5)                # a still robot gains nothing
    ahead_after_hold = (bearing[cfg.hold_steps + 1:].abs() <= 15.0).double().mean().item()
    assert 0.15 < ahead_after_hold < 0.25                                        # 21 of 95 steps


def test_arc_target_is_the_earlier_path_and_still_available():
    cfg = TaskConfig.for_moving_path("arc")
    assert (cfg.moving_path, cfg.hold_steps, cfg.target_speed) == ("arc", 20, 0.25)
    assert TaskConfig.for_moving_path("arc", hold_steps=3).hold_steps == 3
    assert cfg.calibration == TaskConfig.for_moving_path("sweep").calibration == "fastest-gait"  # one unit
    head = 0.25
    left, right = _paths(cfg, head=head)
    assert torch.allclose(left[:21], left[0].expand(21, 2))                      # holds for 20 steps
    radius = torch.linalg.vector_norm(left, dim=-1)                              # about the robot's start
    assert torch.allclose(radius, torch.full_like(radius, head + cfg.target_distance_m), rtol=1e-6)
    step_len = torch.linalg.vector_norm(left[30] - left[29]).item() / cfg.unit_m
    assert step_len == pytest.approx(0.25, rel=1e-3)
    assert left[119, 1] > 0 and torch.equal(left[:, 1], -right[:, 1])
    # the old formula, radius (head + D0) about the origin, angle = side * moved / radius
    moved = (torch.arange(120.0) - 20).clamp_min(0) * 0.25 * cfg.unit_m
    angle = moved / (head + cfg.target_distance_m)
    old = (head + cfg.target_distance_m) * torch.stack((torch.cos(angle), torch.sin(angle)), -1)
    assert torch.allclose(left.float(), old, atol=1e-7)


def test_moving_path_is_validated_with_its_choices():
    with pytest.raises(ValueError, match="sweep, arc"):
        TaskConfig(moving_path="zigzag").validate()
    with pytest.raises(ValueError, match="sweep, arc"):
        TaskConfig.for_moving_path("zigzag")
    with pytest.raises(ValueError, match="sweep_deg"):
        TaskConfig(sweep_deg=-1.0).validate()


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


# ---------------------------------------------------------------- calibrations (issue 17)
def test_default_task_is_the_fastest_gait_calibration():
    from envs.task import CALIBRATIONS

    task = TaskConfig()
    assert task.calibration == "fastest-gait" and task.target_distance_m == CALIBRATIONS["fastest-gait"]
    assert task.unit_m * 40 == task.target_distance_m == 1.4851  # 40 units = the fastest gait's 100 steps
    assert TaskConfig.for_calibration("fastest-gait") == task


def test_canonical_80_is_todays_calibration_by_name():
    old = TaskConfig.for_calibration("canonical-80", hold_steps=7)
    assert old.target_distance_m == 0.435 and old.unit_m == 0.435 / 40 and old.hold_steps == 7
    assert old.calibration == "canonical-80"
    with pytest.raises(ValueError, match="unknown calibration 'fast'; valid choices: fastest-gait, canonical-80"):
        TaskConfig.for_calibration("fast")


def test_unit_length_sets_the_unit_apart_from_the_target_distance():
    far = TaskConfig(target_distance_m=2.0, unit_length_m=0.010875)
    assert far.unit_m == 0.010875 and far.calibration == "custom"
    xy = target_position(T(0), T(1), 0.25, far, kind="fixed")
    d, _ = observe_target(torch.zeros(3, dtype=torch.float64), xy.double(), 0.25, far)
    assert d.item() == pytest.approx(2.0 / 0.010875, rel=1e-12)  # the distance in the set unit
    # the unit D0 / 40 given explicitly is still the named calibration
    assert TaskConfig(unit_length_m=1.4851 / 40).calibration == "fastest-gait"
    assert TaskConfig(target_distance_m=0.5).calibration == "custom"
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="TaskConfig.unit_length_m must be None or a finite number > 0"):
            TaskConfig(unit_length_m=bad).validate()


def test_both_targets_use_the_fastest_gait_calibration():
    from envs.task import default_task

    assert default_task("fixed") == TaskConfig() == default_task("moving")
    assert default_task("moving").calibration == "fastest-gait"
    # the moving target's path, chosen in this unit (docs/algorithm.md section 0)
    assert (TaskConfig().target_speed, TaskConfig().sweep_deg, TaskConfig().hold_steps) == (0.5, 60.0, 5)
    with pytest.raises(ValueError, match="unknown target 'still'"):
        default_task("still")


def test_envs_and_runner_default_to_the_targets_calibration():
    from envs import PostureModelEnv
    from envs.transitions.quasi_static import QuasiStaticModel
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig

    model = QuasiStaticModel()
    for target, name in (("fixed", "fastest-gait"), ("moving", "fastest-gait")):
        env = PostureModelEnv(1, model=model, target=target, reward="progress")
        assert env.task_config.calibration == name
        assert float(env.reset()["target_distance"].squeeze()) == pytest.approx(40.0, rel=1e-6)  # float32 obs
        runner = QDSEGA(QDSEGAConfig(target=target, reward="progress"), model, experiments=1)
        assert runner.task.config.calibration == name and runner.task.target == target


def test_canonical_80_reproduces_the_runs_made_before_the_new_calibration():
    """A quasi-static run at canonical-80 and the slip of then (0.4414) gives the bits commit 8e365b5
    gave (before issue 17's calibration): the old calibration is kept, not approximated."""
    from envs.transitions.quasi_static import QuasiStaticConfig, QuasiStaticModel
    from qdsega_torch.ga.generation import GAConfig
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
    from qdsega_torch.learning.qlearning import QLearningConfig

    model = QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=0.4414))
    cfg = QDSEGAConfig(ga=GAConfig(population_size=10), qlearning=QLearningConfig(trials=200), generations=3)
    runner = QDSEGA(cfg, model, experiments=3, seed=5, task_config=TaskConfig.for_calibration("canonical-80"))
    gains = [[float(x).hex() for x in runner.step(evolve=g < 2).gain] for g in range(3)]
    assert gains == [  # printed by commit 8e365b5 with TaskConfig() (then D0 = 0.435 m)
        ["0x1.d8d17427a4d48p+2", "-0x1.19e3f8e11e7c0p+2", "-0x1.b79ddb07a76dap+4"],
        ["-0x1.1211d1397f185p+5", "0x1.00db3487c8a9ep+5", "-0x1.3d26fac2b1f77p+5"],
        ["-0x1.3878ee9767eddp+5", "-0x1.70a969cd09680p+3", "-0x1.998453118acc5p+5"],
    ]


# --------------------------------------------------------------------------- the task as one value
def test_task_holds_target_reward_config_and_head_offset_validated_once():
    import dataclasses

    from envs.robot import RobotConfig
    from envs.task import Task, default_task

    fixed = Task(head_offset_m=0.1)
    assert (fixed.target, fixed.reward, fixed.config, fixed.head_offset_m) == ("fixed", "progress", TaskConfig(), 0.1)
    moving = Task(target="moving", reward="adjusted", head_offset_m=0.1)
    assert moving.config == default_task("moving") and moving.moving and not fixed.moving
    assert int(moving.reward_kind) == 1 and int(fixed.reward_kind) == 0
    robot = RobotConfig()
    assert Task.for_robot(robot, target="moving").head_offset_m == robot.head_offset
    assert Task(head_offset_m=0.1) == fixed and hash(Task(head_offset_m=0.1)) == hash(fixed)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fixed.reward = "adjusted"
    with pytest.raises(ValueError, match=r"^unknown target 'orbit'; valid choices: fixed, moving$"):
        Task(target="orbit", head_offset_m=0.1)
    with pytest.raises(ValueError, match=r"^unknown reward 'shaped'; valid choices: progress, adjusted$"):
        Task(reward="shaped", head_offset_m=0.1)
    with pytest.raises(ValueError, match="Task.head_offset_m must be a finite number"):
        Task(head_offset_m=math.nan)
    with pytest.raises(TypeError):
        Task()  # the head offset has no default: it is the robot's
    with pytest.raises(ValueError, match="Task.config must be a TaskConfig"):
        Task(config={"hold_steps": 3}, head_offset_m=0.1)
    with pytest.raises(ValueError, match="TaskConfig.hold_steps must be >= 0"):
        Task(config=TaskConfig(hold_steps=-1), head_offset_m=0.1)


def test_task_methods_are_the_free_functions():
    from envs.task import Task

    task = Task(target="moving", config=TaskConfig.for_moving_path("arc"), head_offset_m=0.2)
    step, side = torch.arange(30), torch.ones(30, dtype=torch.int64)
    xy = task.target_at(step, side)
    assert torch.equal(xy, target_position(step, side, 0.2, task.config, kind="moving"))
    pose = torch.zeros(30, 3, dtype=torch.float64)
    for a, b in zip(task.observe(pose, xy.double()), observe_target(pose, xy.double(), 0.2, task.config)):
        assert torch.equal(a, b)
