"""QDSEGA: the generation loop that composes population, transition tables, Q-learning, fitness
and the GA, for ``B`` independent experiments at once.

One generation (``QDSEGA.step``)::

    population [B, n, 12] --measure once in PyBullet--> transition tables [B, n, n]
        -> Q-learning (trials x steps, Boltzmann)         Q [B, S*n, n]
        -> greedy trial (argmax Q) from the start          gain [B], usage u [B, n]
        -> fitness F(a) from Q and u                       [B, n]
        -> GA (elites, selection, crossover, mutation)     new population
        -> restructure Q (survivors keep their values)     Q [B, S*n, n]

``S = 1`` (``state="posture"``) is the paper's Q-table, the state being the posture; with
``state="posture+target"`` [ours, beyond the paper] the state is (target sector, posture), ``S``
sectors of the target's bearing (:func:`envs.task.target_sector`), row ``sector * n + posture``.

Each experiment ``b`` owns one ``torch.Generator``; everything random it does draws from it, so
its result does not depend on the batch it runs in.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import torch

from envs.gaits import GAITS
from envs.posture import NUM_LEGS, NUM_POSTURES, start_individual, validate_genes
from envs.robot import RobotConfig
from envs.task import (
    REWARDS, SECTOR_COUNTS, TARGET_SIDES, TARGETS, Task, TaskConfig, TaskHolder, check_choice, experiment_side,
)
from envs.transitions.protocol import TransitionModel

from .ga.fitness import FitnessConfig, qdsega_fitness
from .ga.generation import GAConfig, diversity, ga_step
from .ga.operators import random_population, seed_population
from .learning.qlearning import GreedyResult, QLearningConfig, greedy_trial, learn

STATES = ("posture", "posture+target")
"""What a Q-table state is: the posture (the paper), or the pair (target sector, posture) [ours]."""
TARGET_SECTORS = tuple(s for s in SECTOR_COUNTS if s > 1)  # (3, 5)


SURVIVAL_MODES = ("generational", "best-controller")

START_POPULATIONS = ("random", "gaits")
"""What generation 1's population is: ``"random"`` (the paper: distinct random postures) or
``"gaits"`` [ours]: the same with the postures of :data:`SEED_GAITS` in its first rows."""
SEED_GAITS = ("fastest", "spin_left", "spin_right")
"""The named gaits (:data:`envs.gaits.GAITS`) whose cycles ``start_population="gaits"`` puts in the start
population: the oracle's building blocks (the fastest straight gait and the two spins, 12 postures)."""


def start_population_seeds(name: str) -> torch.Tensor | None:
    """``[k, 12]`` the postures a start population ``name`` (:data:`START_POPULATIONS`) is seeded with,
    or None for ``"random"``."""
    check_choice("QDSEGAConfig.start_population", name, START_POPULATIONS)
    if name == "random":
        return None
    return torch.cat([GAITS[g]() for g in SEED_GAITS])


