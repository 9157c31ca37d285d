"""Peers on the fixed target at an equal budget of full-physics steps: Stable-Baselines3's PPO on the
Gymnasium env and an EvoTorch GA over open-loop posture cycles (k = 2..6), beside the named gaits.

Each method gets ``--physics-steps`` env steps of full physics per seed, counted as they are taken
(PPO: whole rollouts of training, then one greedy evaluation episode; the GA: every candidate's
episode; a reset's settle is not a step), and is scored by the same measure: the distance closed
toward the fixed target in one
episode of at most 100 steps (paper units; 40 = what the fastest gait found walks, the task's
calibration). The learners are the libraries' own at their documented defaults, except what the
options below state (``qdsega_torch.baselines.peers`` says which and why).

Outputs in ``--out`` (default ``runs/peers-<timestamp>``): ``options.json`` and ``results.json``
(each method and seed: gain, physics steps, wall time, settings; the reference gaits; ``"run"``:
host and wall time). Not resumable yet: a stopped run is started again.

Run::

    .venv/bin/python recipes/peers.py                                   # 20,000 steps a method (~10 min a seed: ~14 ms a step)
    .venv/bin/python recipes/peers.py --physics-steps 400 --cycle-lengths 2 --ga-popsize 2 --ppo-n-steps 64
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass

from qdsega_torch.runs.recipe_run import (
    atomic_write_json, cli, host_info, parse_dataclass_args, prepare_out_dir, save_options,
)

METHODS = ("sb3-ppo", "evotorch-ga")


@dataclass
class Args:
    physics_steps: int = 20_000
    """Each method's budget per seed, in full-physics steps (the GA splits it equally over the cycle lengths)."""
    methods: tuple[str, ...] = METHODS
    """The peers to run: sb3-ppo, evotorch-ga."""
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
    overwrite: bool = False
    """Replace a run already in --out."""


def check(args: Args) -> None:
    """Every option, before any physics (a bad one is one line naming it)."""
    from envs.gaits import GAITS
    from qdsega_torch.baselines.peers import check_ga_budget

    unknown = [m for m in args.methods if m not in METHODS]
    if unknown or not args.methods:
        raise ValueError(f"--methods {' '.join(args.methods) or '(none)'}: choose from {', '.join(METHODS)}")
    for name in ("physics_steps", "seeds", "ppo_n_steps"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if "sb3-ppo" in args.methods and args.physics_steps <= 100:
        raise ValueError(f"--physics-steps {args.physics_steps}: PPO's budget must exceed its 100-step evaluation")
    bad = [g for g in args.references if g not in GAITS]
    if bad:
        raise ValueError(f"--references {' '.join(bad)}: unknown gait; choose from {', '.join(sorted(GAITS))}")
    if "evotorch-ga" in args.methods:
        check_ga_budget(args.physics_steps, args.cycle_lengths, args.ga_popsize)


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    check(args)
    import torch

    from qdsega_torch.baselines.peers import TASK, evotorch_cycle_search, reference_gains, train_sb3_ppo

    torch.set_num_threads(1)  # SB3's small networks: fastest on one thread here, and reductions in one order
    if "evotorch-ga" in args.methods:
        import evotorch  # noqa: F401  (it sets its logger to INFO on import)

        logging.getLogger("evotorch").setLevel(logging.WARNING)  # its INFO lines repeat each problem's dtype
    out = prepare_out_dir(args.out, default_prefix="runs/peers", resume=False, overwrite=args.overwrite)
    save_options(out, args)
    start = time.perf_counter()
    results = []
    for seed in range(args.seed, args.seed + args.seeds):
        for method in args.methods:
            if method == "sb3-ppo":
                result = train_sb3_ppo(args.physics_steps, seed, n_steps=args.ppo_n_steps)
            else:
                result = evotorch_cycle_search(args.physics_steps, seed, cycle_lengths=args.cycle_lengths,
                                               popsize=args.ga_popsize)
            results.append(result)
            print(f"{method:<12} seed {seed}: gain {result['gain_units']:7.2f} units in "
                  f"{result['physics_steps']:,} physics steps ({result['wall_s']:.0f} s)")
    references = reference_gains(args.references)
    for name, ref in references.items():
        print(f"{name:<12} (gait): gain {ref['gain_units']:7.2f} units in {ref['physics_steps']} physics steps")
    summary = {
        "task": {**TASK, "model": "physics", "measure": "gain d(0) - d(end), paper units, one episode <= 100 steps"},
        "budget_physics_steps": args.physics_steps, "options": asdict(args), "results": results,
        "references": references, "run": {"wall_s": round(time.perf_counter() - start, 1), "host": host_info()},
    }
    atomic_write_json(out / "results.json", summary)
    print(f"wrote {out / 'results.json'}")
    return summary


if __name__ == "__main__":
    cli(main, "peers")
