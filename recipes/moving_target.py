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
    python recipes/moving_target.py --preset reproduce   # the same on the quasi-static model, physics evaluation
    python recipes/moving_target.py --preset paper --dry-run   # only print the cost
    tensorboard --logdir runs                            # watch it

Outputs in ``--out`` (default ``runs/moving_target-<timestamp>``): ``results.json``,
``results.md``, ``config.json``, ``options.json``, TensorBoard runs under
``tb/<model>/<method>-<reward>/``, trajectory images, and ``checkpoint.pt`` (written after every
generation). ``--resume DIR`` continues a stopped run with the options saved in
``DIR/options.json``; options given beside it must agree (``--workers``, ``--cache-dir``,
``--backend``, ``--address`` and ``--video`` may change).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch

from envs import LeggedRobotEnv, PostureModelEnv
from envs.robot import RobotConfig
from envs.task import TaskConfig, default_task
from envs.transitions.models import make_transition_model
from qdsega_torch.evaluation.measures import LABELS, evaluate_controller, summarize
from qdsega_torch.evaluation.references import REFERENCES, evaluate_references
from qdsega_torch.paper import METHODS, PAPER_TABLES, TABLE_REWARDS
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
from qdsega_torch.runs import tensorboard as tb
from qdsega_torch.runs.checkpoint import fingerprint, load_checkpoint, save_checkpoint
from qdsega_torch.runs.options import check_run_options, preset_values, qdsega_config, run_cost
from qdsega_torch.runs.recipe_run import (
    Interrupted, atomic_write_json, handle_signals, host_info, parse_dataclass_args, prepare_out_dir, progress_bar,
    atomic_write_text, resume_command, save_options,
)
from qdsega_torch.runs.training_loop import run_generations
from qdsega_torch.stats.tables import episode_record, format_statistics, tables_summary

ROOT = Path(__file__).resolve().parents[1]

EXTENSION = "proposed/with_adjustment/target-aware"
"""The configuration beyond the paper (``--target-aware``): the state is (target sector, posture)."""

PRESETS = {
    # experiments, generations, population n, trials per generation, evaluation episodes
    "smoke": dict(experiments=1, generations=2, population=8, trials=100, episodes=2),
    "default": dict(experiments=2, generations=3, population=50, trials=3000, episodes=4),
    "paper": dict(experiments=100, generations=200, population=50, trials=3000, episodes=10),
    "reproduce": dict(experiments=100, generations=200, population=50, trials=3000, episodes=2),
}
PRESET_MODELS = {"reproduce": "quasi-static"}
"""The training model of a preset when ``--model`` is not given (otherwise physics): ``reproduce``
is the paper's protocol on the quasi-static model, every final controller evaluated in physics."""


