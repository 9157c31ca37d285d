"""How much of the turning a moving-target run's controllers expect from their model they make in physics.

Every configuration's final controllers walk one physics episode to each of their sides, and each step's
yaw is set beside the yaw the run's training model gives the same pair: the turn ratio
(:mod:`qdsega_torch.evaluation.run_turns`; the on-policy report's for the fixed target's controllers and the
oracle is ``recipes/fidelity.py --on-policy``).

    python recipes/controller_turns.py --run out/moving_target-reproduce-closed-16x100 --cache-dir /work/pairs

The run's folder must hold its ``checkpoint.pt`` (the committed ``docs/results`` folders do not carry it); the
weights must be the model the run trained on (default: the shipped ones); a run with active measurement
reads its measured pairs from ``--cache-dir`` (cache hits). Writes ``--json`` (default ``<run>/turns.json``).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from envs.transitions.learned import LearnedTransitionModel
from envs.transitions.measured_model import PostureTransitionModel
from qdsega_torch.evaluation.run_turns import run_turns
from qdsega_torch.runs.checkpoint import load_checkpoint
from qdsega_torch.runs.recipe_run import atomic_write_json, parse_dataclass_args
from qdsega_torch.runs.run_args import DEFAULT_CACHE_DIR


@dataclass
class Args:
    """Options of the turn measurement."""

    run: str
    """A finished moving-target run's folder (``results.json`` and ``checkpoint.pt``)."""
    weights: str | None = None
    """The learned model's weights the run trained on (default: the shipped weights of the default robot)."""
    cache_dir: str = DEFAULT_CACHE_DIR
    """Where the run's measured pairs are cached (a run with active measurement)."""
    workers: int = 1
    """Processes measuring pairs in PyBullet (only pairs missing from the cache are measured)."""
    json: str | None = None
    """Output file (default ``<run>/turns.json``)."""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    run = Path(args.run)
    for name in ("results.json", "checkpoint.pt"):
        if not (run / name).is_file():
            raise SystemExit(f"{run}: no {name} (a finished recipes/moving_target.py run's folder holds both)")
    model = LearnedTransitionModel.load(args.weights) if args.weights else LearnedTransitionModel.default()
    t0 = time.time()
    with PostureTransitionModel(workers=args.workers, cache_dir=args.cache_dir or None) as truth:
        results = json.loads((run / "results.json").read_text())
        state = load_checkpoint(run / "checkpoint.pt", config_fingerprint=None)
        report = run_turns(results, state, model=model, truth=truth, run=str(run),
                           log=lambda msg: print(msg, flush=True))
    report["elapsed_s"] = round(time.time() - t0, 1)
    out = Path(args.json) if args.json else run / "turns.json"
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
    return report


if __name__ == "__main__":
    main()
