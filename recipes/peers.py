"""Peers of QDSEGA at an equal budget of full-physics steps: Stable-Baselines3's PPO on the Gymnasium
env and an EvoTorch GA over open-loop posture cycles (k = 2..6), on the fixed target and on the moving
one, beside the named gaits.

Each method gets ``--physics-steps`` env steps of full physics per seed and task, counted as they
are taken (PPO: whole rollouts of training, then its greedy evaluation; the GA: every candidate's
episode, then, on the moving target, its best cycle's evaluation; a reset's settle is not a step).
They are scored by the task's measure (``qdsega_torch.baselines.peers``):

- ``fixed`` (Fig. 2's task, progress reward): the distance closed toward the fixed target in one
  episode of at most 100 steps (paper units; 40 = what the fastest gait found walks);
- ``moving`` (Tables 1-2's task, adjusted reward): Ahead % and the max gain over
  ``--episodes`` evaluation episodes with start yaws training never saw; PPO sees the target and
  is scored on both sides, the GA's open-loop cycles have one side per seed (even: left), as
  QDSEGA's posture-only state has one per experiment.

The learners are the libraries' own at their documented defaults, except what the options below
state (``qdsega_torch.baselines.peers`` says which and why).

Outputs in ``--out`` (default ``runs/peers-<timestamp>``): ``options.json``, ``checkpoint.pt``
(the finished (task, method, seed) units) and ``results.json`` (each unit: the score, physics
steps, settings; the reference gaits; ``"run"``: host and wall times, the units' too). ``--resume DIR``
continues a stopped run where its last finished unit left it; SIGINT / SIGTERM stop after the
unit in progress is saved (exit 130).

Run::

    .venv/bin/python recipes/peers.py                                   # 20,000 steps a unit (~5 min each: ~14 ms a step)
    .venv/bin/python recipes/peers.py --tasks fixed --physics-steps 400 --cycle-lengths 2 --ga-popsize 2 --ppo-n-steps 64
    .venv/bin/python recipes/peers.py --resume runs/peers-...
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass

from envs.task import default_task
from qdsega_torch.runs.recipe_run import (
    Interrupted, atomic_write_json, cli, handle_signals, host_info, parse_dataclass_args, prepare_out_dir,
    resume_command, save_options,
)

METHODS = ("sb3-ppo", "evotorch-ga")
TASK_NAMES = ("fixed", "moving")


@dataclass
class Args:
    physics_steps: int = 20_000
    """Each method's budget per seed and task, in full-physics steps (the GA splits it equally over the cycle
    lengths, after the evaluation's steps)."""
    tasks: tuple[str, ...] = TASK_NAMES
    """The tasks: fixed (Fig. 2's), moving (Tables 1-2's)."""
    methods: tuple[str, ...] = METHODS
    """The peers to run: sb3-ppo, evotorch-ga."""
    episodes: int = 10
    """Moving-target evaluation episodes per controller (their steps come out of the budget)."""
    seed: int = 0
    """The first seed."""
    seeds: int = 1
    """How many seeds (seed .. seed + seeds - 1), one after the other."""
    ppo_n_steps: int = 2048
    """SB3 PPO's rollout length (SB3's default; cut to the budget when it is smaller)."""
    ga_popsize: int = 16
    """The GA's population (each generation scores this many new cycles)."""
    cycle_lengths: tuple[int, ...] = (2, 3, 4, 5, 6)
    """The postures per open-loop cycle the GA searches, one GA per length."""
    references: tuple[str, ...] = ("fastest", "wave3")
    """Named gaits (envs.gaits.GAITS) scored the same way, for scale."""
    out: str | None = None
    """Output folder (default runs/peers-<timestamp>)."""
    resume: str | None = None
    """Continue the stopped run in this folder with its saved options."""
    overwrite: bool = False
    """Replace a run already in --out."""


