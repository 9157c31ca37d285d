"""The main job: QDSEGA on the moving target, Tables 1 and 2 of the paper.

Trains QDSEGA with the conventional crossover and with the proposed (neighboring) crossover,
each without (``progress``) and with (``adjusted``) the paper's modified reward, on the
posture-transition model (every transition measured once in PyBullet). Every learned
controller is then evaluated in full PyBullet physics and on the model, and the tables are
printed beside the paper's numbers.

    python recipes/moving_target.py                      # default preset (< 15 min on 2 cores)
    python recipes/moving_target.py --preset smoke       # < 3 min
    python recipes/moving_target.py --preset paper       # the paper's protocol (prints its cost)
    tensorboard --logdir runs                            # watch it

Outputs in ``--out`` (default ``runs/moving_target-<timestamp>``): ``results.json``,
``results.md``, ``config.json``, TensorBoard runs under ``tb/<method>-<reward>/``, trajectory
images, and ``checkpoint.pt`` (written after every generation; ``--resume DIR`` continues).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel  # noqa: E402
from envs.robot import RobotConfig  # noqa: E402
from envs.task import TaskConfig  # noqa: E402
from qdsega_torch.checkpoint import fingerprint, load_checkpoint, save_checkpoint  # noqa: E402
from qdsega_torch.evaluation import LABELS, evaluate_controller, summarize  # noqa: E402
from qdsega_torch.experiment import history_entry, run_generations  # noqa: E402
from qdsega_torch.ga import GAConfig  # noqa: E402
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig  # noqa: E402
from qdsega_torch.qlearning import QLearningConfig  # noqa: E402
from qdsega_torch.runs import (  # noqa: E402
    Interrupted, as_option_error, atomic_write_json, handle_signals, host_info, parse_dataclass_args, prepare_out_dir, progress_bar,
)
from qdsega_torch.table_stats import episode_record, format_statistics, tables_summary  # noqa: E402
from qdsega_torch import tensorboard as tb  # noqa: E402

METHODS = {"conventional": "uniform", "proposed": "neighboring"}
"""Method name -> crossover: the conventional QDSEGA crossover [1], the paper's neighboring one."""
REWARDS = {"without_adjustment": "progress", "with_adjustment": "adjusted"}
"""Table column -> reward: ``progress`` = 100 (d(t-1) - d(t)); ``adjusted`` = the paper's eqs. (1)-(6)."""
PAPER = {
    "conventional": {"without_adjustment": {"left": 21.7, "ahead": 50.7, "right": 27.5},
                     "with_adjustment": {"left": 17.8, "ahead": 63.4, "right": 17.8}},
    "proposed": {"without_adjustment": {"left": 21.0, "ahead": 50.6, "right": 28.2},
                 "with_adjustment": {"left": 21.9, "ahead": 63.3, "right": 14.8}},
}
"""The paper's Tables 1 and 2 (percent of steps with the target Left / Ahead / Right)."""

PRESETS = {
    # experiments, generations, population n, trials per generation, evaluation episodes
    "smoke": dict(experiments=1, generations=2, population=8, trials=100, episodes=2),
    "default": dict(experiments=3, generations=8, population=20, trials=1000, episodes=4),
    "paper": dict(experiments=100, generations=200, population=50, trials=3000, episodes=10),
}


@dataclass
class Args:
    """Options of the moving-target experiment (``None`` = the preset's value)."""

    preset: str = "default"
    """``smoke`` (tests, < 3 min), ``default`` (< 15 min on 2 cores) or ``paper`` (the paper's protocol)."""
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
    """Processes measuring transitions in PyBullet (default: the machine's cores)."""
    cache_dir: str | None = str(ROOT / ".cache" / "transitions")
    """Persistent transition cache shared by runs with the same robot settings ('' to disable)."""
    video: bool = False
    """Record one physics evaluation episode per configuration (TensorBoard and GIF)."""
    resume: str | None = None
    """Continue the stopped run in this folder."""
    overwrite: bool = False
    """Replace a finished or stopped run in ``--out``."""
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
    qlearning_backend: str = "auto"
    """Q-learning kernel: ``auto`` (compiled C on CPU when available), ``fast`` or ``reference``."""


