"""Does the GA climb? QDSEGA variants on the fixed target, where the paper leaves the GA to us.

Every variant keeps the paper's parameters (n = 50, 3,000 trials of 100 steps, alpha = gamma = 0.7,
the temperature schedule, Pc = 0.5, Pm = 0.2, k_sim = 4, k_f = 200, p = 0.1, w) and changes one
[ours] element: selection, elitism, what replaces duplicates, whether the greedy controller's
postures survive, whether the Q-table is kept. Experiment b of every variant starts from the same
population and seed (common random numbers). The default model is the quasi-static one
(`envs.QuasiStaticModel`: a generation costs a fraction of a second, so 200 generations fit);
``--model physics`` measures every pair in PyBullet (hours).

Reports, per variant: the mean greedy gain at generations 10 / 50 / 200 (95% t-intervals over
experiments), the mean over the last 10 generations, the generation at which the mean gain first
exceeds 38, how many experiments ever exceed 38, and a paired permutation test of each variant's
last-10-generation mean gain against the paper's GA (``paper-ga``).

    python recipes/ga_ablation.py --preset smoke        # seconds
    python recipes/ga_ablation.py                       # default: 8 experiments x 100 generations
    python recipes/ga_ablation.py --generations 200 --variants paper-ga keep-path
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, field
from typing import ClassVar

import torch

from envs.transitions.models import TRANSITION_MODELS, make_transition_model
from envs.task import TaskConfig
from qdsega_torch.runs.checkpoint import save_checkpoint
from qdsega_torch.runs.training_loop import run_generations
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.paper import THRESHOLD
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig, relearn_gain
from qdsega_torch.runs.options import preset_values
from qdsega_torch.runs.run_args import DEFAULT_CACHE_DIR, StudyArgs
from qdsega_torch.runs.study_config import AblationConfig
from qdsega_torch.learning.qlearning import QLearningConfig
from qdsega_torch.runs.recipe_run import (
    Interrupted, atomic_write_json, handle_signals, host_info, open_checkpointed_run, parse_dataclass_args, progress_bar,
    resume_command,
)
from qdsega_torch.stats.ga_ablation import format_table, summarize


VARIANTS: dict[str, dict] = {
    "paper-ga": {},                                        # today's defaults: 2 elites, tournaments of 2
    "no-variation": {"pc": 0.0, "pm": 0.0},                # control: only selection and duplicates act
    "fresh-q": {"fresh_q_table": True},                    # no Q-values carried over
    "roulette": {"selection": "roulette"},
    "elites-25": {"elites": 25},
    "keep-path": {"keep_greedy_path": True},               # the greedy controller's postures survive
    "keep-start": {"keep_start": True},                    # the start individual survives
    "mutate-dups": {"duplicates": "mutate"},               # duplicates become one-gene neighbours
    "keep-path+mutate-dups": {"keep_greedy_path": True, "duplicates": "mutate"},
    "best-controller": {"survival": "best-controller"},   # go back to the best (population, Q-table)
    "best-controller+keep-path+mutate-dups": {"survival": "best-controller", "keep_greedy_path": True,
                                              "duplicates": "mutate"},
}
"""Each variant's changes to :class:`GAConfig` (``survival``: to :class:`QDSEGAConfig`); all [ours],
the paper's parameters never change."""
PRESETS = {
    "smoke": dict(experiments=2, generations=3, population=8, trials=100),
    "default": dict(experiments=8, generations=100, population=50, trials=3000),
    "paper": dict(experiments=100, generations=200, population=50, trials=3000),
}
RELEARN_REPEATS = 4
"""Fresh Q-learning runs per population when measuring what the initial and final populations are
worth apart from one Q-learning run's luck (``qdsega.relearn_gain``)."""


