"""The moving-target report: the reference controllers' rows stand beside every learned row."""

from envs.task import TaskConfig, default_task
from qdsega_torch.paper import METHODS, TABLE_REWARDS
from qdsega_torch.stats.moving_target_tables import format_tables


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
