"""The on-policy fidelity report (``qdsega_torch.evaluation.on_policy_report``): a tiny case where the
"physics" episodes are the model's own, so every error is zero, and the recipe's ``--on-policy`` option."""

import json
import math

import pytest
import torch
from tensordict import TensorDict

from envs import PostureModelEnv
from envs.task import default_task
from envs.transitions.on_policy import CONTEXTS
from envs.transitions.quasi_static import QuasiStaticModel
from qdsega_torch.evaluation.measures import _first_done_cut
from qdsega_torch.evaluation.on_policy_report import ORACLE_GROUP, format_on_policy, on_policy_report


def model_rollout(model):
    """A stand-in for full physics: the episode on ``model``'s own env (so physics == model)."""
    def rollout(policy, start_genes, *, target, side, start_yaw_deg=0.0):
        env = PostureModelEnv(1, model=model, target=target, reward="progress" if target == "fixed" else "adjusted",
                              start_posture=start_genes.tolist(), task_config=default_task(target))
        td = env.reset(TensorDict({"target_side": torch.tensor([[side]]),
                                   "start_yaw": torch.tensor([[math.radians(start_yaw_deg)]], dtype=torch.float64)},
                                  [1]))
        td = env.rollout(env.options.max_steps, policy, auto_reset=False, tensordict=td.exclude("start_yaw"),
                         break_when_any_done=True)
        return _first_done_cut(td[0])
    return rollout


@pytest.fixture(scope="module")
def tiny():
    model = QuasiStaticModel()
    return on_policy_report(models={"quasi-static": model}, experiments=2, generations=2, population=8, trials=50,
                            seed=1, oracle_episodes=2, rollout=model_rollout(model))


def test_on_policy_report_of_a_model_against_itself_has_no_error(tiny):
    groups = tiny["errors"]["quasi-static"]
    assert set(groups) == {"trained_on_quasi-static", ORACLE_GROUP}
    assert tiny["own"] == {"quasi-static": "trained_on_quasi-static"}
    assert tiny["episodes"] == {"trained_on_quasi-static": 2, ORACLE_GROUP: 2}
    for group, table in groups.items():
        assert list(table) == [c for c in CONTEXTS if c in table] and table["all"]["steps"] == tiny["steps"][group]
        assert table["first"]["steps"] == tiny["episodes"][group]
        for row in table.values():  # float32 poses: equal to well under a micrometre
            for key in ("forward_mae_mm", "lateral_mae_mm", "forward_bias_mm"):
                assert abs(row[key]) < 1e-2, (group, row)
            assert abs(row["yaw_mae_deg"]) < 1e-3 and abs(row["yaw_bias_deg"]) < 1e-3
            assert row["turn_ratio"] is None or abs(row["turn_ratio"] - 1) < 1e-3
    # the controllers' gains on the model are those its stand-in "physics" replay made
    learned = tiny["gains"]["trained_on_quasi-static"]
    assert learned["physics"] == pytest.approx(learned["model"]["quasi-static"], abs=1e-3)
    oracle = tiny["gains"][ORACLE_GROUP]
    assert oracle["sides"] == [1, -1] and len(set(oracle["start_yaw_deg"])) == 2  # distinct episodes
    assert oracle["physics"] == pytest.approx(oracle["model"]["quasi-static"], abs=1e-3)
    text = format_on_policy(tiny)
    assert "quasi-static model vs full physics, trained_on_quasi-static steps (its own controllers)" in text
    assert "fwd MAE mm" in text and "yaw bias deg" in text
    json.dumps(tiny)  # JSON-able as the recipe writes it


def test_on_policy_report_checks_its_sizes():
    with pytest.raises(ValueError, match="population"):
        on_policy_report(models={"quasi-static": QuasiStaticModel()}, population=0)
    with pytest.raises(ValueError, match="models"):
        on_policy_report(models={})


@pytest.mark.slow
def test_fidelity_recipe_on_policy_option_in_physics(tmp_path):
    from test_recipe_smoke import run

    out = tmp_path / "on_policy.json"
    proc = run("fidelity.py", "--on-policy", "--on-policy-experiments", "1", "--on-policy-generations", "1",
               "--on-policy-population", "8", "--on-policy-trials", "50", "--oracle-episodes", "1",
               "--json", out, "--cache-dir", tmp_path / "cache", timeout=600)
    report = json.loads(out.read_text())
    assert set(report["errors"]) == {"physics", "quasi-static"}
    for kind in ("physics", "quasi-static"):
        assert set(report["errors"][kind]) == {"trained_on_physics", "trained_on_quasi-static", ORACLE_GROUP}
        for table in report["errors"][kind].values():
            assert table["all"]["forward_mae_mm"] >= 0 and table["first"]["steps"] == 1
    # the physics-measured model's pairs are measured from a settle, as the first step of an episode is
    assert report["errors"]["physics"]["trained_on_physics"]["first"]["forward_mae_mm"] < 0.5
    assert "physics model vs full physics, trained_on_physics steps (its own controllers)" in proc.stdout
    assert f"wrote {out}" in proc.stderr
