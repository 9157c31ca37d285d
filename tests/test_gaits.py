"""The canonical gaits walk and turn in full physics (issue: >= 1 body length, < 15 deg; >= 90 deg turns)."""

import math

import numpy as np
import pytest

from envs.gaits import forward_cycle, gait_sequence, group_a_mask, turn_left_cycle
from envs.robot import LeggedRobot, RobotConfig


def test_forward_cycle_layout():
    cycle = forward_cycle()
    a = group_a_mask()
    assert a.tolist()[:4] == [True, False, False, True]  # (k + side) even
    assert cycle[0][a].unique().tolist() == [0] and cycle[0][~a].unique().tolist() == [3]
    assert cycle[1][a].unique().tolist() == [1] and cycle[1][~a].unique().tolist() == [2]
    assert cycle[2][a].unique().tolist() == [3] and cycle[2][~a].unique().tolist() == [0]
    assert cycle[3][a].unique().tolist() == [2] and cycle[3][~a].unique().tolist() == [1]
    left = turn_left_cycle()
    assert (left[:, 0::2] == cycle[:, 0::2] ^ 1).all() and (left[:, 1::2] == cycle[:, 1::2]).all()


def run_gait(name):
    cfg = RobotConfig()
    robot = LeggedRobot(cfg)
    robot.reset(np.zeros(12, dtype=np.int64))
    x0, y0, yaw0 = robot.pose()
    turned, fell, prev = 0.0, False, yaw0
    for genes in gait_sequence(name, 100).tolist():
        info = robot.step_posture(genes)
        fell |= info.fallen
        yaw = robot.pose()[2]
        turned += (yaw - prev + math.pi) % (2 * math.pi) - math.pi
        prev = yaw
    x, y, _ = robot.pose()
    robot.close()
    return cfg, x - x0, y - y0, math.degrees(turned), fell


@pytest.mark.slow
def test_forward_gait_walks_one_body_length_straight():
    cfg, dx, dy, turned, fell = run_gait("forward")
    assert not fell
    assert math.hypot(dx, dy) >= cfg.body_length and dx > 0
    assert abs(turned) < 15.0


@pytest.mark.slow
@pytest.mark.parametrize("name,sign", [("turn_left", 1), ("turn_right", -1)])
def test_turning_gaits_turn_90_degrees(name, sign):
    _, _, _, turned, fell = run_gait(name)
    assert not fell
    assert sign * turned >= 90.0
