"""Calibrating the quasi-static model's one factor against physics.

:func:`calibrate` runs the canonical and speed gaits (:data:`GAITS`) in full physics and on the
geometry alone, fits ``QuasiStaticConfig.displacement_scale`` by least squares of the relative
distance errors of the fitted straight gaits, and reports every gait on the model at that
factor (``recipes/calibrate_quasi_static.py`` prints it; its docstring tells the method).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..gaits import gait_sequence
from ..robot import LeggedRobot, RobotConfig
from .fidelity import model_rollout, physics_rollout, sequence_metrics
from .quasi_static import QuasiStaticConfig, QuasiStaticModel

__all__ = ["GAITS", "STRAIGHT", "DIGITS", "calibrate"]

GAITS = ("forward", "wave3", "fastest", "turn_left", "turn_right")
STRAIGHT = ("forward", "wave3", "fastest")
"""Gaits whose error is a distance (the turning gaits': the head's path)."""
DIGITS = 4
"""Decimals of the printed factor (what goes into the config)."""


def calibrate(steps: int = 100, config: RobotConfig | None = None, fit: tuple[str, ...] = ("forward", "wave3")) -> dict:
    """Physics gaits, the fitted factor and the quasi-static gaits at it (see the module docstring)."""
    config = config or RobotConfig()
    start = np.zeros(12, dtype=np.int64)
    robot = LeggedRobot(config)
    t0 = time.perf_counter()
    try:
        physics = {g: physics_rollout(robot, gait_sequence(g, steps), start) for g in GAITS}
    finally:
        robot.close()
    physics_seconds = time.perf_counter() - t0

    def compare(scale: float) -> dict:
        model = QuasiStaticModel(config, quasi_static=QuasiStaticConfig(displacement_scale=scale))
        out = {}
        for g in GAITS:
            phys = physics[g]["poses"]
            quasi = model_rollout(model, gait_sequence(g, steps), start, phys[0])
            out[g] = sequence_metrics(phys, quasi["poses"], head_offset=config.head_offset,
                                      denominator="centre_distance" if g in STRAIGHT else "head_path")
            out[g]["model_centre_distance_m"] = float(np.hypot(*(quasi["poses"][-1, :2] - quasi["poses"][0, :2])))
        return out

    if not fit or any(g not in STRAIGHT for g in fit):
        raise ValueError(f"--fit must name straight gaits among {', '.join(STRAIGHT)}, got {list(fit)}")
    geometric = compare(1.0)
    ratio = {g: geometric[g]["model_centre_distance_m"] / geometric[g]["centre_distance_m"] for g in fit}
    fitted = sum(ratio.values()) / sum(r * r for r in ratio.values())
    scale = round(fitted, DIGITS)
    if not 0.0 < scale <= 1.0:
        raise ValueError(f"the fitted displacement_scale {fitted:.4f} is outside (0, 1]: geometric / physics "
                         f"distance ratios {ratio}")
    gaits = compare(scale)
    return {
        "displacement_scale": scale,
        "fitted_displacement_scale": fitted,
        "fit": list(fit),
        "steps": steps,
        "distance_m": {g: {"physics": gaits[g]["centre_distance_m"], "geometric": geometric[g]["model_centre_distance_m"],
                           "quasi_static": gaits[g]["model_centre_distance_m"],
                           "error_pct": 100 * (gaits[g]["model_centre_distance_m"] / gaits[g]["centre_distance_m"] - 1)}
                       for g in STRAIGHT},
        "heading_deg": {g: {"physics": gaits[g]["heading_physics_deg"], "quasi_static": gaits[g]["heading_model_deg"]}
                        for g in GAITS},
        "position_error_m": {g: gaits[g]["position_error_m"] for g in GAITS},
        "physics_seconds": physics_seconds,
        "robot_config": config.to_dict(),
        "quasi_static_config": dataclasses.asdict(QuasiStaticConfig(displacement_scale=scale)),
    }
