"""The command-line options the QDSEGA recipes share, and the moving-target job's configurations.

Two layers (tyro reads a dataclass's inherited fields: each recipe's ``Args`` subclasses one and
adds its own)::

    StudyArgs        preset, sizes (experiments, generations, population, trials), seed, out, resume, overwrite
      |                 recipes/ga_ablation.py, recipes/task_sensitivity.py
      +- QDSEGARunArgs  + the model, the GA's and Q-learning's options, workers, the correction, active
                          measurement, the backend: recipes/fixed_target.py, recipes/moving_target.py

The checks are :mod:`qdsega_torch.runs.options`. :func:`table_configs` builds the
moving target's configurations from them: the paper's four (method x reward) and, when asked,
the target-aware one beyond the paper (:data:`EXTENSION`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from ..paper import METHODS, TABLE_REWARDS
from ..qdsega import QDSEGAConfig
from .options import qdsega_config

__all__ = ["DEFAULT_CACHE_DIR", "StudyArgs", "QDSEGARunArgs", "EXTENSION", "table_configs"]

DEFAULT_CACHE_DIR = str(Path(__file__).resolve().parents[2] / ".cache" / "transitions")
"""The repository's persistent transition cache (``.cache/transitions`` in the checkout)."""


@dataclass
class StudyArgs:
    """Options every QDSEGA study has: its sizes (``None`` = the preset's value), seed and output folder."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = ()
    """Where and how the run is done, not what it computes: these may change on ``--resume``."""

    preset: str = "default"
    """The run's sizes by name (each recipe lists its presets)."""
    experiments: int | None = None
    """Independent experiments per configuration (the paper: 100)."""
    generations: int | None = None
    """GA generations per experiment (the paper: 200)."""
    population: int | None = None
    """Individuals n (states = actions of the Q-table; the paper: 50)."""
    trials: int | None = None
    """Q-learning trials per generation (the paper: 3000; 100 steps each)."""
    seed: int = 0
    """Base seed; experiment b of every configuration shares its seed (common random numbers)."""
    out: str | None = None
    """Output folder (default ``runs/<recipe>-<timestamp>``)."""
    resume: str | None = None
    """Continue the stopped run in this folder with its saved options (options given too must agree)."""
    overwrite: bool = False
    """Replace a finished or stopped run in ``--out``."""


