"""The GA studies' summaries and tables (``qdsega_torch.stats.ga_ablation``, ``.task_sensitivity``)
on small made-up gains: the entries the recipes report, and one table row each."""

from __future__ import annotations

import torch

from envs.task import TaskConfig
from qdsega_torch.stats import ga_ablation, task_sensitivity


def _gains(G=12, B=3, slope=1.0):
    return torch.arange(G, dtype=torch.float64)[:, None] * slope + torch.arange(B, dtype=torch.float64)[None]


def test_ga_ablation_summary_and_table():
    relearn = [[1.0, 2.0], [2.0, 3.0], [3.0, 4.0]]
    ref = ga_ablation.summarize(_gains(), None, 0, proposals=_gains(), relearn_final=relearn, relearn_initial=relearn)
    assert "vs_paper_ga_last10" not in ref and ref["gain_curve"][:2] == [1.0, 2.0]
    assert ref["gain_last10"]["mean"] == (sum(range(2, 12)) / 10 + 1)
    other = ga_ablation.summarize(_gains(slope=5.0), _gains(), 0, proposals=_gains(), relearn_final=relearn,
                                  relearn_initial=relearn)
    assert other["generations_to_mean_gain_38"] is not None and other["vs_paper_ga_last10"]["difference"] > 0
    table = ga_ablation.format_table({"paper-ga": ref, "fast": other}, generations=12, experiments=3)
    lines = table.splitlines()
    assert len(lines) == 4 and lines[0].startswith("| variant | gain @ 1 | gain @ 10 |")
    assert lines[3].startswith("| fast |") and " / 3 |" in lines[3]


def test_task_sensitivity_cells_summary_and_table():
    assert task_sensitivity.cell_task("canonical-80") == TaskConfig(target_distance_m=task_sensitivity.CELLS[
        "canonical-80"]["target_distance_m"])
    assert not hasattr(task_sensitivity.cell_task("fastest-gait+keep-start"), "keep_start")
    relearn = {"initial": [[1.0, 1.0]] * 3, "conventional": [[2.0, 2.0]] * 3, "proposed": [[3.0, 3.0]] * 3}
    cell = task_sensitivity.summarize_cell({"conventional": _gains(), "proposed": _gains() + 1}, relearn, 0)
    diff = cell["proposed_minus_conventional_last10"]
    assert diff["mean"] == 1.0 and diff["proposed_ahead"] == 3 and diff["experiments"] == 3
    assert cell["proposed"]["relearn_final_minus_initial"]["mean"] == 2.0
    task = task_sensitivity.cell_task("canonical-80")
    config = {"generations": 12, "tasks": {"canonical-80": {"target_distance_m": task.target_distance_m,
                                                            "unit_m": task.unit_m}}}
    lines = task_sensitivity.format_table(config, {"canonical-80": cell}).splitlines()
    assert len(lines) == 4 and lines[2].startswith("| canonical-80 | 0.435 | 10.875 | conventional |")
    assert lines[3].endswith("(p = " + f"{diff['paired']['p_value']:.3f}; 3 of 3) |")
