"""The posture transition model: what one posture step does, measured in PyBullet and cached.

QDSEGA's Q-learning runs on a *model* of the robot: for a pair of postures (``src``,
``dst``) the model gives the body-frame motion of one step from ``src`` to ``dst`` and
whether the robot ends stuck. :class:`PostureTransitionModel` measures such pairs with
:class:`envs.robot.LeggedRobot` and caches them, in memory and optionally on disk.

Measurement semantics
---------------------
A pair ``(src, dst)`` is measured as::

    robot.reset(src)                     # canonical settle, body at pose (0, 0, 0)
    settled = robot.pose()
    state = robot.save_state()
    for dst in destinations_of(src):     # one settle per source ("source reuse")
        robot.restore_state(state, src)
        robot.step_posture(dst)
        delta = envs.frames.relative(settled, robot.pose())   # body frame of the robot at src
        stuck = envs.task.is_stuck(robot.belly_contact(), robot.fallen())

The step always starts from a restored state, even for a single pair, so a pair's
result is bit-identical whether it is measured alone, together with other
destinations of its source, in this process or in a worker process, and whatever
the number of workers (the tests check this). ``delta`` is ``(dx, dy, dyaw)``: metres
forward and to the left in the body frame of the settled robot at ``src``, and the
counter-clockwise yaw change in radians; :func:`envs.frames.compose` applies it to a
world pose. It is computed in float64 and returned as float32.

Caching
-------
Every model in a process shares one in-memory cache per :meth:`RobotConfig.digest`
(pass ``private_cache=True`` for a model of its own, e.g. for benchmarks), keyed by
``(posture_index(src), posture_index(dst))``. ``hits`` counts the looked-up pairs that
needed no measurement, ``misses`` the distinct pairs this model measured.

With ``cache_dir`` the cache persists in ``cache_dir/<digest>/``: ``config.json`` (the
RobotConfig, for humans) and shard files ``pairs-<pid>-<uuid>-<n>.shard``, one per call
that measured something. A shard is a 68-byte header (magic ``QDSTRANS``, format
version, config digest, record count, sha256 of the payload) followed by packed
records (src index, dst index, float64 delta[3], flags, substeps). Shards are written
to a temporary file in the same directory, fsynced and ``os.replace``-d into place, with
a unique name per writer, so concurrent writers (processes or models) never clobber
each other and a reader never sees a partial shard. All shards are loaded on
construction and by :meth:`reload`. A shard that cannot be trusted (unreadable,
truncated, bad magic or version, another digest, checksum mismatch) is reported with
``warnings.warn`` naming the file, renamed to ``*.corrupt`` and never used: its pairs
are measured again when asked for.

Workers
-------
``workers=1`` measures in this process. ``workers >= 2`` uses a process pool (the
``forkserver`` start method where available, else ``spawn``), created on first need;
each worker owns one LeggedRobot (one BulletClient), built once and reused. A call's
missing pairs are grouped by source and each group (or, when there are fewer groups than
workers, a balanced piece of one) is one task, so a worker round trip carries tens of
pairs and the source settles once per task. The pool is shut down by :meth:`close`,
the context manager, or at interpreter exit. As with any multiprocessing pool, a script that
uses ``workers >= 2`` needs the ``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import atexit
import concurrent.futures as _cf
import hashlib
import heapq
import json
import math
import multiprocessing as _mp
import os
import struct
import threading
import time
import uuid
import warnings
import weakref
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from .frames import relative
from .posture import NUM_LEGS, NUM_POSTURES, posture_from_index, posture_index, validate_genes
from .robot import LeggedRobot, RobotConfig
from .task import is_stuck

__all__ = ["PostureTransitionModel", "SHARD_MAGIC", "SHARD_VERSION"]

SHARD_MAGIC = b"QDSTRANS"
SHARD_VERSION = 1
_HEADER = struct.Struct("<8sI16sQ32s")  # magic, version, digest (ascii), count, sha256(payload)
_RECORD = np.dtype([("src", "<i8"), ("dst", "<i8"), ("delta", "<f8", (3,)), ("flags", "u1"), ("substeps", "<i2")])
_SHARD_SUFFIX = ".shard"
_BELLY, _FALLEN = 1, 2


# =============================================================================== measurement
def _measure_group(robot: LeggedRobot, src: np.ndarray, dsts: np.ndarray):
    """Measure ``src -> dst`` for every row of ``dsts`` with one settle of ``src``.

    Returns ``(settled pose [3], pose after each step [k, 3], flags [k] uint8, substeps [k] int16)``.
    """
    state, settled_pose = robot.settled_state(src)  # settles src once per process (LRU)
    settled = np.asarray(settled_pose, dtype=np.float64)
    k = len(dsts)
    after = np.empty((k, 3), dtype=np.float64)
    flags = np.zeros(k, dtype=np.uint8)
    substeps = np.zeros(k, dtype=np.int16)
    for i in range(k):
        robot.restore_state(state, src)
        info = robot.step_posture(dsts[i])
        after[i] = info.pose_after
        flags[i] = (_BELLY if info.belly_contact else 0) | (_FALLEN if info.fallen else 0)
        substeps[i] = info.substeps
    return settled, after, flags, substeps


_WORKER_ROBOT: LeggedRobot | None = None


def _worker_init(config: RobotConfig) -> None:
    global _WORKER_ROBOT
    _WORKER_ROBOT = LeggedRobot(config)


def _worker_ping() -> int:
    return os.getpid()


def _worker_measure(src: np.ndarray, dsts: np.ndarray):
    assert _WORKER_ROBOT is not None, "transition worker was not initialised"
    t0, c0 = time.perf_counter(), time.process_time()
    out = _measure_group(_WORKER_ROBOT, src, dsts)
    return out + (time.perf_counter() - t0, time.process_time() - c0)


def _plan_pieces(groups, workers: int, settle_cost: float, pair_cost: float, min_piece: int = 4):
    """Split source groups into tasks for ``workers`` processes, minimising the estimated makespan.

    ``groups``: list of ``(src_index, dst_indices)``. Splitting a group costs one more settle, so
    it is only done when there are too few groups to keep every worker busy. Returns the tasks
    in longest-first order (the pool hands them out as workers free up: LPT list scheduling).
    """
    total = sum(len(d) for _, d in groups)
    caps = {None}
    for m in (1, 2, 3, 4):
        caps.add(max(min_piece, math.ceil(total / (m * workers))))
    best = None
    for cap in sorted(caps, key=lambda c: -1 if c is None else -c):  # fewest pieces first: ties keep them
        pieces = []
        for s, d in groups:
            n = 1 if cap is None else max(1, math.ceil(len(d) / cap))
            pieces.extend((s, part) for part in np.array_split(d, n) if len(part))
        pieces.sort(key=lambda p: (-len(p[1]), p[0]))
        loads = [0.0] * workers
        for _, part in pieces:
            heapq.heapreplace(loads, loads[0] + settle_cost + len(part) * pair_cost)
        makespan = max(loads)
        if best is None or makespan < best[0] - 1e-9:
            best = (makespan, pieces)
    return best[1]


# =============================================================================== cache store
class _DirState:
    """What the store knows about one cache directory."""

    def __init__(self, path: Path):
        self.path = path
        self.on_disk: set[int] = set()  # keys stored in a valid shard of this dir
        self.loaded: set[str] = set()  # shard names already read
        self.scanned_rows = 0  # store rows [0, scanned_rows) have been written or found on disk
        self.corrupt = 0
        self.counter = 0


class _Store:
    """Pair key -> row of growable arrays. Key = src_index * 4**12 + dst_index."""

    def __init__(self, config: RobotConfig):
        self.config = config
        self.digest = config.digest()
        self.lock = threading.RLock()
        self.dirs: dict[str, _DirState] = {}
        self.clear()

    def clear(self) -> None:
        with self.lock:
            self.index: dict[int, int] = {}
            self.keys = np.empty(0, dtype=np.int64)
            self.delta = np.empty((0, 3), dtype=np.float64)
            self.flags = np.empty(0, dtype=np.uint8)
            self.substeps = np.empty(0, dtype=np.int16)
            self.n = 0
            for state in self.dirs.values():  # keep the objects (models hold them): forget what was read
                state.on_disk, state.loaded, state.scanned_rows = set(), set(), 0

    def __len__(self) -> int:
        return self.n

    def _grow(self, extra: int) -> None:
        need = self.n + extra
        if need <= len(self.keys):
            return
        cap = max(need, 2 * len(self.keys), 1024)
        for name in ("keys", "delta", "flags", "substeps"):
            old = getattr(self, name)
            new = np.empty((cap,) + old.shape[1:], dtype=old.dtype)
            new[: self.n] = old[: self.n]
            setattr(self, name, new)

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        with self.lock:
            get = self.index.get
            return np.fromiter((get(k, -1) for k in keys.tolist()), dtype=np.int64, count=len(keys))

    def add(self, keys, delta, flags, substeps) -> tuple[int, list[int]]:
        """Insert new pairs; returns (number added, keys already present with a different value)."""
        with self.lock:
            mism = []
            fresh = []
            for i, k in enumerate(keys.tolist()):
                row = self.index.get(k)
                if row is None:
                    fresh.append(i)
                elif not (np.array_equal(self.delta[row], delta[i]) and self.flags[row] == flags[i]):
                    mism.append(k)
            if fresh:
                fresh_i = np.asarray(fresh, dtype=np.int64)
                # duplicates inside ``keys`` itself: keep the first
                uk, first = np.unique(keys[fresh_i], return_index=True)
                fresh_i = fresh_i[np.sort(first)]
                self._grow(len(fresh_i))
                lo, hi = self.n, self.n + len(fresh_i)
                self.keys[lo:hi] = keys[fresh_i]
                self.delta[lo:hi] = delta[fresh_i]
                self.flags[lo:hi] = flags[fresh_i]
                self.substeps[lo:hi] = substeps[fresh_i]
                for j, k in enumerate(self.keys[lo:hi].tolist()):
                    self.index[k] = lo + j
                self.n = hi
                return hi - lo, mism
            return 0, mism

    # ------------------------------------------------------------ persistence
    def attach_dir(self, root: Path) -> _DirState:
        path = (root / self.digest).resolve()
        with self.lock:
            state = self.dirs.get(str(path))
            if state is None:
                path.mkdir(parents=True, exist_ok=True)
                cfg_file = path / "config.json"
                if not cfg_file.exists():
                    blob = json.dumps({"digest": self.digest, "robot_config": self.config.to_dict()},
                                      indent=2, sort_keys=True).encode()
                    _atomic_write(path, "config.json", blob)
                state = self.dirs[str(path)] = _DirState(path)
            return state

    def load_dir(self, state: _DirState) -> int:
        """Read every shard of ``state``'s directory not read yet; returns the number of new pairs."""
        added_total = 0
        with self.lock:
            names = sorted(p.name for p in state.path.glob("*" + _SHARD_SUFFIX))
            for name in names:
                if name in state.loaded:
                    continue
                file = state.path / name
                try:
                    records = _read_shard(file, self.digest)
                except FileNotFoundError:  # moved aside or replaced by another reader meanwhile
                    continue
                except _CorruptShard as exc:
                    state.corrupt += 1
                    aside = _move_aside(file)
                    warnings.warn(
                        f"transition cache shard {file} is corrupt ({exc}); "
                        f"{'moved aside to ' + str(aside) if aside else 'could not move it aside'}, "
                        "its pairs will be measured again",
                        RuntimeWarning, stacklevel=3,
                    )
                    continue
                state.loaded.add(name)
                keys = records["src"] * NUM_POSTURES + records["dst"]
                added, mism = self.add(keys, records["delta"], records["flags"], records["substeps"])
                added_total += added
                state.on_disk.update(keys.tolist())
                if mism:
                    warnings.warn(
                        f"transition cache shard {file}: {len(mism)} pairs differ from the values already in "
                        "memory (the measurement is not deterministic, or a setting outside RobotConfig "
                        "changed); the values in memory are kept",
                        RuntimeWarning, stacklevel=3,
                    )
        return added_total

    def pending_rows(self, state: _DirState) -> np.ndarray:
        with self.lock:
            rows = np.arange(state.scanned_rows, self.n)
            if len(rows):
                on_disk = state.on_disk
                keep = np.fromiter((k not in on_disk for k in self.keys[rows].tolist()), dtype=bool, count=len(rows))
                rows = rows[keep]
            return rows

    def flush_dir(self, state: _DirState) -> int:
        with self.lock:
            rows = self.pending_rows(state)
            end = self.n
            if len(rows) == 0:
                state.scanned_rows = end
                return 0
            rec = np.empty(len(rows), dtype=_RECORD)
            keys = self.keys[rows]
            rec["src"] = keys // NUM_POSTURES
            rec["dst"] = keys % NUM_POSTURES
            rec["delta"] = self.delta[rows]
            rec["flags"] = self.flags[rows]
            rec["substeps"] = self.substeps[rows]
            payload = rec.tobytes()
            header = _HEADER.pack(SHARD_MAGIC, SHARD_VERSION, self.digest.encode("ascii"), len(rec),
                                  hashlib.sha256(payload).digest())
            state.counter += 1
            name = f"pairs-{os.getpid()}-{uuid.uuid4().hex[:12]}-{state.counter:06d}{_SHARD_SUFFIX}"
            _atomic_write(state.path, name, header + payload)
            state.loaded.add(name)
            state.on_disk.update(keys.tolist())
            state.scanned_rows = end
            return len(rec)


