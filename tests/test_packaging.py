"""What an install holds: the library (``qdsega_torch``, ``envs``), not the checkout's benchmarks,
recipes or tests; ``recipes/benchmark.py`` still finds ``benchmarks`` from a checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def installed_packages() -> list[str]:
    from setuptools import find_packages

    find = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    return find_packages(where=str(ROOT), include=find["include"], exclude=find.get("exclude", ()))


def test_only_the_library_is_installed():
    packages = installed_packages()
    assert {"qdsega_torch", "qdsega_torch.ga", "envs", "envs.transitions"} <= set(packages)
    assert not [p for p in packages if p.split(".")[0] not in ("qdsega_torch", "envs")], packages


def test_the_benchmark_recipe_finds_benchmarks_in_the_checkout(tmp_path):
    code = ("import runpy, sys, importlib.util as u; "
            f"runpy.run_path({str(ROOT / 'recipes' / 'benchmark.py')!r}); "
            "print(u.find_spec('benchmarks.qlearning').origin)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # as `python recipes/benchmark.py` runs
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         check=True)
    assert Path(out.stdout.strip()) == ROOT / "benchmarks" / "qlearning.py"
