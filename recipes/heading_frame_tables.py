"""Tables 1-2 again, from a finished moving-target run's final controllers, in the body heading frame of the physics.

PyBullet's friction depends on where the body faces in the world (``docs/robot.md``, "Physics is not rotation
invariant"), and the moving target turns the robot through 45 deg and beyond. This study evaluates the same
controllers, on the same episodes and sides, in physics with ``--heading-frame`` (``body`` [ours]: the body
turned back to face +x after every step, so the world heading changes nothing; ``world`` repeats the run's own
evaluation, a check) and on the model they trained on, and recomputes the run's statistics
(:func:`qdsega_torch.evaluation.moving_target.reevaluate_run`):

    python recipes/heading_frame_tables.py --run out/moving_target-reproduce-16x100

The run's folder must hold its ``checkpoint.pt`` (the committed ``docs/results`` folders do not carry it); the
learned model's weights must be those the run trained on (default: the shipped ones; another run's model is
made by its kind). Runs with active measurement or the
in-context correction are refused. Writes ``--json`` (default ``<run>/results-<frame>.json``, the shape of
``results.json``) and the tables beside it (``.md``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from envs.transitions.models import make_transition_model
from qdsega_torch.evaluation.measures import EPISODE_YAW_DEG
from qdsega_torch.evaluation.moving_target import reevaluate_run
from qdsega_torch.runs.finished_run import (
    FinishedRunArgs, check_heading_frame, output_path, read_finished_run, trained_model,
)
from qdsega_torch.runs.recipe_run import atomic_write_json, atomic_write_text, parse_dataclass_args
from qdsega_torch.stats.moving_target_tables import results_markdown


@dataclass
class Args(FinishedRunArgs):
    """Options of the re-evaluation (a finished moving-target run; output default ``<run>/results-<frame>.json``)."""

    heading_frame: str = "body"
    """The physics' heading frame: ``body`` [ours] or ``world`` (PyBullet as it is: repeats the run's evaluation)."""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    check_heading_frame(args.heading_frame)
    results, state = read_finished_run(args.run, recipe="moving_target.py")
    kind = results.get("model")  # the model the run trained on, measured again for the model-side columns
    model = (trained_model(args.weights) if kind == "learned" else
             make_transition_model(kind, cache_dir=args.cache_dir or None, workers=args.workers))
    t0 = time.time()

    class Log:  # the evaluation's progress, one line per experiment
        def set_description(self, text):
            print(text, flush=True)

        def update(self, _):
            pass

    try:
        report = reevaluate_run(results, state, model=model, heading_frame=args.heading_frame, bar=Log())
    finally:
        model.close()
    report["reevaluation"] = {"heading_frame": args.heading_frame, "elapsed_s": round(time.time() - t0, 1),
                              "of": str(args.run)}
    out = output_path(args, f"results-{args.heading_frame}.json")
    atomic_write_json(out, report)
    table = results_markdown(report, episode_yaw_deg=EPISODE_YAW_DEG)
    if args.heading_frame != "world":
        table = (f"Physics in the {args.heading_frame} heading frame [ours] (`envs.robot.LeggedRobot(heading_frame="
                 f"\"{args.heading_frame}\")`): the same controllers, episodes and sides as the run's `results.json`, "
                 "evaluated again; the posture-only optimum, searched in the world frame, is left out.\n\n" + table)
    atomic_write_text(out.with_suffix(".md"), table + "\n")
    print(table)
    print(f"wrote {out} and {out.with_suffix('.md')}")
    return report


if __name__ == "__main__":
    main()
