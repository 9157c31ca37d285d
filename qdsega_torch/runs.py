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


OPTION_NAMES = {"GAConfig.k_sim": "--k-sim", "GAConfig.pc": "--pc", "GAConfig.pm": "--pm",
                "GAConfig.population_size": "--population", "QLearningConfig.trials": "--trials"}


def as_option_error(exc: ValueError) -> ValueError:
    """A config error re-worded with the command-line option that set the value."""
    message = str(exc)
    for field, option in OPTION_NAMES.items():
        message = message.replace(field + " ", option + " ")
    return ValueError(message)


def cli(main, name: str) -> None:
    """Run a recipe's ``main()``: a bad option, an existing run or an unusable checkpoint ends with
    one clear line (``<name>: error: ...``, exit status 1) instead of a traceback."""
    from .checkpoint import CheckpointError

    try:
        main()
    except (ValueError, FileExistsError, FileNotFoundError, CheckpointError, ImportError) as exc:
        raise SystemExit(f"{name}: error: {exc}") from None


def field_docs(cls) -> dict[str, str]:
    """The docstrings written under a dataclass's fields (CleanRL-style option docs)."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr)
                and isinstance(getattr(nxt, "value", None), ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def parse_dataclass_args(cls, argv=None, *, description: str = ""):
    """Parse ``--option value`` flags into the dataclass ``cls`` (bools are switches; the help text of
    each flag is its field's docstring)."""
    import argparse
    import dataclasses

    parser = argparse.ArgumentParser(description=description)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else None
        helptext = docs.get(f.name, "") + (f" (default: {default!r})" if default not in (None, False) else "")
        if f.type in ("bool", bool):
            parser.add_argument(flag, action="store_true", help=helptext)
        else:
            kind = int if "int" in str(f.type) else float if "float" in str(f.type) else str
            parser.add_argument(flag, type=kind, default=default, help=helptext)
    return cls(**vars(parser.parse_args(argv)))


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
