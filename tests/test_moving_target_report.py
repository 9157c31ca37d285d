"""The moving-target report: the reference controllers' rows stand beside every learned row."""

import json
from pathlib import Path

import pytest

from envs.task import TaskConfig, default_task
from qdsega_torch.evaluation.measures import EPISODE_YAW_DEG
from qdsega_torch.paper import METHODS, TABLE_REWARDS
from qdsega_torch.stats.moving_target_tables import (
    POSTURE_OPTIMUM_SEARCHES, find_posture_optimum, format_tables, posture_optimum_record, posture_optimum_row,
    results_markdown, run_posture_optimum,
)

REPO = Path(__file__).resolve().parents[1]


def summary(left, ahead, gain):
    row = {"left": left, "ahead": ahead, "right": 100.0 - left - ahead, "max_gain": gain, "max_gain_std": 0.5}
    return {**row, "model": dict(row)}


def test_every_table_lists_the_references_and_the_sentence_quotes_them():
    configs = {m: {c: summary(10.0, 61.0, 1.5) for c in TABLE_REWARDS} for m in METHODS}
    references = {"stationary": summary(39.0, 22.1, 0.0), "straight": summary(42.0, 15.8, 15.3),
                  "random": summary(40.0, 21.1, 3.3), "oracle": summary(1.0, 99.0, 20.6)}
    text = format_tables(configs, references)
    tables = text.split("Table ")[1:]
    assert len(tables) == len(METHODS)
    for table in tables:
        for name in references:
            assert f"| reference: {name} |" in table
    assert "| reference: stationary | 39.0 | 22.1 | 38.9 | 0.00 ± 0.50 |" in text
    assert "stationary 22.1 % Ahead, max gain 0.00" in text and "oracle 99.0 % Ahead, max gain 20.60" in text
    assert "reference:" not in format_tables(configs)  # runs from before the references


def test_the_moving_target_is_in_the_fastest_gait_unit():
    """What ``moving_target.py`` saves as its task (``config.json``; the smoke run checks the file)."""
    task = default_task("moving")
    assert task == TaskConfig()
    assert task.calibration == "fastest-gait" and task.moving_path == "sweep"


def test_the_posture_only_optimum_is_the_last_reference_row_of_both_tables():
    configs = {m: {c: summary(10.0, 61.0, 1.5) for c in TABLE_REWARDS} for m in METHODS}
    references = {"stationary": summary(39.0, 22.1, 0.0)}
    optimum = {"left": 14.74, "ahead": 64.21, "right": 21.05, "max_gain": 12.77, "episodes": 2}
    text = format_tables(configs, references, posture_optimum=optimum)
    for table in text.split("Table ")[1:]:
        rows = [line for line in table.splitlines() if line.startswith("| reference:")]
        assert rows[-1] == posture_optimum_row(optimum)
        assert rows[-1].endswith("| 14.7 | 64.2 | 21.1 | 12.77 | - |") and "its own 2 episodes" in rows[-1]
    missing = format_tables(configs, references)
    assert missing.count("| not searched on this run's path |") == len(METHODS)
    assert posture_optimum_row(None, columns=7).count("|") == 8 and posture_optimum_row(optimum, columns=7).count("|") == 8


def test_the_optimum_is_found_on_the_runs_path_only():
    search = json.loads((REPO / POSTURE_OPTIMUM_SEARCHES[0]).read_text())
    config = {"task": dict(search["task"]), "calibration": search["task"]["calibration"]}
    assert find_posture_optimum(config, search) is search
    assert posture_optimum_record(config, {"a.json": search}) == {
        "source": "a.json", "physics": search["row"]["physics"]["posture_optimum"]}
    other = {**config, "task": {**config["task"], "sweep_deg": config["task"]["sweep_deg"] + 5}}
    assert find_posture_optimum(other, search) is None and posture_optimum_record(other, {"a.json": search}) is None
    # a run that recorded its optimum keeps it; one saved before looks it up among the searches
    assert run_posture_optimum({"config": other, "posture_optimum": None}, search) is None
    assert run_posture_optimum({"config": config}, search) == search["row"]["physics"]["posture_optimum"]


@pytest.mark.parametrize("run", ["moving_target-default", "moving_target-default-sweep45", "moving_target-per-trial",
                                 "moving_target-reproduce-learned-16x100", "moving_target-reproduce-refit-16x100",
                                 "moving_target-reproduce-seeded-16x100"])
def test_a_committed_runs_results_md_is_its_results_json_rendered(run):
    """results.md is generated from results.json alone (with the optimum's search the JSON names)."""
    folder = REPO / "docs" / "results" / run
    results = json.loads((folder / "results.json").read_text())
    assert "posture_optimum" in results  # the recipe records it (None where no search was on the path)
    text = results_markdown(results, episode_yaw_deg=EPISODE_YAW_DEG) + "\n"
    assert text == (folder / "results.md").read_text()
    assert text.count("reference: posture-only optimum") == len(METHODS)
