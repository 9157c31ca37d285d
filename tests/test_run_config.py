"""The typed run configuration: each target recipe's options become one ``RunConfig``, whose dict is
what the recipe saved before the class (so saved runs keep their fingerprints) and reads back."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from envs.task import TaskConfig
from qdsega_torch.qdsega import QDSEGAConfig
from qdsega_torch.runs.checkpoint import fingerprint
from qdsega_torch.runs.run_config import RunConfig
from recipe_helpers import load_recipe

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("recipe, argv", [
    ("fixed_target", ["--preset", "smoke"]),
    ("fixed_target", ["--preset", "paper", "--model", "learned", "--active-every", "2"]),
    ("fixed_target", ["--correction-rounds", "2", "--correction-control", "--k-sim", "5"]),
    ("moving_target", ["--preset", "smoke"]),
    ("moving_target", ["--preset", "reproduce", "--target-side", "per-trial"]),
    ("moving_target", ["--state", "posture+target", "--model", "quasi-static"]),
    ("moving_target", ["--model", "learned", "--active-every", "1", "--no-target-aware"]),
    ("moving_target", ["--preset", "reproduce", "--start-population", "gaits"]),
])
def test_a_recipe_config_is_typed_and_its_dict_reads_back(recipe, argv):
    module = load_recipe(recipe)
    config = module.effective_config(module.parse_args(argv))
    assert isinstance(config, RunConfig) and isinstance(config.task, TaskConfig)
    assert all(isinstance(c, QDSEGAConfig) for c in config.qdsega.values())
    data = config.to_dict()
    written = json.loads(json.dumps(data))  # config.json as the run writes it (tuples become lists)
    back = RunConfig.from_dict(written)
    assert json.loads(json.dumps(back.to_dict())) == written
    assert fingerprint(back.to_dict()) == fingerprint(data)  # a saved run resumes
    assert back == config


def test_the_committed_runs_configs_read_back_to_the_same_dict():
    """Saved runs: config.json of committed fixed- and moving-target runs round-trips key for key."""
    for run in ("fixed_target-learned-paper-100x200", "fixed_target-qs-8x20-correction", "moving_target-default",
                "moving_target-per-trial", "fixed_target-learned-active-8x40"):
        data = json.loads((ROOT / "docs/results" / run / "results.json").read_text())["config"]
        assert json.loads(json.dumps(RunConfig.from_dict(data).to_dict())) == data, run
    older = json.loads((ROOT / "docs/results/fixed_target-qs-100x200/results.json").read_text())["config"]
    with pytest.raises(ValueError, match="needs correction: this one was written by an older recipe"):
        RunConfig.from_dict(older)  # made before the in-context correction's option


def test_the_target_decides_the_fields_and_a_missing_one_is_named():
    base = dict(preset="smoke", model="learned", experiments=1, generations=1, population=8, trials=10, seed=0,
                qdsega={})
    with pytest.raises(ValueError, match="threshold"):
        RunConfig(target="fixed", **base)
    with pytest.raises(ValueError, match="episodes, start_yaw_deg"):
        RunConfig(target="moving", **base)
    with pytest.raises(ValueError, match="choose one of fixed, moving"):
        RunConfig(target="arc", **base)
    moving = RunConfig(target="moving", episodes=2, start_yaw_deg=5.0, **base)
    assert "target_side" not in moving.to_dict()  # per trial: the key written before the option
    assert dataclasses.replace(moving, target_side="per-experiment").to_dict()["target_side"] == "per-experiment"
    assert "episodes" not in RunConfig(target="fixed", threshold=38.0, **base).to_dict()
