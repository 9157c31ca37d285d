"""The in-context correction with a refit [ours], on a finished fixed-target run's final controllers.

A run's in-context correction (``--correction-rounds R``) replaces, per experiment, the model's motion of
the pairs its controller took in physics by what physics did; the relearned controller then tends to
take the path of a near-copy of those postures, which the model over-credits by as much. This runs the
same correction (the same rounds, selection and report episodes, choice) again on the run's final
controllers with each round's model refit to the experiment's observed steps (``refit_epochs``,
:func:`qdsega_torch.evaluation.correction.correct_in_physics`), and sets it beside the run's own
correction, paired by experiment::

    python recipes/refit_correction.py --run out/fixed_target-learned-refit-paper-100x200 --workers 2

The run's folder must hold its ``checkpoint.pt`` (the committed ``docs/results`` folders do not) and its
correction; the weights must be the model it trained on (checked: round 0, the uncorrected controllers,
must give the run's model gains). Writes ``--json`` (default ``<run>/correction-refit.json``) after each
method, and skips a method that file already holds (an interrupted study goes on where it stopped).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass

from envs.task import TaskConfig
from qdsega_torch.evaluation.correction import correct_trained
from qdsega_torch.qdsega import QDSEGAConfig
from qdsega_torch.runs.finished_run import FinishedRunArgs, output_path, read_finished_run, trained_model
from qdsega_torch.runs.recipe_run import atomic_write_json, host_info, parse_dataclass_args
from qdsega_torch.stats.correction import compare_corrections, correction_summary


@dataclass
class Args(FinishedRunArgs):
    """Options of the refit correction (a finished fixed-target run with ``--correction-rounds``; output
    default ``<run>/correction-refit.json``; ``--workers``: processes for the physics episodes)."""

    refit_epochs: int = 20
    """Epochs of each round's refit of the learned model to an experiment's observed steps (from the trained
    weights, at the refit's default learning rate)."""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    if isinstance(args.refit_epochs, bool) or args.refit_epochs < 1:
        raise SystemExit(f"--refit-epochs must be >= 1, got {args.refit_epochs}")
    results, state = read_finished_run(args.run, recipe="fixed_target.py")
    config = results["config"]
    rounds = (config.get("correction") or {}).get("rounds", 0)
    if not rounds:
        raise SystemExit(f"{args.run}: the run has no in-context correction to compare with "
                         "(recipes/fixed_target.py --correction-rounds R)")
    model = trained_model(args.weights)
    out = output_path(args, "correction-refit.json")
    report = json.loads(out.read_text()) if out.is_file() else {}
    same = {"run": str(args.run), "model": {"kind": model.kind, "digest": model.digest}, "rounds": rounds,
            "refit_epochs": args.refit_epochs}
    if any(report.get(k) != v for k, v in same.items() if k != "run"):
        report = {}  # another study's file: start again
    report = {**same, "methods": report.get("methods", {})}
    task = TaskConfig(**config["task"])
    for method, progress in state["configs"].items():
        if method in report["methods"]:
            print(f"{method}: already in {out}")
            continue
        plain = results["methods"][method]["correction"]
        t0 = time.time()
        _, corrected = correct_trained(
            QDSEGAConfig.from_dict(config["qdsega"][method]), progress["qdsega"], model,
            experiments=list(progress["qdsega"]["experiment_ids"]), seed=config["seed"], rounds=rounds,
            task_config=task, workers=args.workers, refit_epochs=args.refit_epochs,
            log=lambda msg, m=method: print(f"{m}: {msg} ({time.time() - t0:.0f} s)", flush=True))
        record = corrected.to_dict()
        if any(abs(a - b) > 1e-3 for a, b in zip(record["model_gain"][0], plain["model_gain"][0])):
            raise SystemExit(f"{args.run}: the {method} controllers' round-0 model gains differ from the run's "
                             "correction: not the model (or the state) the run ended with")
        report["methods"][method] = {
            "correction": {**record, "summary": correction_summary(record, seed=config["seed"])},
            "comparison": compare_corrections(record, plain, seed=config["seed"]),  # after: refit, before: the run's
            "elapsed_s": round(time.time() - t0, 1),
        }
        report["host"] = host_info()
        atomic_write_json(out, report)
        c = report["methods"][method]["comparison"]
        print(f"{method}: replay ratio {c['before']['ratio']['mean']:.2f} (lowest {c['before']['lowest']:.2f}, "
              f"{c['before']['below']} below {c['aim_lowest']}) -> {c['after']['ratio']['mean']:.2f} "
              f"(lowest {c['after']['lowest']:.2f}, {c['after']['below']} below); physics gain refit minus plain "
              f"{c['physics_change']['mean']:+.2f} (paired p = {c['physics_change']['test']['p_value']:.3g})")
    print(f"wrote {out}")
    return report


if __name__ == "__main__":
    main()