class _CorruptShard(Exception):
    pass


def _read_shard(file: Path, digest: str) -> np.ndarray:
    try:
        blob = file.read_bytes()
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise _CorruptShard(f"unreadable: {exc}") from exc
    if len(blob) < _HEADER.size:
        raise _CorruptShard(f"truncated: {len(blob)} bytes, shorter than the {_HEADER.size}-byte header")
    magic, version, file_digest, count, checksum = _HEADER.unpack_from(blob)
    if magic != SHARD_MAGIC:
        raise _CorruptShard(f"bad magic {magic!r}, expected {SHARD_MAGIC!r}")
    if version != SHARD_VERSION:
        raise _CorruptShard(f"unsupported format version {version}, expected {SHARD_VERSION}")
    if file_digest != digest.encode("ascii"):
        raise _CorruptShard(f"written for robot config digest {file_digest!r}, expected {digest!r}")
    payload = blob[_HEADER.size:]
    expected = count * _RECORD.itemsize
    if len(payload) != expected:
        raise _CorruptShard(f"truncated or padded: header says {count} records = {expected} bytes, "
                            f"payload has {len(payload)} bytes")
    if hashlib.sha256(payload).digest() != checksum:
        raise _CorruptShard("sha256 checksum mismatch")
    rec = np.frombuffer(payload, dtype=_RECORD)
    if count and (
        (rec["src"] < 0).any() or (rec["src"] >= NUM_POSTURES).any() or (rec["dst"] < 0).any()
        or (rec["dst"] >= NUM_POSTURES).any() or (rec["flags"] > 3).any() or not np.isfinite(rec["delta"]).all()
    ):
        raise _CorruptShard("records out of range")
    return rec


