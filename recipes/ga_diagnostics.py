"""Why the GA does not climb: the measurements behind docs/algorithm.md section 9.

On the quasi-static model (default; ``--model physics`` measures in PyBullet), at the paper's
settings (n = 50, 3,000 trials of 100 steps), the fixed target:

1. *What limits a generation-1 controller*: the greedy trajectory of each experiment's first
   controller: its speed (paper units per step), where it is after 100 steps (ahead / beside the
   target), its heading.
2. *How much of a generation's gain is luck*: the same populations, Q-learning run with
   ``--repeats`` different random streams: the spread of the greedy gain per population.
3. *Does Q-learning use a better gait when the population holds one*: the canonical forward gait
   (straight) put into the populations; the gain and the share of the greedy trial's steps that use
   the gait, with the paper's gamma = 0.7 and with 0.95; and the 3-phase wave ``wave3`` (the fastest
   gait the quasi-static model walks) at gamma = 0.7.
4. *What a GA step does to the greedy controller*: for ``--generations`` generations of the
   paper's GA, how many of the postures the greedy controller used are still in the next
   population, and how often the next generation's controller gains less.

    python recipes/ga_diagnostics.py                 # about a minute on 2 cores (quasi-static)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch

from envs.task import TaskConfig
from envs.transitions.models import make_transition_model
from qdsega_torch.evaluation.ga_diagnostics import ga_steps, luck, trajectories, with_gait
from qdsega_torch.runs.recipe_run import atomic_write_json, parse_dataclass_args


@dataclass
class Args:
    """Options of the diagnostics."""

    model: str = "quasi-static"
    """Transition model: ``quasi-static``, ``physics`` or ``learned``."""
    experiments: int = 8
    """Experiments (populations) per measurement."""
    repeats: int = 6
    """Q-learning random streams per population (measurement 2)."""
    generations: int = 10
    """Generations of the paper's GA (measurement 4)."""
    seed: int = 3
    """Base seed."""
    json: str | None = None
    """Also write the numbers to this JSON file."""


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    torch.set_num_threads(2)
    model = make_transition_model(args.model)
    out = {"model": args.model, "experiments": args.experiments, "seed": args.seed,
           "calibration": TaskConfig().calibration, "unit_m": TaskConfig().unit_m}
    run = {"experiments": args.experiments, "seed": args.seed}
    for name, fn in (("1_trajectories", lambda: trajectories(model, **run)),
                     ("2_luck", lambda: luck(model, **run, repeats=args.repeats)),
                     ("3_gait_gamma_0.7", lambda: with_gait(model, 0.7, **run)),
                     ("3_gait_gamma_0.95", lambda: with_gait(model, 0.95, **run)),
                     ("3_wave3_gamma_0.7", lambda: with_gait(model, 0.7, "wave3", **run)),
                     ("4_ga_steps", lambda: ga_steps(model, **run, generations=args.generations))):
        out[name] = fn()
        print(name, json.dumps(out[name]), flush=True)
    if args.json:
        atomic_write_json(Path(args.json), out)
    model.close()
    return out


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "ga_diagnostics")