@dataclass
class QDSEGARunArgs(StudyArgs):
    """Options of a QDSEGA experiment (``None`` = the preset's value)."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = ("workers", "cache_dir", "backend", "address")
    """Where and how the run is done, not what it computes: these may change on ``--resume``."""

    model: str | None = "physics"
    """Training model: ``physics`` (PyBullet, measured once), ``quasi-static`` or ``learned`` (the shipped fit to
    measured pairs; a labelled fast model); the evaluation stays physics."""
    device: str = "cpu"
    """Where populations and Q-tables live (``cpu`` or ``cuda``); transitions are measured on CPUs."""
    workers: int | None = None
    """Processes measuring transitions in PyBullet (--model physics, active measurement) and running the in-context
    correction's physics episodes (default: the machine's cores; the results are the same for any number)."""
    cache_dir: str | None = DEFAULT_CACHE_DIR
    """Persistent transition cache shared by runs with the same robot settings ('' to disable; --model physics, and
    the pairs active measurement measures)."""
    dry_run: bool = False
    """Only print the run's estimated cost (any preset; options as given) and stop: no folder, no training."""
    k_sim: int = 4
    """Neighboring crossover: a mate shares at least this many genes at the same loci (0..12; the paper: 4)."""
    pc: float = 0.5
    """Crossover probability per individual (the paper: 0.5)."""
    pm: float = 0.2
    """Mutation probability per individual (the paper: 0.2)."""
    survival: str = "generational"
    """[ours] ``generational`` (each generation starts from the GA's offspring) or ``best-controller``
    (an experiment whose new controller is worse goes back to its best population and Q-table;
    docs/algorithm.md, GA ablation)."""
    start_population: str = "random"
    """[ours] Generation 1's population: ``random`` (the paper) or ``gaits`` (its first 12 rows the cycles of the
    fastest gait and the two spins, the oracle's postures, the rest random; needs n >= 12; docs/algorithm.md,
    section 10)."""
    state: str = "posture"
    """The Q-table's state: ``posture`` (the paper) or ``posture+target`` ([ours, beyond the paper]: (target
    sector, posture), sectors from the reward's +/-15 deg bins; docs/algorithm.md)."""
    qlearning_backend: str = "auto"
    """Q-learning kernel: ``auto`` (compiled C on CPU when available), ``fast`` or ``reference``."""
    correction_rounds: int | None = None
    """[ours] Rounds of the in-context correction after training (docs/algorithm.md, "The in-context
    correction"): each rolls every final controller out in full physics, corrects the training model on
    the steps it took and relearns for one generation; the round whose controller gains most in physics
    is kept. 0: off (the controllers as trained). Default: the preset's, 1 for ``smoke`` (it checks that
    the correction runs), 3 for every other."""
    correction_refit_epochs: int = 0
    """[ours] The correction with a refit (``--model learned`` only; docs/algorithm.md, "The correction with a
    refit"): before each round, each experiment's learned model is the trained one refit for this many
    epochs to the steps that experiment's controllers took in physics, so the correction also reaches the
    postures next to those taken. 0: off (the default; results unchanged)."""
    active_every: int = 0
    """[ours] Active measurement (``--model learned`` only; docs/algorithm.md, "Active measurement"): after
    every ``G``-th generation, measure in physics the pairs the new greedy controllers visit and
    ``--active-budget`` pairs per experiment where the ensemble disagrees most, add them to the
    ``--cache-dir`` store and refit the model (warm start). 0: off (the default; results unchanged)."""
    active_budget: int | None = None
    """[ours] Most-uncertain unmeasured pairs per experiment and measuring generation, beside the visited
    ones (0: the visited pairs only). Default 64; needs ``--active-every``."""
    active_epochs: int | None = None
    """[ours] Refit epochs after each measuring generation (0: measure, never refit). Default 3; needs
    ``--active-every``."""
    active_exact: bool = False
    """[ours] With ``--active-every``: learn on the model with every pair this run measured answered by its
    measurement (a lookup before the fit), not by the refitted fit alone (docs/algorithm.md, "Active
    measurement")."""
    active_close: int = 0
    """[ours] With ``--active-exact``: after the last generation, up to ``R`` rounds of the closure (learn the
    final Q-tables again on the measured pairs, measure the pairs their new greedy paths take that were
    never measured; it stops when they take none), so the final controllers' model gain is a gain on
    measured pairs (docs/algorithm.md, "Active measurement"). 0: off."""
    backend: str = "local"
    """Where the work runs: ``local`` (this machine) or ``ray`` (experiments as Ray tasks; docs/ray.md)."""
    address: str | None = None
    """Ray cluster address for ``--backend ray`` (default: start or join a local instance)."""


EXTENSION = "proposed/with_adjustment/target-aware"
"""The moving target's configuration beyond the paper (``--target-aware``): proposed crossover,
adjusted reward, and the state (target sector, posture)."""


def table_configs(args, values: dict, *, target_aware: bool) -> dict[str, QDSEGAConfig]:
    """The moving target's QDSEGA configurations (validated) by name: ``<method>/<column>``
    for every method of ``paper.METHODS`` and column of ``paper.TABLE_REWARDS`` (Tables 1-2), then,
    with ``target_aware``, :data:`EXTENSION` (its state ``posture+target``, whatever ``args.state``).

    ``args``: the options (``k_sim``, ``pc``, ``pm``, ``survival``, ``state``, and ``target_side`` where the
    recipe has it: the paper's four take it, the target-aware one keeps ``per-trial``); ``values``: the preset's sizes
    (:func:`qdsega_torch.runs.options.preset_values`)."""
    qdsega = {f"{method}/{column}": qdsega_config(args, values, crossover=crossover, target="moving", reward=reward)
              for method, crossover in METHODS.items() for column, reward in TABLE_REWARDS.items()}
    if target_aware:  # beyond the paper: the same configuration as proposed/with_adjustment, seeing the target
        qdsega[EXTENSION] = qdsega_config(args, values, crossover=METHODS["proposed"], target="moving",
                                          reward=TABLE_REWARDS["with_adjustment"], state="posture+target")
    return qdsega
