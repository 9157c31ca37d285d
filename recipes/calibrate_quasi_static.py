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

from dataclasses import dataclass

from envs.transitions.quasi_static_calibration import DIGITS, GAITS, calibrate
from qdsega_torch.runs.recipe_run import atomic_write_json, cli, parse_dataclass_args

@dataclass
class Args:
    steps: int = 100
    """Steps of each gait (the fitted gaits' distances over them are what is fitted)."""
    fit: tuple[str, ...] = ("forward", "wave3")
    """The straight gaits whose distances are fitted (``forward``, ``wave3``, ``fastest``)."""
    json: str | None = None
    """Also write the result as JSON to this path."""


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
