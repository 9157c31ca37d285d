"""The robot's posture-transition models, by name (what a recipe's ``--model`` picks).

- ``"physics"``: :class:`envs.PostureTransitionModel`: every transition measured once in PyBullet
  (in ``workers`` processes) and cached (on disk under ``cache_dir`` when given).
- ``"quasi-static"``: :class:`envs.transitions.quasi_static.QuasiStaticModel`: the robot as a statically stable
  walker in batched tensor math (no PyBullet, nothing measured or cached).
- ``"learned"``: :class:`envs.transitions.learned.LearnedTransitionModel`: an ensemble of small networks
  fitted to the pairs physics measured, the weights the package ships for the robot (a labelled fast
  model, not physics; nothing measured or cached).

All three satisfy :class:`envs.transitions.TransitionModel` (``table(population)``, ``model(src, dst)``,
``.kind``: the name above, ...), so the algorithm and the envs take either; results say which one
made their numbers. Any of them corrected by in-context observations
(:class:`envs.transitions.corrected.CorrectedModel`) is named by its kind too: ``"<base>+corrected"``
(``make_transition_model("learned+corrected", experiments=4)``), so ``make_transition_model(m.kind, ...)``
builds a model of ``m``'s kind. :func:`register_transition_model` adds a model of one's own.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

from ..robot import RobotConfig
from .protocol import TransitionModel


@dataclass(frozen=True)
class ModelEntry:
    """One name of :data:`TRANSITION_MODELS`: ``build(config, *, cache_dir, workers)`` returns the model
    (whose ``.kind`` is the name); ``summary`` says what it is, for ``--help`` and errors."""

    build: Callable[..., TransitionModel]
    summary: str


def _physics(config: RobotConfig | None, *, cache_dir, workers) -> TransitionModel:
    from .measured_model import PostureTransitionModel

    return PostureTransitionModel(config, workers=workers, cache_dir=cache_dir)


def _quasi_static(config: RobotConfig | None, *, cache_dir, workers) -> TransitionModel:
    from .quasi_static import QuasiStaticModel  # lazy: its module may not be there in every checkout

    return QuasiStaticModel(config)


def _learned(config: RobotConfig | None, *, cache_dir, workers) -> TransitionModel:
    from .learned import LearnedTransitionModel

    return LearnedTransitionModel.default(config)


TRANSITION_MODELS: dict[str, ModelEntry] = {
    "physics": ModelEntry(_physics, "every transition measured once in PyBullet and cached (ground truth)"),
    "quasi-static": ModelEntry(_quasi_static, "a statically stable walker in tensor math (a labelled fast model)"),
    "learned": ModelEntry(_learned, "an ensemble fitted to measured pairs, the shipped weights (a labelled fast model)"),
}
"""The transition models by name (the recipes' ``--model`` choices are its keys); each builds with
:func:`make_transition_model`, and ``"<name>+corrected"`` builds it corrected (:data:`CORRECTED`)."""

CORRECTED = "+corrected"
"""The suffix of a corrected model's kind (:class:`~envs.transitions.corrected.CorrectedModel`)."""


def register_transition_model(name: str, build: Callable[..., TransitionModel], *, summary: str) -> None:
    """Add a model to :data:`TRANSITION_MODELS`: ``build(config, *, cache_dir, workers)`` must return a
    :class:`TransitionModel` whose ``.kind`` is ``name``. A name taken, empty or ending in
    :data:`CORRECTED` is a ``ValueError``."""
    if not isinstance(name, str) or not name or name.endswith(CORRECTED):
        raise ValueError(f"a model name is a non-empty string not ending in {CORRECTED!r}, got {name!r}")
    if name in TRANSITION_MODELS:
        raise ValueError(f"transition model {name!r} is registered already ({TRANSITION_MODELS[name].summary})")
    TRANSITION_MODELS[name] = ModelEntry(build, summary)


def check_model_kind(kind: str) -> str:
    """``kind`` if it names a transition model, else ``ValueError`` naming ``--model`` and the choices."""
    if kind not in TRANSITION_MODELS:
        raise ValueError(f"--model {kind!r} is unknown; choose one of {', '.join(TRANSITION_MODELS)}")
    return kind


def make_transition_model(
    kind: str,
    *,
    config: RobotConfig | None = None,
    cache_dir: str | os.PathLike | None = None,
    workers: int | None = None,
    experiments: int | None = None,
    weight: float = 1.0,
) -> TransitionModel:
    """The transition model named ``kind`` for the robot ``config`` (default ``RobotConfig()``).

    ``cache_dir`` (persistent transition cache) and ``workers`` (measuring processes; ``None`` =
    :class:`PostureTransitionModel`'s default) only concern ``"physics"``: the quasi-static and the
    learned models measure nothing, so they ignore them (a recipe can pass its options unchanged).
    ``"learned"`` loads the shipped weights of ``config``'s robot digest (``ValueError`` if the
    package ships none for it). ``"<name>+corrected"`` wraps model ``name`` in a
    :class:`~envs.transitions.corrected.CorrectedModel` of ``experiments`` (required) and ``weight``.
    """
    if isinstance(kind, str) and kind.endswith(CORRECTED):
        if experiments is None:
            raise ValueError(f"{kind!r} corrects one model per experiment: pass experiments=")
        from .corrected import CorrectedModel

        base = make_transition_model(kind[: -len(CORRECTED)], config=config, cache_dir=cache_dir, workers=workers)
        return CorrectedModel(base, experiments=experiments, weight=weight)
    check_model_kind(kind)
    return TRANSITION_MODELS[kind].build(config, cache_dir=cache_dir, workers=workers)


__all__ = ["TRANSITION_MODELS", "ModelEntry", "CORRECTED", "register_transition_model", "check_model_kind",
           "make_transition_model"]
