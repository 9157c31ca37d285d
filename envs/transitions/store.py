"""The transition cache: measured posture pairs in memory, shared per robot config, and on disk as shards.

This module stores what :mod:`envs.transitions.measurement` measured; it never simulates.
:class:`envs.transitions.measured_model.PostureTransitionModel` is its user.

Caching
-------
Every model in a process shares one in-memory cache per :meth:`RobotConfig.digest`
(pass ``private_cache=True`` for a model of its own, e.g. for benchmarks), keyed by
``(posture_index(src), posture_index(dst))``. ``hits`` counts the looked-up pairs that
needed no measurement, ``misses`` the distinct pairs this model measured.

With ``cache_dir`` the cache persists in ``cache_dir/<digest>/``: ``config.json`` (the
RobotConfig, for humans) and shard files ``pairs-<pid>-<uuid>-<n>.shard``, one per call
that measured something (a large call one per chunk of about
:data:`~envs.transitions.measured_model.FLUSH_EVERY_PAIRS` pairs, so a stop loses one chunk at most). A shard is a 68-byte header (magic ``QDSTRANS``, format
version, config digest, record count, sha256 of the payload) followed by packed
records (src index, dst index, float64 delta[3], flags, substeps). Shards are written
to a temporary file in the same directory, fsynced and ``os.replace``-d into place, with
a unique name per writer, so concurrent writers (processes or models) never clobber
each other and a reader never sees a partial shard. All shards are loaded on
construction and by :meth:`~envs.transitions.measured_model.PostureTransitionModel.reload`. A
shard that cannot be trusted (unreadable, truncated, bad magic or version, another
digest, checksum mismatch) is reported with
``warnings.warn`` naming the file, renamed to ``*.corrupt`` and never used: its pairs
are measured again when asked for.

In code::

    store = shared_store(config)          # the process-wide PairStore of this digest
    rows = store.lookup(keys)             # key = src_index * 4**12 + dst_index; -1 = not cached
    store.add(keys, delta, flags, substeps)
    folder = store.attach_dir(root)       # CacheDir for root/<digest>/
    store.load_dir(folder); store.flush_dir(folder)

Shard layout (little-endian, ``SHARD_HEADER`` then ``count`` x ``SHARD_RECORD``)::

    header  68 B  | magic 8s | version u32 | digest 16s (ascii) | count u64 | sha256(payload) 32s |
    record  43 B  | src i64 | dst i64 | delta f64[3] | flags u8 (FLAG_BELLY | FLAG_FALLEN) | substeps i16 |
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import threading
import uuid
import warnings
from pathlib import Path

import numpy as np

from ..util.atomic_write import atomic_write_bytes
from ..posture import NUM_POSTURES
from ..robot import RobotConfig

__all__ = [
    "SHARD_MAGIC", "SHARD_VERSION", "SHARD_HEADER", "SHARD_RECORD", "SHARD_SUFFIX", "FLAG_BELLY", "FLAG_FALLEN",
    "CacheDir", "PairStore", "CorruptShard", "encode_shard", "read_shard", "shared_store", "clear_shared_stores",
]

SHARD_MAGIC = b"QDSTRANS"
SHARD_VERSION = 1
SHARD_HEADER = struct.Struct("<8sI16sQ32s")  # magic, version, digest (ascii), count, sha256(payload)
SHARD_RECORD = np.dtype([("src", "<i8"), ("dst", "<i8"), ("delta", "<f8", (3,)), ("flags", "u1"), ("substeps", "<i2")])
SHARD_SUFFIX = ".shard"
FLAG_BELLY, FLAG_FALLEN = 1, 2  # bits of a record's ``flags``: the body touched the ground, the robot fell


class CacheDir:
    """What a store knows about one cache directory (``root/<digest>/``)."""

    def __init__(self, path: Path):
        self.path = path
        self.on_disk: set[int] = set()  # keys stored in a valid shard of this dir
        self.loaded: set[str] = set()  # shard names already read
        self.scanned_rows = 0  # store rows [0, scanned_rows) have been written or found on disk
        self.corrupt = 0
        self.counter = 0


class PairStore:
    """Pair key -> row of growable arrays. Key = src_index * 4**12 + dst_index.

    Rows hold ``delta`` float64 ``[3]`` (body-frame motion), ``flags`` uint8 (``FLAG_*`` bits) and
    ``substeps`` int16; a row never changes once added. Thread-safe (one ``RLock``)."""

    def __init__(self, config: RobotConfig):
        self.config = config
        self.digest = config.digest()
        self.lock = threading.RLock()
        self.dirs: dict[str, CacheDir] = {}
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
        """Row of each key, ``-1`` where the pair is not cached."""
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
    def attach_dir(self, root: Path) -> CacheDir:
        """The :class:`CacheDir` of ``root/<digest>/``, created (with its ``config.json``) if needed."""
        path = (root / self.digest).resolve()
        with self.lock:
            state = self.dirs.get(str(path))
            if state is None:
                path.mkdir(parents=True, exist_ok=True)
                cfg_file = path / "config.json"
                if not cfg_file.exists():
                    blob = json.dumps({"digest": self.digest, "robot_config": self.config.to_dict()},
                                      indent=2, sort_keys=True).encode()
                    atomic_write_bytes(path / "config.json", blob)
                state = self.dirs[str(path)] = CacheDir(path)
            return state

    def load_dir(self, state: CacheDir) -> int:
        """Read every shard of ``state``'s directory not read yet; returns the number of new pairs."""
        added_total = 0
        with self.lock:
            names = sorted(p.name for p in state.path.glob("*" + SHARD_SUFFIX))
            for name in names:
                if name in state.loaded:
                    continue
                file = state.path / name
                try:
                    records = read_shard(file, self.digest)
                except FileNotFoundError:  # moved aside or replaced by another reader meanwhile
                    continue
                except CorruptShard as exc:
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

    def pending_rows(self, state: CacheDir) -> np.ndarray:
        """Rows not yet stored in a shard of ``state``'s directory."""
        with self.lock:
            rows = np.arange(state.scanned_rows, self.n)
            if len(rows):
                on_disk = state.on_disk
                keep = np.fromiter((k not in on_disk for k in self.keys[rows].tolist()), dtype=bool, count=len(rows))
                rows = rows[keep]
            return rows

    def flush_dir(self, state: CacheDir) -> int:
        """Write the pending rows as one new shard; returns the number written."""
        with self.lock:
            rows = self.pending_rows(state)
            end = self.n
            if len(rows) == 0:
                state.scanned_rows = end
                return 0
            rec = np.empty(len(rows), dtype=SHARD_RECORD)
            keys = self.keys[rows]
            rec["src"] = keys // NUM_POSTURES
            rec["dst"] = keys % NUM_POSTURES
            rec["delta"] = self.delta[rows]
            rec["flags"] = self.flags[rows]
            rec["substeps"] = self.substeps[rows]
            state.counter += 1
            name = f"pairs-{os.getpid()}-{uuid.uuid4().hex[:12]}-{state.counter:06d}{SHARD_SUFFIX}"
            atomic_write_bytes(state.path / name, encode_shard(rec, self.digest))
            state.loaded.add(name)
            state.on_disk.update(keys.tolist())
            state.scanned_rows = end
            return len(rec)


