"""One cost model: ``run_cost``'s measurement constants are the 4 x 10 physics run's, and the core-hours
it prints for the paper's Fig. 2 in physics agree with what the ``physics-protocol-cost`` fragment
derives from the committed JSON (docs/results/fixed_target-physics-4x10, the paper preset's size)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from qdsega_torch.reports import render_fragment
from qdsega_torch.reports.fragments import fixed_target
from qdsega_torch.runs import options
from qdsega_torch.runs.options import run_cost

ROOT = Path(__file__).resolve().parents[1]


def _load(source: str) -> dict:
    return json.loads((ROOT / source).read_text())


def test_the_constants_are_the_4x10_runs_measurements():
    physics = _load(fixed_target.PHYSICS_4x10)
    _, _, per = fixed_target._pairs_per_experiment_generation(physics)
    _, _, rate = fixed_target._rate(physics)
    n = physics["config"]["population"]
    assert options.NEW_PAIRS_PER_GENERATION == pytest.approx(per / n ** 2, abs=0.001)
    assert options.PAIRS_PER_CORE_S == pytest.approx(rate, abs=0.5)


def _paper_physics_config():
    """The config ``recipes/fixed_target.py --preset paper --model physics --dry-run`` passes to ``run_cost``
    (its ``effective_config``, built here from the same preset values, without running the recipe)."""
    import sys

    sys.path.insert(0, str(ROOT))
    try:
        from recipes import fixed_target as recipe
    finally:
        sys.path.remove(str(ROOT))
    args = recipe.parse_args(["--preset", "paper", "--model", "physics"])
    return recipe.effective_config(args)


def test_run_cost_of_the_paper_preset_agrees_with_the_docs_derivation():
    config = _paper_physics_config()
    assert (config.experiments, config.generations, config.population) == (100, 200, 50)
    cost = run_cost(config, configurations=2, target="fixed", reward="progress", episodes=1)
    physics, paper = _load(fixed_target.PHYSICS_4x10), _load(fixed_target.QS_100x200)
    _, _, per = fixed_target._pairs_per_experiment_generation(physics)
    _, _, rate = fixed_target._rate(physics)
    units = paper["config"]["experiments"] * (1 + len(paper["methods"]) * (paper["config"]["generations"] - 1))
    derived = units * per / rate / 3600
    assert cost["measure_core_hours"] == pytest.approx(derived, rel=0.05)
    # and the number the documents print (its two significant digits)
    quoted = float(re.search(r"about ([\d,]+) core-hours of measurement",
                             render_fragment("physics-protocol-cost", ROOT))[1].replace(",", ""))
    assert cost["measure_core_hours"] == pytest.approx(quoted, rel=0.05)


def test_a_learned_run_costs_its_tables_at_the_rate_measured_now():
    import dataclasses

    config = dataclasses.replace(_paper_physics_config(), model="learned", experiments=2, generations=3)
    cost = run_cost(config, configurations=2, target="fixed", reward="progress", episodes=1)
    pairs = 2 * 2 * 3 * 50 * 50  # every generation's table, per configuration and experiment
    assert cost["measured_model_pairs_per_s"] > 0
    assert cost["model_table_hours"] == pytest.approx(pairs / cost["measured_model_pairs_per_s"] / 3600, abs=0.006)
    assert "measure_core_hours" not in cost  # the learned model measures nothing
    physics = run_cost(_paper_physics_config(), configurations=2, target="fixed", reward="progress", episodes=1)
    assert "model_table_hours" not in physics
