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
made their numbers.
"""

from __future__ import annotations

import os

from ..robot import RobotConfig
from .protocol import TransitionModel

TRANSITION_MODELS = ("physics", "quasi-static", "learned")
"""The names :func:`make_transition_model` knows (the recipes' ``--model`` choices)."""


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
) -> TransitionModel:
    """The transition model named ``kind`` for the robot ``config`` (default ``RobotConfig()``).

    ``cache_dir`` (persistent transition cache) and ``workers`` (measuring processes; ``None`` =
    :class:`PostureTransitionModel`'s default) only concern ``"physics"``: the quasi-static and the
    learned models measure nothing, so they ignore them (a recipe can pass its options unchanged).
    ``"learned"`` loads the shipped weights of ``config``'s robot digest (``ValueError`` if the
    package ships none for it).
    """
    check_model_kind(kind)
    if kind == "physics":
        from .measured_model import PostureTransitionModel

        return PostureTransitionModel(config, workers=workers, cache_dir=cache_dir)
    if kind == "learned":
        from .learned import LearnedTransitionModel

        return LearnedTransitionModel.default(config)
    from .quasi_static import QuasiStaticModel  # lazy: its module may not be there in every checkout

    return QuasiStaticModel(config)


__all__ = ["TRANSITION_MODELS", "check_model_kind", "make_transition_model"]
