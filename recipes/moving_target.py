"""The main job: QDSEGA on the moving target, Tables 1 and 2 of the paper.

Trains QDSEGA with the conventional crossover and with the proposed (neighboring) crossover,
each without (``progress``) and with (``adjusted``) the paper's modified reward, on a
posture-transition model: ``--model physics`` (default; every transition measured once in
PyBullet) or ``--model quasi-static`` (the robot as a statically stable walker, tensor math).
Every learned controller is then evaluated in full PyBullet physics and on the training model,
and the tables are printed beside the paper's numbers; results say which model made each number.

    python recipes/moving_target.py                      # default preset (< 15 min on 2 cores)
    python recipes/moving_target.py --preset smoke       # < 3 min
    python recipes/moving_target.py --preset paper       # the paper's protocol in physics (prints its cost)
    python recipes/moving_target.py --preset reproduce   # Tables 1-2 at 16 x 100 on the learned model, physics evaluation
    python recipes/moving_target.py --preset paper --dry-run   # only print the cost
    tensorboard --logdir runs                            # watch it

With ``--model learned``, ``--active-every G`` turns on active measurement [ours]: after every G-th
generation the pairs of the new greedy controllers' left and right trials and ``--active-budget K``
pairs per experiment where the ensemble disagrees most (default 64) are measured in physics (into
the ``--cache-dir`` store) and the configuration's own copy of the learned model is refitted from its
current weights for ``--active-epochs E`` epochs (default 3); the refitted weights are checkpointed,
and the evaluation on the training model uses them. ``--active-exact`` learns on every measured pair
as measured, and ``--active-close R`` closes the final controllers (up to R rounds: learn again,
measure the pairs their new paths take that were never measured). docs/algorithm.md, "Active
measurement".

Outputs in ``--out`` (default ``runs/moving_target-<timestamp>``): ``results.json``,
``results.md``, ``config.json``, ``options.json``, TensorBoard runs under
``tb/<model>/<method>-<reward>/``, trajectory images, and ``checkpoint.pt`` (written after every
generation). ``--resume DIR`` continues a stopped run with the options saved in
``DIR/options.json``; options given beside it must agree (``--workers``, ``--cache-dir``,
``--backend``, ``--address`` and ``--video`` may change).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar


from envs.task import default_task, experiment_side
from qdsega_torch.evaluation import moving_target
from qdsega_torch.evaluation.correction import correct_trained
from qdsega_torch.evaluation.measures import EPISODE_YAW_DEG
from qdsega_torch.paper import METHODS, PAPER_TABLES, TABLE_REWARDS
from qdsega_torch.runs import tensorboard as tb
from qdsega_torch.runs.checkpoint import save_checkpoint
from qdsega_torch.runs.options import active_options, check_run_options, preset_values, run_cost
from qdsega_torch.runs.recipe_run import (
    atomic_write_json, atomic_write_text, host_info, open_checkpointed_run, parse_dataclass_args,
)
from qdsega_torch.runs.run_args import EXTENSION, QDSEGARunArgs, table_configs
from qdsega_torch.runs.run_config import RunConfig
from qdsega_torch.runs.configuration import RunContext, open_models, train_configuration, worker_count
from qdsega_torch.stats.correction import correction_summary
from qdsega_torch.stats.moving_target_tables import (
    load_posture_optimum_searches, posture_optimum_record, results_markdown, run_statistics,
)

REPO = Path(__file__).resolve().parents[1]
"""The repository: its ``docs/results`` holds the posture-only optimum's searches (the tables' last row)."""

PRESETS = {
    # experiments, generations, population n, trials per generation, evaluation episodes
    "smoke": dict(experiments=1, generations=2, population=8, trials=100, episodes=2),
    "default": dict(experiments=2, generations=3, population=50, trials=3000, episodes=4),
    "paper": dict(experiments=100, generations=200, population=50, trials=3000, episodes=10),
    # issue 26: 16 experiments (8 a side), the paper's n and trials, 100 generations (where the gains level off)
    "reproduce": dict(experiments=16, generations=100, population=50, trials=3000, episodes=2),
}
PRESET_MODELS = {"reproduce": "learned"}
"""The training model of a preset when ``--model`` is not given (otherwise physics): ``reproduce``
trains on the learned transition model (the fastest model that holds in physics), every final
controller evaluated in physics."""


@dataclass
class Args(QDSEGARunArgs):
    """Options of the moving-target experiment (``None`` = the preset's value)."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = (*QDSEGARunArgs.RUN_ONLY, "video")
    """Where and how the run is done, not what it computes: these may change on ``--resume``."""
    SAVED_DEFAULTS: ClassVar[dict] = {"target_side": "per-trial"}
    """What an option missing from a resumed run's ``options.json`` was: a run saved before
    ``--target-side`` existed trained on per-trial sides, whatever today's default."""

    preset: str = "default"
    """``smoke`` (tests, < 3 min), ``default`` (n = 50, 3,000 trials: the paper's per-generation size, < 15 min
    on 2 cores), ``paper`` (the paper's protocol in physics) or ``reproduce`` (Tables 1-2 at a size that can
    decide: 16 experiments x 100 generations at the paper's n and trials on the learned model, no correction,
    every final controller evaluated in physics; about 40 min on 2 cores)."""
    model: str | None = None
    """Training model: ``physics`` (PyBullet, measured once), ``quasi-static`` or ``learned`` (default: physics; the
    ``reproduce`` preset: learned); the evaluation stays physics."""
    episodes: int | None = None
    """Moving-target evaluation episodes per experiment, in physics and on the model."""
    video: bool = False
    """Record one physics evaluation episode per configuration (TensorBoard and GIF)."""
    target_aware: bool = True
    """Also run the configuration beyond the paper, proposed + adjusted reward with ``--state posture+target``,
    beside the paper's four (``--no-target-aware`` to skip it)."""
    target_side: str | None = None
    """[ours] The moving target's side: ``per-experiment`` (experiment b's target goes left for even b, right
    for odd b, in every training trial and every evaluation and correction episode, so the paper's
    posture-only state can learn the one path it meets) or ``per-trial`` (drawn at random for every training
    trial; the evaluation episodes alternate left / right; what runs did before this option). Default:
    ``per-experiment`` with the paper's state (``--state posture``), ``per-trial`` with ``--state
    posture+target``. The target-aware configuration trains on ``per-trial`` either way (it sees the target).
    docs/algorithm.md, section 10."""


def parse_args(argv: list[str] | None = None) -> Args:
    return parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])