@dataclass
class QDSEGAConfig:
    """Everything that defines a QDSEGA run (defaults: the paper's parameters)."""

    ga: GAConfig = field(default_factory=GAConfig)
    """GA settings: population size n, pc, pm, k_sim, the crossover method, elites, selection."""
    qlearning: QLearningConfig = field(default_factory=QLearningConfig)
    """Q-learning settings: trials per generation, steps per trial, alpha, gamma, temperature."""
    fitness: FitnessConfig = field(default_factory=FitnessConfig)
    """Fitness settings (k_f, p, w_1, w_Ns; our reconstruction of the paper's fitness)."""
    target: str = "fixed"
    """Target task: ``"fixed"`` or ``"moving"``."""
    reward: str = "progress"
    """``"progress"`` (the paper's "without adjustment") or ``"adjusted"`` (eqs. 1-6)."""
    generations: int = 200
    """Generations per experiment (the paper: 200)."""
    start_posture: tuple[int, ...] = (0,) * NUM_LEGS
    """The env's start posture; trials start at the individual most similar to it."""
    state: str = "posture"
    """The Q-table's state: ``"posture"`` (the paper; Q ``[n, n]``) or ``"posture+target"``
    [ours, beyond the paper]: (target sector, posture), Q ``[sectors * n, n]``."""
    sectors: int = 3
    """Target sectors of ``state="posture+target"`` (unused for ``"posture"``): 3 (left / ahead /
    right of the reward's +/-15 deg bin) or 5 (also split at its +/-45 deg side bins);
    :func:`envs.task.target_sector`."""
    survival: str = "generational"
    """[ours; the paper is silent] What a generation starts from. ``"generational"``: the previous
    generation's GA offspring, whatever their controller gained. ``"best-controller"``: an
    experiment whose new greedy controller gains less than the best one it has had goes back to
    that best population and its learned Q-table before the GA step, so the GA always varies the
    best (population, Q-table) found so far and the reported gain never falls (the greedy gain of
    a table on the model is deterministic, so "best" is exact)."""
    target_side: str = "per-trial"
    """[ours] The moving target's side (:data:`envs.task.TARGET_SIDES`). ``"per-trial"`` (the default):
    drawn at random for every training trial, and the greedy evaluation of a generation is the mean of
    a left and a right trial. ``"per-experiment"``: experiment ``b`` has one side,
    :func:`envs.task.experiment_side` (even ``b`` left, odd ``b`` right), in every training trial, the
    greedy evaluation and the correction's episodes; only for ``state="posture"`` and the moving target
    (the target-aware state sees the target and keeps the per-trial side). docs/algorithm.md, section 10."""

    start_population: str = "random"
    """[ours; the paper starts from random postures] Generation 1's population (:data:`START_POPULATIONS`):
    ``"random"`` (the default), or ``"gaits"``: its first 12 rows are the cycles of :data:`SEED_GAITS` (the
    fastest gait and the two spins, what the oracle walks), the rest random, to measure whether a
    learner uses the turning postures that a random population lacks (issue 26; needs n >= 12).
    docs/algorithm.md, section 10."""

    @property
    def num_sectors(self) -> int:
        """``S``, the target sectors in the state: 1 for ``"posture"``, else :attr:`sectors`."""
        return 1 if self.state == "posture" else self.sectors

    def experiment_sides(self, experiment_ids) -> list[int] | None:
        """The target side of each experiment id under ``target_side="per-experiment"``
        (:func:`envs.task.experiment_side`), or None (``"per-trial"``: drawn per trial)."""
        if self.target_side != "per-experiment":
            return None
        return [experiment_side(int(b)) for b in experiment_ids]

    def validate(self) -> "QDSEGAConfig":
        self.ga.validate()
        self.qlearning.validate()
        self.fitness.validate()
        check_choice("target", self.target, TARGETS)
        check_choice("reward", self.reward, REWARDS)
        check_choice("QDSEGAConfig.state", self.state, STATES)
        if isinstance(self.sectors, bool) or self.sectors not in TARGET_SECTORS:
            raise ValueError(
                f"QDSEGAConfig.sectors must be one of {', '.join(map(str, TARGET_SECTORS))}, got {self.sectors!r}"
            )
        check_choice("survival", self.survival, SURVIVAL_MODES)
        check_choice("QDSEGAConfig.target_side", self.target_side, TARGET_SIDES)
        if self.target_side == "per-experiment" and self.target != "moving":
            raise ValueError(f"QDSEGAConfig.target_side 'per-experiment' is for the moving target, got target "
                             f"{self.target!r} (the fixed target has no side)")
        if self.target_side == "per-experiment" and self.state != "posture":
            raise ValueError(f"QDSEGAConfig.target_side 'per-experiment' is for the paper's state (state 'posture'), "
                             f"got state {self.state!r}; the target-aware state keeps 'per-trial'")
        if isinstance(self.generations, bool) or not isinstance(self.generations, int) or self.generations < 1:
            raise ValueError(f"generations must be an integer >= 1, got {self.generations!r}")
        if self.ga.population_size > NUM_POSTURES:
            raise ValueError(f"population_size must be <= {NUM_POSTURES} distinct postures")
        validate_genes(torch.as_tensor(self.start_posture), what="start_posture")
        seeds = start_population_seeds(self.start_population)
        if seeds is not None and seeds.shape[0] > self.ga.population_size:
            raise ValueError(f"QDSEGAConfig.start_population {self.start_population!r} seeds {seeds.shape[0]} postures, "
                             f"more than the population's n = {self.ga.population_size}; use n >= {seeds.shape[0]}")
        return self

    def to_dict(self) -> dict:
        """The config as JSON-able dicts. The paper's state (``state="posture"`` with the default
        ``sectors``) leaves both keys out, so configs, and the checkpoint fingerprints made from
        them, read as they did before the option existed (:meth:`from_dict` restores them)."""
        data = asdict(self)
        if self.state == "posture" and self.sectors == QDSEGAConfig.sectors:
            del data["state"], data["sectors"]
        if self.target_side == QDSEGAConfig.target_side:  # likewise: configs without it are per-trial
            del data["target_side"]
        if self.start_population == QDSEGAConfig.start_population:  # likewise: configs without it start at random
            del data["start_population"]
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "QDSEGAConfig":
        """Inverse of :meth:`to_dict` (e.g. from a saved ``config.json``)."""
        fitness = dict(data.get("fitness", {}))
        if fitness.get("full_weights") is not None:
            fitness["full_weights"] = tuple(fitness["full_weights"])
        return cls(
            ga=GAConfig(**data.get("ga", {})), qlearning=QLearningConfig(**data.get("qlearning", {})),
            fitness=FitnessConfig(**fitness), target=data.get("target", "fixed"),
            reward=data.get("reward", "progress"), generations=data.get("generations", 200),
            start_posture=tuple(data.get("start_posture", (0,) * NUM_LEGS)),
            state=data.get("state", "posture"), sectors=data.get("sectors", 3),
            survival=data.get("survival", "generational"), target_side=data.get("target_side", "per-trial"),
            start_population=data.get("start_population", "random"),
        )


