"""The training loop the recipes share: generations with logging and a checkpoint after each."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from . import tensorboard as tb
from ..qdsega import QDSEGA, GenerationRecord


def history_entry(record: GenerationRecord) -> dict:
    """What a run keeps of a generation (JSON-able; it goes into checkpoints and results)."""
    return {
        "generation": record.generation,
        "gain_mean": round(float(record.gain.mean()), 4),
        "gain": [round(float(x), 4) for x in record.gain],
        "proposal_gain": [round(float(x), 4) for x in record.proposal_gain],
        "training_shares": [round(float(x), 4) for x in record.bearing_shares.double().mean(0)],
        "fitness_mean": round(float(record.fitness.double().mean()), 3),
        "unique_postures": float(record.unique.double().mean()),
        "mate_found": [int(record.crossover_crossed.sum()), int(record.crossover_attempted.sum())],
        "pairs_measured": record.pairs_measured,
    }


def run_generations(
    runner: QDSEGA, *, name: str, progress: dict, writer_dir: Path, bar, save: Callable[[], None],
) -> None:
    """Run ``runner`` to its last generation: log each to TensorBoard, append it to
    ``progress["history"]``, store the runner's state in ``progress["qdsega"]`` and call ``save``
    (which checkpoints and honours a pending Ctrl-C). The last generation keeps its population."""
    generations = runner.config.generations
    # resume: drop events from the generation we restart at, so no step is duplicated
    writer = tb.open_writer(writer_dir, resume_step=runner.generation + 1)
    progress["writer_dir"] = str(writer_dir)
    try:
        while runner.generation < generations:
            bar.set_description(f"train {name} gen {runner.generation + 1}/{generations}")
            record = runner.step(evolve=runner.generation + 1 < generations)
            tb.log_generation(writer, record, cache_hit_rate=runner.model.hit_rate)
            writer.flush()
            progress["history"].append(history_entry(record))
            progress["qdsega"] = runner.state_dict()
            save()
            bar.update(1)
    finally:
        writer.close()
