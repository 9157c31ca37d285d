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

``--heading-frames`` instead replays every final controller in full physics in both of the robot's heading
frames (``envs.robot.LeggedRobot``: ``world``, PyBullet as it is, which must repeat the run's recorded replay,
and ``body``, turned back to face +x after every step so that the world heading changes nothing;
``qdsega_torch.evaluation.replay_gap.heading_frame_replays``) and writes ``<run>/heading_replay.json``:

    python recipes/replay_gap.py --run out/fixed_target-learned-exact-paper-100x200 --heading-frames
"""

from __future__ import annotations

from dataclasses import dataclass

from envs.transitions.measured_model import PostureTransitionModel
from qdsega_torch.evaluation.replay_gap import fixed_target_replay_gap, heading_frame_replays
from qdsega_torch.runs.finished_run import FinishedRunArgs, output_path, read_finished_run, trained_model
from qdsega_torch.runs.recipe_run import atomic_write_json, parse_dataclass_args


@dataclass
class Args(FinishedRunArgs):
    """Options of the replay-gap measurement (a finished fixed-target run; output default ``<run>/replay_gap.json``)."""

    workers: int = 2
    """Processes measuring pairs in PyBullet."""
    heading_frames: bool = False
    """Instead of the replay gap: every final controller replayed in full physics in both heading frames."""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    results, state = read_finished_run(args.run, recipe="fixed_target.py")
    if args.heading_frames:
        report = heading_frame_replays(results, state, run=str(args.run), log=print)
        out = output_path(args, "heading_replay.json")
        atomic_write_json(out, report)
        print(f"wrote {out}")
        return report
    model = trained_model(args.weights)
    with PostureTransitionModel(workers=args.workers, cache_dir=args.cache_dir or None) as truth:
        report = fixed_target_replay_gap(results, state, model=model, truth=truth, run=str(args.run))
        report["truth_pairs_measured"] = truth.misses
    out = output_path(args, "replay_gap.json")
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