# =============================================================================== the shard format
class CorruptShard(Exception):
    """A shard that cannot be trusted; the message says why."""


def encode_shard(records: np.ndarray, digest: str) -> bytes:
    """Header + payload of a shard holding ``records`` (a ``SHARD_RECORD`` array) for config ``digest``."""
    payload = records.tobytes()
    header = SHARD_HEADER.pack(SHARD_MAGIC, SHARD_VERSION, digest.encode("ascii"), len(records),
                               hashlib.sha256(payload).digest())
    return header + payload


def read_shard(file: Path, digest: str) -> np.ndarray:
    """The records of ``file`` (read-only ``SHARD_RECORD`` array); raises :class:`CorruptShard` if it
    cannot be trusted, ``FileNotFoundError`` if it is gone."""
    try:
        blob = file.read_bytes()
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise CorruptShard(f"unreadable: {exc}") from exc
    if len(blob) < SHARD_HEADER.size:
        raise CorruptShard(f"truncated: {len(blob)} bytes, shorter than the {SHARD_HEADER.size}-byte header")
    magic, version, file_digest, count, checksum = SHARD_HEADER.unpack_from(blob)
    if magic != SHARD_MAGIC:
        raise CorruptShard(f"bad magic {magic!r}, expected {SHARD_MAGIC!r}")
    if version != SHARD_VERSION:
        raise CorruptShard(f"unsupported format version {version}, expected {SHARD_VERSION}")
    if file_digest != digest.encode("ascii"):
        raise CorruptShard(f"written for robot config digest {file_digest!r}, expected {digest!r}")
    payload = blob[SHARD_HEADER.size:]
    expected = count * SHARD_RECORD.itemsize
    if len(payload) != expected:
        raise CorruptShard(f"truncated or padded: header says {count} records = {expected} bytes, "
                           f"payload has {len(payload)} bytes")
    if hashlib.sha256(payload).digest() != checksum:
        raise CorruptShard("sha256 checksum mismatch")
    rec = np.frombuffer(payload, dtype=SHARD_RECORD)
    if count and (
        (rec["src"] < 0).any() or (rec["src"] >= NUM_POSTURES).any() or (rec["dst"] < 0).any()
        or (rec["dst"] >= NUM_POSTURES).any() or (rec["flags"] > 3).any() or not np.isfinite(rec["delta"]).all()
    ):
        raise CorruptShard("records out of range")
    return rec


def _move_aside(file: Path) -> Path | None:
    aside = file.with_name(file.name + ".corrupt")
    try:
        os.replace(file, aside)
        return aside
    except OSError:
        return None


# =============================================================================== the process-wide registry
_SHARED: dict[str, PairStore] = {}
_SHARED_LOCK = threading.Lock()


def shared_store(config: RobotConfig) -> PairStore:
    """The one :class:`PairStore` of this process for ``config``'s digest (created on first use)."""
    digest = config.digest()
    with _SHARED_LOCK:
        store = _SHARED.get(digest)
        if store is None:
            store = _SHARED[digest] = PairStore(config)
        return store


def clear_shared_stores() -> None:
    """Empty every process-wide store (files on disk stay; :meth:`PairStore.load_dir` rereads them)."""
    with _SHARED_LOCK:
        for store in _SHARED.values():
            store.clear()
