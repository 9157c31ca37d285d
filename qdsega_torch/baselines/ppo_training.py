"""TorchRL PPO on either task (``args.target``: the moving target of Tables 1-2, or the fixed target of
Fig. 2): the envs, one seed's training loop and the greedy evaluation.

The run plumbing (option checks, output folders, checkpoint files, signals, Ray) lives in
:mod:`qdsega_torch.runs.ppo_run`; here are the computations it drives, on an options object with the
fields of :class:`qdsega_torch.runs.ppo_run.PPOArgs` (``reward``, ``max_steps``, ``num_envs``, ...):

- :func:`make_model_env`, :func:`make_physics_env`: the training and evaluation envs (a batched
  ``PostureModelEnv``, or ``LeggedRobotEnv`` alone or in a ``ParallelEnv``), with the task features.
- :func:`train_and_evaluate`: one seed trained (collector batches, GAE, clipped PPO updates,
  TensorBoard scalars), continued from a saved state when given one, then its greedy policy
  evaluated by :func:`evaluate_physics` and :func:`evaluate_model`: on the moving target Left /
  Ahead / Right % and the max gain over ``args.episodes`` episodes; on the fixed target the gain
  ``d(0) - d(end)`` of one episode from the start posture (the envs are deterministic there, so
  more episodes would replay it), as Fig. 2's physics replay and the peers measure it.
- :func:`iteration_seed`: the physics envs' seed at the start of an iteration.
"""

from __future__ import annotations

import os
import platform
import socket
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torchrl.collectors import Collector
from torchrl.envs import EnvCreator, ParallelEnv, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from envs import LeggedRobotEnv, PostureModelEnv, TaskConfig
from envs.transitions.models import make_transition_model

from .ppo import (
    capture_rollout, greedy_batch_episodes, greedy_episodes, greedy_gain, make_actor_critic, ppo_epochs,
    restore_rollout, seed_torch, with_task_features,
)

__all__ = ["make_model_env", "make_physics_env", "evaluate_physics", "evaluate_model", "iteration_seed",
           "train_and_evaluate"]


# ============================================================================ envs
def make_model_env(batch: int, model, args, seed: int) -> TransformedEnv:
    env = PostureModelEnv(batch, model=model, target=args.target, reward=args.reward, max_steps=args.max_steps,
                          seed=seed)
    return with_task_features(env, max_steps=args.max_steps)


def _physics_env(target: str, reward: str, max_steps: int) -> LeggedRobotEnv:
    return LeggedRobotEnv(target=target, reward=reward, max_steps=max_steps)


def make_physics_env(args, seed: int, *, parallel: int = 0) -> TransformedEnv:
    if parallel:
        # use_buffers=False: with shared buffers TorchRL's main process spin-polls its workers and
        # takes a core from them (benchmarks/env.py measures both)
        creator = EnvCreator(lambda: _physics_env(args.target, args.reward, args.max_steps))
        env = ParallelEnv(parallel, creator, use_buffers=False, mp_start_method="spawn" if os.name == "nt" else "fork")
    else:
        env = _physics_env(args.target, args.reward, args.max_steps)
    env.set_seed(seed)
    return with_task_features(env, max_steps=args.max_steps)


# ============================================================================ evaluation
def evaluate_physics(actor, args, seed: int) -> dict:
    """The greedy policy in one full-physics robot: ``args.episodes`` episodes one after the other on
    the moving target (:func:`~qdsega_torch.baselines.ppo.greedy_episodes`), one on the fixed target
    (:func:`~qdsega_torch.baselines.ppo.greedy_gain`)."""
    env = make_physics_env(args, seed)
    try:
        if args.target == "fixed":
            return greedy_gain(env, actor, max_steps=args.max_steps)
        return greedy_episodes(env, actor, episodes=args.episodes, max_steps=args.max_steps,
                               hold_steps=TaskConfig().hold_steps)
    finally:
        env.close()


def evaluate_model(actor, model, args, seed: int) -> dict:
    """The greedy policy on the model: ``args.episodes`` robots in one batched env on the moving
    target, one robot on the fixed target (the same measures as :func:`evaluate_physics`)."""
    env = make_model_env(1 if args.target == "fixed" else args.episodes, model, args, seed)
    try:
        if args.target == "fixed":
            return greedy_gain(env, actor, max_steps=args.max_steps)
        return greedy_batch_episodes(env, actor, max_steps=args.max_steps, hold_steps=TaskConfig().hold_steps)
    finally:
        env.close()


# ============================================================================ one seed
def iteration_seed(seed: int, iteration: int) -> int:
    """The physics envs' seed at the start of ``iteration`` (``--env physics`` only)."""
    return seed + 1000 * (iteration + 1)


def train_and_evaluate(args, seed: int, out: Path, *, state: dict | None, save_state: Callable[[dict], None]) -> dict:
    """Train seed ``seed`` in ``out`` (TensorBoard events, ``ppo.pt``) from ``state`` (what an earlier
    ``save_state`` got; ``None``: from the start), handing ``save_state`` the whole training state after
    every iteration, then evaluate the greedy policy. Returns ``{"result": what results.json reports
    for the seed, "run": its timings and counts}``; whatever ``save_state`` raises ends the run (the
    envs, collector and model closed)."""
    t_start = time.perf_counter()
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
        save_state({
            "iteration": iteration, "history": history, "actor": actor.state_dict(), "critic": critic.state_dict(),
            "loss": loss_module.state_dict(), "optim": optim.state_dict(),
            **capture_rollout(None if physics else collector, env_generator=env_generator),
        })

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
        for key in ("gain_units",) if args.target == "fixed" else ("left", "ahead", "right", "max_gain"):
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
