"""Calibrate the quasi-static model's slip: ``QuasiStaticConfig.displacement_scale``.

In physics the stance feet slip, so the robot walks less far than its geometry says. This
recipe walks the canonical forward gait for ``--steps`` steps in full physics
(:class:`envs.robot.LeggedRobot`, one reset, no resets in between; a few seconds) and fits the
one factor so that the quasi-static forward gait covers the same straight-line distance. The
forward gait's quasi-static motion is a pure translation proportional to the factor, so the fit
is the ratio of the two distances (checked by walking the gait again at the printed value).
Then it reports, at the printed value, the turning gaits' total yaw beside physics: the check
that was not fitted.

Prints the value to put in ``QuasiStaticConfig.displacement_scale`` (its default is the value this
command printed):

    python recipes/calibrate_quasi_static.py
    python recipes/calibrate_quasi_static.py --json /tmp/quasi_static_calibration.json
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from envs.fidelity import model_rollout, physics_rollout, sequence_metrics
from envs.gaits import gait_sequence
from envs.quasi_static import QuasiStaticConfig, QuasiStaticModel
from envs.robot import LeggedRobot, RobotConfig
from qdsega_torch.runs import atomic_write_json, cli, parse_dataclass_args

GAITS = ("forward", "turn_left", "turn_right")
DIGITS = 4
"""Decimals of the printed factor (what goes into the config)."""


@dataclass
class Args:
    steps: int = 100
    """Steps of each gait (the forward gait's distance over them is what is fitted)."""
    json: str | None = None
    """Also write the result as JSON to this path."""


def calibrate(steps: int = 100, config: RobotConfig | None = None) -> dict:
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
                                      denominator="centre_distance" if g == "forward" else "head_path")
            out[g]["model_centre_distance_m"] = float(np.hypot(*(quasi["poses"][-1, :2] - quasi["poses"][0, :2])))
        return out

    geometric = compare(1.0)["forward"]
    physics_m = geometric["centre_distance_m"]
    geometric_m = geometric["model_centre_distance_m"]
    fitted = physics_m / geometric_m
    scale = round(fitted, DIGITS)
    if not 0.0 < scale <= 1.0:
        raise ValueError(f"the fitted displacement_scale {fitted:.4f} is outside (0, 1]: physics walks "
                         f"{physics_m:.3f} m, the quasi-static geometry {geometric_m:.3f} m")
    gaits = compare(scale)
    quasi_forward_m = gaits["forward"]["model_centre_distance_m"]
    return {
        "displacement_scale": scale,
        "fitted_displacement_scale": fitted,
        "steps": steps,
        "physics_forward_m": physics_m,
        "geometric_forward_m": geometric_m,
        "quasi_static_forward_m": quasi_forward_m,
        "heading_deg": {g: {"physics": gaits[g]["heading_physics_deg"], "quasi_static": gaits[g]["heading_model_deg"]}
                        for g in GAITS},
        "position_error_m": {g: gaits[g]["position_error_m"] for g in GAITS},
        "physics_seconds": physics_seconds,
        "robot_config": config.to_dict(),
        "quasi_static_config": dataclasses.asdict(QuasiStaticConfig(displacement_scale=scale)),
    }


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__)
    if args.steps < 2:
        raise ValueError(f"--steps must be >= 2, got {args.steps}")
    result = calibrate(args.steps)
    print(f"physics forward gait: {result['physics_forward_m']:.4f} m in {result['steps']} steps "
          f"({result['physics_seconds']:.1f} s of physics); quasi-static geometry alone: "
          f"{result['geometric_forward_m']:.4f} m")
    print(f"displacement_scale = {result['displacement_scale']:.{DIGITS}f}   "
          f"(quasi-static forward gait at it: {result['quasi_static_forward_m']:.4f} m)")
    for g in GAITS:
        h = result["heading_deg"][g]
        print(f"  {g:<10} heading: physics {h['physics']:+7.1f} deg, quasi-static {h['quasi_static']:+7.1f} deg; "
              f"final position apart {result['position_error_m'][g]:.3f} m")
    if args.json:
        atomic_write_json(args.json, result)
        print(f"wrote {args.json}")
    return result


if __name__ == "__main__":
    cli(main, "calibrate_quasi_static")
