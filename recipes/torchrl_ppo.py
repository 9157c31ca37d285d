"""PPO on the moving-target task with TorchRL's own PPO, in one readable file (CleanRL style).

The policy picks the next posture: 12 independent 4-way categoricals (one per leg), so an action is
12 int64 genes, exactly the envs' ``MultiCategorical`` action. It sees a flat float vector built by
a small TorchRL transform (:class:`qdsega_torch.baselines.ppo.TaskFeatures`): the posture one-hot (48), the target
distance / 40, sin / cos of the target bearing and the step index / max_steps; the networks, the
greedy evaluation and the exact-resume state come from :mod:`qdsega_torch.baselines.ppo`. Training uses ``ClipPPOLoss``,
``GAE`` and ``torchrl.collectors.Collector`` on either

- ``--env model`` (default): a batched ``PostureModelEnv``: B robots on the ``--model``
  transition model (``physics``: pairs not measured yet are measured in PyBullet on demand and
  cached, on disk with ``--cache-dir``, so reruns only look them up; ``quasi-static``: tensor
  math), or
- ``--env physics``: a ``ParallelEnv`` of full-physics ``LeggedRobotEnv``.

After training, the greedy (mode) policy is evaluated for ``--episodes`` episodes in full physics
and on the model with :mod:`qdsega_torch.evaluation.measures` (Left / Ahead / Right % after the target
starts moving, and the max gain), as in the QDSEGA recipe.

Outputs in ``--out`` (default ``runs/torchrl_ppo-<timestamp>``): TensorBoard events
(``train/*``, ``eval/physics/*``, ``eval/model/*``), ``config.json``, ``options.json``, ``checkpoint.pt`` and
``results.json``. Everything in ``results.json`` outside ``"run"`` (timings, host, output paths,
worker counts, backend) is a function of the seed and options alone: a rerun gives an identical
file outside ``"run"``.

Checkpoint / resume: ``checkpoint.pt`` is written (atomically) after every PPO iteration (one
collector batch + its updates): networks, optimizer, torch RNG, the env's generator and the
collector's carrier (the envs' current state: with ``--env model`` the env is stateless, so episodes
continue across the checkpoint exactly), frames, metric history. ``--resume DIR`` continues it
with the options saved in ``DIR/options.json`` (options given beside it must agree, except
``RUN_ONLY`` ones such as ``--cache-dir``; others are refused by name) and gives the same
``results.json`` outside ``"run"`` as an uninterrupted run. SIGINT / SIGTERM stop after the next
checkpoint (exit code 130). ``--env physics`` cannot snapshot PyBullet, so there every iteration
starts from fresh episodes (``set_seed(seed + 1000 * (iteration + 1))`` + reset): its episodes never
span two iterations, in an uninterrupted run too.

``--seeds K`` trains K independent runs (seeds ``seed .. seed+K-1``, each in ``DIR/seed-<s>/``;
``results.json`` has each seed's results and their mean), one after the other (``--backend local``)
or as Ray tasks (``--backend ray [--address ...]``; each task builds its own env and model and
checkpoints into its folder, which must be on a shared file system to resume). Both backends give
the same ``results.json`` outside ``"run"``. With K=1 the layout is that of a single run.

Run::

    .venv/bin/python recipes/torchrl_ppo.py --preset smoke            # < 1 min
    .venv/bin/python recipes/torchrl_ppo.py --reward adjusted          # default preset (minutes, see --preset)
    .venv/bin/python recipes/torchrl_ppo.py --env physics --num-envs 2 --total-frames 4000
    .venv/bin/python recipes/torchrl_ppo.py --resume runs/torchrl_ppo-...       # continue a stopped run
    .venv/bin/python recipes/torchrl_ppo.py --preset smoke --seeds 4 --backend ray
    .venv/bin/tensorboard --logdir runs
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import signal
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch
from torchrl.collectors import Collector
from torchrl.envs import EnvCreator, ParallelEnv, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from envs import LeggedRobotEnv, PostureModelEnv, TaskConfig
from envs.task import REWARDS
from envs.transitions.models import TRANSITION_MODELS, make_transition_model
from qdsega_torch.baselines.ppo import (
    capture_rollout, greedy_batch_episodes, greedy_episodes, make_actor_critic, mean_of, ppo_epochs, restore_rollout,
    seed_torch, with_task_features,
)
from qdsega_torch.runs.checkpoint import fingerprint, load_checkpoint, save_checkpoint
from qdsega_torch.runs.recipe_run import (
    Interrupted, atomic_write_json, handle_signals, parse_dataclass_args, prepare_out_dir, resume_command, save_options,
)

REPO = Path(__file__).resolve().parents[1]


# ============================================================================ options
@dataclass
class Args:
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
    """Transition model of --env model and the model evaluation: ``physics`` (PyBullet) or ``quasi-static``."""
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
    """Evaluation episodes of the greedy policy, in physics and on the model (each)."""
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
    cache_dir: str = str(REPO / ".cache" / "transitions")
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
CHOICES = {"preset": tuple(PRESETS), "env": ("model", "physics"), "model": TRANSITION_MODELS, "reward": tuple(REWARDS),
           "backend": ("local", "ray")}
RUN_ONLY = Args.RUN_ONLY
POSITIVE_INTS = ("total_frames", "frames_per_batch", "num_envs", "max_steps", "episodes", "ppo_epochs",
                 "minibatch_size", "hidden", "workers", "seeds")
# float options: (lowest, highest, lowest allowed?, what is allowed)
FLOAT_RANGES = {
    "lr": (0.0, math.inf, False, "> 0"), "gamma": (0.0, 1.0, False, "in (0, 1]"),
    "lmbda": (0.0, 1.0, True, "in [0, 1]"), "clip_epsilon": (0.0, math.inf, False, "> 0"),
    "entropy_coeff": (0.0, math.inf, True, ">= 0"), "critic_coeff": (0.0, math.inf, True, ">= 0"),
    "max_grad_norm": (0.0, math.inf, False, "> 0"), "reward_scale": (0.0, math.inf, False, "> 0"),
}


def validate(args: Args) -> None:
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


def parse_args(argv=None) -> Args:
    """The options (a preset's values, then the options given; with ``--resume DIR`` the run's saved
    options: :func:`qdsega_torch.runs.recipe_run.parse_dataclass_args`), validated. A bad one exits with
    ``torchrl_ppo.py: error: ...`` (status 2)."""
    try:
        args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0], presets=PRESETS)
        if not args.out:
            args.out = str(Path("runs") / f"torchrl_ppo-{time.strftime('%Y%m%d-%H%M%S')}")
        validate(args)
    except ValueError as exc:
        print(f"torchrl_ppo.py: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    return args


def effective_config(args: Args) -> dict:
    """What the run computes (saved with the results; its fingerprint guards the checkpoints)."""
    return {k: v for k, v in dataclasses.asdict(args).items() if k not in RUN_ONLY}


# ============================================================================ envs
def make_model_env(batch: int, model, args: Args, seed: int) -> TransformedEnv:
    env = PostureModelEnv(batch, model=model, target="moving", reward=args.reward, max_steps=args.max_steps, seed=seed)
    return with_task_features(env, max_steps=args.max_steps)


def _physics_env(reward: str, max_steps: int) -> LeggedRobotEnv:
    return LeggedRobotEnv(target="moving", reward=reward, max_steps=max_steps)


def make_physics_env(args: Args, seed: int, *, parallel: int = 0) -> TransformedEnv:
    if parallel:
        # use_buffers=False: with shared buffers TorchRL's main process spin-polls its workers and
        # takes a core from them (benchmarks/env.py measures both)
        creator = EnvCreator(lambda: _physics_env(args.reward, args.max_steps))
        env = ParallelEnv(parallel, creator, use_buffers=False, mp_start_method="spawn" if os.name == "nt" else "fork")
    else:
        env = _physics_env(args.reward, args.max_steps)
    env.set_seed(seed)
    return with_task_features(env, max_steps=args.max_steps)


# ============================================================================ evaluation
def evaluate_physics(actor, args: Args, seed: int) -> dict:
    """``args.episodes`` greedy episodes of one full-physics robot, one after the other."""
    env = make_physics_env(args, seed)
    summary = greedy_episodes(env, actor, episodes=args.episodes, max_steps=args.max_steps,
                              hold_steps=TaskConfig().hold_steps)
    env.close()
    return summary


def evaluate_model(actor, model, args: Args, seed: int) -> dict:
    """``args.episodes`` greedy episodes on the model: that many robots in one batched env."""
    env = make_model_env(args.episodes, model, args, seed)
    summary = greedy_batch_episodes(env, actor, max_steps=args.max_steps, hold_steps=TaskConfig().hold_steps)
    env.close()
    return summary


# ============================================================================ one seed
class _NoStop:
    """The stop flag of a run that handles no signals (a Ray task: the driver handles them)."""

    def check(self) -> None:
        pass


def iteration_seed(seed: int, iteration: int) -> int:
    """The physics envs' seed at the start of ``iteration`` (``--env physics`` only)."""
    return seed + 1000 * (iteration + 1)


