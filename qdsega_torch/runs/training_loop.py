"""The training loop the recipes share: generations with logging and a checkpoint after each."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from . import tensorboard as tb
from ..active_measurement import ActiveMeasurement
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
    active: ActiveMeasurement | None = None,
) -> None:
    """Run ``runner`` to its last generation: log each to TensorBoard, append it to
    ``progress["history"]``, store the runner's state in ``progress["qdsega"]`` and call ``save``
    (which checkpoints and honours a pending Ctrl-C). The last generation keeps its population.

    ``active``: after each generation, active measurement (measure, refit, the runner's model replaced);
    its round goes into the generation's history entry (``"active"``) and its state (the refitted
    weights) into ``progress["active"]``, checkpointed with the runner's. With the closure on
    (``active.config.close``, ``--active-close``) the last generation's controllers are closed
    (:meth:`ActiveMeasurement.close`) once, after the last generation: its record goes into
    ``progress["closure"]`` and the closed state into ``progress["qdsega"]``, checkpointed (a run stopped
    during the closure closes again from the last generation's checkpoint: the same draws, its pairs
    cache hits)."""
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
            entry = history_entry(record)
            if active is not None:
                bar.set_description(f"active measurement {name} gen {runner.generation}/{generations}")
                round_ = active.after_generation(runner)
                if round_ is not None:
                    entry["active"] = round_
                progress["active"] = active.state_dict()
            progress["history"].append(entry)
            progress["qdsega"] = runner.state_dict()
            save()
            bar.update(1)
        if active is not None and active.config.close and progress.get("closure") is None:
            bar.set_description(f"closure {name}")
            progress["closure"] = active.close(runner, log=lambda msg: bar.set_description(f"{name}: {msg}"))
            progress["active"] = active.state_dict()
            progress["qdsega"] = runner.state_dict()
            save()
    finally:
        writer.close()
