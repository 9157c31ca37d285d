"""The GA ablation recipe: variants on the quasi-static model, the table, the relearned populations."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def recipe():
    spec = importlib.util.spec_from_file_location("ga_ablation", ROOT / "recipes" / "ga_ablation.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["ga_ablation"] = module
    spec.loader.exec_module(module)
    return module


def test_smoke_run_reports_every_variant(tmp_path):
    results = recipe().main(["--preset", "smoke", "--variants", "paper-ga", "best-controller",
                             "--out", str(tmp_path / "run")])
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
    with pytest.raises(ValueError, match=message):
        recipe().main([*argv, "--out", str(tmp_path / "x")])
