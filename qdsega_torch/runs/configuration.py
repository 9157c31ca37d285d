"""One way to run a configuration: :func:`train_configuration` trains one QDSEGA configuration to its
last generation on either backend, resuming from its checkpointed progress, and :class:`RunContext`
owns what a recipe run holds while it trains::

    with RunContext(script=__file__, out=out, checkpoint=ckpt, backend=args.backend, address=args.address,
                    total=steps, save=lambda: save_checkpoint(ckpt, state, config_fingerprint=fp)) as run:
        model = run.own(make_transition_model(args.model))        # closed when the run ends
        trained = train_configuration(qdsega_config, model, name="proposed", experiments=B, seed=0,
                                      progress=progress, writer_dir=out / "tb" / name, run=run)

  Ctrl-C / SIGTERM  ->  finish the generation, checkpoint  ->  close the models, stop Ray
                    ->  "Resume with: ... --resume out"     ->  exit 130

Local or Ray give the same results (experiment b draws only from its own generator), both checkpoint
after every generation, and either resumes the other's checkpoint.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from envs.task import TaskConfig
from envs.transitions.models import make_transition_model

from ..qdsega import QDSEGA, QDSEGAConfig
from .recipe_run import Interrupted, handle_signals, progress_bar, resume_command
from .training_loop import run_generations

if TYPE_CHECKING:
    from envs.transitions.protocol import TransitionModel

    from ..active_measurement import ActiveConfig

BACKENDS = ("local", "ray")
"""Where a configuration's experiments train: this process, or shards on a Ray cluster."""


class RunContext:
    """A recipe run's resources and its stop path, as a context manager.

    Entering starts (or joins) Ray with ``backend="ray"`` (``address`` as ``--address``), turns
    SIGINT / SIGTERM into a stop at the next checkpoint and opens the progress bar (``total`` steps,
    ``done`` of them already). :meth:`save` checkpoints (the ``save`` given) and honours a pending
    stop; :meth:`own` hands it a model (or anything with ``close``) to close at the end. Leaving closes
    what it owns and stops Ray, whichever way the run ended; a stop prints where the checkpoint is and
    the command that resumes it, and exits with status 130.
    """

    def __init__(self, *, script: str, out: Path, checkpoint: Path, save: Callable[[], None], total: int,
                 done: int = 0, backend: str = "local", address: str | None = None):
        if backend not in BACKENDS:
            raise ValueError(f"--backend {backend!r} is unknown; choose one of {', '.join(BACKENDS)}")
        self.script, self.out, self.checkpoint = script, Path(out), Path(checkpoint)
        self.backend, self.address = backend, address
        self._save, self._total, self._done = save, total, done
        self._owned: list = []
        self._signals = self._bar = None
        self.bar = None
        self._stop = None

    def __enter__(self) -> "RunContext":
        if self.backend == "ray":
            from .distributed import ray_init

            ray_init(self.address)
        self._signals = handle_signals()
        self._stop = self._signals.__enter__()
        self._bar = progress_bar(self._total)
        self.bar = self._bar.__enter__()
        if self._done:
            self.bar.update(self._done)
        return self

    def own(self, resource):
        """``resource`` (a transition model, ...), closed when the run ends; returned as given."""
        if resource is not None:
            self._owned.append(resource)
        return resource

    def save(self) -> None:
        """Checkpoint, then stop here (:class:`Interrupted`) if a signal arrived since the last one."""
        self._save()
        self._stop.check()

    def close(self) -> None:
        """Close what the run owns (last owned first) and stop Ray; safe to call twice."""
        while self._owned:
            self._owned.pop().close()
        if self.backend == "ray":
            from .distributed import ray_shutdown

            ray_shutdown()

    def __exit__(self, kind, error, traceback) -> bool:
        try:
            self._bar.__exit__(kind, error, traceback)
            self._signals.__exit__(kind, error, traceback)
        finally:
            self.close()
        if isinstance(error, Interrupted):
            print(f"\n{error}: stopped; the last checkpoint is {self.checkpoint}.\n"
                  f"Resume with: {resume_command(self.script, self.out)}", file=sys.stderr)
            raise SystemExit(130)
        return False