@dataclass
class Args:
    """Options of the moving-target experiment (``None`` = the preset's value)."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = ("workers", "cache_dir", "backend", "address", "video")
    """Where and how the run is done, not what it computes: these may change on ``--resume``."""

    preset: str = "default"
    """``smoke`` (tests, < 3 min), ``default`` (n = 50, 3,000 trials: the paper's per-generation size, < 15 min
    on 2 cores), ``paper`` (the paper's protocol in physics) or ``reproduce`` (the paper's protocol on the
    quasi-static model, every final controller evaluated in physics)."""
    model: str | None = None
    """Training model: ``physics`` (PyBullet, measured once) or ``quasi-static`` (default: physics; the
    ``reproduce`` preset: quasi-static); the evaluation stays physics."""
    experiments: int | None = None
    """Independent experiments per configuration (the paper: 100)."""
    generations: int | None = None
    """GA generations per experiment (the paper: 200)."""
    population: int | None = None
    """Individuals n (states = actions of the Q-table; the paper: 50)."""
    trials: int | None = None
    """Q-learning trials per generation (the paper: 3000; 100 steps each)."""
    episodes: int | None = None
    """Moving-target evaluation episodes per experiment, in physics and on the model."""
    seed: int = 0
    """Base seed; experiment b of every configuration shares its seed (common random numbers)."""
    out: str | None = None
    """Output folder (default ``runs/moving_target-<timestamp>``)."""
    device: str = "cpu"
    """Where populations and Q-tables live (``cpu`` or ``cuda``); transitions are measured on CPUs."""
    workers: int | None = None
    """Processes measuring transitions in PyBullet (default: the machine's cores; --model physics only)."""
    cache_dir: str | None = str(ROOT / ".cache" / "transitions")
    """Persistent transition cache shared by runs with the same robot settings ('' to disable; --model physics only)."""
    video: bool = False
    """Record one physics evaluation episode per configuration (TensorBoard and GIF)."""
    resume: str | None = None
    """Continue the stopped run in this folder with its saved options (options given too must agree)."""
    overwrite: bool = False
    """Replace a finished or stopped run in ``--out``."""
    dry_run: bool = False
    """Only print the run's estimated cost (any preset; options as given) and stop: no folder, no training."""
    backend: str = "local"
    """Where the work runs: ``local`` (this machine) or ``ray`` (see docs/ray.md)."""
    address: str | None = None
    """Ray cluster address for ``--backend ray`` (default: start or join a local instance)."""
    k_sim: int = 4
    """Neighboring crossover: a mate shares at least this many genes at the same loci (0..12; the paper: 4)."""
    pc: float = 0.5
    """Crossover probability per individual (the paper: 0.5)."""
    pm: float = 0.2
    """Mutation probability per individual (the paper: 0.2)."""
    survival: str = "generational"
    """[ours] ``generational`` (each generation starts from the GA's offspring) or ``best-controller``
    (an experiment whose new controller is worse goes back to its best population and Q-table;
    docs/algorithm.md, GA ablation)."""
    state: str = "posture"
    """The Q-table's state: ``posture`` (the paper) or ``posture+target`` ([ours, beyond the paper]: (target
    sector, posture), sectors from the reward's +/-15 deg bins; docs/algorithm.md)."""
    target_aware: bool = True
    """Also run the configuration beyond the paper, proposed + adjusted reward with ``--state posture+target``,
    beside the paper's four (``--no-target-aware`` to skip it)."""
    qlearning_backend: str = "auto"
    """Q-learning kernel: ``auto`` (compiled C on CPU when available), ``fast`` or ``reference``."""


def parse_args(argv: list[str] | None = None) -> Args:
    return parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])


# ----------------------------------------------------------------------------- configuration
def effective_config(args: Args) -> dict:
    """The whole effective configuration (validated), saved with the results."""
    values = preset_values(args, PRESETS)
    if args.model is None:
        args.model = PRESET_MODELS.get(args.preset, "physics")
    check_run_options(args)
    qdsega = {f"{method}/{column}": qdsega_config(args, values, crossover=crossover, target="moving", reward=reward)
              for method, crossover in METHODS.items() for column, reward in TABLE_REWARDS.items()}
    if args.target_aware:  # beyond the paper: the same configuration as proposed/with_adjustment, seeing the target
        qdsega[EXTENSION] = qdsega_config(args, values, crossover=METHODS["proposed"], target="moving",
                                          reward=TABLE_REWARDS["with_adjustment"], state="posture+target")
    return {
        "preset": args.preset,
        "model": args.model,
        **values,
        "seed": args.seed,
        "qdsega": qdsega,
        "robot": RobotConfig().to_dict(),
        "task": dataclasses.asdict(default_task("moving")),
        "calibration": default_task("moving").calibration,  # the moving target keeps canonical-80 (envs.task)
    }


# ----------------------------------------------------------------------------- one configuration
def train_configuration(name: str, cfg_dict: dict, config: dict, model, out: Path, state: dict, args: Args,
                        bar, save) -> dict:
    """Train one (method, reward) configuration, checkpointing after every generation."""
    cfg = QDSEGAConfig.from_dict(cfg_dict)
    runner = QDSEGA(cfg, model, experiments=config["experiments"], seed=config["seed"],
                    task_config=TaskConfig(**config["task"]), backend=args.qlearning_backend, device=args.device)
    progress = state["configs"].setdefault(name, {"history": [], "qdsega": None, "done": False})
    if progress["qdsega"] is not None:
        runner.load_state_dict(progress["qdsega"])
    run_generations(runner, name=name, progress=progress, writer_dir=tb_dir(out, config, name), bar=bar, save=save)
    return progress


