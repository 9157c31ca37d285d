"""What the recipe tests share: running a recipe's command line and reading its results."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "recipes"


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
