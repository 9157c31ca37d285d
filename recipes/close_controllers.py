"""Close a finished fixed-target run's final controllers [ours] and replay them in full physics.

A run on the learned model without active measurement ends with controllers whose model gain counts
pairs the model over-credits (``recipes/replay_gap.py`` measures how much). This measures the pairs each
final controller's greedy path takes, learns its Q-table again on the model with them answered by their
measurements, measures the new path's unmeasured pairs, and so on for at most ``--rounds`` rounds (what
``--active-exact --active-close R`` does inside a run), then replays every closed controller once in
full physics beside the run's own replay: :mod:`qdsega_torch.evaluation.closure`.

    python recipes/close_controllers.py --run out/fixed_target-learned-paper-100x200 --weights learned-f78791bd.pt

The run's folder must hold its ``checkpoint.pt`` (the committed ``docs/results`` folders do not carry it);
the weights must be the model the run trained on (default: the shipped ones; a run on other weights is
refused by digest). Writes ``--json`` (default ``<run>/closure.json``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from envs.transitions.measured_model import PostureTransitionModel
from qdsega_torch.evaluation.closure import close_fixed_target_run
from qdsega_torch.runs.finished_run import FinishedRunArgs, output_path, read_finished_run, trained_model
from qdsega_torch.runs.recipe_run import atomic_write_json, host_info, parse_dataclass_args


@dataclass
class Args(FinishedRunArgs):
    """Options of the closure (a finished fixed-target run without active measurement; output default
    ``<run>/closure.json``)."""

    rounds: int = 5
    """Closure rounds at most (each: learn again, measure the new paths' unmeasured pairs)."""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    if args.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {args.rounds}")
    results, state = read_finished_run(args.run, recipe="fixed_target.py")
    model = trained_model(args.weights)
    t0 = time.time()
    with PostureTransitionModel(workers=args.workers, cache_dir=args.cache_dir or None) as truth:
        report = close_fixed_target_run(results, state, model=model, truth=truth, rounds=args.rounds, run=str(args.run),
                                        seed=results["config"]["seed"], log=lambda msg: print(msg, flush=True))
        report["truth_pairs_measured"] = truth.misses
    report["elapsed_s"] = round(time.time() - t0, 1)
    report["host"] = host_info()
    out = output_path(args, "closure.json")
    atomic_write_json(out, report)
    for method, r in report["methods"].items():
        before, after, change = r["replay_before"], r["replay"], r["physics_change"]
        closed = sum(n == 0 for n in r["closure"]["open_pairs"])
        print(f"{method}: {closed} of {r['experiments']} closed in {len(r['closure']['rounds'])} rounds "
              f"({r['physics_pairs']} physics pairs); model / physics gain "
              f"{_mean(r['model_gain_before']):.2f} / {_mean(r['physics_gain_before']):.2f} -> "
              f"{_mean(r['model_gain']):.2f} / {_mean(r['physics_gain']):.2f}; replay ratio "
              f"{before['mean_ci']['mean']:.2f} (lowest {before['lowest']:.2f}) -> {after['mean_ci']['mean']:.2f} "
              f"(lowest {after['lowest']:.2f}); physics change {change['mean']:+.2f} "
              f"(paired p = {change['test']['p_value']:.3g})")
    print(f"wrote {out}")
    return report


def _mean(values) -> float:
    return sum(values) / len(values)


if __name__ == "__main__":
    main()
