"""What one run of a GA study computes, typed until the run writes it (as :class:`~.run_config.RunConfig`
is for the target recipes).

The options become an :class:`AblationConfig` (``recipes/ga_ablation.py``) or a :class:`SensitivityConfig`
(``recipes/task_sensitivity.py``) once, checked (each recipe's ``effective_config``); the run reads its
fields (``config.qdsega[name]``, a ``QDSEGAConfig``; ``config.task`` or ``config.tasks[cell]``, a
``TaskConfig``), and only the places that write it turn it into JSON::

    Args --effective_config--> AblationConfig    --to_dict()--> config.json, the checkpoint's fingerprint,
                               SensitivityConfig                results.json["config"]
                                  ^
                                  +------from_dict()----- (a saved run's config.json, read back)

Each ``to_dict`` is, key for key and in the same order, the dict the recipe built before these classes,
so runs saved then keep their fingerprints and resume, and their ``results.json`` compare equal. The
names a run covers (the ablation's variants, the sensitivity study's cells) are the keys of its
``qdsega`` or ``tasks``, in run order, so the names and the configurations cannot disagree.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from envs.task import TaskConfig

from ..qdsega import QDSEGAConfig

__all__ = ["StudySizes", "AblationConfig", "SensitivityConfig"]


@dataclass(frozen=True, kw_only=True)
class StudySizes:
    """What every GA study's run has (the options of ``run_args.StudyArgs``, resolved by the preset)."""

    preset: str
    """The preset the sizes came from (options given beside it override them)."""
    experiments: int
    """Experiments per configuration (experiment b of every configuration shares its population and seed)."""
    generations: int
    """GA generations per experiment."""
    population: int
    """Individuals n."""
    trials: int
    """Q-learning trials per generation."""
    seed: int
    """Base seed."""

    def _sizes(self) -> dict:
        """The fields above, in this order: how each study's JSON starts."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(StudySizes)}


@dataclass(frozen=True, kw_only=True)
class AblationConfig(StudySizes):
    """One GA-ablation run: its sizes and seed (:class:`StudySizes`), model and the QDSEGA configuration of
    every variant."""

    model: str
    """The training model's registry name (``envs.transitions.models.TRANSITION_MODELS``)."""
    crossover: str
    """Every variant's crossover: ``uniform`` (conventional) or ``neighboring`` (proposed)."""
    threshold: float
    """The gain the table counts generations to (``paper.THRESHOLD``)."""
    qdsega: dict[str, QDSEGAConfig]
    """Each variant's configuration, by variant name (``recipes/ga_ablation.py``'s ``VARIANTS``), in run
    order."""
    task: TaskConfig = field(default_factory=TaskConfig)
    """The fixed-target task of every variant."""

    @property
    def variants(self) -> list[str]:
        """The variants run, in order (the keys of :attr:`qdsega`)."""
        return list(self.qdsega)

    def to_dict(self) -> dict:
        """The JSON the run writes (``config.json``, results.json's ``"config"``, the fingerprint's input)."""
        return {**self._sizes(), "model": self.model,
                "crossover": self.crossover, "threshold": self.threshold, "variants": self.variants,
                "qdsega": {name: cfg.to_dict() for name, cfg in self.qdsega.items()},
                "task": dataclasses.asdict(self.task), "calibration": self.task.calibration}

    @classmethod
    def from_dict(cls, data: dict) -> "AblationConfig":
        """Inverse of :meth:`to_dict` (a saved run's ``config.json``; ``variants`` and ``calibration``
        follow from ``qdsega`` and ``task``)."""
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(StudySizes)}, model=data["model"],
                   crossover=data["crossover"], threshold=data["threshold"],
                   qdsega={name: QDSEGAConfig.from_dict(c) for name, c in data["qdsega"].items()},
                   task=TaskConfig(**data["task"]))


@dataclass(frozen=True, kw_only=True)
class SensitivityConfig(StudySizes):
    """One task-sensitivity run: its sizes and seed (:class:`StudySizes`), each cell's task and the QDSEGA
    configuration of every (cell, crossover) run."""

    model: str = "quasi-static"
    """The training model's registry name: the quasi-static model, the only one the study's grid is
    affordable on."""
    report_unit_m: float = field(default_factory=lambda: TaskConfig().unit_m)
    """The unit (m) every gain is reported in, whatever unit its cell learned in: the default task's."""
    tasks: dict[str, TaskConfig]
    """Each cell's task, by cell name (``qdsega_torch.stats.task_sensitivity.CELLS``), in run order."""
    qdsega: dict[str, QDSEGAConfig]
    """Each run's configuration, by ``<cell>/<method>`` (``method``: a key of
    ``qdsega_torch.stats.task_sensitivity.CROSSOVERS``), in run order."""

    @property
    def cells(self) -> list[str]:
        """The cells run, in order (the keys of :attr:`tasks`)."""
        return list(self.tasks)

    def to_dict(self) -> dict:
        """The JSON the run writes (``config.json``, results.json's ``"config"``, the fingerprint's input):
        each task with its ``unit_m`` and ``calibration`` beside its fields, as the table reads them."""
        tasks = {cell: {**dataclasses.asdict(task), "unit_m": task.unit_m, "calibration": task.calibration}
                 for cell, task in self.tasks.items()}
        return {**self._sizes(), "model": self.model,
                "cells": self.cells, "report_unit_m": self.report_unit_m, "tasks": tasks,
                "qdsega": {name: cfg.to_dict() for name, cfg in self.qdsega.items()}}

    @classmethod
    def from_dict(cls, data: dict) -> "SensitivityConfig":
        """Inverse of :meth:`to_dict` (a saved run's ``config.json``; ``cells`` follows from ``tasks``, and
        each task's ``unit_m`` and ``calibration`` from its fields)."""
        tasks = {cell: TaskConfig(**{k: v for k, v in task.items() if k not in ("unit_m", "calibration")})
                 for cell, task in data["tasks"].items()}
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(StudySizes)}, model=data["model"],
                   report_unit_m=data["report_unit_m"], tasks=tasks,
                   qdsega={name: QDSEGAConfig.from_dict(c) for name, c in data["qdsega"].items()})
