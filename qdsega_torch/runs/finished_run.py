"""What the recipes that study a finished run share: its options, and its folder read back.

``recipes/replay_gap.py``, ``recipes/close_controllers.py``, ``recipes/controller_turns.py`` and
``recipes/heading_frame_tables.py`` each take a finished run's folder (its ``results.json`` and ``checkpoint.pt``), the learned model's weights it trained on,
the physics cache, and write one JSON file::

    FinishedRunArgs (run, weights, cache_dir, workers, json)  --+--> read_finished_run(run, recipe) -> (results, state)
                                                                +--> trained_model(weights) -> the learned model

The two that walk physics episodes again choose its heading frame (``--heading-frame``, checked by
:func:`check_heading_frame`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from envs.robot import HEADING_FRAMES

from .checkpoint import load_checkpoint
from .run_args import DEFAULT_CACHE_DIR

__all__ = ["FinishedRunArgs", "read_finished_run", "trained_model", "output_path", "check_heading_frame"]


@dataclass
class FinishedRunArgs:
    """Options of a study of a finished run."""

    run: str
    """The finished run's folder (``results.json`` and ``checkpoint.pt``)."""
    weights: str | None = None
    """The learned model's weights the run trained on (default: the shipped weights of the default robot; a run
    on other weights is refused by digest)."""
    cache_dir: str = DEFAULT_CACHE_DIR
    """Where the measured pairs are cached (the physics-measured model's store)."""
    workers: int = 1
    """Processes measuring pairs in PyBullet (only pairs missing from the cache are measured)."""
    json: str | None = None
    """Output file (default: in the run's folder, named after the study)."""


def read_finished_run(folder: str | Path, *, recipe: str) -> tuple[dict, dict]:
    """``(results.json, checkpoint state)`` of a finished ``recipe`` run's ``folder``; ``SystemExit`` naming
    what is missing (the committed ``docs/results`` folders keep no checkpoint)."""
    folder = Path(folder)
    for name in ("results.json", "checkpoint.pt"):
        if not (folder / name).is_file():
            raise SystemExit(f"{folder}: no {name} (a finished recipes/{recipe} run's folder holds both)")
    return (json.loads((folder / "results.json").read_text()),
            load_checkpoint(folder / "checkpoint.pt", config_fingerprint=None))


def trained_model(weights: str | None):
    """The learned model of ``weights`` (default: the shipped one)."""
    from envs.transitions.learned import LearnedTransitionModel

    return LearnedTransitionModel.load(weights) if weights else LearnedTransitionModel.default()


def output_path(args: FinishedRunArgs, name: str) -> Path:
    """``args.json``, or ``<run>/<name>``."""
    return Path(args.json) if args.json else Path(args.run) / name


def check_heading_frame(value: str) -> str:
    """``value`` if it names one of :data:`envs.robot.HEADING_FRAMES`, else ``SystemExit`` naming them."""
    if value not in HEADING_FRAMES:
        raise SystemExit(f"--heading-frame must be one of {HEADING_FRAMES}, got {value!r}")
    return value
