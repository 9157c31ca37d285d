"""The TorchRL PPO baseline as a resumable run: its options and their checks, one checkpointed seed.

- :class:`PPOArgs`: the options of ``recipes/torchrl_ppo.py`` (the defaults are the ``default``
  preset; :data:`PRESETS`), :func:`validate` and :func:`parse_args` (a bad option exits with one
  ``torchrl_ppo.py: error: ...`` line, status 2), :func:`effective_config` (what a run computes).
- :func:`train_seed`: one seed in its folder, checkpointed after every PPO iteration and resumed
  from its ``checkpoint.pt`` (the training itself is
  :func:`qdsega_torch.baselines.ppo_training.train_and_evaluate`); :func:`train_seed_task`, the
  same as a Ray task; :func:`seed_dir`, where a seed runs.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch

from envs.task import REWARDS
from envs.transitions.models import TRANSITION_MODELS

from ..baselines.ppo_training import train_and_evaluate
from .checkpoint import fingerprint, load_checkpoint, save_checkpoint
from .recipe_run import parse_dataclass_args
from .run_args import DEFAULT_CACHE_DIR

__all__ = ["PPOArgs", "PRESETS", "RUN_ONLY", "validate", "parse_args", "effective_config", "train_seed",
           "train_seed_task", "seed_dir"]


@dataclass
class PPOArgs:
    """Options of the recipe (the defaults are the ``default`` preset)."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = ("device", "workers", "cache_dir", "out", "backend", "address", "resume",
                                           "overwrite")
    """Where and how a run is done, not what it computes: in results.json under "run"; may change on --resume."""

    preset: str = "default"
    """``smoke`` (128 frames, 4 envs, 32 steps, 4 episodes, 2 epochs, minibatch 32, hidden 64, 1 worker; < 1 min) or
    ``default`` (3072 frames: ~8-11 min on 2 busy cores with a cold transition cache, ~1 min warm; new pairs cost
    ~0.1-0.2 s each); explicit options override it."""
    env: str = "model"
    """Training env: ``model`` (batched PostureModelEnv on --model) or ``physics`` (ParallelEnv of LeggedRobotEnv)."""
    model: str = "physics"
    """Transition model of --env model and the model evaluation: ``physics`` (PyBullet), ``quasi-static``
    or ``learned``."""
    target: str = "moving"
    """Task: ``moving`` (Tables 1-2's moving target; scored by Left / Ahead / Right % and the max gain over
    ``--episodes`` episodes) or ``fixed`` (Fig. 2's fixed target; scored by the gain of one episode from the
    start posture, as QDSEGA's physics replay)."""
    reward: str = "progress"
    """Reward: ``progress`` (the paper's "without adjustment") or ``adjusted`` (its eqs. 1-6)."""
    total_frames: int = 3072
    """Env steps to collect for training (all robots together)."""
    frames_per_batch: int = 256
    """Env steps per collector batch (one PPO update per batch); a multiple of num_envs."""
    num_envs: int = 16
    """Robots stepped together: B of the PostureModelEnv, or ParallelEnv processes for --env physics."""
    max_steps: int = 100
    """Episode length, in training and in evaluation."""
    episodes: int = 10
    """Evaluation episodes of the greedy policy on the moving target, in physics and on the model (each);
    the fixed target takes one."""
    seed: int = 0
    """Seeds torch, the envs' target sides and the minibatch order."""
    lr: float = 1e-3
    """Adam learning rate."""
    gamma: float = 0.95
    """Discount."""
    lmbda: float = 0.95
    """GAE lambda."""
    clip_epsilon: float = 0.2
    """PPO clipping."""
    entropy_coeff: float = 0.001
    """Entropy bonus weight (the entropy is the sum over the 12 legs, at most 12 ln 4 = 16.6)."""
    critic_coeff: float = 0.5
    """Value loss weight."""
    ppo_epochs: int = 8
    """Passes over each batch."""
    minibatch_size: int = 64
    """PPO minibatch size."""
    max_grad_norm: float = 0.5
    """Gradient clipping (global norm)."""
    hidden: int = 128
    """Width of the two hidden layers of the policy and value MLPs."""
    reward_scale: float = 0.01
    """Rewards are multiplied by this for GAE and the value loss (they are about +-100 per step)."""
    device: str = "cpu"
    """Device of the PPO update; the envs and the collector stay on CPU (determinism)."""
    workers: int = 2
    """Processes that measure new posture transitions (1 = in this process; --model physics only)."""
    cache_dir: str = DEFAULT_CACHE_DIR
    """Persistent transition cache shared by runs ('' = in memory only; physics only); results do not depend on it."""
    out: str = ""
    """Output folder (default ``runs/torchrl_ppo-<timestamp>``)."""
    seeds: int = 1
    """Independent runs, with seeds seed .. seed+K-1 (results.json reports each and their mean)."""
    backend: str = "local"
    """Where the seeds run: ``local`` (one after the other, here) or ``ray`` (one Ray task each)."""
    address: str = ""
    """Ray cluster address for ``--backend ray`` (default: start or join a local instance)."""
    resume: str = ""
    """Continue the stopped run in this folder with its saved options (options given too must agree)."""
    overwrite: bool = False
    """Replace a finished or stopped run in ``--out``."""


PRESETS = {
    "default": {},
    "smoke": dict(
        total_frames=128, frames_per_batch=64, num_envs=4, max_steps=32, episodes=4,
        ppo_epochs=2, minibatch_size=32, hidden=64, workers=1,
    ),
}
CHOICES = {"preset": tuple(PRESETS), "env": ("model", "physics"), "model": TRANSITION_MODELS,
           "target": ("moving", "fixed"), "reward": tuple(REWARDS), "backend": ("local", "ray")}