def tb_dir(out: Path, config: dict, name: str) -> Path:
    """The TensorBoard run of a configuration: ``tb/<model>/<method>-<reward>`` (the run name says the model)."""
    return out / "tb" / config["model"] / name.replace("/", "-")


def train_configuration_ray(name: str, cfg_dict: dict, config: dict, out: Path, state: dict, args: Args,
                            bar, save) -> dict:
    """Train one configuration with ``--backend ray`` (:func:`qdsega_torch.runs.distributed.run_generations_ray`:
    shards of experiments in Ray tasks, merged in experiment order, so the results are the local
    backend's; the checkpoint is written once the whole configuration is trained)."""
    from qdsega_torch.runs.distributed import run_generations_ray

    progress = state["configs"].setdefault(name, {"history": [], "qdsega": None, "done": False})
    run_generations_ray(cfg_dict, experiments=config["experiments"], seed=config["seed"], name=name, progress=progress,
                        writer_dir=tb_dir(out, config, name), bar=bar, save=save,
                        cache_dir=str(Path(args.cache_dir).resolve()) if args.cache_dir else None,
                        model=config["model"], qlearning_backend=args.qlearning_backend, device=args.device)
    return progress


def evaluate_configuration(name: str, progress: dict, config: dict, model, out: Path, args: Args, bar) -> dict:
    """Evaluate every experiment's final greedy controller in physics and on the model."""
    cfg_dict = config["qdsega"][name]
    task = TaskConfig(**config["task"])
    pop_all, q_all = progress["qdsega"]["population"], progress["qdsega"]["q_table"]
    from qdsega_torch.qdsega import start_individual

    starts = start_individual(pop_all, torch.zeros(12, dtype=torch.int64))
    physics_env = LeggedRobotEnv(target="moving", reward=cfg_dict["reward"], task_config=task)

    def model_env(batch, start_genes):
        return PostureModelEnv(batch, model=model, target="moving", reward=cfg_dict["reward"],
                               start_posture=start_genes.tolist(), task_config=task, device=args.device)

    phys_all, model_all, phys_logs_first, frames = [], [], None, [] if args.video else None
    for b in range(pop_all.shape[0]):
        bar.set_description(f"evaluate {name} experiment {b + 1}/{pop_all.shape[0]} (physics)")
        phys, mod, logs, _ = evaluate_controller(
            pop_all[b], q_all[b], int(starts[b]), physics_env=physics_env, model_env_factory=model_env,
            episodes=config["episodes"], hold_steps=task.hold_steps, video_frames=frames if b == 0 else None,
        )
        phys_all += phys
        model_all += mod
        if b == 0:
            phys_logs_first = logs
        bar.update(1)
    physics_env.close()
    result = summarize(phys_all)
    result["model"] = summarize(model_all)
    result["per_episode"] = {"physics": episode_record(phys_all, experiments=pop_all.shape[0]),
                             "model": episode_record(model_all, experiments=pop_all.shape[0])}
    result["model_minus_physics"] = {k: round(result["model"][k] - result[k], 2) for k in (*LABELS, "max_gain")}
    result["final_model_gain_mean"] = progress["history"][-1]["gain_mean"]

    writer = tb.open_writer(progress["writer_dir"])
    step = cfg_dict["generations"]
    for label in (*LABELS, "max_gain"):
        writer.add_scalar(f"eval/physics/{label}", result[label], step)
        writer.add_scalar(f"eval/model/{label}", result["model"][label], step)
    fig = tb.trajectory_figure(phys_logs_first, f"{name}: physics evaluation, experiment 0")
    fig.savefig(out / f"trajectories-{name.replace('/', '-')}.png")
    writer.add_figure("eval/trajectories_physics", fig, step)
    if frames:
        kind = tb.log_video(writer, "eval/physics_episode", frames)
        import imageio.v2 as imageio

        imageio.mimsave(out / f"episode-{name.replace('/', '-')}.gif", frames, duration=0.12)
        result["video"] = kind
    writer.add_hparams(
        {"model": config["model"], "method": name.split("/")[0], "reward": cfg_dict["reward"],
         "population": config["population"],
         "generations": config["generations"], "trials": config["trials"], "k_sim": cfg_dict["ga"]["k_sim"]},
        {"hparam/ahead": result["ahead"], "hparam/max_gain": result["max_gain"],
         "hparam/final_gain": result["final_model_gain_mean"]},
        run_name=".",
    )
    writer.close()
    return result