def parse_args(argv: list[str] | None = None) -> Args:
    return parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])


# ----------------------------------------------------------------------------- configuration
def effective_config(args: Args) -> dict:
    """The whole effective configuration (validated), saved with the results."""
    if args.preset not in PRESETS:
        raise ValueError(f"--preset {args.preset!r} is unknown; choose one of {', '.join(PRESETS)}")
    preset = PRESETS[args.preset]
    values = {k: (getattr(args, k) if getattr(args, k) is not None else v) for k, v in preset.items()}
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"--{name} must be an integer >= 1, got {value!r}")
    if args.backend not in ("local", "ray"):
        raise ValueError(f"--backend {args.backend!r} is unknown; choose local or ray")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.qlearning_backend not in ("auto", "fast", "reference"):
        raise ValueError(f"--qlearning-backend {args.qlearning_backend!r} is unknown; choose auto, fast or reference")
    if args.device != "cpu" and not args.device.startswith("cuda"):
        raise ValueError(f"--device must be cpu or cuda[:i], got {args.device!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {args.device}: CUDA is not available on this machine")
    qdsega = {}
    for method, crossover in METHODS.items():
        for column, reward in REWARDS.items():
            cfg = QDSEGAConfig(
                ga=GAConfig(population_size=values["population"], crossover=crossover, k_sim=args.k_sim, pc=args.pc,
                            pm=args.pm),
                qlearning=QLearningConfig(trials=values["trials"]),
                target="moving", reward=reward, generations=values["generations"],
            )
            try:
                cfg.validate()
            except ValueError as exc:
                raise as_option_error(exc) from None
            qdsega[f"{method}/{column}"] = cfg.to_dict()
    return {
        "preset": args.preset,
        **values,
        "seed": args.seed,
        "qdsega": qdsega,
        "robot": RobotConfig().to_dict(),
        "task": dataclasses.asdict(TaskConfig()),
    }


def estimated_cost(config: dict, pairs_per_core_s: float = 50.0, agent_steps_per_s: float = 2.5e6) -> dict:
    """A rough cost of the run (transition measurement dominates), from figures measured here:
    ~50 pairs/s per core (``recipes/benchmark.py``) and ~0.72 n^2 new pairs per generation after the
    first (n = 50, paper trials: 1,790 per generation; ``docs/ray.md``)."""
    n, g, e = config["population"], config["generations"], config["experiments"]
    new_pairs = n * n + (g - 1) * 0.72 * n * n
    runs = 4 * e
    measure_h = runs * new_pairs / pairs_per_core_s / 3600
    learn_h = runs * g * config["trials"] * 100 / agent_steps_per_s / 3600
    evaluate_h = runs * config["episodes"] * 100 * 0.02 / 3600
    return {"measure_core_hours": round(measure_h, 1), "learn_hours": round(learn_h, 1),
            "physics_eval_core_hours": round(evaluate_h, 1)}


# ----------------------------------------------------------------------------- one configuration
def train_configuration(name: str, cfg_dict: dict, config: dict, model, out: Path, state: dict, args: Args,
                        bar, save) -> dict:
    """Train one (method, reward) configuration, checkpointing after every generation."""
    cfg = QDSEGAConfig.from_dict(cfg_dict)
    runner = QDSEGA(cfg, model, experiments=config["experiments"], seed=config["seed"],
                    backend=args.qlearning_backend, device=args.device)
    progress = state["configs"].setdefault(name, {"history": [], "qdsega": None, "done": False})
    if progress["qdsega"] is not None:
        runner.load_state_dict(progress["qdsega"])
    writer_dir = out / "tb" / name.replace("/", "-")
    run_generations(runner, name=name, progress=progress, writer_dir=writer_dir, bar=bar, save=save)
    return progress