def experiment_generators(seed: int, experiments: int | list[int]) -> list[torch.Generator]:
    """One generator per experiment; experiment ``b``'s stream depends on (seed, b) only."""
    ids = range(experiments) if isinstance(experiments, int) else experiments
    return [torch.Generator().manual_seed(int(seed) * 1_000_003 + int(b) * 7_919 + 1) for b in ids]


@dataclass
class GenerationRecord:
    """Per-generation statistics (per experiment unless noted), for logging and results."""

    generation: int
    gain: torch.Tensor                 # [B] greedy-trial gain on the model (paper units) of the
                                       #     controller the experiment holds after this generation
    proposal_gain: torch.Tensor        # [B] gain of this generation's newly learned controller (equal
                                       #     to gain unless survival="best-controller" rejected it)
    fitness: torch.Tensor              # [B, n] fitness of the population that learned
    mean_hamming: torch.Tensor         # [B]
    unique: torch.Tensor               # [B]
    crossover_attempted: torch.Tensor  # [B] individuals that drew a crossover
    crossover_crossed: torch.Tensor    # [B] of those, the ones that found an eligible mate
    bearing_shares: torch.Tensor       # [B, 3] left / ahead / right shares of the training steps
    mean_return: torch.Tensor          # [B] mean training-trial return
    temperature_last: float            # temperature of the last trial
    pairs_measured: int                # transitions measured in physics this generation (all B)
    pairs_looked_up: int               # transition lookups this generation (all B)
    learn_steps_per_s: float
    elapsed_s: float
    q_values: torch.Tensor             # [B, S*n, n] the learned table (before restructuring)


