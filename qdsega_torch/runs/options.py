"""The option checks the QDSEGA recipes share (``moving_target.py``, ``fixed_target.py``).

Every check runs before any work and raises ``ValueError`` naming the option as typed on the
command line, its bad value and what is allowed (the recipes' ``cli`` wrapper prints it as one
line).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from envs.transitions.models import check_model_kind

from ..ga.generation import GAConfig
from ..qdsega import QDSEGAConfig
from ..learning.qlearning import BACKENDS as QLEARNING_BACKENDS
from ..learning.qlearning import QLearningConfig

if TYPE_CHECKING:
    from ..active_measurement import ActiveConfig
    from .run_config import RunConfig

BACKENDS = ("local", "ray")
"""Where the experiments run (``--backend``); the Q-learning backends (``--qlearning-backend``) are
``learning.qlearning.BACKENDS``."""
OPTION_NAMES = {"GAConfig.k_sim": "--k-sim", "GAConfig.pc": "--pc", "GAConfig.pm": "--pm",
                "GAConfig.population_size": "--population", "QLearningConfig.trials": "--trials",
                "unknown survival": "unknown --survival", "QDSEGAConfig.state": "--state",
                "QDSEGAConfig.sectors": "--sectors", "QDSEGAConfig.target_side": "--target-side",
                "QDSEGAConfig.start_population": "--start-population"}
"""Config fields the recipes set from an option: a config error is re-worded with the option."""


def as_option_error(exc: ValueError) -> ValueError:
    """A config error re-worded with the command-line option that set the value."""
    message = str(exc)
    for field, option in OPTION_NAMES.items():
        message = message.replace(field + " ", option + " ")
    return ValueError(message)


CORRECTION_ROUNDS = 3
"""The in-context correction's rounds when ``--correction-rounds`` is not given, in every preset but those
of :data:`PRESET_CORRECTION_ROUNDS`."""
PRESET_CORRECTION_ROUNDS = {"smoke": 1, "reproduce": 0}
"""The presets whose correction has other rounds by default: ``smoke`` checks that the correction runs and
is recorded, not what it gains, so one round (each round pays physics episodes and a generation);
``reproduce`` (the moving target's Tables 1-2 at 16 experiments) evaluates the controllers as trained: the
correction's rounds would cost four times the evaluation's physics, and the default job measures it."""


def preset_correction_rounds(preset: str) -> int:
    """The correction's rounds of ``preset`` when ``--correction-rounds`` is not given."""
    return PRESET_CORRECTION_ROUNDS.get(preset, CORRECTION_ROUNDS)


def preset_values(args, presets: dict[str, dict]) -> dict:
    """The sizes of the run: ``presets[args.preset]`` with every option the user set (not
    ``None``) in its place; each must be an integer >= 1. For options with a ``correction_rounds``
    field left ``None``, it also sets that field to the preset's (:func:`preset_correction_rounds`)."""
    if args.preset not in presets:
        raise ValueError(f"--preset {args.preset!r} is unknown; choose one of {', '.join(presets)}")
    values = {k: (getattr(args, k) if getattr(args, k) is not None else v) for k, v in presets[args.preset].items()}
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"--{name} must be an integer >= 1, got {value!r}")
    if hasattr(args, "correction_rounds") and args.correction_rounds is None:
        args.correction_rounds = preset_correction_rounds(args.preset)
    return values


def check_run_options(args) -> None:
    """``--model``, ``--backend`` (and ``--address``), ``--workers``, ``--qlearning-backend``, ``--device``."""
    check_model_kind(args.model)
    if args.backend not in BACKENDS:
        raise ValueError(f"--backend {args.backend!r} is unknown; choose local or ray")
    if args.address is not None and args.backend != "ray":
        raise ValueError(f"--address {args.address} is only used with --backend ray")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.qlearning_backend not in QLEARNING_BACKENDS:
        raise ValueError(f"--qlearning-backend {args.qlearning_backend!r} is unknown; choose auto, fast or reference")
    if args.device != "cpu" and not args.device.startswith("cuda"):
        raise ValueError(f"--device must be cpu or cuda[:i], got {args.device!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {args.device}: CUDA is not available on this machine")
    rounds = getattr(args, "correction_rounds", 0)
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"--correction-rounds must be an int >= 0 (0: no correction), got {rounds!r}")
    refit = getattr(args, "correction_refit_epochs", 0)
    if isinstance(refit, bool) or not isinstance(refit, int) or refit < 0:
        raise ValueError(f"--correction-refit-epochs must be an int >= 0 (0: off), got {refit!r}")
    if refit and (args.model != "learned" or not rounds):
        raise ValueError("--correction-refit-epochs refits the learned model in the correction: it needs "
                         f"--model learned and --correction-rounds >= 1 (got --model {args.model}, "
                         f"--correction-rounds {rounds})")


