"""The fixed target's distance D0 measured in full physics: the head's progress toward a target
straight ahead, from rest (all legs down-front), of a named gait after a number of steps.

- :data:`CALIBRATION_GAITS`: each calibration of ``envs.task.CALIBRATIONS`` as (gait, steps).
- :func:`head_progress`: the head's progress after each step of a gait.
- :func:`calibrate`: a calibration measured (D0, its unit) and checked against ``TaskConfig``.
"""

from __future__ import annotations

import math

import numpy as np

from ..gaits import gait_sequence
from ..robot import LeggedRobot, RobotConfig
from ..task import TaskConfig

__all__ = ["CALIBRATION_GAITS", "DIGITS", "head_progress", "calibrate"]

CALIBRATION_GAITS = {"fastest-gait": ("fastest", 100), "canonical-80": ("forward", 80)}
"""Each calibration's (gait of ``envs.gaits.GAITS``, steps): D0 is that gait's head progress after them."""
DIGITS = 4
"""Decimals of the printed D0 (m), as ``envs.task.CALIBRATIONS`` holds it."""


def head_progress(steps: int = 100, config: RobotConfig | None = None, gait: str = "forward") -> list[float]:
    """Head x (m, along the start heading) after each step of the named gait."""
    config = config or RobotConfig()
    robot = LeggedRobot(config)
    robot.reset(np.zeros(12, dtype=np.int64))
    x0, _, _ = robot.pose()
    heads = []
    for genes in gait_sequence(gait, steps).tolist():
        robot.step_posture(genes)
        x, _, yaw = robot.pose()
        heads.append(x - x0 + config.head_offset * (math.cos(yaw) - 1.0))
    robot.close()
    return heads


def calibrate(name: str) -> dict:
    """The named calibration measured: D0 (m), its unit, and whether ``envs.task.CALIBRATIONS`` holds it."""
    gait, steps = CALIBRATION_GAITS[name]
    heads = head_progress(100, gait=gait)
    d0 = round(heads[steps - 1], DIGITS)
    return {"calibration": name, "gait": gait, "steps": steps, "target_distance_m": d0,
            "unit_m": round(d0 / 40, DIGITS + 2), "head_progress_100_steps_m": round(heads[-1], DIGITS),
            # within 0.5 mm: canonical-80 was stored to the millimetre (0.435 m), fastest-gait to 0.1 mm
            "matches_task_config": abs(d0 - TaskConfig.for_calibration(name).target_distance_m) <= 5e-4}
