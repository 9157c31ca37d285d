"""Run QDSEGA experiments as Ray tasks (``--backend ray``); Ray is an optional extra.

Experiments are independent (experiment ``b`` draws only from its own generator, seeded from
``(seed, b)``; transition measurements are deterministic), so a configuration's experiments can
be split into shards that train in separate processes or machines and then be merged back in
experiment order: the merged records equal those of one batched run. Each shard task builds its
own transition model (physics: a :class:`envs.PostureTransitionModel` with ``workers=1``), so a
cluster measures and learns in parallel.

Nothing here imports Ray at module import time: the local backend never needs it.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import torch

from ..qdsega import GenerationRecord

RAY_MISSING = "--backend ray needs Ray: pip install .[ray]"


def _import_ray():
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(RAY_MISSING) from exc
    return ray


def ray_init(address: str | None = None, **kwargs):
    """Connect to the Ray cluster at ``address`` (``"auto"``, ``"ray://host:10001"``, ...) or,
    with ``None``, start (or join, if ``RAY_ADDRESS`` is set) a local instance using all cores.
    Does nothing when Ray is already initialised. Returns the ``ray`` module."""
    ray = _import_ray()
    if ray.is_initialized():
        return ray
    if address is None and not os.environ.get("RAY_ADDRESS"):
        kwargs.setdefault("num_cpus", os.cpu_count() or 1)
    kwargs.setdefault("include_dashboard", False)
    kwargs.setdefault("log_to_driver", True)
    ray.init(address=address, **kwargs)
    global _STARTED
    _STARTED = True
    return ray


_STARTED = False


def ray_shutdown() -> None:
    """Disconnect from Ray if :func:`ray_init` connected (a local instance it started stops)."""
    global _STARTED
    if _STARTED:
        _import_ray().shutdown()
        _STARTED = False


def available_cpus() -> int:
    """CPUs of the connected Ray cluster (at least 1)."""
    ray = _import_ray()
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def shard_experiments(experiments: int, shards: int) -> list[list[int]]:
    """Split experiment ids ``0..experiments-1`` into at most ``shards`` contiguous, balanced,
    non-empty shards (the first ones get the extra experiment): ``(5, 2) -> [[0, 1, 2], [3, 4]]``."""
    if experiments < 1 or shards < 1:
        raise ValueError(f"experiments and shards must be >= 1, got {experiments}, {shards}")
    shards = min(shards, experiments)
    size, extra = divmod(experiments, shards)
    out, start = [], 0
    for i in range(shards):
        stop = start + size + (1 if i < extra else 0)
        out.append(list(range(start, stop)))
        start = stop
    return out


def map_shards(fn: Callable, shards: Sequence[Any], *, num_cpus: float = 1, **kwargs) -> list:
    """``[fn(shard, **kwargs) for shard in shards]``, each call one Ray task (``fn`` and its
    arguments must be picklable); results come back in the order of ``shards``."""
    ray = _import_ray()
    if not ray.is_initialized():
        ray_init(None)
    remote = ray.remote(num_cpus=num_cpus)(fn)
    refs = [remote.remote(shard, **kwargs) for shard in shards]
    return ray.get(refs)


# ----------------------------------------------------------------------------- QDSEGA shards
def slice_state(state: dict, positions: Sequence[int]) -> dict:
    """The part of a :meth:`QDSEGA.state_dict` for the experiments at ``positions`` (batch indices)."""
    idx = torch.as_tensor(list(positions), dtype=torch.int64)
    return {
        "population": state["population"][idx].clone(),
        "q_table": state["q_table"][idx].clone(),
        "generation": state["generation"],
        "generators": [state["generators"][i] for i in positions],
        "experiment_ids": [state["experiment_ids"][i] for i in positions],
    }


def merge_states(states: Sequence[dict]) -> dict:
    """Inverse of :func:`slice_state` for shards given in experiment order."""
    generations = {s["generation"] for s in states}
    if len(generations) != 1:
        raise ValueError(f"shards are at different generations: {sorted(generations)}")
    return {
        "population": torch.cat([s["population"] for s in states]),
        "q_table": torch.cat([s["q_table"] for s in states]),
        "generation": states[0]["generation"],
        "generators": [g for s in states for g in s["generators"]],
        "experiment_ids": [b for s in states for b in s["experiment_ids"]],
    }


_PER_EXPERIMENT = ("gain", "proposal_gain", "fitness", "mean_hamming", "unique", "crossover_attempted", "crossover_crossed",
                   "bearing_shares", "mean_return", "q_values")


def merge_records(records: Sequence[GenerationRecord]) -> GenerationRecord:
    """One generation's records of several shards (in experiment order) as one record: the
    per-experiment tensors are concatenated along the experiment dim (so means over experiments
    equal a batched run's); counts are summed, throughput summed, elapsed time is the slowest shard's."""
    first = records[0]
    if any(r.generation != first.generation for r in records):
        raise ValueError("records of different generations")
    merged = {name: torch.cat([getattr(r, name) for r in records]) for name in _PER_EXPERIMENT}
    return dataclasses.replace(
        first, **merged,
        pairs_measured=sum(r.pairs_measured for r in records),
        pairs_looked_up=sum(r.pairs_looked_up for r in records),
        learn_steps_per_s=sum(r.learn_steps_per_s for r in records),
        elapsed_s=max(r.elapsed_s for r in records),
    )


class ShardRunner:
    """One shard of a configuration's experiments, kept alive across generations (a Ray actor in
    :func:`run_generations_ray`): its QDSEGA runner and transition model are built once, and
    :meth:`step` runs one generation and hands back its record and state, so the driver can
    checkpoint every generation. Built from a checkpointed state slice, it continues exactly."""

    def __init__(self, experiment_ids: list[int], *, config: dict, seed: int, state: dict | None = None,
                 cache_dir: str | None = None, model: str = "physics", qlearning_backend: str = "auto",
                 device: str = "cpu", task: dict | None = None):
        from envs.task import TaskConfig
        from envs.transitions.models import make_transition_model

        from ..qdsega import QDSEGA, QDSEGAConfig

        torch.set_num_threads(1)
        self.config = QDSEGAConfig.from_dict(config)
        self.flush = cache_dir is not None and model == "physics"
        self.transitions = make_transition_model(model, workers=1, cache_dir=cache_dir)
        self.runner = QDSEGA(self.config, self.transitions, experiments=list(experiment_ids), seed=seed,
                             task_config=None if task is None else TaskConfig(**task), backend=qlearning_backend,
                             device=device)
        if state is not None:
            self.runner.load_state_dict(state)

    def pid(self) -> int:
        """The process this shard runs in (what a test kills)."""
        return os.getpid()

    def step(self) -> dict:
        """One generation: ``{"record", "hits", "misses" (the model's cumulative counts), "state"}``;
        the new pairs are on disk (physics with a cache) before it returns."""
        runner = self.runner
        record = runner.step(evolve=runner.generation + 1 < self.config.generations)
        if self.flush:
            self.transitions.flush()
        return {"record": record, "hits": self.transitions.hits, "misses": self.transitions.misses,
                "state": runner.state_dict()}

    def close(self) -> None:
        self.transitions.close()


MAX_SHARD_RESTARTS = 3
"""How many times in a row one generation is retried after a shard's process died (Ray's
``RayActorError``) before the run gives up: each retry rebuilds every shard from the last
checkpointed generation."""


def train_shard(experiment_ids: list[int], *, config: dict, seed: int, state: dict | None = None,
                **shard_options) -> dict:
    """A :class:`ShardRunner` run to its last generation in this process: ``{"records": [GenerationRecord
    per generation run], "hits": [...], "misses": [...] (the model's cumulative counts after each),
    "state": the final state_dict, "transitions": the model's stats()}`` (what a shard's actor hands
    the driver, gathered; no TensorBoard, no checkpoint)."""
    shard = ShardRunner(experiment_ids, config=config, seed=seed, state=state, **shard_options)
    try:
        outs = [shard.step() for _ in range(shard.runner.generation, shard.config.generations)]
        return {"records": [o["record"] for o in outs], "hits": [o["hits"] for o in outs],
                "misses": [o["misses"] for o in outs], "state": outs[-1]["state"] if outs else shard.runner.state_dict(),
                "transitions": shard.transitions.stats()}
    finally:
        shard.close()


def run_generations_ray(config: dict, *, experiments: int, seed: int, name: str, progress: dict, writer_dir: Path,
                        bar, save: Callable[[], None], **shard_options) -> None:
    """The Ray counterpart of :func:`qdsega_torch.runs.training_loop.run_generations`: train the
    ``experiments`` of one configuration (``config``: a ``QDSEGAConfig.to_dict()``) to its last
    generation, split into contiguous shards (one per Ray CPU, at most one per experiment), each a
    :class:`ShardRunner` actor built with ``shard_options`` (``cache_dir``, ``model``,
    ``qlearning_backend``, ``device``, ``task``: a ``TaskConfig`` as a dict, default the default task).

    Every generation, each shard runs one generation; the driver merges the shards' records in
    experiment order, logs them through the same TensorBoard / history code as the local loop (so
    the results are the same), stores the merged state in ``progress["qdsega"]`` and calls ``save``:
    the checkpoint granularity is one generation, as with the local backend. A shard whose process
    dies (a lost node, an OOM kill) costs that generation only: every shard is rebuilt from the
    last saved state and the generation is run again (at most :data:`MAX_SHARD_RESTARTS` times in a
    row); ``progress["ray"]`` gets each call's shard sizes, wall time and restarts
    (``{"generation", "error"}``)."""
    from ray.exceptions import RayActorError

    from . import tensorboard as tb
    from .training_loop import history_entry

    ray = _import_ray()
    if not ray.is_initialized():
        ray_init(None)
    progress["writer_dir"] = str(writer_dir)
    done = progress["qdsega"]["generation"] if progress["qdsega"] is not None else 0
    generations = config["generations"]
    if done >= generations:
        return
    shards = shard_experiments(experiments, available_cpus())
    remote = ray.remote(num_cpus=1, max_restarts=0)(ShardRunner)
    call = {"shards": [len(ids) for ids in shards], "restarts": []}
    progress.setdefault("ray", []).append(call)

    def build() -> list:
        state = progress["qdsega"]
        positions = iter(range(experiments))
        starts = [None if state is None else slice_state(state, [next(positions) for _ in ids]) for ids in shards]
        return [remote.remote(ids, config=config, seed=seed, state=start, **shard_options)
                for ids, start in zip(shards, starts)]

    def stop(actors: list) -> None:
        for actor in actors:
            ray.kill(actor)

    t0 = time.perf_counter()
    actors = build()
    writer = tb.open_writer(writer_dir, resume_step=done + 1)
    failures = 0
    try:
        while progress["qdsega"] is None or progress["qdsega"]["generation"] < generations:
            generation = 1 if progress["qdsega"] is None else progress["qdsega"]["generation"] + 1
            bar.set_description(f"train {name} gen {generation}/{generations} on Ray ({len(shards)} shards)")
            try:
                outs = ray.get([actor.step.remote() for actor in actors])
            except RayActorError as error:
                failures += 1
                call["restarts"].append({"generation": generation, "error": type(error).__name__})
                if failures > MAX_SHARD_RESTARTS:
                    raise RuntimeError(f"{name}: generation {generation} lost a shard {failures} times in a row "
                                       f"({type(error).__name__}); the last checkpoint holds generation "
                                       f"{generation - 1}") from error
                stop(actors)
                actors = build()  # from the last saved generation: the lost one is run again
                continue
            failures = 0
            record = merge_records([o["record"] for o in outs])
            hits, misses = sum(o["hits"] for o in outs), sum(o["misses"] for o in outs)
            tb.log_generation(writer, record, cache_hit_rate=hits / (hits + misses) if hits + misses else 0.0)
            writer.flush()
            progress["history"].append(history_entry(record))
            progress["qdsega"] = merge_states([o["state"] for o in outs])
            call["elapsed_s"] = round(time.perf_counter() - t0, 2)
            save()
            bar.update(1)
        try:
            ray.get([actor.close.remote() for actor in actors])
        except RayActorError:  # a shard lost after its last generation was saved: nothing to redo
            pass
    finally:
        writer.close()
        stop(actors)


__all__ = ["ray_init", "ray_shutdown", "available_cpus", "shard_experiments", "map_shards", "slice_state",
           "merge_states", "merge_records", "train_shard", "ShardRunner", "MAX_SHARD_RESTARTS",
           "run_generations_ray", "RAY_MISSING"]
