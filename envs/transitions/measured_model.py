"""The posture transition model: what one posture step does, measured in PyBullet and cached.

QDSEGA's Q-learning runs on a *model* of the robot: for a pair of postures (``src``,
``dst``) the model gives the body-frame motion of one step from ``src`` to ``dst`` and
whether the robot ends stuck. :class:`PostureTransitionModel` is the front of three modules:

- :mod:`envs.transitions.measurement` measures pairs with :class:`envs.robot.LeggedRobot`, in this
  process or in worker processes. Its "Measurement semantics": ``src`` is settled once at the
  origin, every destination's step starts from that restored state, and ``delta`` is the motion in
  the body frame of the settled robot, so a result is bit-identical however it was measured.
- :mod:`envs.transitions.store` caches them: one in-memory cache per robot-config digest shared
  by the process, and with ``cache_dir`` checksummed shard files written atomically (its
  "Caching" section documents the format and what happens to a corrupt shard).
- this module: the queries (:meth:`~PostureTransitionModel.__call__`, ``table``, ``prefetch``),
  the hit/miss counts and the lifetime (``close``, the context manager, interpreter exit).

Workers: ``workers=1`` (the default) measures in this process, so a plain script needs no
``if __name__ == "__main__":`` guard. ``workers >= 2`` measures in a process pool started on first
need; a script asking for it needs the guard, and one that lacks it gets a ``RuntimeError`` saying
so before any worker starts (see :mod:`envs.transitions.measurement`).
"""

from __future__ import annotations

import atexit
import os
import threading
import time
import weakref
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from ..posture import NUM_LEGS, NUM_POSTURES, posture_from_index, posture_index, validate_genes
from ..robot import RobotConfig
from ..task import is_stuck
from .measurement import TransitionMeasurer
from .measurement import measure_group as _measure_group  # noqa: F401  (kept importable from here)
from .store import (
    FLAG_BELLY, FLAG_FALLEN, SHARD_MAGIC, SHARD_VERSION, CacheDir, PairStore, clear_shared_stores, shared_store,
)

__all__ = ["PostureTransitionModel", "SHARD_MAGIC", "SHARD_VERSION"]


FLUSH_EVERY_PAIRS = 4096
"""A large query is measured in chunks of about this many pairs, each written to ``cache_dir`` as it ends,
so an interrupted measurement (a stop, a lost machine) keeps what it measured: at 2 workers a chunk is
a few minutes of physics. Chunks end at a source posture's last pair (a source is settled once)."""


def _source_chunks(keys: np.ndarray, size: int) -> list[np.ndarray]:
    """Sorted unique pair ``keys`` cut into consecutive chunks of at least ``size`` pairs (the last may be
    smaller), never between two pairs of one source posture::

        keys by source   | a a a | b b | c c c c | d |      size = 4
        chunks           | a a a   b b | c c c c | d |
    """
    if len(keys) == 0:
        return []
    sources = keys // NUM_POSTURES
    last_of_source = np.flatnonzero(np.diff(sources)) + 1  # where a new source begins
    cuts, start = [], 0
    for boundary in last_of_source:
        if boundary - start >= size:
            cuts.append(boundary)
            start = boundary
    return np.split(keys, cuts)


# =============================================================================== the model
_LIVE: "weakref.WeakSet[PostureTransitionModel]" = weakref.WeakSet()


@atexit.register
def _close_all() -> None:  # pragma: no cover - runs at interpreter exit
    for model in list(_LIVE):
        try:
            model.close()
        except Exception:
            pass