class QDSEGA(TaskHolder):
    """``B`` independent QDSEGA experiments as one tensor program.

    Args:
        config: the run's :class:`QDSEGAConfig`.
        model: the :class:`envs.transitions.TransitionModel` that supplies the transitions
            (:class:`envs.PostureTransitionModel` measures and caches them, :class:`envs.QuasiStaticModel`
            computes them).
        experiments: B, or a list of experiment ids (their seeds; ``[3]`` reproduces experiment 3
            of a batch alone).
        seed: the base seed.
        task_config: the task (default :func:`envs.task.default_task` of ``config.target``: the
            ``fastest-gait`` calibration for the fixed target, ``canonical-80`` for the moving one).
        backend: Q-learning backend (``"auto"``, ``"fast"``, ``"reference"``).
        device: where populations and Q-tables live (transitions are measured on the CPU).
    """

    def __init__(
        self,
        config: QDSEGAConfig,
        model: TransitionModel,
        *,
        experiments: int | list[int] = 1,
        seed: int = 0,
        task_config: TaskConfig | None = None,
        backend: str = "auto",
        device: torch.device | str = "cpu",
        fitness_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
    ):
        self.config = config.validate()
        self.model = model
        self.robot_config: RobotConfig = model.config
        self.task = Task.for_robot(self.robot_config, target=self.config.target, reward=self.config.reward,
                                   config=task_config)
        """The task of every experiment (:class:`envs.task.Task`), from the config's target and reward."""
        self.backend = backend
        self.device = torch.device(device)
        self.experiment_ids = list(range(experiments)) if isinstance(experiments, int) else list(experiments)
        if not self.experiment_ids:
            raise ValueError("experiments must be >= 1")
        self.generators = experiment_generators(seed, self.experiment_ids)
        sides = self.config.experiment_sides(self.experiment_ids)
        self.sides = None if sides is None else torch.tensor(sides, dtype=torch.int64)
        """``[B]`` the target side of each experiment (``target_side="per-experiment"``), or None (per trial)."""
        n = config.ga.population_size
        self.population = torch.stack(
            [random_population((), n, generator=g) for g in self.generators]
        ).to(self.device)
        seeds = start_population_seeds(self.config.start_population)
        if seeds is not None:  # after the random draw, so the random rows are the unseeded run's
            self.population = torch.stack([seed_population(p, seeds.to(self.device), generator=g)
                                           for p, g in zip(self.population, self.generators)])
        rows = config.num_sectors * n  # states: (target sector, posture), row sector * n + posture
        self.q_table = torch.zeros(len(self.generators), rows, n, dtype=torch.float32, device=self.device)
        self.generation = 0
        self._start_genes = torch.tensor(config.start_posture, dtype=torch.int64, device=self.device)
        if fitness_fn is None:
            fitness_cfg = config.fitness
            fitness_fn = lambda q, u: qdsega_fitness(q, u, fitness_cfg)  # noqa: E731
        self.fitness_fn = fitness_fn
        # survival="best-controller": the best (population, learned Q-table, usage) per experiment
        self.best: dict | None = None
        self.last_greedy: tuple[torch.Tensor, list[GreedyResult]] | None = None
        """The population ``[B, n, 12]`` and the greedy trials of the last :meth:`evaluate_greedy` (in
        :meth:`step`: the newly learned controller, before the GA), for who wants its path (active
        measurement); not part of the state."""

    @property
    def experiments(self) -> int:
        return len(self.generators)

    # ------------------------------------------------------------------ pieces
    def start_index(self) -> torch.Tensor:
        return start_individual(self.population, self._start_genes)

    def transition_tables(self):
        """The measured tables of the current population: TensorDict ``[B, n, n]``."""
        return self.model.table(self.population.cpu()).to(self.device)

    def greedy(self, tables, side: int | torch.Tensor = 1) -> GreedyResult:
        return greedy_trial(
            self.q_table, tables["delta"], tables["stuck"], tables["fallen"], self.start_index(),
            steps=self.config.qlearning.steps, task=self.task, side=side,
        )

    def greedy_results(self, tables) -> list[GreedyResult]:
        """The greedy trials of the current Q-table: one for the fixed target, a left-moving and a
        right-moving one for the moving target (one, to each experiment's side, under
        ``target_side="per-experiment"``)."""
        if self.config.target == "fixed":
            return [self.greedy(tables)]
        if self.sides is not None:  # per-experiment: the one trial to each experiment's side
            return [self.greedy(tables, side=self.sides.to(self.device))]
        return [self.greedy(tables, side=1), self.greedy(tables, side=-1)]

    def evaluate_greedy(self, tables) -> tuple[torch.Tensor, torch.Tensor]:
        """(gain [B], usage [B, n]) of the greedy controller; for the moving target the mean of a
        left-moving and a right-moving trial, or (``target_side="per-experiment"``) the one trial to
        each experiment's side."""
        results = self.greedy_results(tables)
        self.last_greedy = (self.population, results)
        if len(results) == 1:
            return results[0].gain, results[0].usage
        left, right = results
        return (left.gain + right.gain) / 2, (left.usage + right.usage) / 2

    def relearn(self) -> torch.Tensor:
        """Q-learning once more on the current population and model, from the current Q-table (the
        config's trials and schedule, the experiments' generators going on), then the greedy trial:
        the gain ``[B]``. The population and the generation count stay; :attr:`last_greedy` is the new
        controller's. (Active measurement's closure, ``--active-close``: the last generation learned
        again after its paths were measured.)"""
        tables = self.transition_tables()
        self._learn(tables)
        return self.evaluate_greedy(tables)[0]

    def _learn(self, tables):
        """One generation's Q-learning on ``tables``, in place on :attr:`q_table` (the experiments' generators)."""
        return learn(self.q_table, tables["delta"], tables["stuck"], tables["fallen"], self.start_index(),
                     config=self.config.qlearning, task=self.task, generators=self.generators, backend=self.backend,
                     sides=self.sides)

    def greedy_gain(self) -> torch.Tensor:
        """The current controller's greedy gain ``[B]`` on the current model (no learning); sets
        :attr:`last_greedy`."""
        return self.evaluate_greedy(self.transition_tables())[0]

    # ------------------------------------------------------------------ one generation
    def step(self, *, evolve: bool = True) -> GenerationRecord:
        """Run one generation; with ``evolve=False`` (the last generation) keep the population."""
        t0 = time.perf_counter()
        hits0, misses0 = self.model.hits, self.model.misses
        tables = self.transition_tables()
        result = self._learn(tables)
        gain, usage = self.evaluate_greedy(tables)
        proposal_gain = gain
        if self.config.survival == "best-controller":
            gain, usage = self._keep_best(gain, usage)
        learned_q = self.q_table.clone()
        fitness = self.fitness_fn(self.q_table, usage.to(self.q_table.dtype))
        div = diversity(self.population)
        attempted = torch.zeros(self.experiments, dtype=torch.int64)
        crossed = torch.zeros(self.experiments, dtype=torch.int64)
        if evolve:
            new_pop, new_q = [], []
            starts = self.start_index()
            for b, g in enumerate(self.generators):  # per experiment: its own generator
                out = ga_step(
                    self.population[b], self.q_table[b], usage[b].to(self.q_table.dtype), self.config.ga,
                    fitness_fn=lambda q, u, b=b: fitness[b], generator=g, start=starts[b],
                )
                new_pop.append(out.population)
                new_q.append(out.q_table)
                attempted[b] = int(out.info.crossover.attempted.sum())
                crossed[b] = int(out.info.crossover.crossed.sum())
            self.population = torch.stack(new_pop)
            self.q_table = torch.stack(new_q).contiguous()
        self.generation += 1
        looked_up = (self.model.hits - hits0) + (self.model.misses - misses0)
        return GenerationRecord(
            generation=self.generation,
            gain=gain.cpu(),
            proposal_gain=proposal_gain.cpu(),
            fitness=fitness.cpu(),
            mean_hamming=div.mean_hamming.cpu(),
            unique=div.unique.cpu(),
            crossover_attempted=attempted,
            crossover_crossed=crossed,
            bearing_shares=result.bearing_shares.cpu(),
            mean_return=result.mean_return.cpu(),
            temperature_last=self.config.qlearning.temperature(self.config.qlearning.trials - 1),
            pairs_measured=self.model.misses - misses0,
            pairs_looked_up=looked_up,
            learn_steps_per_s=result.steps_per_s,
            elapsed_s=time.perf_counter() - t0,
            q_values=learned_q.cpu(),
        )

    def _keep_best(self, gain: torch.Tensor, usage: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """survival="best-controller": experiments whose new controller is worse than their best go
        back to the best population and learned Q-table (in place); returns the held (gain, usage)."""
        current = {"population": self.population, "q_table": self.q_table, "usage": usage, "gain": gain}
        if self.best is None:
            self.best = {k: v.clone() for k, v in current.items()}
        better = gain >= self.best["gain"].to(gain.device)  # ties: the newer controller
        for key, value in current.items():
            held = self.best[key].to(value.device)
            mask = better.view(-1, *([1] * (value.ndim - 1)))
            self.best[key] = torch.where(mask, value, held).clone()
        self.population = self.best["population"].clone()
        self.q_table = self.best["q_table"].clone().contiguous()
        return self.best["gain"].clone(), self.best["usage"].clone()

    # ------------------------------------------------------------------ state (checkpoints)
    def state_dict(self) -> dict:
        return {
            "population": self.population.cpu(),
            "q_table": self.q_table.cpu(),
            "generation": self.generation,
            "generators": [g.get_state() for g in self.generators],
            "experiment_ids": list(self.experiment_ids),
            "best": None if self.best is None else {k: v.cpu() for k, v in self.best.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        if list(state["experiment_ids"]) != self.experiment_ids:
            raise ValueError(
                f"checkpoint holds experiments {state['experiment_ids']}, this run has {self.experiment_ids}"
            )
        want = tuple(self.q_table.shape)
        if tuple(state["q_table"].shape) != want:
            raise ValueError(
                f"checkpoint holds a Q-table of shape {tuple(state['q_table'].shape)}, this run needs {want} "
                f"(QDSEGAConfig.state={self.config.state!r}, sectors={self.config.num_sectors})"
            )
        # copies: learning updates the Q-table in place, and must never change the caller's state (a checkpoint,
        # or the trained state that the correction and its control both start from)
        self.population = state["population"].to(self.device, copy=True)
        self.q_table = state["q_table"].to(self.device, copy=True)
        self.generation = int(state["generation"])
        best = state.get("best")
        self.best = None if best is None else {k: v.to(self.device, copy=True) for k, v in best.items()}
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)


__all__ = ["QDSEGA", "QDSEGAConfig", "STATES", "SURVIVAL_MODES", "START_POPULATIONS", "SEED_GAITS",
           "start_population_seeds", "TARGET_SECTORS", "relearn_gain",
           "GenerationRecord", "start_individual", "experiment_generators"]


def relearn_gain(population: torch.Tensor, model: TransitionModel, config: QDSEGAConfig, *, seed: int, repeats: int = 4,
                 task_config: TaskConfig | None = None) -> torch.Tensor:
    """``[B, repeats]`` greedy gains of Q-learning run afresh (zero Q-table, new random streams) on
    each of the ``B`` populations ``[B, n, 12]``: what a population is worth, apart from the luck of
    one Q-learning run (the spread over ``repeats`` is that luck). One generation of ``config``'s
    Q-learning and greedy trial, no GA."""
    B = population.shape[0]
    cfg = QDSEGAConfig.from_dict({**config.to_dict(), "generations": 1, "survival": "generational"})
    ids = [1_000_000 + b * repeats + r for b in range(B) for r in range(repeats)]  # streams unused by runs
    runner = QDSEGA(cfg, model, experiments=ids, seed=seed, task_config=task_config)
    runner.population = population.to(runner.device).repeat_interleave(repeats, dim=0)
    return runner.step(evolve=False).gain.view(B, repeats)
