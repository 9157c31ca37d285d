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
import sys

from envs.target_calibration import CALIBRATION_GAITS, calibrate
from envs.task import MOVING_PATHS
from qdsega_torch.evaluation.target_paths import reference_scores, score_candidate_paths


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
        print(json.dumps(score_candidate_paths(log=lambda msg: print(msg, file=sys.stderr, flush=True)), indent=2))
        return
    if args.references:
        scores = reference_scores(args.path, episodes=args.episodes, physics=args.physics, cache_dir=args.cache_dir)
        print(json.dumps(scores, indent=2))
        return
    print(json.dumps(calibrate(args.calibration), indent=2))


if __name__ == "__main__":
    main()