class PostureTransitionModel:
    """Measured, cached posture transitions ``(src, dst) -> (delta, stuck, fallen, belly_contact)``.

    Args:
        robot_config: the robot (default ``RobotConfig()``); its digest keys the caches.
        workers: processes that measure (default 1: in this process). ``>= 2`` starts a pool of
            worker processes on the first miss; a script asking for it needs the
            ``if __name__ == "__main__":`` guard (see :mod:`envs.transitions.measurement`).
        cache_dir: persist measured pairs in ``cache_dir/<digest>/`` (see :mod:`envs.transitions.store`).
        private_cache: use an in-memory cache of this model's own instead of the process-wide one.
    """

    kind = "physics"
    """Which model made a result (:class:`envs.transitions.quasi_static.QuasiStaticModel` says ``"quasi-static"``)."""

    def __init__(
        self,
        robot_config: RobotConfig | None = None,
        *,
        workers: int | None = None,
        cache_dir: str | os.PathLike | None = None,
        private_cache: bool = False,
    ):
        self.config = robot_config if robot_config is not None else RobotConfig()
        if not isinstance(self.config, RobotConfig):
            raise TypeError(f"robot_config must be a RobotConfig, got {type(self.config).__name__}")
        self.config.validate()
        if workers is None:
            workers = 1  # in-process: a library object must not need a script's __main__ guard
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
        self.workers = workers
        self.digest = self.config.digest()
        self._store: PairStore = PairStore(self.config) if private_cache else shared_store(self.config)
        self.hits = 0
        self.misses = 0
        self.measure_seconds = 0.0  # wall time of measuring calls, in this process
        self.worker_seconds = 0.0  # wall / CPU time the worker processes spent measuring
        self.worker_cpu_seconds = 0.0
        self._lock = threading.RLock()
        self._measurer = TransitionMeasurer(self.config, workers)
        self._closed = False
        self._dir: CacheDir | None = None
        self.cache_dir = None
        if cache_dir is not None:
            self.cache_dir = self._store.attach_dir(Path(cache_dir)).path
            self._dir = self._store.dirs[str(self.cache_dir)]
            self.reload()
        _LIVE.add(self)

    # ------------------------------------------------------------ public API
    def __call__(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        """Transitions for pairs ``src[i] -> dst[i]``; ``src``, ``dst`` int gene tensors ``[..., 12]``
        of the same shape. Returns a TensorDict with the batch size ``src.shape[:-1]`` on ``src``'s
        device: ``delta`` float32 ``[..., 3]``, ``stuck``, ``fallen``, ``belly_contact`` bool."""
        device = src.device if isinstance(src, torch.Tensor) else torch.device("cpu")
        src_idx, dst_idx, batch = self._pair_indices(src, dst)
        return self._query(src_idx.reshape(-1), dst_idx.reshape(-1), batch, device)

    def table(self, population: torch.Tensor) -> TensorDict:
        """All pairs of a population ``[..., n, 12]``: TensorDict ``[..., n, n]``, entry ``[..., i, j]``
        is the step from individual ``i`` (row, src) to individual ``j`` (column, dst)."""
        device = population.device if isinstance(population, torch.Tensor) else torch.device("cpu")
        genes = validate_genes(population, what="population")
        if genes.ndim < 2:
            raise ValueError(f"population must have shape [..., n, {NUM_LEGS}], got shape {tuple(genes.shape)}")
        idx = posture_index(genes.cpu()).numpy()  # [..., n]
        n = idx.shape[-1]
        src_idx = np.broadcast_to(idx[..., :, None], idx.shape + (n,))
        dst_idx = np.broadcast_to(idx[..., None, :], idx.shape + (n,))
        return self._query(src_idx.reshape(-1), dst_idx.reshape(-1), tuple(idx.shape) + (n,), device)

    def prefetch(self, src: torch.Tensor, dst: torch.Tensor) -> int:
        """Measure the pairs ``src[i] -> dst[i]`` that are not cached yet; returns how many were measured."""
        src_idx, dst_idx, _ = self._pair_indices(src, dst)
        keys = src_idx.reshape(-1) * NUM_POSTURES + dst_idx.reshape(-1)
        _, measured = self._ensure(keys)
        return measured

    def flush(self) -> int:
        """Write pairs not yet in ``cache_dir`` as one new shard; returns the number written."""
        if self._dir is None:
            return 0
        return self._store.flush_dir(self._dir)

    def reload(self) -> int:
        """Read shards of ``cache_dir`` that appeared since the last read (e.g. from other processes)."""
        if self._dir is None:
            return 0
        return self._store.load_dir(self._dir)

    def start(self) -> None:
        """Create the robot (workers=1) or the pool with every worker's robot (workers >= 2) now,
        instead of on the first miss (e.g. to keep start-up out of a timing)."""
        with self._lock:
            self._check_open()
            self._measurer.start()

    def is_cached(self, src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
        """``bool [...]``: whether each step ``src[i] -> dst[i]`` is already in the cache (memory, and the
        cache directory's shards read so far: :meth:`reload` first to see other processes' pairs);
        measures nothing and counts no hits."""
        self._check_open()
        src_idx, dst_idx, batch = self._pair_indices(src, dst)
        keys = np.ascontiguousarray(src_idx.reshape(-1), dtype=np.int64) * NUM_POSTURES + dst_idx.reshape(-1)
        return torch.from_numpy(self._store.lookup(keys) >= 0).reshape(batch)

    def cached_pairs(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every pair in the in-memory cache (with a ``cache_dir``: every pair stored there, read on
        construction): ``(src, dst)`` ``[N, 12]`` int64 genes, in the order they were stored."""
        with self._store.lock:
            keys = torch.from_numpy(np.array(self._store.keys[: self._store.n], dtype=np.int64))
        return posture_from_index(keys // NUM_POSTURES), posture_from_index(keys % NUM_POSTURES)

    @property
    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 0.0

    def __len__(self) -> int:
        """Number of pairs in the (shared) in-memory cache."""
        return len(self._store)

    def stats(self) -> dict:
        return {
            "digest": self.digest,
            "workers": self.workers,
            "hits": self.hits,
            "misses": self.misses,
            "hit_rate": self.hit_rate,
            "cached_pairs": len(self._store),
            "measure_seconds": self.measure_seconds,
            "measured_pairs_per_s": self.misses / self.measure_seconds if self.measure_seconds > 0 else 0.0,
            "worker_seconds": self.worker_seconds,
            "worker_cpu_seconds": self.worker_cpu_seconds,
            "cache_dir": None if self.cache_dir is None else str(self.cache_dir),
            "pairs_on_disk": 0 if self._dir is None else len(self._dir.on_disk),
            "corrupt_shards": 0 if self._dir is None else self._dir.corrupt,
        }

    @classmethod
    def clear_shared_cache(cls) -> None:
        """Empty the process-wide in-memory caches (the files in a cache_dir stay; models reread them
        on :meth:`reload`)."""
        clear_shared_stores()

    def close(self) -> None:
        """Flush, shut the worker pool down and free the in-process robot. Idempotent."""
        if getattr(self, "_closed", True):
            return
        with self._lock:
            if self._closed:
                return
            try:
                self.flush()
            finally:
                self._closed = True
                self._measurer.close()

    def __enter__(self) -> "PostureTransitionModel":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        return (f"PostureTransitionModel(digest={self.digest}, workers={self.workers}, "
                f"cached_pairs={len(self._store)}, cache_dir={self.cache_dir})")

    # ------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("PostureTransitionModel is closed")

    @staticmethod
    def _pair_indices(src, dst):
        src = validate_genes(src, what="src")
        dst = validate_genes(dst, what="dst")
        if src.shape != dst.shape:
            raise ValueError(
                f"src and dst must have the same shape [N, {NUM_LEGS}], got {tuple(src.shape)} and {tuple(dst.shape)}"
            )
        src_idx = posture_index(src.cpu()).numpy()
        dst_idx = posture_index(dst.cpu()).numpy()
        return src_idx, dst_idx, tuple(src.shape[:-1])

    def _query(self, src_idx: np.ndarray, dst_idx: np.ndarray, batch: tuple, device) -> TensorDict:
        keys = np.ascontiguousarray(src_idx, dtype=np.int64) * NUM_POSTURES + dst_idx
        rows, _ = self._ensure(keys)
        store = self._store
        with store.lock:
            delta = torch.from_numpy(store.delta[rows].astype(np.float32)).reshape(batch + (3,))
            flags = torch.from_numpy(store.flags[rows]).reshape(batch)
        belly = (flags & FLAG_BELLY) != 0
        fallen = (flags & FLAG_FALLEN) != 0
        return TensorDict(
            {"delta": delta, "stuck": is_stuck(belly, fallen), "fallen": fallen, "belly_contact": belly},
            batch_size=batch,
        ).to(device)

    def _ensure(self, keys: np.ndarray) -> tuple[np.ndarray, int]:
        """Rows of ``keys`` in the store, measuring the missing ones; returns (rows, pairs measured)."""
        self._check_open()
        rows = self._store.lookup(keys)
        missing = rows < 0
        measured = 0
        if missing.any():
            with self._lock:
                self._check_open()
                todo = np.unique(keys[missing])
                if self._dir is not None:
                    self.reload()  # another process sharing cache_dir may have measured some meanwhile
                todo = todo[self._store.lookup(todo) < 0]  # ... or another thread of this one
                for chunk in _source_chunks(todo, FLUSH_EVERY_PAIRS):  # a stop loses one chunk at most
                    measured += self._measure(chunk)
                    self.flush()
            rows = self._store.lookup(keys)
            assert (rows >= 0).all()
        self.misses += measured
        self.hits += len(keys) - measured
        return rows, measured

    def _measure(self, keys: np.ndarray) -> int:
        """Measure the (sorted, unique) pair keys and add them to the store."""
        t0 = time.perf_counter()
        got = self._measurer.measure(keys)
        self.worker_seconds += got.worker_seconds
        self.worker_cpu_seconds += got.worker_cpu_seconds
        self._store.add(got.keys, got.delta, got.flags, got.substeps)
        self.measure_seconds += time.perf_counter() - t0
        return len(keys)
