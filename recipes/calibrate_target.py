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
    python recipes/calibrate_target.py --posture-optimum --json /tmp/optimum.json
    python recipes/calibrate_target.py --posture-optimum --sweep-deg 60 --json /tmp/optimum-60.json

With ``--posture-optimum``, searches the posture-only optimum [ours] of each side in full physics on the
current default moving target, or on a candidate path (``--target-speed``, ``--sweep-deg``: the default
path's other settings kept) (``qdsega_torch.evaluation.references.posture_only_optimum``: spin ``k``
steps toward the target's side for ``k`` in ``--ks``, then the fastest gait, and spin k, walk j, spin
k2, walk for ``j`` in ``--walks``, ``k2`` in ``--k2s``; ``--walks '' --k2s ''``: one spin only), scores the stationary, straight and oracle controllers on
the same episodes (``--episodes`` per side, default 1, start yaws within ``--yaw-deg``, default 0), and
prints the path criteria's verdicts (``target_paths.path_criteria``, docs/algorithm.md section 0) with
every candidate's scores as JSON (also to ``--json PATH``). About 2 (candidates + 3) physics episodes
(the default space: 90 candidates a side, ~190 episodes, ~3.5 min on 2 cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from envs.searches.target_calibration import CALIBRATION_GAITS, calibrate
from envs.task import MOVING_PATHS, TaskConfig
from qdsega_torch.evaluation.references import POSTURE_OPTIMUM_K2S, POSTURE_OPTIMUM_KS, POSTURE_OPTIMUM_WALKS
from qdsega_torch.evaluation.target_paths import posture_optimum_report, reference_scores, score_candidate_paths


def step_list(name: str, minimum: int):
    """An argparse type: comma-separated ints >= ``minimum`` (``""``: none)."""
    def parse(text: str) -> tuple[int, ...]:
        try:
            values = tuple(int(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated ints >= {minimum}, got {text!r}") from None
        if any(v < minimum for v in values):
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated ints >= {minimum}, got {text!r}")
        return values
    return parse


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calibration", default="fastest-gait", choices=tuple(CALIBRATION_GAITS),
                        help="which D0 to measure (envs.task.CALIBRATIONS)")
    parser.add_argument("--references", action="store_true", help="score the reference controllers instead")
    parser.add_argument("--paths", action="store_true",
                        help="score the moving target's candidate paths (qdsega_torch.evaluation.target_paths: "
                             "stationary, straight and oracle in full physics, ~6 min) and print the chosen one")
    parser.add_argument("--path", default="sweep", choices=MOVING_PATHS, help="the moving target's path")
    parser.add_argument("--posture-optimum", action="store_true",
                        help="search the posture-only optimum of each side in full physics on the default moving "
                             "target and print the path criteria's verdicts (~2 (candidates + 3) physics episodes)")
    parser.add_argument("--ks", type=step_list("--ks", 0), default=POSTURE_OPTIMUM_KS,
                        help="--posture-optimum: the spin lengths k (steps), comma-separated (default "
                             f"{','.join(map(str, POSTURE_OPTIMUM_KS))})")
    parser.add_argument("--walks", type=step_list("--walks", 1), default=POSTURE_OPTIMUM_WALKS,
                        help="--posture-optimum: walk lengths j between two spins (with --k2s; '' for none; default "
                             f"{','.join(map(str, POSTURE_OPTIMUM_WALKS))})")
    parser.add_argument("--k2s", type=step_list("--k2s", 1), default=POSTURE_OPTIMUM_K2S,
                        help="--posture-optimum: second spin lengths k2 (with --walks; '' for none; default "
                             f"{','.join(map(str, POSTURE_OPTIMUM_K2S))})")
    parser.add_argument("--yaw-deg", type=float, default=0.0,
                        help="--posture-optimum: start yaws uniform within +/- this (deg; default 0)")
    parser.add_argument("--seed", type=int, default=0, help="--posture-optimum: the episodes' seed")
    parser.add_argument("--target-speed", type=float, default=None,
                        help="--posture-optimum: the candidate path's target speed (units a step; default: the "
                             f"default path's, {TaskConfig().target_speed:g})")
    parser.add_argument("--sweep-deg", type=float, default=None,
                        help="--posture-optimum: the candidate path's sweep about the head's start (deg; default: "
                             f"the default path's, {TaskConfig().sweep_deg:g})")
    parser.add_argument("--json", default=None, metavar="PATH", help="--posture-optimum: also write the JSON here")
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes per controller (sides alternate; default 4), or per side with "
                             "--posture-optimum (default 1)")
    parser.add_argument("--physics", action="store_true", help="also in PyBullet (~2 s per episode)")
    parser.add_argument("--cache-dir", default=None, help="persistent transition cache")
    args = parser.parse_args()
    if args.episodes is None:
        args.episodes = 1 if args.posture_optimum else 4
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if sum((args.paths, args.references, args.posture_optimum)) > 1:
        parser.error("choose one of --paths, --references, --posture-optimum")
    path = {k: v for k, v in (("target_speed", args.target_speed), ("sweep_deg", args.sweep_deg)) if v is not None}
    if path and not args.posture_optimum:
        parser.error("--target-speed and --sweep-deg choose the path of --posture-optimum")
    task = dataclasses.replace(TaskConfig(), **path)
    try:  # the task's own checks, naming the field
        task.validate()
    except ValueError as exc:
        parser.error(str(exc))
    if args.posture_optimum:
        if not args.ks:
            parser.error("--ks must give at least one spin length")
        if bool(args.walks) != bool(args.k2s):
            parser.error("--walks and --k2s go together: give both or neither")
        report = posture_optimum_report(task=task, ks=args.ks, walks=args.walks,
                                        k2s=args.k2s, episodes=args.episodes,
                                        seed=args.seed, yaw_deg=args.yaw_deg,
                                        log=lambda msg: print(msg, file=sys.stderr, flush=True))
        text = json.dumps(report, indent=2)
        if args.json:
            with open(args.json, "w") as f:
                f.write(text + "\n")
        print(text)
        return
    if args.paths:
        print(json.dumps(score_candidate_paths(log=lambda msg: print(msg, file=sys.stderr, flush=True)), indent=2))
        return
    if args.references:
        scores = reference_scores(args.path, episodes=args.episodes, physics=args.physics, cache_dir=args.cache_dir)
        print(json.dumps(scores, indent=2))
        return
    print(json.dumps(calibrate(args.calibration), indent=2))


if __name__ == "__main__":
    main()
