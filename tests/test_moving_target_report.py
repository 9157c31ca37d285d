"""The moving-target report: the reference controllers' rows stand beside every learned row."""

import importlib.util
import sys
from pathlib import Path

import pytest

from envs.task import TaskConfig, default_task
from qdsega_torch.paper import METHODS, TABLE_REWARDS

RECIPE = Path(__file__).resolve().parents[1] / "recipes" / "moving_target.py"


@pytest.fixture(scope="module")
def recipe():
    spec = importlib.util.spec_from_file_location("recipes.moving_target", RECIPE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up while the module runs
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def summary(left, ahead, gain):
    row = {"left": left, "ahead": ahead, "right": 100.0 - left - ahead, "max_gain": gain, "max_gain_std": 0.5}
    return {**row, "model": dict(row)}


def test_every_table_lists_the_references_and_the_sentence_quotes_them(recipe):
    configs = {m: {c: summary(10.0, 61.0, 1.5) for c in TABLE_REWARDS} for m in METHODS}
    references = {"stationary": summary(39.0, 22.1, 0.0), "straight": summary(42.0, 15.8, 15.3),
                  "random": summary(40.0, 21.1, 3.3), "oracle": summary(1.0, 99.0, 20.6)}
    text = recipe.format_tables(configs, references)
    tables = text.split("Table ")[1:]
    assert len(tables) == len(METHODS)
    for table in tables:
        for name in references:
            assert f"| reference: {name} |" in table
    assert "| reference: stationary | 39.0 | 22.1 | 38.9 | 0.00 ± 0.50 |" in text
    assert "stationary 22.1 % Ahead, max gain 0.00" in text and "oracle 99.0 % Ahead, max gain 20.60" in text
    assert "reference:" not in recipe.format_tables(configs)  # runs from before the references


def test_the_run_config_rebuilds_the_task_it_was_made_with(recipe):
    config = recipe.effective_config(recipe.parse_args(["--preset", "smoke"]))
    assert TaskConfig(**config["task"]) == default_task("moving") == TaskConfig.for_calibration("canonical-80")
    assert config["calibration"] == "canonical-80"  # the moving target keeps the calibration it was derived in
    assert config["task"]["moving_path"] == "sweep"
