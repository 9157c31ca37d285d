"""How much of the turning a moving-target run's controllers expect from their model they make in physics.

Every configuration's final controllers walk one physics episode to each of their sides, and each step's
yaw is set beside the yaw the run's training model gives the same pair: the turn ratio
(:mod:`qdsega_torch.evaluation.run_turns`; the on-policy report's for the fixed target's controllers and the
oracle is ``recipes/fidelity.py --on-policy``).

    python recipes/controller_turns.py --run out/moving_target-reproduce-closed-16x100 --cache-dir /work/pairs
    python recipes/controller_turns.py --run out/moving_target-reproduce-16x100 --heading-frame body

``--heading-frame body`` walks the same episodes in the body heading frame [ours] (``envs.robot.LeggedRobot``:
the body turned back to face +x after every step, so the world heading changes nothing) and writes
``<run>/turns-body.json``; with the world frame's ``turns.json`` beside it, it also prints the two side by side
(:func:`qdsega_torch.evaluation.run_turns.frame_comparison`, paired by episode).

The run's folder must hold its ``checkpoint.pt`` (the committed ``docs/results`` folders do not carry it); the
weights must be the model the run trained on (default: the shipped ones); a run with active measurement
reads its measured pairs from ``--cache-dir`` (cache hits). Writes ``--json`` (default ``<run>/turns.json``).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from envs.transitions.measured_model import PostureTransitionModel
from qdsega_torch.evaluation.run_turns import frame_comparison, run_turns
from qdsega_torch.runs.finished_run import (
    FinishedRunArgs, check_heading_frame, output_path, read_finished_run, trained_model,
)
from qdsega_torch.runs.recipe_run import atomic_write_json, parse_dataclass_args


@dataclass
class Args(FinishedRunArgs):
    """Options of the turn measurement (a finished moving-target run; output default ``<run>/turns.json``, in the
    body frame ``<run>/turns-body.json``)."""

    heading_frame: str = "world"
    """The physics episodes' heading frame: ``world`` (PyBullet as it is) or ``body`` [ours] (module docstring)."""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    check_heading_frame(args.heading_frame)
    results, state = read_finished_run(args.run, recipe="moving_target.py")
    model = trained_model(args.weights)
    t0 = time.time()
    with PostureTransitionModel(workers=args.workers, cache_dir=args.cache_dir or None) as truth:
        report = run_turns(results, state, model=model, truth=truth, run=str(args.run),
                           log=lambda msg: print(msg, flush=True), heading_frame=args.heading_frame)
    report["elapsed_s"] = round(time.time() - t0, 1)
    out = output_path(args, "turns.json" if args.heading_frame == "world" else f"turns-{args.heading_frame}.json")
    atomic_write_json(out, report)
    for name, r in report["configs"].items():
        eps = r["episodes"]
        phys = sum(abs(e["yaw_physics_deg"]) for e in eps) / len(eps)
        promised = sum(abs(e["yaw_model_deg"]) for e in eps) / len(eps)
        ratio = "n/a" if r["turn_ratio"] is None else f"{r['turn_ratio']:.2f}"
        net = "n/a" if r["net_yaw_ratio"] is None else f"{r['net_yaw_ratio']:.2f}"
        print(f"{name}: net yaw ratio {net}, per-step turn ratio {ratio} ({len(eps)} episodes; net |yaw| per episode: "
              f"physics {phys:.1f} deg, the model for the same steps {promised:.1f} deg; forward ratio "
              f"{r['table']['all']['forward_ratio']:.2f})")
    print(f"wrote {out}")
    world = Path(args.run) / "turns.json"
    if args.heading_frame == "body" and world.is_file():
        for name, c in frame_comparison(json.loads(world.read_text()), report)["configs"].items():
            d = c["net_yaw_ratio_difference"]
            if d is not None:
                print(f"{name}: net yaw ratio world {c['world']['net_yaw_ratio']:.2f}, body {c['body']['net_yaw_ratio']:.2f};"
                      f" body minus world {d['difference']:+.2f} {d['ci']}, p = {d['p_value']:.3g} ({d['verdict']})")
    return report


if __name__ == "__main__":
    main()
