"""Calibrate the quasi-static model's slip: ``QuasiStaticConfig.displacement_scale``.

In physics the stance feet slip, so the robot walks less far than its geometry says. This
recipe walks the fitted gaits (``--fit``, default the canonical forward gait and the 3-phase
wave ``wave3``, the fastest gait that pushes with stance legs) for ``--steps`` steps in full
physics (:class:`envs.robot.LeggedRobot`, one reset each; a few seconds) and fits the one factor
so that the quasi-static gaits cover the same straight-line distances, in the least-squares
sense of *relative* errors. A straight gait's quasi-static motion is proportional to the factor,
so with ``r_g`` = geometric / physics distance of gait ``g`` the fit is
``sum_g r_g / sum_g r_g^2`` (checked by walking the gaits again at the printed value). Then it
reports, at the printed value, every gait of :data:`envs.gaits.GAITS` beside physics: the
turning gaits' yaw, and the fastest gait, which pushes with landing legs and so hardly moves on
this model (docs/robot.md, "The fastest gaits").

Prints the value to put in ``QuasiStaticConfig.displacement_scale`` (its default is the value this
command printed):

    python recipes/calibrate_quasi_static.py
    python recipes/calibrate_quasi_static.py --fit forward      # the forward gait alone (0.4414)
    python recipes/calibrate_quasi_static.py --json /tmp/quasi_static_calibration.json
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from envs.transitions.fidelity import model_rollout, physics_rollout, sequence_metrics
from envs.gaits import gait_sequence
from envs.transitions.quasi_static import QuasiStaticConfig, QuasiStaticModel
from envs.robot import LeggedRobot, RobotConfig
from qdsega_torch.runs.recipe_run import atomic_write_json, cli, parse_dataclass_args

GAITS = ("forward", "wave3", "fastest", "turn_left", "turn_right")
STRAIGHT = ("forward", "wave3", "fastest")
"""Gaits whose error is a distance (the turning gaits': the head's path)."""
DIGITS = 4
"""Decimals of the printed factor (what goes into the config)."""


@dataclass
class Args:
    steps: int = 100
    """Steps of each gait (the fitted gaits' distances over them are what is fitted)."""
    fit: tuple[str, ...] = ("forward", "wave3")
    """The straight gaits whose distances are fitted (``forward``, ``wave3``, ``fastest``)."""
    json: str | None = None
    """Also write the result as JSON to this path."""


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


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__)
    if args.steps < 2:
        raise ValueError(f"--steps must be >= 2, got {args.steps}")
    result = calibrate(args.steps, fit=tuple(args.fit))
    print(f"displacement_scale = {result['displacement_scale']:.{DIGITS}f}   (fitted on {', '.join(result['fit'])}; "
          f"{result['physics_seconds']:.1f} s of physics)")
    for g, d in result["distance_m"].items():
        print(f"  {g:<10} {result['steps']} steps: physics {d['physics']:.4f} m, quasi-static {d['quasi_static']:.4f} m "
              f"({d['error_pct']:+.1f} %), geometry alone {d['geometric']:.4f} m")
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