def check(args: Args) -> None:
    """Every option, before any physics (a bad one is one line naming it)."""
    from envs.gaits import GAITS
    from qdsega_torch.baselines.peers import check_ga_budget

    from qdsega_torch.baselines.peers import evaluation_steps

    for flag, given, allowed in (("--methods", args.methods, METHODS), ("--tasks", args.tasks, TASK_NAMES)):
        if not given or any(v not in allowed for v in given):
            raise ValueError(f"{flag} {' '.join(given) or '(none)'}: choose from {', '.join(allowed)}")
    for name in ("physics_steps", "seeds", "ppo_n_steps", "episodes"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    for task in args.tasks:
        reserved = evaluation_steps(task, episodes=args.episodes)
        if "sb3-ppo" in args.methods and args.physics_steps <= reserved:
            raise ValueError(f"--physics-steps {args.physics_steps}: PPO's budget must exceed its {reserved}-step "
                             f"evaluation on the {task} target")
    bad = [g for g in args.references if g not in GAITS]
    if bad:
        raise ValueError(f"--references {' '.join(bad)}: unknown gait; choose from {', '.join(sorted(GAITS))}")
    if "evotorch-ga" in args.methods:
        for task in args.tasks:
            reserved = 0 if task == "fixed" else evaluation_steps(task, episodes=args.episodes)
            check_ga_budget(args.physics_steps - reserved, args.cycle_lengths, args.ga_popsize)


def units(args: Args) -> list[tuple[str, str, int]]:
    """The (task, method, seed) runs, in the order they are done."""
    return [(task, method, seed) for seed in range(args.seed, args.seed + args.seeds) for task in args.tasks
            for method in args.methods]


def run_unit(args: Args, task: str, method: str, seed: int) -> dict:
    from qdsega_torch.baselines.peers import evotorch_cycle_search, train_sb3_ppo

    if method == "sb3-ppo":
        return train_sb3_ppo(args.physics_steps, seed, task=task, episodes=args.episodes, n_steps=args.ppo_n_steps)
    return evotorch_cycle_search(args.physics_steps, seed, task=task, episodes=args.episodes,
                                 cycle_lengths=args.cycle_lengths, popsize=args.ga_popsize)


def score_words(result: dict) -> str:
    if result["task"] == "fixed":
        return f"gain {result['gain_units']:7.2f} units"
    return f"Ahead {result['ahead_pct']:5.1f} %, max gain {result['max_gain']:6.2f}"


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    check(args)
    import torch

    from qdsega_torch.baselines.peers import TASKS, reference_gains
    from qdsega_torch.runs.checkpoint import fingerprint, load_checkpoint, save_checkpoint

    torch.set_num_threads(1)  # SB3's small networks: fastest on one thread here, and reductions in one order
    if "evotorch-ga" in args.methods:
        import evotorch  # noqa: F401  (it sets its logger to INFO on import)

        logging.getLogger("evotorch").setLevel(logging.WARNING)  # its INFO lines repeat each problem's dtype
    out = prepare_out_dir(args.resume or args.out, default_prefix="runs/peers", resume=args.resume is not None,
                          overwrite=args.overwrite)
    computed = {k: v for k, v in asdict(args).items() if k not in ("out", "resume", "overwrite")}
    fp, ckpt = fingerprint(computed), out / "checkpoint.pt"
    state = load_checkpoint(ckpt, config_fingerprint=fp) if args.resume else {"results": [], "wall_s": 0.0}
    if not args.resume:
        save_options(out, args)
    start = time.perf_counter()
    done = {(r["task"], r["method"], r["seed"]) for r in state["results"]}
    todo = [u for u in units(args) if u not in done]
    print(f"peers: {len(done)} of {len(done) + len(todo)} units done; {len(todo)} to run, "
          f"{args.physics_steps:,} physics steps each")
    try:
        with handle_signals() as stop:
            for task, method, seed in todo:
                result = run_unit(args, task, method, seed)
                state["results"].append(result)
                save_checkpoint(ckpt, {**state, "wall_s": state["wall_s"] + time.perf_counter() - start},
                                config_fingerprint=fp)
                print(f"{task:<7} {method:<12} seed {seed}: {score_words(result)} in "
                      f"{result['physics_steps']:,} physics steps ({result['wall_s']:.0f} s)", flush=True)
                stop.check()
    except Interrupted as why:
        print(f"interrupted ({why}) after the last saved unit; resume with:\n  {resume_command(__file__, out)}")
        raise SystemExit(130) from None
    references = reference_gains(args.references) if "fixed" in args.tasks else {}
    for name, ref in references.items():
        print(f"{name:<12} (gait): gain {ref['gain_units']:7.2f} units in {ref['physics_steps']} physics steps")
    order = {u: i for i, u in enumerate(units(args))}
    finished = sorted(state["results"], key=lambda r: order[(r["task"], r["method"], r["seed"])])
    # a unit's wall time is the host's, not the method's: under "run", so a rerun's file is equal outside it
    results = [{k: v for k, v in r.items() if k != "wall_s"} for r in finished]
    unit_wall = [{"task": r["task"], "method": r["method"], "seed": r["seed"], "wall_s": r["wall_s"]} for r in finished]
    summary = {
        "tasks": {t: {**TASKS[t], "model": "physics"} for t in args.tasks},
        "task_config": asdict(default_task("moving")),  # the path the moving target took (and the fixed D0)
        "measure": {"fixed": "gain d(0) - d(end), paper units, one episode <= 100 steps",
                    "moving": f"Ahead % and max gain after the target starts, {args.episodes} evaluation episodes"},
        "budget_physics_steps": args.physics_steps, "options": computed, "results": results,
        "references": references,
        "run": {"wall_s": round(state["wall_s"] + time.perf_counter() - start, 1), "unit_wall_s": unit_wall,
                "host": host_info()},
    }
    atomic_write_json(out / "results.json", summary)
    print(f"wrote {out / 'results.json'}")
    return summary


if __name__ == "__main__":
    cli(main, "peers")
