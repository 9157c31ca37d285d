"""The GA ablation recipe: variants on the quasi-static model, the table, the relearned populations."""

import json

import pytest
from recipe_helpers import run_in_process, run_recipe


def test_smoke_run_reports_every_variant(tmp_path):
    run_recipe("ga_ablation.py", "--preset", "smoke", "--variants", "paper-ga", "best-controller",
               "--out", tmp_path / "run")
    results = json.loads((tmp_path / "run" / "results.json").read_text())
    assert results["model"] == "quasi-static"
    assert list(results["variants"]) == ["paper-ga", "best-controller"]
    best = results["variants"]["best-controller"]
    assert all(b >= a for a, b in zip(best["gain_curve"], best["gain_curve"][1:]))  # the held gain never falls
    assert "vs_paper_ga_last10" in best and "vs_paper_ga_last10" not in results["variants"]["paper-ga"]
    for v in results["variants"].values():
        assert v["relearn_initial"]["n"] == 2 and v["relearn_final"]["n"] == 2
    text = (tmp_path / "run" / "results.md").read_text()
    assert "| best-controller |" in text and "quasi-static model" in text


@pytest.mark.parametrize("argv, message", [
    (["--variants", "paper-ga", "nope"], "--variants nope unknown"),
    (["--model", "mujoco"], "--model 'mujoco' is unknown"),
    (["--preset", "huge"], "--preset 'huge' is unknown"),
])
def test_options_are_validated_before_work(argv, message, tmp_path):
    proc = run_in_process("ga_ablation.py", *argv, "--out", tmp_path / "x")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr and message in proc.stderr
