"""Atomic file writes: a reader sees the old file or the new one, never a part of either.

The one writer behind the transition cache's shards, checkpoints and every JSON or text file a
run leaves. It lives at the bottom of the layering (``envs``) so that both packages use it.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

__all__ = ["atomic_write_bytes"]


def atomic_write_bytes(path: str | os.PathLike, blob: bytes) -> None:
    """Write ``blob`` to ``path`` atomically: a temporary file in the same folder (named by
    process and a random suffix, so concurrent writers never share one), fsynced, then renamed
    over ``path``. On any failure, a ``KeyboardInterrupt`` included, the temporary file is
    removed and ``path`` keeps its old content."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(blob)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    try:  # make the rename itself durable (best effort: not every platform can open a directory)
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass
