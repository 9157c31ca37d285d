"""Calibrate D0, the fixed target's initial distance (40 paper units).

D0 is chosen so that the canonical forward gait, in full physics from rest, brings the
robot's head D0 closer to a target straight ahead in ``--steps`` (default 80) of 100 steps.
That keeps the paper's reward constants (50, 100, 200, -100) and its Boltzmann temperature
on the scale they were written for. Prints the value to put in ``TaskConfig.target_distance_m``.

    python recipes/calibrate_target.py
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from envs.gaits import gait_sequence
from envs.robot import LeggedRobot, RobotConfig


def head_progress(steps: int = 100, config: RobotConfig | None = None) -> list[float]:
    """Head x (m, along the start heading) after each step of the forward gait."""
    config = config or RobotConfig()
    robot = LeggedRobot(config)
    robot.reset(np.zeros(12, dtype=np.int64))
    x0, _, _ = robot.pose()
    heads = []
    for genes in gait_sequence("forward", steps).tolist():
        robot.step_posture(genes)
        x, _, yaw = robot.pose()
        heads.append(x - x0 + config.head_offset * (math.cos(yaw) - 1.0))
    robot.close()
    return heads


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=80, help="steps the gait should need to close D0")
    args = parser.parse_args()
    heads = head_progress(100)
    d0 = heads[args.steps - 1]
    print(json.dumps({"target_distance_m": round(d0, 4), "head_progress_100_steps_m": round(heads[-1], 4),
                      "unit_m": round(d0 / 40, 5)}, indent=2))


if __name__ == "__main__":
    main()