@dataclass
class Args(StudyArgs):
    """Options of the GA ablation (``None`` = the preset's value): the sizes, seed and output folder
    every study has (:class:`~qdsega_torch.runs.run_args.StudyArgs`), and these."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = ("cache_dir",)
    """Where and how the run is done, not what it computes: these may change on ``--resume``."""

    preset: str = "default"
    """``smoke`` (tests), ``default`` (8 experiments x 100 generations) or ``paper`` (100 x 200)."""
    seed: int = 3
    """Base seed (experiment b of every variant shares it)."""
    variants: list[str] = field(default_factory=lambda: list(VARIANTS))
    """Variants to run (names of ``VARIANTS``)."""
    crossover: str = "uniform"
    """``uniform`` (conventional) or ``neighboring`` (proposed)."""
    model: str = "quasi-static"
    """Transition model for learning: ``quasi-static``, ``physics`` or ``learned``."""
    cache_dir: str | None = DEFAULT_CACHE_DIR
    """Persistent transition cache for ``--model physics`` ('' to disable)."""


def effective_config(args: Args) -> AblationConfig:
    """What the run computes (validated; typed until the run writes it, :class:`AblationConfig`)."""
    values = preset_values(args, PRESETS)
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown or not args.variants:
        raise ValueError(f"--variants {' '.join(unknown) or '(none)'} unknown; choose from {', '.join(VARIANTS)}")
    if args.model not in TRANSITION_MODELS:
        raise ValueError(f"--model {args.model!r} is unknown; choose one of {', '.join(TRANSITION_MODELS)}")
    qdsega = {}
    for name in args.variants:
        changes = dict(VARIANTS[name])
        survival = changes.pop("survival", "generational")
        ga = GAConfig(population_size=values["population"], crossover=args.crossover, **changes)
        if ga.elites >= values["population"]:
            ga = dataclasses.replace(ga, elites=values["population"] // 2)
        cfg = QDSEGAConfig(ga=ga, qlearning=QLearningConfig(trials=values["trials"]), target="fixed",
                           reward="progress", generations=values["generations"], survival=survival)
        qdsega[name] = cfg.validate()
    return AblationConfig(preset=args.preset, **values, seed=args.seed, model=args.model, crossover=args.crossover,
                          threshold=THRESHOLD, qdsega=qdsega, task=TaskConfig())


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    config = effective_config(args)
    out, ckpt, fp, state = open_checkpointed_run(args, config.to_dict(), default_prefix="runs/ga_ablation",
                                                 fresh_state={"configs": {}})
    model = make_transition_model(config.model, cache_dir=args.cache_dir or None)
    t0 = time.time()
    with handle_signals() as stop, progress_bar(len(config.variants) * config.generations) as bar:
        def save():
            save_checkpoint(ckpt, state, config_fingerprint=fp)
            stop.check()

        bar.update(sum(len(c["history"]) for c in state["configs"].values()))
        try:
            for name, cfg in config.qdsega.items():
                progress = state["configs"].setdefault(name, {"history": [], "qdsega": None})
                if len(progress["history"]) >= config.generations:
                    continue
                runner = QDSEGA(cfg, model, experiments=config.experiments, seed=config.seed)
                if progress["qdsega"] is not None:
                    runner.load_state_dict(progress["qdsega"])
                run_generations(runner, name=name, progress=progress, writer_dir=out / "tb" / name, bar=bar, save=save)
            # what the populations are worth: fresh Q-learning on the initial (shared by all
            # variants: common random numbers) and on each variant's final population
            relearn = state.setdefault("relearn", {})
            for name in ["initial", *config.variants]:
                if name in relearn:
                    continue
                bar.set_description(f"relearn {name}")
                cfg = config.qdsega[config.variants[0] if name == "initial" else name]
                if name == "initial":
                    population = QDSEGA(cfg, model, experiments=config.experiments, seed=config.seed).population
                else:
                    population = state["configs"][name]["qdsega"]["population"]
                relearn[name] = relearn_gain(population, model, cfg, seed=config.seed,
                                             repeats=RELEARN_REPEATS).tolist()
                save()
        except Interrupted as exc:
            model.close()
            print(f"\n{exc}: stopped; the last checkpoint is {ckpt}.\nResume with: {resume_command(__file__, out)}",
                  file=sys.stderr)
            raise SystemExit(130)
    model.close()

    gains = {name: torch.tensor([h["gain"] for h in state["configs"][name]["history"]], dtype=torch.float64)
             for name in config.variants}
    reference = gains.get("paper-ga")
    variants = {}
    for name, g in gains.items():
        proposals = torch.tensor([h["proposal_gain"] for h in state["configs"][name]["history"]], dtype=torch.float64)
        variants[name] = summarize(g, None if name == "paper-ga" else reference, config.seed, proposals=proposals,
                                   relearn_final=state["relearn"][name], relearn_initial=state["relearn"]["initial"])
    table = format_table(variants, generations=config.generations, experiments=config.experiments)
    results = {"config": config.to_dict(), "model": config.model, "variants": variants, "table": table,
               "run": {"elapsed_s": round(time.time() - t0, 1), "host": host_info()}}
    atomic_write_json(out / "results.json", results)
    (out / "results.md").write_text(
        f"# GA ablation ({config.model} model, {config.crossover} crossover, {config.experiments} experiments"
        f" x {config.generations} generations, n = {config.population}, {config.trials} trials)\n\n"
        f"Mean greedy gain [95% t-interval over experiments] of the controller each experiment holds; the paired "
        f"test compares each variant's mean gain over the last 10 generations with paper-ga's, experiment by "
        f"experiment (common random numbers). 'New controllers': the gain of the controllers learned in those "
        f"generations (with survival=best-controller a worse one is rejected, so the held gain is the running "
        f"best). 'Relearned': fresh Q-learning ({RELEARN_REPEATS} runs) on the final population, against the "
        f"initial one (paired difference, p): whether the GA made the *postures* better.\n\n"
        f"{table}\n")
    print(table)
    print(f"results: {out / 'results.json'} ({config.model} model)")
    return results


if __name__ == "__main__":
    from qdsega_torch.runs.recipe_run import cli

    cli(main, "ga_ablation")
