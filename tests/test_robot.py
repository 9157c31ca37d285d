"""The robot's resets are canonical and cached settles are exact."""

import numpy as np
import torch

from envs.gaits import gait_sequence
from envs.posture import posture_from_index
from envs.robot import LeggedRobot, RobotConfig


def genes(index):
    return posture_from_index(torch.tensor(index)).numpy()


def walk(robot, steps=6):
    robot.reset(np.zeros(12, dtype=np.int64))
    for genes in gait_sequence("turn_left", steps).tolist():
        robot.step_posture(genes)
    return robot.pose()


def test_reset_is_canonical_after_any_history():
    fresh = walk(LeggedRobot())
    used = LeggedRobot()
    for genes in gait_sequence("forward", 8).tolist():
        used.step_posture(genes)
    assert walk(used) == fresh  # bit-identical: no contact or solver state survives a reset


def test_reset_is_canonical_after_a_belly_contact_step():
    # The history found in a main job's worker (2026-12-24): this step ends on the belly, and before
    # the robot cleared its contact points on restore, the next settle of ``src`` landed 4.2 mm and
    # 0.4 deg away from a fresh robot's, because restoreState kept the stale points.
    src, dst = genes(745431), genes(3351849)
    fresh = LeggedRobot()
    fresh.reset(src)
    settled, after = fresh.pose(), fresh.step_posture(dst).pose_after
    used = LeggedRobot()
    used.reset(genes(412649))
    assert used.step_posture(genes(15659848)).belly_contact
    used.reset(src)
    assert used.pose() == settled
    assert used.step_posture(dst).pose_after == after


def test_a_restore_holds_exactly_the_saved_contact_points():
    robot = LeggedRobot()
    state, _ = robot.settled_state(genes(412649))
    saved = sorted((p[3], p[4]) for p in robot.client.getContactPoints())
    robot.step_posture(genes(15659848))  # ends on the belly
    assert any(p[3] == -1 for p in robot.client.getContactPoints())
    robot.restore_state(state, robot.genes)
    assert sorted((p[3], p[4]) for p in robot.client.getContactPoints()) == saved
    robot._restore(robot._pristine)  # the world as built saved no contact point
    assert robot.client.getContactPoints() == ()


def test_cached_settled_state_equals_a_fresh_settle():
    robot = LeggedRobot()
    src = gait_sequence("forward", 2)[1].numpy()
    dst = gait_sequence("forward", 3)[2].numpy()
    state, pose = robot.settled_state(src)
    walk(robot)  # unrelated work in between
    again, pose_again = robot.settled_state(src)
    assert again == state and pose_again == pose
    robot.restore_state(state, src)
    cached = robot.step_posture(dst).pose_after
    other = LeggedRobot()
    other.reset(src)
    other.restore_state(other.save_state(), src)
    assert other.step_posture(dst).pose_after == cached


def test_settled_state_lru_evicts():
    robot = LeggedRobot(RobotConfig(settle_substeps=10))
    ids = [robot.settled_state(np.full(12, g), capacity=2)[0] for g in range(3)]
    assert len(robot._settled) == 2 and len(set(ids)) == 3