def _move_aside(file: Path) -> Path | None:
    aside = file.with_name(file.name + ".corrupt")
    try:
        os.replace(file, aside)
        return aside
    except OSError:
        return None


def _atomic_write(directory: Path, name: str, blob: bytes) -> None:
    tmp = directory / f".{name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        with open(tmp, "wb") as f:
            f.write(blob)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, directory / name)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    try:  # make the rename itself durable (best effort: not every platform can open a directory)
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


# =============================================================================== the model
_LIVE: "weakref.WeakSet[PostureTransitionModel]" = weakref.WeakSet()


@atexit.register
def _close_all() -> None:  # pragma: no cover - runs at interpreter exit
    for model in list(_LIVE):
        try:
            model.close()
        except Exception:
            pass


def _pool_context():
    methods = _mp.get_all_start_methods()
    if "forkserver" in methods:
        ctx = _mp.get_context("forkserver")
        # workers fork from a server that already imported this module (torch, tensordict, pybullet): fast start
        ctx.set_forkserver_preload(["envs.transition_model"])
        return ctx
    return _mp.get_context("spawn")


class PostureTransitionModel:
    """Measured, cached posture transitions ``(src, dst) -> (delta, stuck, fallen, belly_contact)``.

    Args:
        robot_config: the robot (default ``RobotConfig()``); its digest keys the caches.
        workers: processes that measure (default ``os.cpu_count()``); 1 = in this process.
        cache_dir: persist measured pairs in ``cache_dir/<digest>/`` (see the module docstring).
        private_cache: use an in-memory cache of this model's own instead of the process-wide one.
    """

    kind = "physics"
    """Which model made a result (:class:`envs.quasi_static.QuasiStaticModel` says ``"quasi-static"``)."""

    _registry: dict[str, _Store] = {}
    _registry_lock = threading.Lock()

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
            workers = os.cpu_count() or 1
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
        self.workers = workers
        self.digest = self.config.digest()
        if private_cache:
            self._store = _Store(self.config)
        else:
            with PostureTransitionModel._registry_lock:
                self._store = PostureTransitionModel._registry.get(self.digest)
                if self._store is None:
                    self._store = PostureTransitionModel._registry[self.digest] = _Store(self.config)
        self.hits = 0
        self.misses = 0
        self.measure_seconds = 0.0  # wall time of measuring calls, in this process
        self.worker_seconds = 0.0  # wall / CPU time the worker processes spent measuring
        self.worker_cpu_seconds = 0.0
        self._lock = threading.RLock()
        self._robot: LeggedRobot | None = None
        self._pool: _cf.ProcessPoolExecutor | None = None
        self._closed = False
        self._dir: _DirState | None = None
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
            if self.workers == 1:
                self._local_robot()
            else:
                pool = self._get_pool()
                futures = [pool.submit(_worker_ping) for _ in range(self.workers)]
                for f in futures:
                    f.result()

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
        with cls._registry_lock:
            for store in cls._registry.values():
                store.clear()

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
                if self._pool is not None:
                    self._pool.shutdown(wait=True, cancel_futures=True)
                    self._pool = None
                if self._robot is not None:
                    self._robot.close()
                    self._robot = None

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
        belly = (flags & _BELLY) != 0
        fallen = (flags & _FALLEN) != 0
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
                if len(todo):
                    measured = self._measure(todo)
                    self.flush()
            rows = self._store.lookup(keys)
            assert (rows >= 0).all()
        self.misses += measured
        self.hits += len(keys) - measured
        return rows, measured

    def _measure(self, keys: np.ndarray) -> int:
        """Measure the (sorted, unique) pair keys and add them to the store."""
        t0 = time.perf_counter()
        src_all = keys // NUM_POSTURES
        dst_all = keys % NUM_POSTURES
        starts = np.flatnonzero(np.r_[True, src_all[1:] != src_all[:-1]])
        groups = [(int(src_all[a]), dst_all[a:b]) for a, b in zip(starts, np.r_[starts[1:], len(keys)])]
        genes_of = lambda idx: posture_from_index(torch.as_tensor(idx, dtype=torch.int64)).numpy()  # noqa: E731
        results = []  # (src_index, dst_indices, settled, after, flags, substeps)
        if self.workers == 1:
            robot = self._local_robot()
            for s, d in groups:
                results.append((s, d) + _measure_group(robot, genes_of(s), genes_of(d)))
        else:
            cfg = self.config
            pieces = _plan_pieces(groups, self.workers,
                                  settle_cost=cfg.settle_substeps + 35.0, pair_cost=cfg.substeps + 1.5)
            pool = self._get_pool()
            try:
                futures = [(s, d, pool.submit(_worker_measure, genes_of(s), genes_of(d))) for s, d in pieces]
                for s, d, f in futures:
                    res = f.result()
                    results.append((s, d) + res[:4])
                    self.worker_seconds += res[4]
                    self.worker_cpu_seconds += res[5]
            except BrokenProcessPool as exc:
                self._pool = None
                raise RuntimeError("a transition-model worker process died; the pool will be recreated "
                                   "on the next call") from exc
        out_keys, out_delta, out_flags, out_sub = [], [], [], []
        for s, d, settled, after, flags, substeps in results:
            delta = relative(torch.from_numpy(settled).expand(len(d), 3), torch.from_numpy(after)).numpy()
            out_keys.append(s * NUM_POSTURES + np.asarray(d, dtype=np.int64))
            out_delta.append(delta)
            out_flags.append(flags)
            out_sub.append(substeps)
        self._store.add(np.concatenate(out_keys), np.concatenate(out_delta),
                                   np.concatenate(out_flags), np.concatenate(out_sub))
        self.measure_seconds += time.perf_counter() - t0
        return len(keys)

    def _local_robot(self) -> LeggedRobot:
        if self._robot is None:
            self._robot = LeggedRobot(self.config)
        return self._robot

    def _get_pool(self) -> _cf.ProcessPoolExecutor:
        if self._pool is None:
            self._pool = _cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=_pool_context(),
                initializer=_worker_init, initargs=(self.config,),
            )
        return self._pool