def active_options(args) -> "ActiveConfig | None":
    """The run's active measurement (``--active-every``, ``--active-budget``, ``--active-epochs``,
    ``--active-exact``, ``--active-close``) as an
    :class:`~qdsega_torch.active_measurement.ActiveConfig`, or ``None`` when it is off
    (``--active-every 0``, the default: the effective configuration then has no ``"active"`` entry, so
    runs and checkpoints made before the option read as they did). ``ValueError`` naming the option:
    a negative or non-integer value, a budget or epochs given without ``--active-every``, active
    measurement on a model other than ``learned`` or with ``--backend ray``."""
    from ..active_measurement import DEFAULT_BUDGET, DEFAULT_EPOCHS, ActiveConfig

    every = getattr(args, "active_every", 0)
    budget, epochs = getattr(args, "active_budget", None), getattr(args, "active_epochs", None)
    exact = getattr(args, "active_exact", False)
    close = getattr(args, "active_close", 0)
    config = ActiveConfig(every=every, budget=DEFAULT_BUDGET if budget is None else budget,
                          epochs=DEFAULT_EPOCHS if epochs is None else epochs, exact=exact, close=close)
    if every == 0:  # off: nothing else of it may be given (a negative or non-integer value: validate's error)
        given = [f"--active-{name} {value}" for name, value in (("budget", budget), ("epochs", epochs))
                 if value is not None] + (["--active-exact"] if exact else []) + \
            ([f"--active-close {close}"] if close else [])
        if given:
            raise ValueError(f"{' and '.join(given)} need active measurement on: --active-every G with G >= 1 "
                             "(0, the default, is off)")
        return None
    config.validate()
    if args.model != "learned":
        raise ValueError(f"--active-every {every} measures and refits the learned model: it needs --model learned, "
                         f"got --model {args.model} (choose learned, or --active-every 0)")
    if args.backend != "local":
        raise ValueError(f"--active-every {every} runs with --backend local only (one model per configuration, "
                         f"refitted between generations), got --backend {args.backend}")
    return config


def qdsega_config(args, values: dict, *, crossover: str, target: str, reward: str,
                  state: str | None = None) -> QDSEGAConfig:
    """One validated ``QDSEGAConfig`` from the recipe's options and preset ``values``
    (``state``: overrides ``args.state``, for the recipes' extra target-aware configuration, which keeps
    the per-trial target side whatever ``--target-side`` says: it sees the target)."""
    cfg = QDSEGAConfig(
        ga=GAConfig(population_size=values["population"], crossover=crossover, k_sim=args.k_sim, pc=args.pc,
                    pm=args.pm),
        qlearning=QLearningConfig(trials=values["trials"]),
        target=target, reward=reward, generations=values["generations"],
        survival=getattr(args, "survival", "generational"),
        state=state or getattr(args, "state", "posture"), sectors=getattr(args, "sectors", 3),
        target_side="per-trial" if state is not None else getattr(args, "target_side", "per-trial"),
        start_population=getattr(args, "start_population", "random"),
    )
    try:
        return cfg.validate()
    except ValueError as exc:
        raise as_option_error(exc) from None


__all__ = ["BACKENDS", "QLEARNING_BACKENDS", "OPTION_NAMES", "CORRECTION_ROUNDS", "PRESET_CORRECTION_ROUNDS",
           "as_option_error", "preset_correction_rounds", "preset_values", "check_run_options",
           "qdsega_config", "active_options", "run_cost"]


PAIRS_PER_CORE_S = 81.0
"""PyBullet transition measurement, pairs per worker CPU-second, measured on the 4 x 10 physics run
(``docs/results/fixed_target-physics-4x10/results.json``, ``run.transitions``): 128,719 pairs measured
(``misses``) in 1,592.3 worker CPU-seconds = 80.8 pairs/s. CPU time, not wall time: the cores were shared
with other runs while it measured. The same derivation as the ``physics-protocol-cost`` fragment
(``qdsega_torch.reports.fragments.fixed_target``); ``tests/test_run_cost.py`` keeps the two in step."""
NEW_PAIRS_PER_GENERATION = 0.873
"""New (not yet cached) pairs per experiment-generation, as a share of n^2, measured on the same run:
165,855 cached pairs over 4 experiments x (1 generation shared by the 2 methods + 2 x 9 later
generations) = 76 experiment-generations = 2,182 pairs, / 50^2 = 0.873 (generation 1 included in the
average, as the fragment derives it)."""