RUN_ONLY = PPOArgs.RUN_ONLY
POSITIVE_INTS = ("total_frames", "frames_per_batch", "num_envs", "max_steps", "episodes", "ppo_epochs",
                 "minibatch_size", "hidden", "workers", "seeds")
# float options: (lowest, highest, lowest allowed?, what is allowed)
FLOAT_RANGES = {
    "lr": (0.0, math.inf, False, "> 0"), "gamma": (0.0, 1.0, False, "in (0, 1]"),
    "lmbda": (0.0, 1.0, True, "in [0, 1]"), "clip_epsilon": (0.0, math.inf, False, "> 0"),
    "entropy_coeff": (0.0, math.inf, True, ">= 0"), "critic_coeff": (0.0, math.inf, True, ">= 0"),
    "max_grad_norm": (0.0, math.inf, False, "> 0"), "reward_scale": (0.0, math.inf, False, "> 0"),
}


def validate(args: PPOArgs) -> None:
    """Raise ``ValueError`` naming the option, its bad value and what is allowed (before any work)."""
    def bad(name, value, allowed):
        raise ValueError(f"--{name.replace('_', '-')} {value!r} is invalid; allowed: {allowed}")

    for name, choices in CHOICES.items():
        if getattr(args, name) not in choices:
            bad(name, getattr(args, name), ", ".join(choices))
    for name in POSITIVE_INTS:
        value = getattr(args, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            bad(name, value, "an integer >= 1")
    if isinstance(args.seed, bool) or not isinstance(args.seed, int) or args.seed < 0:
        bad("seed", args.seed, "an integer >= 0")
    for name, (low, high, closed, allowed) in FLOAT_RANGES.items():
        value = getattr(args, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value > high or value < low or (
                value == low and not closed):
            bad(name, value, allowed)
    if args.frames_per_batch % args.num_envs:
        bad("frames_per_batch", args.frames_per_batch, f"a multiple of --num-envs ({args.num_envs})")
    if args.device != "cpu" and not (args.device == "cuda" or (
            args.device.startswith("cuda:") and args.device[5:].isdigit())):
        bad("device", args.device, "cpu, cuda or cuda:<index>")
    if args.device != "cpu" and not torch.cuda.is_available():
        bad("device", args.device, "cpu (CUDA is not available on this machine)")
    if args.env == "physics" and args.device != "cpu":
        bad("device", args.device, "cpu with --env physics (this recipe trains physics on cpu only)")
    if args.address and args.backend != "ray":
        bad("address", args.address, "only with --backend ray")


def parse_args(argv=None, *, description: str = "", cls: type = PPOArgs) -> PPOArgs:
    """The options (a preset's values, then the options given; with ``--resume DIR`` the run's saved
    options: :func:`qdsega_torch.runs.recipe_run.parse_dataclass_args`), validated. A bad one exits with
    ``torchrl_ppo.py: error: ...`` (status 2)."""
    try:
        args = parse_dataclass_args(cls, argv, description=description, presets=PRESETS)
        if not args.out:
            args.out = str(Path("runs") / f"torchrl_ppo-{time.strftime('%Y%m%d-%H%M%S')}")
        validate(args)
    except ValueError as exc:
        print(f"torchrl_ppo.py: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    return args


def effective_config(args: PPOArgs) -> dict:
    """What the run computes (saved with the results; its fingerprint guards the checkpoints). The
    moving target (the only task before ``--target``) leaves ``target`` out, so runs saved before the
    option resume and compare as they did."""
    config = {k: v for k, v in dataclasses.asdict(args).items() if k not in RUN_ONLY}
    if config["target"] == "moving":
        del config["target"]
    return config


class _NoStop:
    """The stop flag of a run that handles no signals (a Ray task: the driver handles them)."""

    def check(self) -> None:
        pass


def train_seed(args: PPOArgs, seed: int, run_dir: str, stop=None) -> dict:
    """Train and evaluate one seed in ``run_dir`` (TensorBoard events, ``checkpoint.pt``, ``ppo.pt``),
    checkpointing after every iteration and resuming from ``run_dir/checkpoint.pt`` when it exists.
    Returns ``{"result": what results.json reports for it, "run": its timings and counts}``; raises
    :class:`qdsega_torch.runs.recipe_run.Interrupted` after a checkpoint once ``stop`` saw SIGINT / SIGTERM."""
    stop = stop or _NoStop()
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / "checkpoint.pt"
    fp = fingerprint({**effective_config(args), "run_seed": seed})
    state = load_checkpoint(ckpt_path, config_fingerprint=fp) if ckpt_path.exists() else None

    def save_state(payload: dict) -> None:
        save_checkpoint(ckpt_path, payload, config_fingerprint=fp)
        stop.check()

    return train_and_evaluate(args, seed, out, state=state, save_state=save_state)


def train_seed_task(seed: int, *, args: PPOArgs, out: str) -> dict:
    """:func:`train_seed` as a Ray task (for :func:`qdsega_torch.runs.distributed.map_shards`)."""
    return train_seed(args, seed, seed_dir(args, out, seed))


def seed_dir(args: PPOArgs, out, seed: int) -> str:
    """Where seed ``seed`` runs: ``out`` itself with one seed, else ``out/seed-<seed>``."""
    return str(out) if args.seeds == 1 else str(Path(out) / f"seed-{seed}")
