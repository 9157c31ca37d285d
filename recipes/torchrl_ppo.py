"""PPO on the moving-target task (or, with ``--target fixed``, Fig. 2's fixed target) with TorchRL's own
PPO: the baseline's entry point.

The policy picks the next posture: 12 independent 4-way categoricals (one per leg), so an action is
12 int64 genes, exactly the envs' ``MultiCategorical`` action. It sees a flat float vector built by
a small TorchRL transform (:class:`qdsega_torch.baselines.ppo.TaskFeatures`): the posture one-hot (48), the target
distance / 40, sin / cos of the target bearing and the step index / max_steps; the networks, the
greedy evaluation and the exact-resume state come from :mod:`qdsega_torch.baselines.ppo`, the envs, the
training loop and the evaluation from :mod:`qdsega_torch.baselines.ppo_training`, the options and the
checkpointed seed from :mod:`qdsega_torch.runs.ppo_run`. Training uses ``ClipPPOLoss``,
``GAE`` and ``torchrl.collectors.Collector`` on either

- ``--env model`` (default): a batched ``PostureModelEnv``: B robots on the ``--model``
  transition model (``physics``: pairs not measured yet are measured in PyBullet on demand and
  cached, on disk with ``--cache-dir``, so reruns only look them up; ``quasi-static``: tensor
  math; ``learned``: the shipped network fitted to measured pairs), or
- ``--env physics``: a ``ParallelEnv`` of full-physics ``LeggedRobotEnv``.

After training, the greedy (mode) policy is evaluated in full physics and on the model: on the moving
target for ``--episodes`` episodes with :mod:`qdsega_torch.evaluation.measures` (Left / Ahead / Right %
after the target starts moving, and the max gain), as in the QDSEGA recipe; on the fixed target by
the gain of one episode from the start posture (paper units; 40 = the fastest gait), as Fig. 2's
physics replay of QDSEGA's controllers.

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
    .venv/bin/python recipes/torchrl_ppo.py --target fixed --env physics --num-envs 2 --total-frames 20000 --seeds 4
    .venv/bin/python recipes/torchrl_ppo.py --resume runs/torchrl_ppo-...       # continue a stopped run
    .venv/bin/python recipes/torchrl_ppo.py --preset smoke --seeds 4 --backend ray
    .venv/bin/tensorboard --logdir runs
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
import time
from pathlib import Path

from envs.task import default_task
from qdsega_torch.baselines.ppo import mean_of
from qdsega_torch.runs.checkpoint import fingerprint, load_checkpoint, save_checkpoint
from qdsega_torch.runs.ppo_run import PPOArgs, RUN_ONLY, effective_config, seed_dir, train_seed, train_seed_task
from qdsega_torch.runs.ppo_run import parse_args as parse_ppo_args
from qdsega_torch.runs.recipe_run import (
    Interrupted, atomic_write_json, handle_signals, prepare_out_dir, resume_command, save_options,
)

REPO = Path(__file__).resolve().parents[1]
Args = PPOArgs
"""The options (``qdsega_torch.runs.ppo_run.PPOArgs``; presets ``ppo_run.PRESETS``)."""


def parse_args(argv=None) -> Args:
    """The options, validated (:func:`qdsega_torch.runs.ppo_run.parse_args`)."""
    return parse_ppo_args(argv, description=__doc__.split("\n\n")[0])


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
        paths = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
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
    task = {"task_config": dataclasses.asdict(default_task(args.target))}  # the target's path, beside the config
    if args.seeds == 1:
        (only,) = done.values()
        only["run"]["seconds"]["total"] = round(time.perf_counter() - t_start, 2)
        results = {"preset": args.preset, "config": config, **task, **only["result"], "run": {**run, **only["run"]}}
    else:
        per_seed = {str(s): done[s]["result"] for s in seeds}
        results = {"preset": args.preset, "config": config, **task, "seeds": per_seed,
                   "mean": mean_of(list(per_seed.values())),
                   "run": {**run, "seconds_total": round(time.perf_counter() - t_start, 2),
                           "seeds": {str(s): done[s]["run"] for s in seeds}}}
    atomic_write_json(out / "results.json", results)

    rows = [(str(s), done[s]["result"]) for s in seeds] + ([("mean", results["mean"])] if args.seeds > 1 else [])
    print(f"\nPPO ({args.preset}, {args.target} target, env={args.env}, model={args.model}, reward={args.reward}, "
          f"seeds={seeds}): {sum(done[s]['result']['env_steps'] for s in seeds)} env steps, "
          f"{time.perf_counter() - t_start:.1f} s")
    fixed = args.target == "fixed"
    print(f"{'greedy policy':<20}{'seed':>6}" + (f"{'gain':>10}{'steps':>8}" if fixed else
          f"{'left %':>8}{'ahead %':>9}{'right %':>9}{'max gain':>10}{'± std':>8}{'episodes':>10}"))
    for label, r in rows:
        for name in ("physics", "model"):
            s = r[name]
            shown = "physics" if name == "physics" else f"{args.model} model"
            print(f"{shown:<20}{label:>6}" + (f"{s['gain_units']:>10.2f}{s['steps']:>8.0f}" if fixed else
                  f"{s['left']:>8.1f}{s['ahead']:>9.1f}{s['right']:>9.1f}{s['max_gain']:>10.2f}"
                  f"{s['max_gain_std']:>8.2f}{s['episodes']:>10.0f}"))
    print(f"results: {out / 'results.json'}")
    return results


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "torchrl_ppo.py")