def _learned_table_rate(n: int, *, experiments: int) -> float:
    """Pairs per second of the shipped learned model's tables of ``experiments`` random populations of ``n`` on
    this machine now (the best of two calls after a warm-up; about a second at n = 50)."""
    import torch

    from envs.transitions.learned import LearnedTransitionModel
    from envs.transitions.protocol import best_table_seconds

    populations = torch.randint(0, 4, (experiments, n, 12), generator=torch.Generator().manual_seed(0))
    with LearnedTransitionModel.default() as model:
        return experiments * n * n / best_table_seconds(model, populations, repeats=2)


def run_cost(config: "RunConfig", *, configurations: int, target: str, reward: str, episodes: int = 0) -> dict:
    """What a run will cost, printed before it starts: Q-learning hours from the rate *measured
    now* on this machine (``qlearning.measure_rate``, half a second, at this run's n and up to 64
    experiments), and, for ``--model physics``, the core-hours of PyBullet measurement (from the
    measured constants above) and of physics evaluation episodes.

    The measurement model is the ``physics-protocol-cost`` fragment's: generation 1 is measured once per
    experiment (every configuration starts from the same population, common random numbers, and the
    transition cache serves the rest), every later generation once per configuration, each
    experiment-generation ``NEW_PAIRS_PER_GENERATION * n^2`` new pairs at ``PAIRS_PER_CORE_S``: for the
    paper's Fig. 2 (2 methods x 100 x 200, n = 50) 100 x (1 + 2 x 199) x 2,182 / 80.8 / 3600 = about
    300 core-hours.

    With active measurement (``config.active``, ``--model learned``): an upper bound on the pairs it
    measures, configurations x experiments x measuring generations x (greedy steps x trials per
    generation (1 fixed, 2 moving) + budget), plus the closure's rounds' greedy steps, as if none were
    cached, at ``PAIRS_PER_CORE_S``; and the
    refits' pair-epochs (a refit trains on at most twice the round's pairs, each with its mirror). The
    refits' time is not estimated (not measured yet). With ``--model learned``, the hours of its tables
    (every generation's ``n^2`` pairs per experiment, at the rate measured now)."""
    from ..learning.qlearning import measure_rate

    n, g, e = config.population, config.generations, config.experiments
    rate = measure_rate(n=n, experiments=min(e, 64), seconds=0.5, target=target, reward=reward)
    steps = configurations * e * g * config.trials * 100
    out = {"agent_steps": steps, "measured_agent_steps_per_s": round(rate),
           "learn_hours": round(steps / rate / 3600, 2)}
    if config.model == "physics":
        pairs = e * (1 + configurations * (g - 1)) * NEW_PAIRS_PER_GENERATION * n * n
        out["measure_core_hours"] = round(pairs / PAIRS_PER_CORE_S / 3600, 1)
    if config.model == "learned":  # every generation's tables computed afresh, at the rate measured now
        pairs_per_s = _learned_table_rate(n, experiments=min(e, 16))
        out["measured_model_pairs_per_s"] = round(pairs_per_s)
        out["model_table_hours"] = round(configurations * e * g * n * n / pairs_per_s / 3600, 2)
    active = config.active
    if active:  # at most: every visited step is new, plus the budget, per experiment and measuring generation
        paths = 1 if target == "fixed" else 2  # the moving target's greedy trials: left and right
        steps = next(iter(config.qdsega.values())).qlearning.steps if config.qdsega else 100
        rounds = g // active.every
        pairs = configurations * e * (rounds * (paths * steps + active.budget) + active.close * paths * steps)
        out["active_measure_pairs_max"] = int(pairs)
        out["active_measure_core_hours_max"] = round(pairs / PAIRS_PER_CORE_S / 3600, 2)
        if active.epochs:  # each refit: the round's pairs and as many earlier ones, with their mirrors
            out["active_refits"] = configurations * rounds
            out["active_refit_pair_epochs_max"] = int(2 * 2 * pairs * active.epochs)
    out["physics_eval_core_hours"] = round(configurations * e * episodes * 100 * 0.02 / 3600, 2)
    rounds = config.correction_rounds
    if rounds:  # per round and experiment: a selection episode per side, the report episodes, a generation
        from ..evaluation.correction import REPORT_EPISODES

        one_side = target == "fixed" or config.target_side == "per-experiment"
        episodes_per_round = (1 if one_side else 2) + REPORT_EPISODES
        runs = 2 if config.correction_control else 1  # the choose-only control repeats it all
        out["correction_physics_core_hours"] = round(
            runs * configurations * e * (rounds + 1) * episodes_per_round * 100 * 0.02 / 3600, 2)
        out["correction_learn_hours"] = round(
            runs * configurations * e * rounds * config.trials * 100 / rate / 3600, 2)
    return out