# ----------------------------------------------------------------------------- configuration
def effective_config(args: Args) -> RunConfig:
    """What the run computes (validated; typed until the run writes it, :class:`RunConfig`)."""
    values = preset_values(args, PRESETS)
    if args.model is None:
        args.model = PRESET_MODELS.get(args.preset, "physics")
    check_run_options(args)
    active = active_options(args)
    if args.target_side is None:  # one path per experiment where the state cannot see the target
        args.target_side = "per-experiment" if args.state == "posture" else "per-trial"
    return RunConfig(
        target="moving", preset=args.preset, model=args.model, **values, seed=args.seed,
        target_side=args.target_side, qdsega=table_configs(args, values, target_aware=args.target_aware),
        task=default_task("moving"), correction_rounds=args.correction_rounds,
        correction_refit_epochs=args.correction_refit_epochs, start_yaw_deg=EPISODE_YAW_DEG, active=active)


def experiment_sides(config: RunConfig) -> list[int] | None:
    """Each experiment's target side in the evaluation (``--target-side per-experiment``: even experiments
    left, odd right, :func:`envs.task.experiment_side`, for every configuration, the target-aware one too, so
    all meet the same episodes), or None (per-trial: every experiment's episodes alternate left / right)."""
    if config.target_side != "per-experiment":
        return None
    return [experiment_side(b) for b in range(config.experiments)]


