"""What the recipe tests share: running a recipe's command line and reading its results."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import runpy
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "recipes"


MOVING_MECHANICS = ["--preset", "smoke", "--experiments", "2", "--generations", "2", "--population", "6",
                    "--trials", "60", "--episodes", "1", "--model", "quasi-static", "--correction-rounds", "0",
                    "--cache-dir", "", "--workers", "1"]
"""``moving_target.py`` for tests whose subject is a run's mechanics (local vs Ray, stop and resume), not
the physics: 2 experiments (so Ray has two shards) x 2 generations, trained on the quasi-static model (no
PyBullet measurement), without the in-context correction; the final physics evaluation still runs. Its
uninterrupted run is the session fixture ``moving_mechanics_run`` (``conftest.py``)."""


def recipe_cmd(name: str, *args) -> list[str]:
    """The command line of ``recipes/<name>`` with ``args``."""
    return [sys.executable, str(RECIPES / name), *map(str, args)]


def run_recipe(name: str, *args, check: bool = True, timeout: float = 400, env: dict | None = None):
    """Run a recipe from the repository root; with ``check``, fail with its output's tail."""
    proc = subprocess.run(recipe_cmd(name, *args), cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"{name} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


def without_run(path) -> dict:
    """A ``results.json`` without its ``"run"`` entry (wall times, host): what must reproduce."""
    data = json.loads(Path(path).read_text())
    data.pop("run")
    return data


def run_in_process(name: str, *args) -> subprocess.CompletedProcess:
    """Run ``recipes/<name> args`` as its command line would, in this process, for a run that ends before
    any work (a refused option, ``--dry-run``, ``--help``): its exit status and what it printed, as
    :func:`run_recipe` gives them. A subprocess would pay the interpreter and torch's imports, 7-9 s a
    case on 2 cores, for a check that takes milliseconds; one test a recipe
    (``test_a_bad_option_is_one_line``) keeps the real command line. ``sys.argv`` and torch's thread
    count (a recipe may set it) are restored."""
    import torch

    argv, threads, out, err = sys.argv, torch.get_num_threads(), io.StringIO(), io.StringIO()
    sys.argv = [str(RECIPES / name), *map(str, args)]
    status = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            runpy.run_path(sys.argv[0], run_name="__main__")
    except SystemExit as exc:  # as the interpreter does: a message is printed, with exit status 1
        if isinstance(exc.code, str):
            err.write(exc.code + "\n")
            status = 1
        else:
            status = exc.code or 0
    finally:
        sys.argv = argv
        torch.set_num_threads(threads)
    return subprocess.CompletedProcess([name, *map(str, args)], status, out.getvalue(), err.getvalue())


def load_recipe(name: str):
    """``recipes/<name>.py`` as a module (its ``main`` not run), to test its options and configs directly.
    Registered in ``sys.modules`` (as ``recipe_<name>``), so its dataclasses resolve their annotations."""
    spec = importlib.util.spec_from_file_location(f"recipe_{name}", RECIPES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
