"""Where a fixed-target run's controllers lose their model gain in physics: the pairs, or the context.

For every final controller of a finished ``recipes/fixed_target.py`` run on a fast model, the pairs its
greedy path takes are measured alone in physics (``--cache-dir``), and its gain is computed three ways:
on the model it trained on, on the same tables with those pairs measured (the *pair-exact* gain), and in
full physics (the run's recorded replay). Their ratios split the replay ratio into a pair factor (the
model wrong about the steps, which measuring them fixes) and a context factor (the steps right alone,
wrong in the gait, which only physics in context fixes): :mod:`qdsega_torch.evaluation.replay_gap`.

    python recipes/replay_gap.py --run docs/results/fixed_target-learned-refit-8x40   # needs its checkpoint.pt
    python recipes/replay_gap.py --run out/fixed_target-learned-paper-100x200 --weights learned-f78791bd.pt

The run's folder must hold its ``checkpoint.pt`` (``recipes/fixed_target.py`` writes it; the committed
``docs/results`` folders do not carry it); the weights must be the model the run trained on (default: the
shipped ones; a run on other weights is refused by digest). Writes ``--json`` (default
``<run>/replay_gap.json``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from envs.transitions.learned import LearnedTransitionModel
from envs.transitions.measured_model import PostureTransitionModel
from qdsega_torch.evaluation.replay_gap import fixed_target_replay_gap
from qdsega_torch.runs.checkpoint import load_checkpoint
from qdsega_torch.runs.recipe_run import atomic_write_json, parse_dataclass_args
from qdsega_torch.runs.run_args import DEFAULT_CACHE_DIR


@dataclass
class Args:
    """Options of the replay-gap measurement."""

    run: str
    """A finished fixed-target run's folder (``results.json`` and ``checkpoint.pt``)."""
    weights: str | None = None
    """The learned model's weights the run trained on (default: the shipped weights of the default robot)."""
    cache_dir: str = DEFAULT_CACHE_DIR
    """Where the measured pairs are cached (the physics-measured model's store)."""
    workers: int = 2
    """Processes measuring pairs in PyBullet."""
    json: str | None = None
    """Output file (default ``<run>/replay_gap.json``)."""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    run = Path(args.run)
    for name in ("results.json", "checkpoint.pt"):
        if not (run / name).is_file():
            raise SystemExit(f"{run}: no {name} (a finished recipes/fixed_target.py run's folder holds both)")
    model = LearnedTransitionModel.load(args.weights) if args.weights else LearnedTransitionModel.default()
    with PostureTransitionModel(workers=args.workers, cache_dir=args.cache_dir or None) as truth:
        results = json.loads((run / "results.json").read_text())
        state = load_checkpoint(run / "checkpoint.pt", config_fingerprint=None)
        report = fixed_target_replay_gap(results, state, model=model, truth=truth, run=str(run))
        report["truth_pairs_measured"] = truth.misses
    out = Path(args.json) if args.json else run / "replay_gap.json"
    atomic_write_json(out, report)
    def num(x):
        return "n/a" if x is None else f"{x:.2f}"

    for method, r in report["methods"].items():
        m, f, med = r["mean"], r["factors_of_means"], r["median"]
        print(f"{method}: mean gain on the model {m['model_gain']:.2f}, pair-exact {m['pair_exact_gain']:.2f}, physics "
              f"{m['physics_gain']:.2f}: replay {num(f['replay'])} = pair factor {num(f['pair_factor'])} x context "
              f"factor {num(f['context_factor'])} (medians over experiments {num(med['replay'])}, "
              f"{num(med['pair_factor'])}, {num(med['context_factor'])}; below 0.75: {r['below_0_75']['pair_factor']} "
              f"by the pairs, {r['below_0_75']['context_factor']} by the context, of {r['experiments']})")
    print(f"wrote {out}")
    return report


if __name__ == "__main__":
    main()