def sides_record(config: RunConfig) -> dict | None:
    """What results.json says of the sides under ``--target-side per-experiment`` (None under per-trial)."""
    sides = experiment_sides(config)
    if sides is None:
        return None
    return {"mode": "per-experiment", "rule": "experiment b: left (+1) for even b, right (-1) for odd b",
            "sides": sides, "left": [b for b, s in enumerate(sides) if s > 0],
            "right": [b for b, s in enumerate(sides) if s < 0],
            "target_aware_training": "per-trial"}


# ----------------------------------------------------------------------------- one configuration
def tb_dir(out: Path, config: RunConfig, name: str) -> Path:
    """The TensorBoard run of a configuration: ``tb/<model>/<method>-<reward>`` (the run name says the model)."""
    return out / "tb" / config.model / name.replace("/", "-")


def evaluate_configuration(name: str, progress: dict, config: RunConfig, model, out: Path, args: Args, bar) -> dict:
    """Correct the configuration's final controllers in physics (``--correction-rounds``), evaluate every
    experiment's controller in physics and on its training model
    (:func:`qdsega_torch.evaluation.moving_target.evaluate_configuration`) and log it to the
    configuration's TensorBoard run, with its trajectory figure (and GIF with ``--video``)."""
    cfg = config.qdsega[name]
    population, q_table, correction = progress["qdsega"]["population"], progress["qdsega"]["q_table"], None
    if args.correction_rounds:
        runner, corrected = correct_trained(
            cfg, progress["qdsega"], model, experiments=config.experiments, seed=config.seed,
            rounds=args.correction_rounds, task_config=config.task, backend=args.qlearning_backend, device=args.device,
            workers=worker_count(args.workers), refit_epochs=args.correction_refit_epochs,
            log=lambda msg: bar.set_description(f"{name}: {msg}"))
        population, q_table, model = runner.population.cpu(), runner.q_table.cpu(), runner.model
        correction = corrected.to_dict()
    evaluation = moving_target.evaluate_configuration(
        population, q_table, model=model, reward=cfg.reward, task_config=config.task, episodes=config.episodes,
        seed=config.seed, device=args.device, video=args.video, bar=bar, name=name,
        sides=experiment_sides(config))
    result = evaluation.result
    if correction is not None:
        result["correction"] = {**correction, "summary": correction_summary(correction, seed=config.seed)}
    closure = progress.get("closure")  # --active-close: the final controllers closed, their gains on the model
    result["final_model_gain_mean"] = (round(sum(closure["gain"]) / len(closure["gain"]), 4) if closure
                                       else progress["history"][-1]["gain_mean"])
    if closure:
        result["closure"] = closure
    stem = name.replace("/", "-")
    kind = tb.log_evaluation(
        progress["writer_dir"], result, step=cfg.generations, title=f"{name}: physics evaluation, experiment 0",
        physics_logs=evaluation.physics_logs, figure_path=out / f"trajectories-{stem}.png", frames=evaluation.frames,
        gif_path=out / f"episode-{stem}.gif",
        hparams={"model": config.model, "method": name.split("/")[0], "reward": cfg.reward,
                 "population": config.population, "generations": config.generations,
                 "trials": config.trials, "k_sim": cfg.ga.k_sim})
    if kind is not None:
        result["video"] = kind
    return result


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    config = effective_config(args)
    if args.preset in ("paper", "reproduce") or args.dry_run:
        cost = run_cost(config, configurations=len(config.qdsega), target="moving", reward="adjusted",
                        episodes=config.episodes)
        print(f"{args.preset} preset on the {config.model} model: estimated cost {json.dumps(cost)}; "
              "consider --backend ray on a cluster (docs/ray.md)", flush=True)
        if args.dry_run:
            print(f"dry run: {len(config.qdsega)} configurations x {config.experiments} experiments x "
                  f"{config.generations} generations (n = {config.population}, {config.trials} trials, "
                  f"{config.episodes} evaluation episodes); nothing was run")
            return {"config": config.to_dict(), "cost": cost}
    out, ckpt_path, fp, state = open_checkpointed_run(args, config.to_dict(), default_prefix="runs/moving_target",
                                                      fresh_state={"configs": {}, "results": {}, "started": time.time()})
    names = list(config.qdsega)
    done = (sum(len(state["configs"].get(n, {}).get("history", [])) for n in names)
            + config.experiments * len(state["results"]))
    t_start = time.time()
    with RunContext(script=__file__, out=out, checkpoint=ckpt_path, backend=args.backend, address=args.address,
                    total=len(names) * (config.generations + config.experiments), done=done,
                    save=lambda: save_checkpoint(ckpt_path, state, config_fingerprint=fp)) as run:
        # --workers default: every core; with --active-* the physics truth each configuration refits against
        model, active = open_models(run, args.model, workers=args.workers, cache_dir=args.cache_dir,
                                    active=config.active)
        for name in names:
            if name in state["results"]:
                continue
            progress = state["configs"].setdefault(name, {"history": [], "qdsega": None, "done": False})
            trained = train_configuration(
                config.qdsega[name], model, name=name, experiments=config.experiments,
                seed=config.seed, progress=progress, writer_dir=tb_dir(out, config, name), run=run,
                task_config=config.task, active=active, qlearning_backend=args.qlearning_backend, device=args.device,
                cache_dir=args.cache_dir or None)
            state["results"][name] = evaluate_configuration(name, progress, config, trained, out, args, run.bar)
            if progress.get("active") is not None:  # what active measurement measured and refitted
                rounds = progress["active"]["rounds"]
                state["results"][name]["active"] = {
                    "rounds": rounds, "physics_pairs": sum(r["physics_pairs"] for r in rounds),
                    "run_pairs": rounds[-1]["run_pairs"] if rounds else 0,
                    "model_digest": rounds[-1]["model_digest"] if rounds else None}
            run.save()
        if "references" not in state:
            state["references"] = moving_target.evaluate_reference_controllers(
                model=model, task_config=config.task, episodes=config.episodes, seed=config.seed, device=args.device,
                bar=run.bar)
            run.save()
        transitions = model.stats()
        active_transitions = active.truth.stats() if active is not None else None
    configs = {m: {c: state["results"][f"{m}/{c}"] for c in TABLE_REWARDS} for m in METHODS}
    for m in METHODS:
        for c in TABLE_REWARDS:
            configs[m][c]["gain_curve"] = [h["gain_mean"] for h in state["configs"][f"{m}/{c}"]["history"]]
    sides = sides_record(config)  # which experiments went which way (per-experiment only)
    results = {
        "preset": args.preset,
        "model": config.model,
        "evaluation_model": "physics",
        "config": config.to_dict(),
        "paper": PAPER_TABLES,
        "configs": configs,
        "references": state["references"],
        **({"target_side": sides} if sides is not None else {}),
        "run": {"elapsed_s": round(time.time() - t_start, 1), "host": host_info(), "transitions": transitions,
                "out": str(out), "argv": sys.argv[1:] if argv is None else argv},
    }
    if args.backend == "ray":
        results["run"]["backend"] = "ray"
        results["run"]["ray"] = {n: state["configs"][n].get("ray", []) for n in names}
    if active_transitions is not None:
        results["run"]["active_transitions"] = active_transitions
    if EXTENSION in state["results"]:
        extension = state["results"][EXTENSION]
        extension["gain_curve"] = [h["gain_mean"] for h in state["configs"][EXTENSION]["history"]]
        results["extension"] = {EXTENSION: extension}
    statistics = run_statistics(configs, state["references"], results.get("extension"), seed=config.seed)
    if statistics is not None:  # only when every configuration kept its per-episode record
        results["statistics"] = statistics
    # the upper bound of the posture-only state on this path, searched once in physics (committed beside the code)
    results["posture_optimum"] = posture_optimum_record(results["config"], load_posture_optimum_searches(REPO))
    table = results_markdown(results, episode_yaw_deg=EPISODE_YAW_DEG)
    atomic_write_json(out / "results.json", results)
    atomic_write_text(out / "results.md", table + "\n")
    with tb.open_writer(out / "tb" / config.model / "summary") as writer:
        writer.add_text("results", table)
    print(table)
    print(f"results: {out / 'results.json'}   TensorBoard: tensorboard --logdir {out / 'tb'}")
    return results


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "moving_target.py")
