"""Run plumbing shared by the recipes: options (parsed with tyro, saved with a run, taken back by
``--resume``), output folders, signals, progress, JSON, host details."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path

from envs.util.atomic_write import atomic_write_bytes

RUN_MARKERS = ("checkpoint.pt", "results.json", "config.json", "options.json")
OPTIONS_FILE = "options.json"
"""The parsed options of a run, saved in its folder when it starts (what ``--resume DIR`` continues with)."""

ALWAYS_RUN_ONLY = ("resume", "overwrite", "dry_run")
"""Options that belong to one invocation, never saved with a run."""


def cli(main, name: str) -> None:
    """Run a recipe's ``main()``: a bad option, an existing run or an unusable checkpoint ends with
    one clear line (``<name>: error: ...``, exit status 1) instead of a traceback."""
    from .checkpoint import CheckpointError

    try:
        main()
    except (ValueError, FileExistsError, FileNotFoundError, CheckpointError, ImportError) as exc:
        raise SystemExit(f"{name}: error: {exc}") from None


# ----------------------------------------------------------------------------- options
def option_flag(name: str) -> str:
    """The command-line flag of a dataclass field: ``k_sim`` -> ``--k-sim``."""
    return "--" + name.replace("_", "-")


def _switches(cls) -> list[str]:
    """The ``bool`` fields of ``cls`` (plain switches on the command line)."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(cls)
    return [f.name for f in dataclasses.fields(cls) if hints[f.name] is bool]


def _tyro(cls, argv, description: str, default):
    """One tyro parse. ``default`` (an instance) replaces the fields' defaults; its switches are
    left off so every ``bool`` stays a plain ``--flag`` (tyro would offer ``--no-flag`` for a
    ``True`` default). Returns the parse with switches as given (``False`` = not given)."""
    import dataclasses

    import tyro

    if default is not None:
        default = dataclasses.replace(default, **{name: False for name in _switches(cls)})
    return tyro.cli(cls, args=argv, description=description or None,
                    default=default if default is not None else tyro.MISSING_NONPROP,
                    config=(tyro.conf.FlagCreatePairsOff,))


def parse_dataclass_args(cls, argv=None, *, description: str = "", presets: dict[str, dict] | None = None):
    """Parse command-line options into the dataclass ``cls`` with `tyro` (CleanRL style).

    Every field is an option named after it (``k_sim`` -> ``--k-sim``) whose ``--help`` is the
    docstring written under it; the type comes from the annotation (``int | None = None`` takes
    an int, or nothing: the QDSEGA recipes read ``None`` as "the preset's value"); a ``bool``
    field is a plain switch (``--overwrite``). A malformed option exits with tyro's message
    (status 2). ``presets``: for a ``cls`` with a ``preset`` field, ``{name: {field: value}}``
    whose chosen entry replaces the fields' defaults (options given still win); an unknown
    ``--preset`` is a ``ValueError``.

    Resume, for a ``cls`` with a ``resume`` field: ``--resume DIR`` continues with the options the
    run saved in ``DIR/options.json`` (:func:`save_options`), presets aside. Options given beside
    it must agree with the saved ones, else ``ValueError`` names each that does not (``--trials
    50 disagrees with the resumed run's 100``). Exceptions: the options in ``cls.RUN_ONLY`` (a
    ``ClassVar``: where and how the run is done, not what it computes, e.g. ``--workers``,
    ``--cache-dir``) may be given anew, the saved value being their default; an option missing from
    ``options.json`` (a run saved before it existed) takes ``cls.SAVED_DEFAULTS[name]`` where given (what
    runs did before the option), else the field's default; ``out`` (if a field)
    becomes ``DIR``; ``--overwrite`` is refused. A folder without ``options.json`` (a run that
    saved no options) resumes with the options given here, and its checkpoint's config
    fingerprint decides.
    """
    import dataclasses

    names = [f.name for f in dataclasses.fields(cls)]
    args = _tyro(cls, argv, description, None)
    resume = getattr(args, "resume", None)
    saved = load_options(cls, resume) if resume else None
    if saved is None:
        if presets is not None:
            if args.preset not in presets:
                raise ValueError(f"--preset {args.preset!r} is unknown; choose one of {', '.join(presets)}")
            preset = dataclasses.replace(cls(), **presets[args.preset])
            args = _tyro(cls, argv, description, preset)
            args = dataclasses.replace(args, **{n: getattr(args, n) or getattr(preset, n) for n in _switches(cls)})
        if resume:
            print(f"note: --resume {resume}: no {OPTIONS_FILE} there (a run from before options were saved); "
                  "resuming with the options given here", file=sys.stderr)
            if "out" in names:
                args = dataclasses.replace(args, out=str(resume))
        return args

    return _resumed(cls, argv, description, args, saved)