def evaluate_reference_controllers(config: dict, model, args: Args, bar) -> dict:
    """The reference controllers (``qdsega_torch.evaluation.references``: stationary, straight, random, oracle)
    on the same moving target, episodes and sides as the learned controllers, in physics and on the
    model: ``{name: summary}``, each summary shaped like a configuration's result (physics at the
    top, ``"model"``, ``"model_minus_physics"``). The measures do not depend on the reward; the
    envs compute the adjusted one."""
    task = TaskConfig(**config["task"])
    physics_env = LeggedRobotEnv(target="moving", reward="adjusted", task_config=task)

    def model_env(batch, start_genes):
        return PostureModelEnv(batch, model=model, target="moving", reward="adjusted",
                               start_posture=start_genes.tolist(), task_config=task, device=args.device)

    bar.set_description(f"evaluate the reference controllers ({', '.join(REFERENCES)})")
    try:
        references = evaluate_references(physics_env=physics_env, model_env_factory=model_env,
                                         episodes=config["episodes"], hold_steps=task.hold_steps, seed=config["seed"])
    finally:
        physics_env.close()
    for r in references.values():
        r["model_minus_physics"] = {k: round(r["model"][k] - r[k], 2) for k in (*LABELS, "max_gain")}
    return references


# ----------------------------------------------------------------------------- tables
def _reference_rows(references: dict) -> list[str]:
    """Table rows of the reference controllers, in the columns of the learned configurations'."""
    rows = []
    for name, r in references.items():
        m = r["model"]
        rows.append(f"| reference: {name} | {r['left']:.1f} | {r['ahead']:.1f} | {r['right']:.1f} | "
                    f"{r['max_gain']:.2f} ± {r['max_gain_std']:.2f} | {m['left']:.1f} / {m['ahead']:.1f} / "
                    f"{m['right']:.1f} (max gain {m['max_gain']:.2f}) |")
    return rows


def reference_sentence(references: dict) -> str:
    """What the Ahead shares of a table mean: the reference controllers' Ahead and max gain."""
    parts = "; ".join(f"{name} {r['ahead']:.1f} % Ahead, max gain {r['max_gain']:.2f}"
                      for name, r in references.items())
    return (f"On this target (physics), the reference controllers score: {parts}. A learned controller whose "
            "Ahead and max gain are near the stationary row's moves little; near the straight row's, it walks "
            "without following; the oracle is what following with the canonical gaits reaches.")


def format_tables(configs: dict, references: dict | None = None) -> str:
    """Tables 1 and 2 (physics; paper in brackets), each with the reference controllers' rows."""
    lines = []
    for i, method in enumerate(METHODS, start=1):
        lines.append(f"Table {i}. {method} method, moving target (physics evaluation; paper in brackets)")
        lines.append("| reward | Left % | Ahead % | Right % | max gain | model Left/Ahead/Right |")
        lines.append("|---|---|---|---|---|---|")
        for column in TABLE_REWARDS:
            r = configs[method][column]
            p = PAPER_TABLES[method][column]
            m = r["model"]
            lines.append(
                f"| {column} | {r['left']:.1f} [{p['left']}] | {r['ahead']:.1f} [{p['ahead']}] | "
                f"{r['right']:.1f} [{p['right']}] | {r['max_gain']:.2f} ± {r['max_gain_std']:.2f} | "
                f"{m['left']:.1f} / {m['ahead']:.1f} / {m['right']:.1f} (max gain {m['max_gain']:.2f}) |"
            )
        lines += _reference_rows(references or {})
        lines.append("")  # whether "Ahead" rose: the statistics' words, which always quote max gain
    if references:
        lines += [reference_sentence(references), ""]
    return "\n".join(lines)