def train_configuration_ray(name: str, cfg_dict: dict, config: dict, out: Path, state: dict, args: Args,
                            bar, save) -> dict:
    """Train one configuration with ``--backend ray``: its experiments are split into contiguous
    shards (one per Ray CPU, at most one per experiment), each shard trains to the last generation
    in its own Ray task (its own transition model, ``workers=1``), and the driver merges the
    shards' records in experiment order and logs them through the same TensorBoard / history code
    as the local backend, so the results are the same. The checkpoint is written once the whole
    configuration is trained (with Ray the checkpoint granularity is one configuration)."""
    from qdsega_torch.distributed import (
        available_cpus, map_shards, merge_records, merge_states, shard_experiments, slice_state,
        train_shard_task,
    )

    progress = state["configs"].setdefault(name, {"history": [], "qdsega": None, "done": False})
    writer_dir = out / "tb" / name.replace("/", "-")
    progress["writer_dir"] = str(writer_dir)
    done = progress["qdsega"]["generation"] if progress["qdsega"] is not None else 0
    if done >= cfg_dict["generations"]:
        return progress
    shards = shard_experiments(config["experiments"], available_cpus())
    positions = iter(range(config["experiments"]))
    starts = [None if progress["qdsega"] is None else slice_state(progress["qdsega"], [next(positions) for _ in ids])
              for ids in shards]
    bar.set_description(f"train {name} gens {done + 1}-{cfg_dict['generations']} "
                        f"on Ray ({len(shards)} shards)")
    t0 = time.perf_counter()
    outs = map_shards(train_shard_task, list(zip(shards, starts)), config=cfg_dict, seed=config["seed"],
                      cache_dir=str(Path(args.cache_dir).resolve()) if args.cache_dir else None,
                      qlearning_backend=args.qlearning_backend,
                      device=args.device)
    progress.setdefault("ray", []).append({"shards": [len(ids) for ids in shards],
                                           "elapsed_s": round(time.perf_counter() - t0, 2)})
    writer = tb.open_writer(writer_dir, resume_step=done + 1)
    try:
        for i in range(len(outs[0]["records"])):
            record = merge_records([o["records"][i] for o in outs])
            hits, misses = sum(o["hits"][i] for o in outs), sum(o["misses"][i] for o in outs)
            tb.log_generation(writer, record, cache_hit_rate=hits / (hits + misses) if hits + misses else 0.0)
            progress["history"].append(history_entry(record))
            bar.update(1)
    finally:
        writer.close()
    progress["qdsega"] = merge_states([o["state"] for o in outs])
    save()
    return progress


def evaluate_configuration(name: str, progress: dict, config: dict, model, out: Path, args: Args, bar) -> dict:
    """Evaluate every experiment's final greedy controller in physics and on the model."""
    cfg_dict = config["qdsega"][name]
    task = TaskConfig()
    pop_all, q_all = progress["qdsega"]["population"], progress["qdsega"]["q_table"]
    from qdsega_torch.qdsega import start_individual

    starts = start_individual(pop_all, torch.zeros(12, dtype=torch.int64))
    physics_env = LeggedRobotEnv(target="moving", reward=cfg_dict["reward"])

    def model_env(batch, start_genes):
        return PostureModelEnv(batch, model=model, target="moving", reward=cfg_dict["reward"],
                               start_posture=start_genes.tolist(), device=args.device)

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
        {"method": name.split("/")[0], "reward": cfg_dict["reward"], "population": config["population"],
         "generations": config["generations"], "trials": config["trials"], "k_sim": cfg_dict["ga"]["k_sim"]},
        {"hparam/ahead": result["ahead"], "hparam/max_gain": result["max_gain"],
         "hparam/final_gain": result["final_model_gain_mean"]},
        run_name=".",
    )
    writer.close()
    return result


