"""Fig. 2 of the paper: conventional vs neighboring crossover on the fixed target.

Experiment b of both methods starts from the same initial population and seed (common random
numbers: a sharper comparison, and the first generation's transitions are measured once).
Trains on ``--model physics`` (default; PyBullet transitions, measured once) or ``--model
quasi-static`` and reports the per-generation mean gain (on that model) with a 95% band, the
generation at which each method's mean gain first exceeds 38 of 40, the per-experiment first
generation above 38 (its mean with a bootstrap CI, unreached experiments censored; the paper:
108.5 conventional vs 56.2 proposed), two-sample and paired permutation tests between the methods
(``qdsega_torch.stats.fig2``), and the final controllers' gains replayed in full physics.

    python recipes/fixed_target.py --preset smoke      # < 2 min
    python recipes/fixed_target.py                     # default preset (< 20 min here)
    python recipes/fixed_target.py --preset paper      # the paper's protocol (prints its cost)
    python recipes/fixed_target.py --preset paper --dry-run   # only print the cost
    python recipes/fixed_target.py --backend ray       # experiments as Ray tasks (docs/ray.md)

With ``--model learned``, ``--active-every G`` turns on active measurement [ours]: after every G-th
generation the pairs the new greedy controllers visit and ``--active-budget K`` pairs per experiment
where the ensemble disagrees most (default 64) are measured in physics (into the ``--cache-dir``
store the physics model uses) and the learned model is refitted from its current weights for
``--active-epochs E`` epochs (default 3); each method refits its own copy, and the refitted weights
are checkpointed. ``--active-exact`` learns on every measured pair as measured, and ``--active-close R``
closes the final controllers (up to R rounds: learn again, measure the pairs their new paths take
that were never measured), so their model gain is a gain on measured pairs. The dry run prints its
physics cost (an upper bound: ``active_measure_core_hours_max``).

    python recipes/fixed_target.py --model learned --active-every 1 --active-budget 64 --active-epochs 3
    python recipes/fixed_target.py --model learned --active-every 1 --active-budget 0 --active-epochs 0 \
        --active-exact --active-close 5

Outputs in ``--out``: ``results.json``, ``fig2.png``, ``config.json``, ``options.json``,
TensorBoard runs under ``tb/<model>/<method>/`` and ``checkpoint.pt`` (after every generation,
on either backend). ``--resume DIR`` continues a stopped run with the options saved in
``DIR/options.json``; options given beside it must agree (``--workers``, ``--cache-dir``,
``--backend`` and ``--address`` may change).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch

from qdsega_torch.evaluation.correction import correct_trained
from qdsega_torch.evaluation.measures import physics_gains
from qdsega_torch.paper import METHODS, PAPER_GENERATIONS, THRESHOLD
from qdsega_torch.runs import tensorboard as tb
from qdsega_torch.runs.checkpoint import save_checkpoint
from qdsega_torch.runs.options import active_options, check_run_options, preset_values, qdsega_config, run_cost
from qdsega_torch.runs.configuration import RunContext, open_models, train_configuration, worker_count
from qdsega_torch.runs.recipe_run import atomic_write_json, host_info, open_checkpointed_run, parse_dataclass_args
from qdsega_torch.runs.run_args import QDSEGARunArgs
from qdsega_torch.runs.run_config import RunConfig
from qdsega_torch.stats.correction import correction_line, correction_summary
from qdsega_torch.stats.fig2 import fig2_lines, fig2_summary
from qdsega_torch.stats.plots import plot_fig2

PRESETS = {
    "smoke": dict(experiments=2, generations=3, population=8, trials=100),
    "default": dict(experiments=4, generations=15, population=20, trials=1000),
    "paper": dict(experiments=100, generations=200, population=50, trials=3000),
}


@dataclass
class Args(QDSEGARunArgs):
    """Options of the fixed-target experiment (``None`` = the preset's value)."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = (*QDSEGARunArgs.RUN_ONLY, "replot")
    """Where and how the run is done, not what it computes: these may change on ``--resume``."""

    preset: str = "default"
    """``smoke`` (tests), ``default`` (< 20 min here) or ``paper`` (the paper's protocol)."""
    model: str = "physics"
    """Training model: ``physics`` (PyBullet, measured once), ``quasi-static`` or ``learned`` (the shipped fit to
    measured pairs; a labelled fast model); the replay stays physics."""
    replot: str | None = None
    """Only redraw ``fig2.png`` of the finished run in this folder (from its results.json)."""
    correction_control: bool = False
    """Also run the in-context correction's choose-only control (the same rounds, episodes and choice on a
    model that never observes a step): the correction's own effect is the corrected minus the control
    (``docs/algorithm.md`` section 11). Doubles the correction's cost."""


def parse_args(argv=None) -> Args:
    return parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])


