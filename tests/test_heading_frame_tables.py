"""Tables 1-2 evaluated again from a finished moving-target run (``recipes/heading_frame_tables.py``,
:func:`qdsega_torch.evaluation.moving_target.reevaluate_run`): in the world frame it repeats the run's own
evaluation, in the body frame it measures the same controllers on the same episodes again."""

from __future__ import annotations

import json

import pytest

from qdsega_torch.evaluation.moving_target import reevaluate_run
from qdsega_torch.runs.checkpoint import load_checkpoint
from recipe_helpers import load_recipe, run_recipe

pytestmark = pytest.mark.slow  # a tiny moving-target run and three evaluations of it: about 3 minutes


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("heading") / "run"
    run_recipe("moving_target.py", "--preset", "smoke", "--model", "quasi-static", "--experiments", "2",
               "--generations", "1", "--population", "6", "--trials", "40", "--episodes", "1",
               "--correction-rounds", "0", "--target-side", "per-experiment", "--out", out, timeout=600)
    return out


def test_the_world_frame_repeats_the_runs_evaluation_and_the_body_frame_measures_it_again(tiny_run):
    recipe = load_recipe("heading_frame_tables")
    world = recipe.main(["--run", str(tiny_run), "--heading-frame", "world"])
    results = json.loads((tiny_run / "results.json").read_text())
    assert json.loads(json.dumps(world["configs"])) == results["configs"]
    assert json.loads(json.dumps(world["statistics"])) == results["statistics"]
    assert json.loads(json.dumps(world["extension"])) == results["extension"]
    body = recipe.main(["--run", str(tiny_run)])  # the default frame: body
    assert body["heading_frame"] == "body" and (tiny_run / "results-body.json").is_file()
    assert "Table 1" in (tiny_run / "results-body.md").read_text()
    for method, columns in body["configs"].items():
        for column, summary in columns.items():
            before = results["configs"][method][column]
            assert summary["gain_curve"] == before["gain_curve"] and summary["sides"] == before["sides"]
            # the same controllers on the same model: the model's side is unchanged, physics is measured anew
            assert summary["model"] == before["model"]
    assert set(body["statistics"]) == {"physics", "model", "extension"}


def test_it_refuses_another_model_a_corrected_run_and_an_unknown_frame(tiny_run):
    from envs.transitions.models import make_transition_model

    results = json.loads((tiny_run / "results.json").read_text())
    state = load_checkpoint(tiny_run / "checkpoint.pt", config_fingerprint=None)
    model = make_transition_model("quasi-static")
    with pytest.raises(ValueError, match="pass the weights it ran on"):
        reevaluate_run({**results, "run": {"transitions": {"digest": "0" * 16}}}, state, model=model, heading_frame="body")
    corrected = json.loads(json.dumps(results))
    corrected["configs"]["proposed"]["with_adjustment"]["correction"] = {"rounds": 1}
    with pytest.raises(ValueError, match="in-context correction cannot be evaluated"):
        reevaluate_run(corrected, state, model=model, heading_frame="body")
    with pytest.raises(ValueError, match="heading_frame must be one of"):
        reevaluate_run(results, state, model=model, heading_frame="sim")
    with pytest.raises(SystemExit, match="--heading-frame must be one of"):
        load_recipe("heading_frame_tables").main(["--run", str(tiny_run), "--heading-frame", "sim"])