def _resumed(cls, argv, description: str, args, saved: dict):
    """The options of a resumed run (``args``: ``argv`` parsed alone): ``saved``, with the options
    given in ``argv`` checked against them."""
    import dataclasses

    resume = args.resume
    if getattr(args, "overwrite", False):
        raise ValueError(f"--overwrite cannot be given with --resume {resume}: a resumed run continues its folder")
    names = [f.name for f in dataclasses.fields(cls)]
    # an option the run did not save (it predates the option) takes what it was then, not today's default
    base = dataclasses.replace(cls(), **{**getattr(cls, "SAVED_DEFAULTS", {}), **saved}, resume=resume)
    if "out" in names:
        base = dataclasses.replace(base, out=str(resume))
    given = _tyro(cls, argv, description, base)
    run_only, switches = set(getattr(cls, "RUN_ONLY", ())), set(_switches(cls))
    disagree, final = [], {}
    for name in names:
        if name in ALWAYS_RUN_ONLY:
            continue
        value, before = getattr(given, name), getattr(base, name)
        if name in switches:  # given = True; not given = False (keeps the saved value)
            if value and not before and name not in run_only:
                disagree.append(f"{option_flag(name)} disagrees with the resumed run (it ran without it)")
            final[name] = value or before
        elif name == "out":
            if Path(value).resolve() != Path(resume).resolve():
                disagree.append(f"--out {value} disagrees with --resume {resume}")
        elif value != before and name not in run_only:
            disagree.append(f"{option_flag(name)} {value} disagrees with the resumed run's {before}")
    if disagree:
        raise ValueError("; ".join(disagree) + f" (saved in {Path(resume) / OPTIONS_FILE}); leave them out to "
                         "continue the run as it was started, or start a new --out")
    return dataclasses.replace(given, **final)


def save_options(out: Path, args) -> None:
    """Save a run's parsed options in ``out/options.json`` (what ``--resume out`` continues with);
    the per-invocation ones (``resume``, ``overwrite``) are left out."""
    import dataclasses

    options = {k: v for k, v in dataclasses.asdict(args).items() if k not in ALWAYS_RUN_ONLY}
    atomic_write_json(Path(out) / OPTIONS_FILE, options)


def load_options(cls, folder) -> dict | None:
    """The options saved in ``folder/options.json`` (``None`` if there is none); ``ValueError``
    if it is unreadable or holds options ``cls`` does not have."""
    import dataclasses

    path = Path(folder) / OPTIONS_FILE
    if not path.is_file():
        return None
    try:
        saved = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"--resume {folder}: cannot read {path} ({exc})") from None
    if not isinstance(saved, dict):
        raise ValueError(f"--resume {folder}: {path} does not hold a run's options")
    unknown = sorted(set(saved) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"--resume {folder}: {path} has options this recipe does not know "
                         f"({', '.join(option_flag(k) for k in unknown)}); it was written by another recipe or version")
    return {k: v for k, v in saved.items() if k not in ALWAYS_RUN_ONLY}


def resume_command(script, out) -> str:
    """The command that resumes the run in ``out``, as a user can paste it: this interpreter and
    ``script`` (relative to the working directory when inside it) and ``--resume out``."""
    def shown(path) -> str:
        path = os.path.abspath(path)  # not resolved: a venv's python stays the venv's
        rel = os.path.relpath(path)
        return path if rel.startswith("..") else rel

    return shlex.join([shown(sys.executable), shown(script), "--resume", str(out)])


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


def open_checkpointed_run(args, config: dict, *, default_prefix: str, fresh_state: dict) -> tuple[Path, Path, str, dict]:
    """The output folder of a recipe run with one ``checkpoint.pt``: ``(out, checkpoint, fingerprint,
    state)``. With ``args.resume`` the state is the checkpoint's (its config fingerprint must be
    ``config``'s); else ``fresh_state`` in a new folder (``args.out``, refusing to clobber a run unless
    ``args.overwrite``) with the options saved. Either way ``config.json`` is (re)written."""
    from .checkpoint import fingerprint, load_checkpoint

    out = prepare_out_dir(args.resume or args.out, default_prefix=default_prefix, resume=args.resume is not None,
                          overwrite=args.overwrite)
    fp = fingerprint(config)
    ckpt = out / "checkpoint.pt"
    if args.resume:
        state = load_checkpoint(ckpt, config_fingerprint=fp)
        print(f"resuming {out} ({sum(len(c['history']) for c in state['configs'].values())} generations done)")
    else:
        state = fresh_state
        save_options(out, args)
    atomic_write_json(out / "config.json", config)
    return out, ckpt, fp, state


def atomic_write_json(path: Path, data) -> None:
    """``data`` as indented JSON in ``path``, written atomically."""
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")


def atomic_write_text(path: Path, text: str) -> None:
    """``text`` (UTF-8) in ``path``, written atomically: a reader sees the old file or the new one."""
    atomic_write_bytes(Path(path), text.encode())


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
