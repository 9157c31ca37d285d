"""Run plumbing shared by the recipes: output folders, signals, progress, JSON, host details."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shutil
import signal
import time
from pathlib import Path

from .checkpoint import atomic_write_bytes

RUN_MARKERS = ("checkpoint.pt", "results.json", "config.json")


class Interrupted(RuntimeError):
    """Raised at a safe point (after a checkpoint) once SIGINT or SIGTERM arrived."""


class _StopFlag:
    def __init__(self):
        self.signal: int | None = None

    def check(self) -> None:
        if self.signal is not None:
            raise Interrupted(signal.Signals(self.signal).name)


@contextlib.contextmanager
def handle_signals():
    """Turn SIGINT / SIGTERM into :class:`Interrupted` at the next ``flag.check()`` (called right
    after each checkpoint), so a stop never leaves a half-written state. A second signal stops
    at once (the previous checkpoint is still valid)."""
    flag = _StopFlag()
    previous = {}

    def handler(signum, frame):
        if flag.signal is not None:
            raise Interrupted(signal.Signals(signum).name)
        flag.signal = signum

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[sig] = signal.signal(sig, handler)
        except ValueError:  # not the main thread
            pass
    try:
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def prepare_out_dir(out: str | None, *, default_prefix: str, resume: bool, overwrite: bool) -> Path:
    """Create (or, for ``resume``, find) the output folder; refuse to clobber an existing run."""
    if resume:
        path = Path(out)
        if not (path / "checkpoint.pt").exists():
            raise FileNotFoundError(f"--resume {path}: no checkpoint.pt there to resume from")
        return path
    path = Path(out) if out else Path(f"{default_prefix}-{time.strftime('%Y%m%d-%H%M%S')}")
    if path.exists() and any((path / m).exists() for m in RUN_MARKERS):
        if not overwrite:
            raise FileExistsError(
                f"--out {path} already holds a run; pass --resume {path} to continue it or --overwrite to replace it"
            )
        for child in path.iterdir():
            if child.is_dir():
                shutil.rmtree(child)
            else:
                child.unlink()
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"--out {path} is not writable ({exc})") from exc
    return path


def atomic_write_json(path: Path, data) -> None:
    atomic_write_bytes(Path(path), (json.dumps(data, indent=2, sort_keys=False, default=str) + "\n").encode())


def host_info() -> dict:
    import torch

    return {"python": platform.python_version(), "torch": torch.__version__, "platform": platform.platform(),
            "cpus": os.cpu_count(), "hostname": platform.node()}


@contextlib.contextmanager
def progress_bar(total: int):
    """A tqdm bar (stage, configuration, generation and an ETA), to stderr."""
    from tqdm import tqdm

    bar = tqdm(total=total, unit="step", dynamic_ncols=True, smoothing=0.1)
    try:
        yield bar
    finally:
        bar.close()


def without_run(results: dict) -> dict:
    """``results`` without its ``"run"`` entry (timings and host details): what must be identical
    across runs with the same seed."""
    return {k: v for k, v in results.items() if k != "run"}