def effective_config(args: Args) -> RunConfig:
    """What the run computes (validated; typed until the run writes it, :class:`RunConfig`)."""
    values = preset_values(args, PRESETS)
    check_run_options(args)
    if args.correction_control and not args.correction_rounds:
        raise ValueError("--correction-control needs --correction-rounds >= 1 (the control repeats the correction's "
                         "rounds without correcting)")
    return RunConfig(
        target="fixed", preset=args.preset, model=args.model, **values, seed=args.seed, threshold=THRESHOLD,
        qdsega={method: qdsega_config(args, values, crossover=crossover, target="fixed", reward="progress")
                for method, crossover in METHODS.items()},
        correction_rounds=args.correction_rounds, correction_control=args.correction_control,
        correction_refit_epochs=args.correction_refit_epochs,
        active=active_options(args))


def replay_in_physics(method: str, config: RunConfig, final: dict, trained, args: Args, bar) -> dict:
    """The final controllers of ``method`` replayed in full physics: ``{"physics_gain": [B]}``, with
    ``--correction-rounds`` the in-context correction's record (its round 0 is the plain replay) and
    with ``--correction-control`` the choose-only control's."""
    bar.set_description(f"physics replay {method}")
    if not args.correction_rounds:
        return {"physics_gain": physics_gains(final["population"].cpu(), final["q_table"].cpu())}
    _, correction = correct_trained(
        config.qdsega[method], final, trained, experiments=config.experiments, seed=config.seed,
        rounds=args.correction_rounds, backend=args.qlearning_backend, device=args.device,
        workers=worker_count(args.workers), refit_epochs=args.correction_refit_epochs,
        log=lambda msg: bar.set_description(f"{method}: {msg}"))
    record = correction.to_dict()
    result = {"physics_gain": record["selection_gain"][0], "correction": record}
    if args.correction_control:  # the same rounds and choice, the model never corrected
        _, control = correct_trained(
            config.qdsega[method], final, trained, experiments=config.experiments, seed=config.seed,
            rounds=args.correction_rounds, backend=args.qlearning_backend, device=args.device, observe=False,
            workers=worker_count(args.workers), log=lambda msg: bar.set_description(f"{method} (control): {msg}"))
        result["correction_control"] = control.to_dict()
    return result


def main(argv=None) -> dict:
    args = parse_args(argv)
    if args.replot:
        done = json.loads((Path(args.replot) / "results.json").read_text())
        if "fig2" in done:
            summary = done["fig2"]
        else:  # a results.json without the statistics: its mean curves alone (no band)
            curves = {m: torch.tensor(v["gain_curve"])[None] for m, v in done["methods"].items()}
            summary = fig2_summary(curves, threshold=done["config"]["threshold"], paper=PAPER_GENERATIONS)
            for m, v in done["methods"].items():
                summary["methods"][m]["experiments"] = v["experiments"]
        plot_fig2(summary, Path(args.replot) / "fig2.png", model=done["config"].get("model", "physics"))
        print(f"wrote {Path(args.replot) / 'fig2.png'}")
        return done
    config = effective_config(args)
    if args.preset == "paper" or args.dry_run:
        cost = run_cost(config, configurations=len(METHODS), target="fixed", reward="progress", episodes=1)
        print(f"{args.preset} preset on the {config.model} model: estimated cost {json.dumps(cost)}", flush=True)
        if args.dry_run:
            print(f"dry run: {len(METHODS)} methods x {config.experiments} experiments x {config.generations} "
                  f"generations (n = {config.population}, {config.trials} trials); nothing was run")
            return {"config": config.to_dict(), "cost": cost}
    out, ckpt, fp, state = open_checkpointed_run(args, config.to_dict(), default_prefix="runs/fixed_target",
                                                 fresh_state={"configs": {}, "results": {}})
    done = sum(len(c["history"]) for c in state["configs"].values()) + len(state["results"])
    t0 = time.time()
    with RunContext(script=__file__, out=out, checkpoint=ckpt, backend=args.backend, address=args.address,
                    total=len(METHODS) * (config.generations + 1), done=done,
                    save=lambda: save_checkpoint(ckpt, state, config_fingerprint=fp)) as run:
        # --workers default: every core; with --active-* the physics truth each configuration refits against
        model, active = open_models(run, args.model, workers=args.workers, cache_dir=args.cache_dir,
                                    active=config.active)
        for method in METHODS:
            if method in state["results"]:
                continue
            progress = state["configs"].setdefault(method, {"history": [], "qdsega": None})
            trained = train_configuration(
                config.qdsega[method], model, name=method,
                experiments=config.experiments, seed=config.seed, progress=progress,
                writer_dir=out / "tb" / config.model / method, run=run, active=active,
                qlearning_backend=args.qlearning_backend, device=args.device, cache_dir=args.cache_dir or None)
            state["results"][method] = replay_in_physics(method, config, progress["qdsega"], trained, args, run.bar)
            run.save()
            run.bar.update(1)
        transitions = model.stats()
        active_transitions = active.truth.stats() if active is not None else None

    gains = {m: torch.tensor([h["gain"] for h in state["configs"][m]["history"]], dtype=torch.float64).T
             for m in METHODS}  # [B, G] per method
    summary = fig2_summary(gains, threshold=THRESHOLD, paper=PAPER_GENERATIONS, seed=config.seed)
    methods = {}
    for method in METHODS:
        ms = summary["methods"][method]
        closure = state["configs"][method].get("closure")  # --active-close: the final controllers closed
        methods[method] = {
            "gain_curve": ms["mean_curve"],
            "generations_to_mean_gain_38": ms["mean_curve_first_above"],
            "per_experiment_generations_to_38": ms["first_above"],
            "reached": ms["reached"],
            "experiments": ms["experiments"],
            "gain_curves": [[round(float(x), 4) for x in row] for row in gains[method]],  # [B][G], for the tests
            # the final controllers' gains on the model: the last generation's, or the closed controllers'
            "final_model_gain": closure["gain"] if closure else [round(float(x), 4) for x in gains[method][:, -1]],
            "final_physics_gain": state["results"][method]["physics_gain"],
            "paper_generations_to_38": PAPER_GENERATIONS[method],
        }
        if "correction" in state["results"][method]:
            corr = state["results"][method]["correction"]
            methods[method]["correction"] = {**corr, "summary": correction_summary(corr, seed=config.seed)}
        if state["configs"][method].get("active") is not None:  # what active measurement measured and refitted
            rounds = state["configs"][method]["active"]["rounds"]
            methods[method]["active"] = {
                "rounds": rounds, "physics_pairs": sum(r["physics_pairs"] for r in rounds),
                "run_pairs": rounds[-1]["run_pairs"] if rounds else 0,
                "model_digest": rounds[-1]["model_digest"] if rounds else None}
        if closure:
            methods[method]["closure"] = closure
        if "correction_control" in state["results"][method]:
            ctrl = state["results"][method]["correction_control"]
            methods[method]["correction_control"] = {**ctrl, "summary": correction_summary(ctrl, seed=config.seed)}
    results = {"preset": args.preset, "model": config.model, "evaluation_model": "physics", "config": config.to_dict(),
               "methods": methods, "comparison": summary["comparison"], "fig2": summary,
               "run": {"elapsed_s": round(time.time() - t0, 1), "host": host_info(), "transitions": transitions,
                       "backend": args.backend}}
    if args.backend == "ray":
        results["run"]["ray"] = {m: state["configs"][m].get("ray", []) for m in METHODS}
    if active_transitions is not None:
        results["run"]["active_transitions"] = active_transitions
    for method, m in methods.items():  # hparams with the final metrics, one run per method
        with tb.open_writer(out / "tb" / config.model / method) as writer:
            writer.add_hparams(
                {"model": config.model, "method": method, "population": config.population,
                 "generations": config.generations, "trials": config.trials,
                 "k_sim": config.qdsega[method].ga.k_sim},
                {"hparam/final_gain": m["gain_curve"][-1], "hparam/reached": m["reached"],
                 "hparam/physics_gain": sum(m["final_physics_gain"]) / len(m["final_physics_gain"])},
                run_name=".",
            )
    atomic_write_json(out / "results.json", results)
    plot_fig2(summary, out / "fig2.png", model=config.model)
    print(f"gains on the {config.model} model (training); physics replay: the final controllers in PyBullet")
    for method, m in methods.items():
        closed = f", closed {sum(m['final_model_gain']) / len(m['final_model_gain']):6.2f}" if "closure" in m else ""
        print(f"{method:13s} final mean gain ({config.model}) {m['gain_curve'][-1]:6.2f}{closed} (physics replay "
              f"{sum(m['final_physics_gain']) / len(m['final_physics_gain']):6.2f})")
        if "correction" in m:
            print("  " + correction_line(m["correction"]["summary"]))
        if "correction_control" in m:
            print("  choose-only control: " + correction_line(m["correction_control"]["summary"]))
    print("\n".join(fig2_lines(summary)))
    print(f"results: {out / 'results.json'}; figure: {out / 'fig2.png'}")
    return results


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "fixed_target.py")