def format_extension(posture_only: dict, extension: dict, references: dict | None) -> str:
    """Table 3 (beyond the paper): proposed + adjusted with the target-aware state, beside the same
    configuration with the paper's posture-only state and the reference controllers."""
    lines = ["Table 3 (beyond the paper). proposed method, adjusted reward, state = (target sector, posture) "
             "(physics evaluation)",
             "| state | Left % | Ahead % | Right % | max gain | model Left/Ahead/Right |", "|---|---|---|---|---|---|"]
    for label, r in (("posture (the paper)", posture_only), ("posture+target [ours]", extension)):
        m = r["model"]
        lines.append(f"| {label} | {r['left']:.1f} | {r['ahead']:.1f} | {r['right']:.1f} | {r['max_gain']:.2f} ± "
                     f"{r['max_gain_std']:.2f} | {m['left']:.1f} / {m['ahead']:.1f} / {m['right']:.1f} "
                     f"(max gain {m['max_gain']:.2f}) |")
    lines += _reference_rows(references or {})
    return "\n".join(lines) + "\n"


def format_extension_statistics(summary: dict) -> str:
    """The target-aware state's rows and its paired difference from the posture-only state."""
    diff = summary["differences"]["proposed"]["target_aware"]
    rows = summary["configs"]["proposed"]

    def est(x):
        return f"{x['estimate']:.1f}" + ("" if x["ci"] is None else f" [{x['ci'][0]:.1f}, {x['ci'][1]:.1f}]")

    return (f"Target-aware minus posture-only state (physics, {diff['experiments']} experiments, paired): Ahead "
            f"{est(diff['ahead'])} points (p = {diff['ahead']['paired_test']['p_value']:.3f}), max gain "
            f"{est(diff['max_gain'])} (p = {diff['max_gain']['paired_test']['p_value']:.3f}); target-aware Ahead "
            f"{est(rows['target_aware']['ahead'])} %, max gain {est(rows['target_aware']['max_gain'])} "
            f"(95% bootstrap intervals over experiments).\n")


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    config = effective_config(args)
    if args.preset in ("paper", "reproduce") or args.dry_run:
        cost = run_cost(config, configurations=len(config["qdsega"]), target="moving", reward="adjusted",
                        episodes=config["episodes"])
        print(f"{args.preset} preset on the {config['model']} model: estimated cost {json.dumps(cost)}; "
              "consider --backend ray on a cluster (docs/ray.md)", flush=True)
        if args.dry_run:
            print(f"dry run: {len(config['qdsega'])} configurations x {config['experiments']} experiments x "
                  f"{config['generations']} generations (n = {config['population']}, {config['trials']} trials, "
                  f"{config['episodes']} evaluation episodes); nothing was run")
            return {"config": config, "cost": cost}
    out = prepare_out_dir(args.resume or args.out, default_prefix="runs/moving_target",
                          resume=args.resume is not None, overwrite=args.overwrite)
    fp = fingerprint(config)
    ckpt_path = out / "checkpoint.pt"
    if args.resume is not None:
        state = load_checkpoint(ckpt_path, config_fingerprint=fp)
        print(f"resuming {out} ({sum(len(c['history']) for c in state['configs'].values())} generations done)")
    else:
        state = {"configs": {}, "results": {}, "started": time.time()}
        save_options(out, args)
    atomic_write_json(out / "config.json", config)

    if args.backend == "ray":
        from qdsega_torch.runs.distributed import ray_init

        ray_init(args.address)
    model = make_transition_model(args.model, workers=args.workers or os.cpu_count() or 1,
                                  cache_dir=args.cache_dir or None)  # --workers default: every core
    names = list(config["qdsega"])
    total = len(names) * (config["generations"] + config["experiments"])
    t_start = time.time()
    with handle_signals() as stop, progress_bar(total) as bar:
        def save():
            save_checkpoint(ckpt_path, state, config_fingerprint=fp)
            stop.check()

        bar.update(sum(len(state["configs"].get(n, {}).get("history", [])) for n in names)
                   + config["experiments"] * len(state["results"]))
        try:
            for name in names:
                if name in state["results"]:
                    continue
                progress = (train_configuration_ray(name, config["qdsega"][name], config, out, state, args, bar, save)
                            if args.backend == "ray" else
                            train_configuration(name, config["qdsega"][name], config, model, out, state, args, bar,
                                                save))
                state["results"][name] = evaluate_configuration(name, progress, config, model, out, args, bar)
                save()
            if "references" not in state:
                state["references"] = evaluate_reference_controllers(config, model, args, bar)
                save()
        except Interrupted as exc:
            model.close()
            _ray_shutdown(args)
            print(f"\n{exc}: stopped; the last checkpoint is {ckpt_path}.\n"
                  f"Resume with: {resume_command(__file__, out)}", file=sys.stderr)
            raise SystemExit(130)
    configs = {m: {c: state["results"][f"{m}/{c}"] for c in TABLE_REWARDS} for m in METHODS}
    for m in METHODS:
        for c in TABLE_REWARDS:
            configs[m][c]["gain_curve"] = [h["gain_mean"] for h in state["configs"][f"{m}/{c}"]["history"]]
    results = {
        "preset": args.preset,
        "model": config["model"],
        "evaluation_model": "physics",
        "config": config,
        "paper": PAPER_TABLES,
        "configs": configs,
        "references": state["references"],
        "run": {"elapsed_s": round(time.time() - t_start, 1), "host": host_info(), "transitions": model.stats(),
                "out": str(out), "argv": sys.argv[1:] if argv is None else argv},
    }
    if args.backend == "ray":
        results["run"]["backend"] = "ray"
        results["run"]["ray"] = {n: state["configs"][n].get("ray", []) for n in names}
    model.close()
    _ray_shutdown(args)
    table = models_note(config["model"]) + "\n\n" + format_tables(configs, state["references"])
    if EXTENSION in state["results"]:
        extension = state["results"][EXTENSION]
        extension["gain_curve"] = [h["gain_mean"] for h in state["configs"][EXTENSION]["history"]]
        results["extension"] = {EXTENSION: extension}
        table += "\n" + format_extension(configs["proposed"]["with_adjustment"], extension, state["references"])
    if all("per_episode" in configs[m][c] for m in METHODS for c in TABLE_REWARDS):  # only when every configuration kept them
        results["statistics"] = {where: tables_summary({m: {c: configs[m][c]["per_episode"][where] for c in TABLE_REWARDS}
                                                        for m in METHODS}, paper=PAPER_TABLES, seed=config["seed"],
                                                       references={n: r if where == "physics" else r["model"]
                                                                   for n, r in state["references"].items()})
                                 for where in ("physics", "model")}
        table += "\n" + format_statistics(results["statistics"]["physics"])
        if "extension" in results:  # target-aware minus posture-only, same seeds: paired by experiment
            results["statistics"]["extension"] = {
                where: tables_summary({"proposed": {"with_adjustment": configs["proposed"]["with_adjustment"][
                    "per_episode"][where], "target_aware": results["extension"][EXTENSION]["per_episode"][where]}},
                    baseline="with_adjustment", treatment="target_aware", seed=config["seed"])
                for where in ("physics", "model")}
            table += "\n" + format_extension_statistics(results["statistics"]["extension"]["physics"])
    atomic_write_json(out / "results.json", results)
    atomic_write_text(out / "results.md", table + "\n")
    with tb.open_writer(out / "tb" / config["model"] / "summary") as writer:
        writer.add_text("results", table)
    print(table)
    print(f"results: {out / 'results.json'}   TensorBoard: tensorboard --logdir {out / 'tb'}")
    return results


def models_note(model: str) -> str:
    """Which model made which number (heads results.md and the printed tables)."""
    return (f"Trained on the {model} transition model (per-generation gains and the 'model' columns); "
            "Left / Ahead / Right % and max gain: the final controllers replayed in full physics (PyBullet).")


def _ray_shutdown(args: Args) -> None:
    if args.backend == "ray":
        from qdsega_torch.runs.distributed import ray_shutdown

        ray_shutdown()


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "moving_target.py")
