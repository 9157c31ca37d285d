"""QDSEGA in PyTorch: a GA over posture populations whose controllers are learned by Q-learning.

The names a user starts from, importable from here::

    from qdsega_torch import QDSEGA, QDSEGAConfig, GAConfig, QLearningConfig, FitnessConfig

- the generation loop and its configuration: :class:`QDSEGA`, :class:`QDSEGAConfig`, and the
  parts' configurations :class:`GAConfig`, :class:`QLearningConfig`, :class:`FitnessConfig`;
- the GA (:mod:`qdsega_torch.ga`): the operators ``similarity``, ``crossover``, ``mutate``,
  ``select_parents``, ``deduplicate``, ``random_population``, ``seed_population``; one generation ``ga_step``; the
  fitness ``qdsega_fitness``;
- Q-learning (:mod:`qdsega_torch.learning`): ``learn`` and the greedy trial ``greedy_trial``;
- evaluation (:mod:`qdsega_torch.evaluation`): the learned controller as a TorchRL policy
  (``qtable_policy``) and the reference ones (``reference_policy``); the episodes
  (``evaluation_episodes``) and a controller judged on them (``evaluate_policy``,
  ``evaluate_controller``, ``evaluate_references``); a trained moving-target configuration
  judged in physics and on its model (``evaluate_configuration``).

The robot, the task, the envs and the transition models are in :mod:`envs`. Names load on first
use (module ``__getattr__``), so ``import qdsega_torch`` imports neither torch nor a sub-package,
and importing a sub-package does not load the others.
"""

from __future__ import annotations

import importlib
TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (static tools read it as True)

_EXPORTS: dict[str, str] = {
    # the generation loop
    "QDSEGA": "qdsega_torch.qdsega",
    "QDSEGAConfig": "qdsega_torch.qdsega",
    # the GA
    "GAConfig": "qdsega_torch.ga.generation",
    "ga_step": "qdsega_torch.ga.generation",
    "FitnessConfig": "qdsega_torch.ga.fitness",
    "qdsega_fitness": "qdsega_torch.ga.fitness",
    "similarity": "qdsega_torch.ga.operators",
    "crossover": "qdsega_torch.ga.operators",
    "mutate": "qdsega_torch.ga.operators",
    "select_parents": "qdsega_torch.ga.operators",
    "deduplicate": "qdsega_torch.ga.operators",
    "random_population": "qdsega_torch.ga.operators",
    "seed_population": "qdsega_torch.ga.operators",
    # Q-learning
    "QLearningConfig": "qdsega_torch.learning.qlearning",
    "learn": "qdsega_torch.learning.qlearning",
    "greedy_trial": "qdsega_torch.learning.qlearning",
    # evaluation
    "qtable_policy": "qdsega_torch.evaluation.policy",
    "reference_policy": "qdsega_torch.evaluation.references",
    "evaluate_references": "qdsega_torch.evaluation.references",
    "evaluation_episodes": "qdsega_torch.evaluation.measures",
    "evaluate_policy": "qdsega_torch.evaluation.measures",
    "evaluate_controller": "qdsega_torch.evaluation.measures",
    "evaluate_configuration": "qdsega_torch.evaluation.moving_target",
}

__all__ = list(_EXPORTS)

if TYPE_CHECKING:  # what static tools see; at run time the names load on first use
    from .evaluation.measures import evaluate_controller, evaluate_policy, evaluation_episodes
    from .evaluation.moving_target import evaluate_configuration
    from .evaluation.policy import qtable_policy
    from .evaluation.references import evaluate_references, reference_policy
    from .ga.fitness import FitnessConfig, qdsega_fitness
    from .ga.generation import GAConfig, ga_step
    from .ga.operators import (crossover, deduplicate, mutate, random_population, seed_population, select_parents,
                               similarity)
    from .learning.qlearning import QLearningConfig, greedy_trial, learn
    from .qdsega import QDSEGA, QDSEGAConfig


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
