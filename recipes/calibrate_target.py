"""Calibrate the targets: D0 (the fixed target's initial distance, 40 paper units), and what the
reference controllers score on the moving target (how its path was chosen; docs/algorithm.md).

D0 is chosen so that the canonical forward gait, in full physics from rest, brings the
robot's head D0 closer to a target straight ahead in ``--steps`` (default 80) of 100 steps.
That keeps the paper's reward constants (50, 100, 200, -100) and its Boltzmann temperature
on the scale they were written for. Prints the value to put in ``TaskConfig.target_distance_m``.

With ``--references``, prints instead the Left / Ahead / Right shares and max gain of the reference
controllers (``qdsega_torch.references``) on the moving target ``--path`` (``sweep``, the default,
or ``arc``, the earlier one), on the posture-transition model and, with ``--physics``, in PyBullet.

    python recipes/calibrate_target.py
    python recipes/calibrate_target.py --references --episodes 4 --physics --cache-dir .cache/transitions
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from envs.gaits import gait_sequence  # noqa: E402
from envs.robot import LeggedRobot, RobotConfig  # noqa: E402
from envs.task import MOVING_PATHS, TaskConfig  # noqa: E402


def head_progress(steps: int = 100, config: RobotConfig | None = None) -> list[float]:
    """Head x (m, along the start heading) after each step of the forward gait."""
    config = config or RobotConfig()
    robot = LeggedRobot(config)
    robot.reset(np.zeros(12, dtype=np.int64))
    x0, _, _ = robot.pose()
    heads = []
    for genes in gait_sequence("forward", steps).tolist():
        robot.step_posture(genes)
        x, _, yaw = robot.pose()
        heads.append(x - x0 + config.head_offset * (math.cos(yaw) - 1.0))
    robot.close()
    return heads


def reference_scores(path: str, *, episodes: int, physics: bool, cache_dir: str | None) -> dict:
    """``{controller: {"model": shares and max gain, "physics": ...}}`` on the moving target ``path``."""
    from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel
    from qdsega_torch.references import evaluate_references

    task = TaskConfig.for_moving_path(path)
    model = PostureTransitionModel(workers=1, cache_dir=cache_dir)

    def model_env(batch, start_genes):
        return PostureModelEnv(batch, model=model, target="moving", reward="adjusted",
                               start_posture=start_genes.tolist(), task_config=task)

    env = LeggedRobotEnv(target="moving", reward="adjusted", task_config=task) if physics else None
    try:
        summaries = evaluate_references(physics_env=env, model_env_factory=model_env, episodes=episodes,
                                        hold_steps=task.hold_steps)
    finally:
        if env is not None:
            env.close()
        model.close()
    keys = ("left", "ahead", "right", "max_gain", "max_gain_min", "max_gain_max")
    out = {}
    for name, s in summaries.items():
        out[name] = {"model": {k: s["model"][k] for k in keys}}
        if physics:
            out[name]["physics"] = {k: s[k] for k in keys}
    return {"path": path, "task": {k: getattr(task, k) for k in ("hold_steps", "target_speed", "sweep_deg")},
            "episodes": episodes, "references": out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=80, help="steps the gait should need to close D0")
    parser.add_argument("--references", action="store_true", help="score the reference controllers instead")
    parser.add_argument("--path", default="sweep", choices=MOVING_PATHS, help="the moving target's path")
    parser.add_argument("--episodes", type=int, default=4, help="episodes per controller (sides alternate)")
    parser.add_argument("--physics", action="store_true", help="also in PyBullet (~2 s per episode)")
    parser.add_argument("--cache-dir", default=None, help="persistent transition cache")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.references:
        scores = reference_scores(args.path, episodes=args.episodes, physics=args.physics, cache_dir=args.cache_dir)
        print(json.dumps(scores, indent=2))
        return
    heads = head_progress(100)
    d0 = heads[args.steps - 1]
    print(json.dumps({"target_distance_m": round(d0, 4), "head_progress_100_steps_m": round(heads[-1], 4),
                      "unit_m": round(d0 / 40, 5)}, indent=2))


if __name__ == "__main__":
    main()
