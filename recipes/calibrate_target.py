"""Calibrate the targets: D0 (the fixed target's initial distance, 40 paper units), and what the
reference controllers score on the moving target (how its path was chosen; docs/algorithm.md).

D0 is the head's progress toward a target straight ahead, in full physics from rest
(all-down-front), of a named gait after a number of steps: the calibrations of
``envs.task.CALIBRATIONS``, chosen by ``--calibration``:

- ``fastest-gait`` (the default task): ``envs.gaits.fastest_cycle()`` after 100 steps, the allotted
  time, so 40 units are the most a controller is known to gain in it (the paper: "the maximum gain
  of the problem was 40 during the allotted time");
- ``canonical-80`` (the moving target's task): the canonical forward gait after
  80 of 100 steps.

Prints the value, which ``TaskConfig.for_calibration(NAME).target_distance_m`` holds (rounded to
0.1 mm; ``canonical-80`` to the millimetre; ``"matches_task_config"`` says whether it does).

With ``--references``, prints instead the Left / Ahead / Right shares and max gain of the reference
controllers (``qdsega_torch.evaluation.references``) on the moving target ``--path`` (``sweep``, the default,
or ``arc``), on the posture-transition model and, with ``--physics``, in PyBullet.

    python recipes/calibrate_target.py
    python recipes/calibrate_target.py --calibration canonical-80
    python recipes/calibrate_target.py --references --episodes 4 --physics --cache-dir .cache/transitions
    python recipes/calibrate_target.py --paths      # the moving target's candidate paths (docs/algorithm.md)
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from envs.gaits import gait_sequence
from envs.robot import LeggedRobot, RobotConfig
from envs.task import MOVING_PATHS, TaskConfig


CALIBRATION_GAITS = {"fastest-gait": ("fastest", 100), "canonical-80": ("forward", 80)}
"""Each calibration's (gait of ``envs.gaits.GAITS``, steps): D0 is that gait's head progress after them."""
DIGITS = 4
"""Decimals of the printed D0 (m), as ``envs.task.CALIBRATIONS`` holds it."""


def head_progress(steps: int = 100, config: RobotConfig | None = None, gait: str = "forward") -> list[float]:
    """Head x (m, along the start heading) after each step of the named gait."""
    config = config or RobotConfig()
    robot = LeggedRobot(config)
    robot.reset(np.zeros(12, dtype=np.int64))
    x0, _, _ = robot.pose()
    heads = []
    for genes in gait_sequence(gait, steps).tolist():
        robot.step_posture(genes)
        x, _, yaw = robot.pose()
        heads.append(x - x0 + config.head_offset * (math.cos(yaw) - 1.0))
    robot.close()
    return heads


def reference_scores(path: str, *, episodes: int, physics: bool, cache_dir: str | None) -> dict:
    """``{controller: {"model": shares and max gain, "physics": ...}}`` on the moving target ``path``."""
    from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel
    from qdsega_torch.evaluation.references import evaluate_references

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
    parser.add_argument("--calibration", default="fastest-gait", choices=tuple(CALIBRATION_GAITS),
                        help="which D0 to measure (envs.task.CALIBRATIONS)")
    parser.add_argument("--references", action="store_true", help="score the reference controllers instead")
    parser.add_argument("--paths", action="store_true",
                        help="score the moving target's candidate paths (qdsega_torch.evaluation.target_paths: "
                             "stationary, straight and oracle in full physics, ~6 min) and print the chosen one")
    parser.add_argument("--path", default="sweep", choices=MOVING_PATHS, help="the moving target's path")
    parser.add_argument("--episodes", type=int, default=4, help="episodes per controller (sides alternate)")
    parser.add_argument("--physics", action="store_true", help="also in PyBullet (~2 s per episode)")
    parser.add_argument("--cache-dir", default=None, help="persistent transition cache")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.paths:
        print(json.dumps(score_candidate_paths(), indent=2))
        return
    if args.references:
        scores = reference_scores(args.path, episodes=args.episodes, physics=args.physics, cache_dir=args.cache_dir)
        print(json.dumps(scores, indent=2))
        return
    print(json.dumps(calibrate(args.calibration), indent=2))


def score_candidate_paths() -> dict:
    """The references' physics (and quasi-static model) scores on every path of ``target_paths.path_grid()``
    and the path the criteria choose (docs/algorithm.md section 0)."""
    from envs import LeggedRobotEnv, PostureModelEnv
    from envs.transitions.quasi_static import QuasiStaticModel
    from qdsega_torch.evaluation.target_paths import choose_path, path_grid, score_paths

    quasi = QuasiStaticModel()

    def model_factory(task):
        return lambda batch, start: PostureModelEnv(batch, model=quasi, target="moving", reward="adjusted",
                                                    start_posture=start.tolist(), task_config=task)

    rows = score_paths(path_grid(), physics_env_factory=lambda task: LeggedRobotEnv(
        target="moving", reward="adjusted", task_config=task), model_env_factory=model_factory,
        log=lambda msg: print(msg, file=sys.stderr, flush=True))
    return {"model": "quasi-static", "rows": rows, "chosen": choose_path(rows)}


def calibrate(name: str) -> dict:
    """The named calibration measured: D0 (m), its unit, and whether ``envs.task.CALIBRATIONS`` holds it."""
    gait, steps = CALIBRATION_GAITS[name]
    heads = head_progress(100, gait=gait)
    d0 = round(heads[steps - 1], DIGITS)
    return {"calibration": name, "gait": gait, "steps": steps, "target_distance_m": d0,
            "unit_m": round(d0 / 40, DIGITS + 2), "head_progress_100_steps_m": round(heads[-1], DIGITS),
            # within 0.5 mm: canonical-80 was stored to the millimetre (0.435 m), fastest-gait to 0.1 mm
            "matches_task_config": abs(d0 - TaskConfig.for_calibration(name).target_distance_m) <= 5e-4}

if __name__ == "__main__":
    main()