def train_seed(args: Args, seed: int, run_dir: str, stop=None) -> dict:
    """Train and evaluate one seed in ``run_dir`` (TensorBoard events, ``checkpoint.pt``, ``ppo.pt``),
    checkpointing after every iteration and resuming from ``run_dir/checkpoint.pt`` when it exists.
    Returns ``{"result": what results.json reports for it, "run": its timings and counts}``; raises
    :class:`Interrupted` after a checkpoint once ``stop`` saw SIGINT / SIGTERM."""
    stop = stop or _NoStop()
    t_start = time.perf_counter()
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / "checkpoint.pt"
    fp = fingerprint({**effective_config(args), "run_seed": seed})
    state = load_checkpoint(ckpt_path, config_fingerprint=fp) if ckpt_path.exists() else None
    seed_torch(seed)
    device = torch.device(args.device)
    from torch.utils.tensorboard import SummaryWriter

    model = make_transition_model(args.model, workers=args.workers, cache_dir=args.cache_dir or None)
    iterations = -(-args.total_frames // args.frames_per_batch)
    start = state["iteration"] if state else 0
    physics = args.env == "physics"

    # ---- env, networks, loss
    if physics:
        train_env = make_physics_env(args, seed=iteration_seed(seed, start), parallel=args.num_envs)
    else:
        train_env = make_model_env(args.num_envs, model, args, seed=seed)
    actor, critic = make_actor_critic(train_env.action_spec_unbatched, hidden=args.hidden, device=device)
    # model env: its generator (the target sides drawn at resets) and the collector's carrier (the robots'
    # current state) are saved and restored; physics restarts its episodes every iteration instead
    env_generator = None if physics else train_env.base_env.rng
    advantage = GAE(gamma=args.gamma, lmbda=args.lmbda, value_network=critic, average_gae=False, device=device)
    loss_module = ClipPPOLoss(
        actor, critic, clip_epsilon=args.clip_epsilon, entropy_coeff=args.entropy_coeff,
        critic_coeff=args.critic_coeff, loss_critic_type="smooth_l1", normalize_advantage=True,
    )
    optim = torch.optim.Adam(loss_module.parameters(), lr=args.lr)
    if state:
        actor.load_state_dict(state["actor"])
        critic.load_state_dict(state["critic"])
        loss_module.load_state_dict(state["loss"])
        optim.load_state_dict(state["optim"])
        history = state["history"]
        print(f"resuming {out} at iteration {start} of {iterations} ({history['frames']} frames)", flush=True)
    else:
        history = {"frames": 0, "updates": 0, "episode_rewards": [], "last": {},
                   "seconds": {"collect": 0.0, "train": 0.0}}
    writer = SummaryWriter(log_dir=str(out), purge_step=history["frames"] + 1 if state else None)

    def save(iteration: int, collector) -> None:
        writer.flush()
        save_checkpoint(ckpt_path, {
            "iteration": iteration, "history": history, "actor": actor.state_dict(), "critic": critic.state_dict(),
            "loss": loss_module.state_dict(), "optim": optim.state_dict(),
            **capture_rollout(None if physics else collector, env_generator=env_generator),
        }, config_fingerprint=fp)
        stop.check()

    # ---- training
    if start < iterations:
        collector = Collector(
            train_env, actor, frames_per_batch=args.frames_per_batch,
            total_frames=(iterations - start) * args.frames_per_batch, device="cpu", policy_device=device,
            auto_register_policy_transforms=False, reset_at_each_iter=physics,
        )
        if state:
            restore_rollout(state, None if physics else collector, env_generator=env_generator)
        batches = iter(collector)
        try:
            for iteration in range(start, iterations):
                t0 = time.perf_counter()
                if physics:
                    train_env.set_seed(iteration_seed(seed, iteration))  # the rollout resets every env
                batch = next(batches)
                history["seconds"]["collect"] += time.perf_counter() - t0
                t1 = time.perf_counter()
                history["frames"] += batch.numel()
                frames = history["frames"]
                done = batch["next", "done"].squeeze(-1)
                finished = batch["next", "episode_reward"].squeeze(-1)[done]
                history["episode_rewards"] += finished.tolist()
                reward_per_step = batch["next", "reward"].mean().item()
                writer.add_scalar("train/reward", reward_per_step, frames)
                if finished.numel():
                    writer.add_scalar("train/episode_reward", finished.mean().item(), frames)
                    writer.add_scalar("train/episodes", float(finished.numel()), frames)

                data = batch.to(device)
                data.set(("next", "reward"), data["next", "reward"] * args.reward_scale)  # batch keeps its own
                with torch.no_grad():
                    advantage(data)
                last = history["last"] = ppo_epochs(data, loss_module, optim, epochs=args.ppo_epochs,
                                                    minibatch_size=args.minibatch_size,
                                                    max_grad_norm=args.max_grad_norm)
                for key, value in last.items():
                    writer.add_scalar(f"train/{key}", value, frames)
                collector.update_policy_weights_()
                history["updates"] += 1
                history["seconds"]["train"] += time.perf_counter() - t1
                if not physics:
                    writer.add_scalar("transitions/measured", model.misses, frames)
                recent = history["episode_rewards"][-args.num_envs:]
                print(f"[{history['updates']}] frames {frames:>7}  reward/step {reward_per_step:7.2f}  "
                      f"episode reward {(sum(recent) / len(recent)) if recent else float('nan'):8.1f}  "
                      f"entropy {last['entropy']:.2f}  {time.perf_counter() - t_start:6.1f} s", flush=True)
                save(iteration + 1, collector)
        except BaseException:
            writer.close()
            collector.shutdown()
            train_env.close(raise_if_closed=False)
            model.close()
            raise
        collector.shutdown()
    train_env.close(raise_if_closed=False)
    torch.save(loss_module.state_dict(), out / "ppo.pt")
    frames, last, episode_rewards = history["frames"], history["last"], history["episode_rewards"]

    # ---- evaluation of the greedy policy
    actor = actor.to("cpu").eval()  # the envs are on cpu
    t2 = time.perf_counter()
    on_physics = evaluate_physics(actor, args, seed=seed + 1)
    t_physics = time.perf_counter() - t2
    t3 = time.perf_counter()
    on_model = evaluate_model(actor, model, args, seed=seed + 2)
    t_model = time.perf_counter() - t3
    for name, summary in (("physics", on_physics), ("model", on_model)):
        for key in ("left", "ahead", "right", "max_gain"):
            writer.add_scalar(f"eval/{name}/{key}", summary[key], frames)
    writer.flush()
    writer.close()

    n_last = min(len(episode_rewards), args.num_envs)
    result = {
        "env_steps": frames,
        "train": {
            "updates": history["updates"],
            "episodes": len(episode_rewards),
            "last_episode_reward": round(sum(episode_rewards[-n_last:]) / n_last, 3) if n_last else None,
            **{k: round(v, 5) for k, v in last.items() if k in ("entropy", "loss_objective", "loss_critic")},
        },
        "physics": on_physics,
        "model": on_model,
    }
    run = {
        "seconds": {
            "total": round(time.perf_counter() - t_start, 2), "collect": round(history["seconds"]["collect"], 2),
            "train": round(history["seconds"]["train"], 2), "eval_physics": round(t_physics, 2),
            "eval_model": round(t_model, 2),
        },
        "resumed_at_iteration": start if state else None,
        "transitions_measured": model.misses, "transition_measure_seconds": round(model.measure_seconds, 2),
        "host": socket.gethostname(), "platform": platform.platform(), "python": platform.python_version(),
        "torch": torch.__version__, "threads": torch.get_num_threads(),
    }
    model.close()
    return {"result": result, "run": run}


def train_seed_task(seed: int, *, args: Args, out: str) -> dict:
    """:func:`train_seed` as a Ray task (for :func:`qdsega_torch.runs.distributed.map_shards`)."""
    return train_seed(args, seed, seed_dir(args, out, seed))


def seed_dir(args: Args, out, seed: int) -> str:
    """Where seed ``seed`` runs: ``out`` itself with one seed, else ``out/seed-<seed>``."""
    return str(out) if args.seeds == 1 else str(Path(out) / f"seed-{seed}")


# ============================================================================ main
def main(argv=None) -> dict:
    args = parse_args(argv)
    t_start = time.perf_counter()
    config = effective_config(args)
    out = prepare_out_dir(args.out, default_prefix="runs/torchrl_ppo", resume=bool(args.resume),
                          overwrite=bool(args.overwrite))
    if not args.resume:
        save_options(out, args)
    atomic_write_json(out / "config.json", {"preset": args.preset, "config": config})
    seeds = list(range(args.seed, args.seed + args.seeds))
    fp = fingerprint(config)
    driver_ckpt = out / "checkpoint.pt"  # with several seeds: which seeds are finished (each has its own)
    done: dict[int, dict] = {}
    if args.seeds > 1:
        if args.resume:
            done = load_checkpoint(driver_ckpt, config_fingerprint=fp)["finished"]
        else:
            save_checkpoint(driver_ckpt, {"finished": done}, config_fingerprint=fp)
    resume_hint = f"Resume with: {resume_command(__file__, out)}"

    if args.backend == "ray":
        from qdsega_torch.runs.distributed import map_shards, ray_init, ray_shutdown

        todo = [s for s in seeds if s not in done]
        paths = os.pathsep.join([str(REPO), str(REPO / "recipes"), os.environ.get("PYTHONPATH", "")])
        previous = signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM like Ctrl-C
        try:
            ray_init(args.address or None, runtime_env={"env_vars": {"PYTHONPATH": paths}})
            outs = map_shards(train_seed_task, todo, args=args, out=str(out)) if todo else []
        except KeyboardInterrupt:
            ray_shutdown()
            print(f"\ninterrupted: stopped; each seed's last checkpoint is in {out}.\n{resume_hint}", file=sys.stderr)
            raise SystemExit(130)
        finally:
            signal.signal(signal.SIGTERM, previous)
        ray_shutdown()
        done.update(zip(todo, outs))
    else:
        with handle_signals() as stop:
            try:
                for s in seeds:
                    if s in done:
                        continue
                    done[s] = train_seed(args, s, seed_dir(args, out, s), stop)
                    if args.seeds > 1:
                        save_checkpoint(driver_ckpt, {"finished": done}, config_fingerprint=fp)
                        stop.check()
            except Interrupted as exc:
                print(f"\n{exc}: stopped; the last checkpoint is in {out}.\n{resume_hint}", file=sys.stderr)
                raise SystemExit(130)

    run = {**{k: getattr(args, k) for k in RUN_ONLY}, "out": str(out)}
    if args.seeds == 1:
        (only,) = done.values()
        only["run"]["seconds"]["total"] = round(time.perf_counter() - t_start, 2)
        results = {"preset": args.preset, "config": config, **only["result"], "run": {**run, **only["run"]}}
    else:
        per_seed = {str(s): done[s]["result"] for s in seeds}
        results = {"preset": args.preset, "config": config, "seeds": per_seed,
                   "mean": mean_of(list(per_seed.values())),
                   "run": {**run, "seconds_total": round(time.perf_counter() - t_start, 2),
                           "seeds": {str(s): done[s]["run"] for s in seeds}}}
    atomic_write_json(out / "results.json", results)

    rows = [(str(s), done[s]["result"]) for s in seeds] + ([("mean", results["mean"])] if args.seeds > 1 else [])
    print(f"\nPPO ({args.preset}, env={args.env}, model={args.model}, reward={args.reward}, seeds={seeds}): "
          f"{sum(done[s]['result']['env_steps'] for s in seeds)} env steps, {time.perf_counter() - t_start:.1f} s")
    print(f"{'greedy policy':<20}{'seed':>6}{'left %':>8}{'ahead %':>9}{'right %':>9}{'max gain':>10}{'± std':>8}"
          f"{'episodes':>10}")
    for label, r in rows:
        for name in ("physics", "model"):
            s = r[name]
            shown = "physics" if name == "physics" else f"{args.model} model"
            print(f"{shown:<20}{label:>6}{s['left']:>8.1f}{s['ahead']:>9.1f}{s['right']:>9.1f}{s['max_gain']:>10.2f}"
                  f"{s['max_gain_std']:>8.2f}{s['episodes']:>10.0f}")
    print(f"results: {out / 'results.json'}")
    return results


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "torchrl_ppo.py")