@dataclass(frozen=True)
class ActiveTraining:
    """Active measurement while a configuration trains (``--active``): its options and the truth
    (a physics model) the refitted model is measured against."""

    config: ActiveConfig
    truth: TransitionModel  # physics


def worker_count(workers: int | None) -> int:
    """``--workers`` as a number of processes: as given, or (``None``) the machine's cores."""
    return workers or os.cpu_count() or 1


def open_models(run: RunContext, kind: str, *, workers: int | None, cache_dir: str | None,
                active: ActiveConfig | None = None) -> tuple[object, ActiveTraining | None]:
    """The run's training model (``--model kind``; ``workers`` measuring processes, default every core)
    and, with ``active`` (``--active-*``), what active measurement needs:
    the physics model on the same cache as the truth. Both are owned by ``run`` (closed when it ends)."""
    workers = worker_count(workers)
    model = run.own(make_transition_model(kind, workers=workers, cache_dir=cache_dir or None))
    if active is None:
        return model, None
    truth = run.own(make_transition_model("physics", workers=workers, cache_dir=cache_dir or None))
    return model, ActiveTraining(active, truth)


def train_configuration(config: QDSEGAConfig, model, *, name: str, experiments: int, seed: int, progress: dict,
                        writer_dir: Path, run: RunContext, task_config: TaskConfig | None = None,
                        qlearning_backend: str = "auto", device: str = "cpu", model_kind: str | None = None,
                        cache_dir: str | None = None, active: ActiveTraining | None = None):
    """Train one configuration's ``experiments`` to ``config.generations`` with ``run.backend``,
    continuing from ``progress["qdsega"]`` (a checkpointed state, or ``None``); each generation goes
    into ``progress["history"]``, TensorBoard under ``writer_dir`` and a checkpoint (``run.save``).

    Returns the model the final controllers were trained on: ``model``, or with ``active`` the
    configuration's own refitted one. With Ray every shard builds its model by name (``model_kind``,
    default ``model.kind``; ``cache_dir`` for physics) and ``active`` is refused (it refits one model
    in this process)."""
    if run.backend == "ray":
        if active is not None:
            raise ValueError("active measurement refits one model in this process: use --backend local with --active")
        from .distributed import run_generations_ray

        run_generations_ray(config.to_dict(), experiments=experiments, seed=seed, name=name, progress=progress,
                            writer_dir=writer_dir, bar=run.bar, save=run.save,
                            cache_dir=str(Path(cache_dir).resolve()) if cache_dir else None,
                            model=model_kind or model.kind, qlearning_backend=qlearning_backend, device=device,
                            task=None if task_config is None else dataclasses.asdict(task_config))
        return model
    runner = QDSEGA(config, model, experiments=experiments, seed=seed, task_config=task_config,
                    backend=qlearning_backend, device=device)
    if progress.get("qdsega") is not None:
        runner.load_state_dict(progress["qdsega"])
    measurement = None
    if active is not None:
        from envs.transitions.active import PairSource

        from ..active_measurement import ActiveMeasurement

        measurement = ActiveMeasurement(active.config, model, PairSource(active.truth), seed=seed)
        if progress.get("active") is not None:
            pairs = len(progress["active"]["keys"])
            if pairs:  # a cache that was lost is measured again here, pair by pair: say so, it can take an hour
                run.bar.write(f"{name}: the {pairs:,} measured pairs the checkpoint names, from the pair cache "
                              "(measured again in physics where it lacks them)")
            measurement.load_state_dict(progress["active"])
        runner.model = measurement.training_model
    run_generations(runner, name=name, progress=progress, writer_dir=writer_dir, bar=run.bar, save=run.save,
                    active=measurement)
    return runner.model


__all__ = ["BACKENDS", "RunContext", "ActiveTraining", "worker_count", "open_models", "train_configuration"]
