"""What one run of a target recipe computes, typed until the run writes it.

The options become a :class:`RunConfig` once, checked (each recipe's ``effective_config``); the run
reads its fields (``config.experiments``, ``config.qdsega[name]``, a ``QDSEGAConfig``; ``config.task``,
a ``TaskConfig``), and only the places that write it turn it into JSON::

    Args --effective_config--> RunConfig --to_dict()--> config.json, the checkpoint's fingerprint,
                                  ^                      results.json["config"]
                                  +------from_dict()----- (a saved run's config.json, read back)

:meth:`RunConfig.to_dict` is, key for key, the dict the recipes built before this class, so runs saved
then keep their fingerprints and resume, and their ``results.json`` compare equal.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from envs.robot import RobotConfig
from envs.task import TaskConfig

from ..active_measurement import ActiveConfig
from ..qdsega import QDSEGAConfig

__all__ = ["RunConfig", "TARGETS"]

TARGETS = ("fixed", "moving")
"""The recipes' tasks: ``fixed`` (``recipes/fixed_target.py``, Fig. 2) and ``moving`` (``recipes/moving_target.py``,
Tables 1-2); each writes the fields of its own task (see :meth:`RunConfig.to_dict`)."""


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """One run's configuration: its sizes, seed, models and every QDSEGA configuration it trains."""

    target: str
    """``fixed`` or ``moving`` (:data:`TARGETS`): which recipe's run, and so which fields it records."""
    preset: str
    """The preset the sizes came from (options given beside it override them)."""
    model: str
    """The training model's registry name (``envs.transitions.models.TRANSITION_MODELS``)."""
    experiments: int
    """Experiments per configuration (experiment b of every configuration shares its seed)."""
    generations: int
    """GA generations per experiment."""
    population: int
    """Individuals n."""
    trials: int
    """Q-learning trials per generation."""
    seed: int
    """Base seed."""
    qdsega: dict[str, QDSEGAConfig]
    """Each configuration the run trains, by name, in run order (``conventional``, ``proposed``, or
    ``<method>/<column>`` and the target-aware extension)."""
    task: TaskConfig = field(default_factory=TaskConfig)
    """The task (targets, rewards) of every configuration."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """The robot (its digest keys the transition cache)."""
    correction_rounds: int = 0
    """Rounds of the in-context correction (0: off)."""
    correction_control: bool = False
    """``fixed``: also the correction's choose-only control."""
    correction_refit_epochs: int = 0
    """Epochs of the correction's refit of the learned model to each experiment's observed steps (0: off;
    ``qdsega_torch.evaluation.correction``)."""
    threshold: float | None = None
    """``fixed``: the gain Fig. 2 counts generations to (``paper.THRESHOLD``)."""
    episodes: int | None = None
    """``moving``: physics evaluation episodes per experiment."""
    start_yaw_deg: float | None = None
    """``moving``: the evaluation episodes' start yaws are drawn within +/- this (deg)."""
    target_side: str = "per-trial"
    """``moving``: ``per-experiment`` or ``per-trial`` (the paper's four configurations')."""
    active: ActiveConfig | None = None
    """Active measurement (``--active-*``), or None when off."""

    def __post_init__(self):
        if self.target not in TARGETS:
            raise ValueError(f"target {self.target!r} is unknown; choose one of {', '.join(TARGETS)}")
        missing = [name for name in (("threshold",) if self.target == "fixed" else ("episodes", "start_yaw_deg"))
                   if getattr(self, name) is None]
        if missing:
            raise ValueError(f"a {self.target}-target RunConfig needs {', '.join(missing)}")

    def sizes(self) -> dict[str, int]:
        """The run's sizes by option name (what a preset gives)."""
        sizes = {"experiments": self.experiments, "generations": self.generations, "population": self.population,
                 "trials": self.trials}
        return {**sizes, "episodes": self.episodes} if self.target == "moving" else sizes

    def to_dict(self) -> dict:
        """The JSON the run writes (``config.json``, results.json's ``"config"``, the fingerprint's input).
        Options off by default leave their keys out (``active``; ``target_side`` per trial), so runs saved
        before them read as they did."""
        head = {"preset": self.preset, "model": self.model, **self.sizes(), "seed": self.seed}
        qdsega = {name: cfg.to_dict() for name, cfg in self.qdsega.items()}
        common = {"robot": self.robot.to_dict(), "task": dataclasses.asdict(self.task),
                  "calibration": self.task.calibration}
        refit = {"refit_epochs": self.correction_refit_epochs} if self.correction_refit_epochs else {}  # off: absent
        if self.target == "fixed":
            data = {**head, "threshold": self.threshold, "qdsega": qdsega, **common,
                    "correction": {"rounds": self.correction_rounds, "control": self.correction_control, **refit}}
        else:
            side = {"target_side": self.target_side} if self.target_side != "per-trial" else {}
            data = {**head, **side, "qdsega": qdsega, **common,
                    "correction": {"rounds": self.correction_rounds, **refit},
                    "evaluation": {"episodes": self.episodes, "start_yaw_deg": self.start_yaw_deg}}
        if self.active is not None:
            data["active"] = self.active.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "RunConfig":
        """Inverse of :meth:`to_dict` (a saved run's ``config.json``): its target is the one whose
        fields it records (``threshold``: fixed; ``evaluation``: moving)."""
        target = "fixed" if "threshold" in data else "moving"
        moving = target == "moving"
        required = ("preset", "model", "experiments", "generations", "population", "trials", "seed", "qdsega", "task",
                    "robot", "correction", *(("evaluation",) if moving else ()))
        missing = [key for key in required if key not in data]
        if missing:
            raise ValueError(f"a {target}-target run's config needs {', '.join(missing)}: this one was written by "
                             "an older recipe (or another study) and is read as JSON only")
        return cls(
            target=target, preset=data["preset"], model=data["model"], experiments=data["experiments"],
            generations=data["generations"], population=data["population"], trials=data["trials"],
            seed=data["seed"], qdsega={name: QDSEGAConfig.from_dict(c) for name, c in data["qdsega"].items()},
            task=TaskConfig(**data["task"]), robot=RobotConfig(**data["robot"]),
            correction_rounds=data["correction"]["rounds"],
            correction_control=data["correction"].get("control", False),
            correction_refit_epochs=data["correction"].get("refit_epochs", 0), threshold=data.get("threshold"),
            episodes=data["evaluation"]["episodes"] if moving else None,
            start_yaw_deg=data["evaluation"]["start_yaw_deg"] if moving else None,
            target_side=data.get("target_side", "per-trial"),
            active=ActiveConfig(**data["active"]) if data.get("active") else None)