# ----------------------------------------------------------------------------- tables
def format_tables(configs: dict) -> str:
    lines = []
    for i, method in enumerate(METHODS, start=1):
        lines.append(f"Table {i}. {method} method, moving target (physics evaluation; paper in brackets)")
        lines.append("| reward | Left % | Ahead % | Right % | max gain | model Left/Ahead/Right |")
        lines.append("|---|---|---|---|---|---|")
        for column in REWARDS:
            r = configs[method][column]
            p = PAPER[method][column]
            m = r["model"]
            lines.append(
                f"| {column} | {r['left']:.1f} [{p['left']}] | {r['ahead']:.1f} [{p['ahead']}] | "
                f"{r['right']:.1f} [{p['right']}] | {r['max_gain']:.2f} ± {r['max_gain_std']:.2f} | "
                f"{m['left']:.1f} / {m['ahead']:.1f} / {m['right']:.1f} |"
            )
        lines.append("")  # whether "Ahead" rose: the statistics' words, which always quote max gain
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    config = effective_config(args)
    if args.preset == "paper":
        print(f"paper preset: estimated cost {json.dumps(estimated_cost(config))}; "
              "consider --backend ray on a cluster (docs/ray.md)", flush=True)
    out = prepare_out_dir(args.resume or args.out, default_prefix="runs/moving_target",
                                 resume=args.resume is not None, overwrite=args.overwrite)
    fp = fingerprint({k: v for k, v in config.items()})
    ckpt_path = out / "checkpoint.pt"
    if args.resume is not None:
        state = load_checkpoint(ckpt_path, config_fingerprint=fp)
        print(f"resuming {out} ({sum(len(c['history']) for c in state['configs'].values())} generations done)")
    else:
        state = {"configs": {}, "results": {}, "started": time.time()}
    atomic_write_json(out / "config.json", config)

    if args.backend == "ray":
        from qdsega_torch.distributed import ray_init

        ray_init(args.address)
    cache_dir = args.cache_dir or None
    model = PostureTransitionModel(workers=args.workers or os.cpu_count() or 1, cache_dir=cache_dir)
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
        except Interrupted as exc:
            model.close()
            _ray_shutdown(args)
            print(f"\n{exc}: stopped; the last checkpoint is {ckpt_path}.\n"
                  f"Resume with: python recipes/moving_target.py --resume {out}", file=sys.stderr)
            raise SystemExit(130)
    configs = {m: {c: state["results"][f"{m}/{c}"] for c in REWARDS} for m in METHODS}
    for m in METHODS:
        for c in REWARDS:
            configs[m][c]["gain_curve"] = [h["gain_mean"] for h in state["configs"][f"{m}/{c}"]["history"]]
    results = {
        "preset": args.preset,
        "config": config,
        "paper": PAPER,
        "configs": configs,
        "run": {"elapsed_s": round(time.time() - t_start, 1), "host": host_info(), "transitions": model.stats(),
                "out": str(out), "argv": sys.argv[1:] if argv is None else argv},
    }
    if args.backend == "ray":
        results["run"]["backend"] = "ray"
        results["run"]["ray"] = {n: state["configs"][n].get("ray", []) for n in names}
    model.close()
    _ray_shutdown(args)
    table = format_tables(configs)
    if all("per_episode" in configs[m][c] for m in METHODS for c in REWARDS):  # not in runs from before it
        results["statistics"] = {where: tables_summary({m: {c: configs[m][c]["per_episode"][where] for c in REWARDS}
                                                        for m in METHODS}, paper=PAPER, seed=config["seed"])
                                 for where in ("physics", "model")}
        table += "\n" + format_statistics(results["statistics"]["physics"])
    atomic_write_json(out / "results.json", results)
    (out / "results.md").write_text(table + "\n")
    with tb.open_writer(out / "tb" / "summary") as writer:
        writer.add_text("results", table)
    print(table)
    print(f"results: {out / 'results.json'}   TensorBoard: tensorboard --logdir {out / 'tb'}")
    return results


def _ray_shutdown(args: Args) -> None:
    if args.backend == "ray":
        from qdsega_torch.distributed import ray_shutdown

        ray_shutdown()


if __name__ == "__main__":
    from qdsega_torch.runs import cli

    cli(main, "moving_target.py")
