"""The task's rewards, sectors, target paths and step with every TaskConfig number changed from
its default (the paper's coefficients coincide, e.g. ``ahead_coef == progress_coef == 100``, so
a field read in the wrong place is invisible with defaults), against plain-Python references.
Written from the surviving mutants of ``scripts/mutation.sh task`` (docs/testing.md)."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from envs.task import (
    Task,
    TaskConfig,
    adjusted_reward,
    bearing_classes,
    is_stuck,
    is_terminated,
    observe_target,
    progress_reward,
    reward_function,
    sample_target_side,
    target_position,
    target_sector,
    task_step,
)

PROPS = settings(max_examples=60, derandomize=True, deadline=None, database=None)
ODD = TaskConfig(stuck_penalty=-7.0, ahead_bin_deg=10.0, side_bin_deg=60.0, ahead_coef=3.0, side_approach_coef=5.0,
                 side_recede_coef=11.0, progress_coef=13.0, reach_radius=2.5)
T64 = dict(dtype=torch.float64)
# the bins' edges and both sides of them
bearings = st.sampled_from([-180.0, -90.0, -60.000001, -60.0, -45.0, -10.000001, -10.0, -5.0, 0.0, 5.0, 10.0,
                            10.000001, 45.0, 60.0, 60.000001, 170.0])
gains = st.sampled_from([-1.5, -0.25, 0.0, 0.25, 2.0])


def reference_adjusted(bearing, gain, stuck, c):
    if stuck or bearing < -c.side_bin_deg or bearing > c.side_bin_deg:
        return c.stuck_penalty
    if -c.ahead_bin_deg <= bearing <= c.ahead_bin_deg:
        return c.ahead_coef * gain
    return (c.side_approach_coef if gain >= 0 else c.side_recede_coef) * gain


@PROPS
@given(bearings, gains, st.booleans(), st.sampled_from([ODD, TaskConfig()]))
def test_adjusted_reward_is_its_reference(bearing, gain, stuck, cfg):
    prev = torch.tensor([20.0], **T64)
    got = adjusted_reward(prev, prev - gain, torch.tensor([bearing], **T64), torch.tensor([stuck]), cfg)
    assert got.dtype == torch.float64
    assert float(got) == pytest.approx(reference_adjusted(bearing, gain, stuck, cfg), abs=1e-12)


@PROPS
@given(bearings, gains, st.booleans(), st.sampled_from([ODD, TaskConfig()]))
def test_progress_reward_is_its_reference(bearing, gain, stuck, cfg):
    prev = torch.tensor([20.0], **T64)
    got = progress_reward(prev, prev - gain, torch.tensor([bearing], **T64), torch.tensor([stuck]), cfg)
    assert float(got) == pytest.approx(cfg.stuck_penalty if stuck else cfg.progress_coef * gain, abs=1e-12)


def test_rewards_default_to_the_papers_numbers():
    prev, d = torch.tensor([20.0, 20.0, 20.0]), torch.tensor([19.0, 21.0, 19.0])
    b, no = torch.tensor([0.0, 30.0, 90.0]), torch.zeros(3, dtype=torch.bool)
    assert adjusted_reward(prev, d, b, no).tolist() == [100.0, -200.0, -100.0]
    assert adjusted_reward(prev, d, torch.tensor([30.0, 0.0, 0.0]), no).tolist() == [50.0, -100.0, 100.0]
    assert progress_reward(prev, d, b, torch.tensor([False, False, True])).tolist() == [100.0, -100.0, -100.0]
    assert reward_function("progress") is progress_reward and reward_function("adjusted") is adjusted_reward


def reference_sector(bearing, sectors, c):
    if sectors == 1:
        return 0
    if -c.ahead_bin_deg <= bearing <= c.ahead_bin_deg:
        return 1 if sectors == 3 else 2
    if sectors == 3:
        return 0 if bearing > 0 else 2
    if bearing > 0:
        return 0 if bearing > c.side_bin_deg else 1
    return 4 if bearing < -c.side_bin_deg else 3


@PROPS
@given(st.lists(bearings, min_size=1, max_size=4), st.sampled_from([1, 3, 5]), st.sampled_from([ODD, TaskConfig()]))
def test_target_sector_is_its_reference(bearing, sectors, cfg):
    b = torch.tensor(bearing, **T64)
    got = target_sector(b, cfg, sectors=sectors)
    assert got.dtype == torch.int64 and got.shape == b.shape
    assert got.tolist() == [reference_sector(x, sectors, cfg) for x in bearing]
    if sectors == 3:  # the same classes as bearing_classes, as an index
        assert bearing_classes(b, cfg).long().argmax(-1).tolist() == got.tolist()


def test_target_sector_defaults_and_validation():
    b = torch.tensor([50.0, 30.0, 15.0, -15.0, -30.0, -50.0])
    assert target_sector(b, sectors=5).tolist() == [0, 1, 2, 2, 3, 4]
    assert target_sector(b, sectors=3).tolist() == [0, 0, 1, 1, 2, 2]
    assert target_sector(b.view(2, 3), sectors=1).tolist() == [[0, 0, 0], [0, 0, 0]]
    with pytest.raises(ValueError, match=r"^sectors must be one of 1, 3, 5, got 4$"):
        target_sector(b, sectors=4)


def test_bearing_classes_one_hot_at_the_edges():
    b = torch.tensor([10.000001, 10.0, -10.0, -10.000001])
    assert bearing_classes(b, ODD).long().tolist() == [[1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1]]
    assert bearing_classes(torch.tensor([15.5, 15.0]), ).long().tolist() == [[1, 0, 0], [0, 1, 0]]


def test_stuck_and_terminated_truth_tables():
    t, f = True, False
    belly, fallen = torch.tensor([f, t, f, t]), torch.tensor([f, f, t, t])
    assert is_stuck(belly, fallen).tolist() == [f, t, t, t]
    d = torch.tensor([2.5, 2.5000001, 0.0, 40.0], **T64)
    assert is_terminated(d, torch.tensor([f, f, f, t]), ODD).tolist() == [t, f, t, t]


# --------------------------------------------------------------------------- target paths


def reference_target(step, side, head, c, kind):
    d0 = c.target_distance_m
    if kind == "fixed":
        return head + d0, 0.0
    moved = max(step - c.hold_steps, 0) * c.target_speed * c.unit_m
    if c.moving_path == "sweep":
        angle = side * min(moved / d0, math.radians(c.sweep_deg))
        return head + d0 * math.cos(angle), d0 * math.sin(angle)
    angle = side * moved / (head + d0)
    return (head + d0) * math.cos(angle), (head + d0) * math.sin(angle)


@PROPS
@given(st.integers(0, 120), st.sampled_from([-1, 1]), st.sampled_from(["fixed", "moving"]),
       st.sampled_from([TaskConfig(), TaskConfig.for_moving_path("arc"),
                        TaskConfig(hold_steps=3, target_speed=1.5, sweep_deg=30.0, target_distance_m=0.5),
                        TaskConfig.for_moving_path("arc", hold_steps=0, target_speed=2.0)]))
def test_target_position_is_its_reference(step, side, kind, cfg):
    head = 0.3
    got = target_position(torch.tensor(step), torch.tensor(side), head, cfg, kind=kind)
    want = reference_target(step, side, head, cfg, kind)
    assert got.shape == (2,) and got.dtype == torch.get_default_dtype()
    assert got.tolist() == pytest.approx(want, abs=1e-6)


def test_target_position_batched_over_steps_and_sides():
    cfg = TaskConfig()
    steps = torch.tensor([[0, 10, 1000], [0, 10, 1000]])
    sides = torch.tensor([[1, 1, 1], [-1, -1, -1]])
    got = target_position(steps, sides, 0.2, cfg, kind="moving")
    assert got.shape == (2, 3, 2)
    assert torch.allclose(got[0, :, 0], got[1, :, 0]) and torch.allclose(got[0, :, 1], -got[1, :, 1])
    # it stops sweep_deg round the head's start
    assert math.degrees(math.atan2(float(got[0, 2, 1]), float(got[0, 2, 0]) - 0.2)) == pytest.approx(cfg.sweep_deg, abs=1e-4)
    with pytest.raises(ValueError, match="unknown target 'orbit'"):
        target_position(steps, sides, 0.2, cfg, kind="orbit")


# --------------------------------------------------------------------------- observation and the step


@PROPS
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.1, 3.1), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_observe_target_is_its_reference(x, y, yaw, tx, ty):
    head = 0.2
    hx, hy = x + head * math.cos(yaw), y + head * math.sin(yaw)
    d, b = observe_target(torch.tensor([x, y, yaw], **T64), torch.tensor([tx, ty], **T64), head, ODD)
    assert float(d) == pytest.approx(math.hypot(tx - hx, ty - hy) / ODD.unit_m, rel=1e-9, abs=1e-9)
    rel = math.atan2(ty - hy, tx - hx) - yaw
    want = math.degrees((rel + math.pi) % (2 * math.pi) - math.pi)
    if abs(abs(want) - 180.0) > 1e-6:  # +180 and -180 are the same direction
        assert float(b) == pytest.approx(want, abs=1e-7)
    assert -180.0 <= float(b) < 180.0


def test_task_step_is_move_observe_reward_terminate():
    pose = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.0, 0.2]], **T64)
    delta = torch.tensor([[0.05, 0.0, 0.0], [0.0, 0.01, 0.1]], **T64)
    target = torch.tensor([[0.35, 0.0], [0.3, 0.3]], **T64)
    prev = torch.tensor([40.0, 30.0], **T64)
    stuck, fallen = torch.tensor([False, True]), torch.tensor([False, True])
    for reward, fn in (("adjusted", adjusted_reward), ("progress", progress_reward)):
        task = Task(reward=reward, config=ODD, head_offset_m=0.2)
        out = task_step(pose, target, prev, stuck, fallen, delta=delta, task=task)
        d, b = observe_target(out.pose, target, 0.2, ODD)
        assert torch.equal(out.distance, d) and torch.equal(out.bearing, b)
        assert torch.equal(out.reward, fn(prev, d, b, stuck, ODD))
        assert out.terminated.tolist() == [bool(d[0] <= ODD.reach_radius), True]
    assert out.pose[0].tolist() == pytest.approx([0.05, 0.0, 0.0])
    # the first robot's head ends 0.25 m out, 0.1 m short of the target: d = 0.1 / unit
    assert float(out.distance[0]) == pytest.approx(0.1 / ODD.unit_m)


# --------------------------------------------------------------------------- sides, validation


def test_sample_target_side_is_plus_or_minus_one_from_the_generator():
    g = torch.Generator().manual_seed(4)
    side = sample_target_side((2, 500), g)
    assert side.shape == (2, 500) and side.dtype == torch.int64
    assert set(side.unique().tolist()) == {-1, 1} and abs(float(side.float().mean())) < 0.15
    want = torch.randint(0, 2, (2, 500), generator=torch.Generator().manual_seed(4)) * 2 - 1
    assert torch.equal(side, want)
    assert sample_target_side((3,), None).shape == (3,)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"target_distance_m": 0.0}, r"^TaskConfig.target_distance_m must be > 0, got 0.0$"),
        ({"hold_steps": -1}, r"^TaskConfig.hold_steps must be >= 0, got -1$"),
        ({"target_speed": -0.5}, r"^TaskConfig.target_speed must be >= 0, got -0.5$"),
        ({"moving_path": "loop"}, r"^TaskConfig.moving_path must be one of sweep, arc, got 'loop'$"),
        ({"sweep_deg": -1.0}, r"^TaskConfig.sweep_deg must be in \[0, 180\], got -1.0$"),
        ({"sweep_deg": 180.5}, r"^TaskConfig.sweep_deg must be in \[0, 180\], got 180.5$"),
        ({"reach_radius": -0.1}, r"^TaskConfig.reach_radius must be >= 0, got -0.1$"),
        ({"ahead_bin_deg": -1.0}, r"^TaskConfig.ahead_bin_deg and side_bin_deg must satisfy 0 <= ahead_bin_deg "
                                  r"<= side_bin_deg <= 180, got -1.0 and 45.0$"),
        ({"ahead_bin_deg": 50.0}, r"must satisfy 0 <= ahead_bin_deg <= side_bin_deg <= 180, got 50.0 and 45.0$"),
        ({"side_bin_deg": 180.5}, r"must satisfy 0 <= ahead_bin_deg <= side_bin_deg <= 180, got 15.0 and 180.5$"),
        ({"ahead_coef": math.inf}, r"^TaskConfig.ahead_coef must be a finite number, got inf$"),
        ({"stuck_penalty": math.nan}, r"^TaskConfig.stuck_penalty must be a finite number, got nan$"),
    ],
)
def test_task_config_validation_names_the_field_and_value(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        TaskConfig(**kwargs).validate()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"hold_steps": 0}, {"target_speed": 0.0}, {"sweep_deg": 0.0}, {"sweep_deg": 180.0}, {"reach_radius": 0.0},
        {"reach_radius": 0.5}, {"ahead_bin_deg": 0.0}, {"ahead_bin_deg": 0.5}, {"ahead_bin_deg": 45.0},
        {"side_bin_deg": 180.0}, {"ahead_bin_deg": 180.0, "side_bin_deg": 180.0},
        {"target_distance_m": 1e-3},
    ],
)
def test_task_config_accepts_its_boundaries(kwargs):
    TaskConfig(**kwargs).validate()


def test_choices_are_named_in_errors():
    with pytest.raises(ValueError, match=r"^unknown moving_path 'loop'; valid choices: sweep, arc$"):
        TaskConfig.for_moving_path("loop")
    with pytest.raises(ValueError, match=r"^unknown reward 'shaped'; valid choices: progress, adjusted$"):
        reward_function("shaped")
    with pytest.raises(ValueError, match=r"^unknown target 'orbit'; valid choices: fixed, moving$"):
        target_position(torch.tensor(0), torch.tensor(1), 0.2, TaskConfig(), kind="orbit")
    arc = TaskConfig.for_moving_path("arc", sweep_deg=10.0)
    assert (arc.moving_path, arc.hold_steps, arc.target_speed, arc.sweep_deg) == ("arc", 20, 0.25, 10.0)


def test_narrow_ahead_bin_and_batched_classes():
    # with a 0.5 deg ahead bin, a target 0.7 deg to the left is "left" (the split is at 0, not 1)
    narrow = TaskConfig(ahead_bin_deg=0.5)
    b = torch.tensor([0.7, 0.3, -0.7])
    assert target_sector(b, narrow, sectors=3).tolist() == [0, 1, 2]
    assert target_sector(b, narrow, sectors=5).tolist() == [1, 2, 3]
    classes = bearing_classes(torch.tensor([[20.0, 0.0], [-20.0, 5.0]]))
    assert classes.shape == (2, 2, 3)
    assert classes.long().tolist() == [[[1, 0, 0], [0, 1, 0]], [[0, 0, 1], [0, 1, 0]]]
