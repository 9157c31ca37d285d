"""What the fixed-target task's calibration does to QDSEGA: target distance D0 x reward unit.

The unit and D0 are [ours] (the paper defines only "the maximum gain of the problem was 40 during
the allotted time"), so before choosing them this recipe measures them: QDSEGA at the paper's
settings on the quasi-static model (``envs.QuasiStaticModel``, a labelled kinematic model; not
physics), each cell of the grid below with both crossovers, experiment b of every run starting from
the same population and seed (common random numbers). Cells
(``qdsega_torch.stats.task_sensitivity.CELLS``):

    D0 \\ unit              10.875 mm (canonical-80)     D0 / 40
    0.435 m (canonical-80)  canonical-80                 (the same cell)
    1.4851 m (fastest-gait) fastest-D0,old-unit          fastest-gait (the default)  [+ keep-start]
    2.0 m (out of reach)    far,old-unit                 far,own-unit

Every gain is reported in the default's units (``TaskConfig().unit_m``: 40 = what the fastest gait
walks in 100 physics steps), whatever unit the cell learned in, so the cells compare in metres.
Per cell and crossover: the mean greedy gain at generations 1 / 10 / 50 / 100 (95% t-intervals),
the mean over the last 10 generations, fresh Q-learning on the final population minus on the
initial one (``qdsega.relearn_gain``, paired by experiment), and the neighboring-minus-conventional
difference of the last-10-generation gain with a paired permutation test.

    python recipes/task_sensitivity.py --preset smoke     # seconds
    python recipes/task_sensitivity.py                    # 16 experiments x 100 generations a run (~15 min here)
    python recipes/task_sensitivity.py --resume runs/task_sensitivity-<stamp>

Outputs in ``--out``: ``results.json``, ``results.md`` (the table), ``config.json``,
``options.json``, ``checkpoint.pt`` (after every generation) and TensorBoard runs under ``tb/``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import torch

from envs.transitions.models import make_transition_model
from qdsega_torch.runs.checkpoint import save_checkpoint
from qdsega_torch.runs.training_loop import run_generations
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.runs.options import preset_values
from qdsega_torch.runs.run_args import StudyArgs
from qdsega_torch.runs.study_config import SensitivityConfig
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig, relearn_gain
from qdsega_torch.learning.qlearning import QLearningConfig
from qdsega_torch.runs.recipe_run import (
    Interrupted, atomic_write_json, handle_signals, host_info, open_checkpointed_run, parse_dataclass_args, progress_bar,
    resume_command,
)
from qdsega_torch.stats.task_sensitivity import CELLS, CROSSOVERS, cell_task, format_table, summarize_cell

PRESETS = {
    "smoke": dict(experiments=2, generations=3, population=8, trials=100),
    "default": dict(experiments=16, generations=100, population=50, trials=3000),
}
RELEARN_REPEATS = 4
"""Fresh Q-learning runs per population for the relearned gains (``qdsega.relearn_gain``)."""


@dataclass
class Args(StudyArgs):
    """Options of the task-sensitivity study (``None`` = the preset's value): the sizes, seed and output
    folder every study has (:class:`~qdsega_torch.runs.run_args.StudyArgs`), and the cells."""

    preset: str = "default"
    """``smoke`` (tests) or ``default`` (16 experiments x 100 generations per cell and crossover)."""
    seed: int = 17
    """Base seed (experiment b of every run shares it)."""
    cells: list[str] = field(default_factory=lambda: list(CELLS))
    """Cells to run (names of ``CELLS``)."""


def effective_config(args: Args) -> SensitivityConfig:
    """What the run computes (validated; typed until the run writes it, :class:`SensitivityConfig`)."""
    values = preset_values(args, PRESETS)
    unknown = [c for c in args.cells if c not in CELLS]
    if unknown or not args.cells:
        raise ValueError(f"--cells {' '.join(unknown) or '(none)'} unknown; choose from {', '.join(CELLS)}")
    runs = {}
    for cell in args.cells:
        for method, crossover in CROSSOVERS.items():
            ga = GAConfig(population_size=values["population"], crossover=crossover,
                          keep_start=CELLS[cell].get("keep_start", False))
            cfg = QDSEGAConfig(ga=ga, qlearning=QLearningConfig(trials=values["trials"]), target="fixed",
                               reward="progress", generations=values["generations"])
            runs[f"{cell}/{method}"] = cfg.validate()
    return SensitivityConfig(preset=args.preset, **values, seed=args.seed,
                             tasks={cell: cell_task(cell) for cell in args.cells}, qdsega=runs)


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    config = effective_config(args)
    out, ckpt, fp, state = open_checkpointed_run(args, config.to_dict(), default_prefix="runs/task_sensitivity",
                                                 fresh_state={"configs": {}, "relearn": {}})
    model = make_transition_model(config.model)
    report = config.report_unit_m
    t0 = time.time()
    with handle_signals() as stop, progress_bar(len(config.qdsega) * config.generations) as bar:
        def save():
            save_checkpoint(ckpt, state, config_fingerprint=fp)
            stop.check()

        bar.update(sum(len(c["history"]) for c in state["configs"].values()))
        try:
            for run, cfg in config.qdsega.items():
                cell = run.split("/")[0]
                task = config.tasks[cell]
                progress = state["configs"].setdefault(run, {"history": [], "qdsega": None})
                if len(progress["history"]) < config.generations:
                    runner = QDSEGA(cfg, model, experiments=config.experiments, seed=config.seed, task_config=task)
                    if progress["qdsega"] is not None:
                        runner.load_state_dict(progress["qdsega"])
                    run_generations(runner, name=run, progress=progress, writer_dir=out / "tb" / run, bar=bar,
                                    save=save)
                for name in (f"{cell}/initial", run):  # fresh Q-learning: initial (once a cell) and final
                    if name in state["relearn"]:
                        continue
                    bar.set_description(f"relearn {name}")
                    if name.endswith("/initial"):
                        population = QDSEGA(cfg, model, experiments=config.experiments, seed=config.seed).population
                    else:
                        population = progress["qdsega"]["population"]
                    gains = relearn_gain(population, model, cfg, seed=config.seed, repeats=RELEARN_REPEATS,
                                         task_config=task)
                    state["relearn"][name] = (gains * (task.unit_m / report)).tolist()
                    save()
        except Interrupted as exc:
            print(f"\n{exc}: stopped; the last checkpoint is {ckpt}.\nResume with: {resume_command(__file__, out)}",
                  file=sys.stderr)
            raise SystemExit(130)

    cells = {}
    for cell, task in config.tasks.items():
        scale = task.unit_m / report  # cell units -> report units
        gains = {m: torch.tensor([h["gain"] for h in state["configs"][f"{cell}/{m}"]["history"]],
                                 dtype=torch.float64) * scale for m in CROSSOVERS}
        relearn = {"initial": state["relearn"][f"{cell}/initial"],
                   **{m: state["relearn"][f"{cell}/{m}"] for m in CROSSOVERS}}
        cells[cell] = summarize_cell(gains, relearn, config.seed)
    written = config.to_dict()  # the table reads what results.json records, as docs/algorithm.md's fragment does
    table = format_table(written, cells)
    results = {"config": written, "model": config.model, "report_unit_m": report, "cells": cells,
               "table": table, "run": {"elapsed_s": round(time.time() - t0, 1), "host": host_info()}}
    atomic_write_json(out / "results.json", results)
    (out / "results.md").write_text(
        f"# Task sensitivity ({config.model} model, {config.experiments} experiments x {config.generations} "
        f"generations, n = {config.population}, {config.trials} trials, seed {config.seed})\n\n"
        f"Gains in units of {1000 * report:.3f} mm (40 = the fastest gait's 100 physics steps), whatever unit the "
        f"cell learned in. Mean [95% t-interval over experiments]. 'Relearned': fresh Q-learning "
        f"({RELEARN_REPEATS} runs) on the final population minus on the initial one, paired by experiment "
        f"(permutation p). The last column: the neighboring crossover's last-10-generation gain minus the "
        f"conventional one's, paired by experiment (common random numbers).\n\n{table}\n")
    print(table)
    print(f"results: {out / 'results.json'} ({config.model} model)")
    return results


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "task_sensitivity")
