"""recipes/task_sensitivity.py through its command line: the grid's cells, gains converted to the
default's unit, the paired crossover comparison, resume and option errors."""

import json

import pytest
from recipe_helpers import run_in_process, run_recipe, without_run

from envs.task import CALIBRATIONS, TaskConfig


@pytest.mark.slow
def test_smoke_grid_reports_in_the_default_unit_and_resumes(tmp_path):
    out = tmp_path / "ts"
    cells = ["canonical-80", "fastest-gait", "fastest-gait+keep-start"]
    proc = run_recipe("task_sensitivity.py", "--preset", "smoke", "--cells", *cells, "--out", out)
    res = json.loads((out / "results.json").read_text())
    assert res["model"] == "quasi-static" and res["report_unit_m"] == TaskConfig().unit_m
    assert list(res["cells"]) == cells
    tasks = res["config"]["tasks"]
    assert tasks["canonical-80"]["calibration"] == "canonical-80" and tasks["fastest-gait"]["calibration"] == "fastest-gait"
    assert tasks["canonical-80"]["target_distance_m"] == CALIBRATIONS["canonical-80"]
    assert res["config"]["qdsega"]["fastest-gait+keep-start/proposed"]["ga"]["keep_start"] is True
    assert res["config"]["qdsega"]["fastest-gait/proposed"]["ga"]["keep_start"] is False
    # the checkpoint holds each run's gains in its own unit; the report converts them to the default's
    from qdsega_torch.runs.checkpoint import load_checkpoint

    state = load_checkpoint(out / "checkpoint.pt", config_fingerprint=None)
    raw = state["configs"]["canonical-80/conventional"]["history"][0]["gain"]
    scale = CALIBRATIONS["canonical-80"] / 40 / TaskConfig().unit_m
    reported = res["cells"]["canonical-80"]["conventional"]["gain_at_1"]["mean"]
    assert reported == pytest.approx(sum(raw) / len(raw) * scale, abs=1e-3)
    for cell in cells:  # both crossovers start from the same population: generation 1 is shared
        c = res["cells"][cell]
        assert c["conventional"]["gain_at_1"] == c["proposed"]["gain_at_1"]
        d = c["proposed_minus_conventional_last10"]
        assert d["experiments"] == 2 and 0 <= d["proposed_ahead"] <= 2 and 0 < d["paired"]["p_value"] <= 1
    table = (out / "results.md").read_text()
    assert table.count("| canonical-80 | 0.435 | 10.875 |") == 2 and "| fastest-gait | 1.485 | 37.127 |" in table
    assert res["table"] in table and res["table"] in proc.stdout
    # a finished run resumed: nothing is trained again, the same results
    again = run_recipe("task_sensitivity.py", "--resume", out)
    assert "resuming" in again.stdout and without_run(out / "results.json") == {k: v for k, v in res.items() if k != "run"}


def test_unknown_cells_are_named_with_the_choices(tmp_path):
    proc = run_in_process("task_sensitivity.py", "--preset", "smoke", "--cells", "far", "--out", tmp_path / "x")
    assert proc.returncode != 0
    assert "--cells far unknown; choose from canonical-80, fastest-D0,old-unit, fastest-gait" in proc.stderr
