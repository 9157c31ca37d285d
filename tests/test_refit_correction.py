"""The in-context correction with a refit: per-experiment bases, the refit itself, its comparison and recipe."""

from __future__ import annotations

import pytest
import torch

from envs.posture import NUM_POSTURES, posture_index
from envs.transitions.corrected import CorrectedModel, Observations
from envs.transitions.learned_training import TrainingConfig, pairs_from_model, train_model
from envs.transitions.quasi_static import QuasiStaticConfig, QuasiStaticModel


def _genes(n: int, seed: int) -> torch.Tensor:
    return torch.randint(0, 4, (n, 12), generator=torch.Generator().manual_seed(seed))


@pytest.fixture(scope="module")
def truth():
    # "physics" slips less than the model the learned one was fitted to: every stance push goes 1.5x as far
    return QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=0.62))


@pytest.fixture(scope="module")
def learned():
    src, dst = _genes(1500, 0), _genes(1500, 1)
    config = TrainingConfig(members=2, hidden=32, layers=2, epochs=6, batch_size=256, lr=3e-3, seed=0)
    return train_model(pairs_from_model(QuasiStaticModel(), src, dst), config)


def _walk(model, src, dst) -> dict:
    out = model(src, dst)
    return {"src": src, "dst": dst, "delta": out["delta"].to(torch.float64), "stuck": out["stuck"],
            "fallen": out["fallen"]}


def test_an_experiment_with_a_base_of_its_own_takes_its_unobserved_pairs_from_it(truth):
    base = QuasiStaticModel()
    pop = torch.stack([_genes(5, 3), _genes(5, 4)])  # [2 experiments, 5, 12]
    model = CorrectedModel(base, experiments=2)
    model.set_base(1, truth)
    seen = _walk(base, pop[1, :1], pop[1, 2:3])  # experiment 1 observed one pair (as the base would move it)
    model.observations[1].add(seen["src"], seen["dst"], seen["delta"], seen["stuck"], seen["fallen"])
    table = model.table(pop)
    assert torch.equal(table["delta"][0], base.table(pop[0])["delta"])  # no base of its own: the shared one
    own = truth.table(pop[1])["delta"].clone()
    own[0, 2] = seen["delta"][0].to(own.dtype)  # the observed pair stays what was observed
    assert torch.allclose(table["delta"][1], own, atol=1e-7)
    assert torch.equal(model.for_experiment(1).table(pop[1])["delta"], table["delta"][1])
    assert model.base_of(0) is base and model.base_of(1) is truth


def test_a_base_of_another_robot_or_experiment_is_refused():
    from envs.robot import RobotConfig

    model = CorrectedModel(QuasiStaticModel(), experiments=2)
    with pytest.raises(ValueError, match="must model the robot"):
        model.set_base(0, QuasiStaticModel(RobotConfig(body_mass=2.0)))
    with pytest.raises(ValueError, match=r"experiment must be an int in 0\.\.1"):
        model.base_of(2)


def test_observations_keep_every_step_in_order():
    obs = Observations()
    assert obs.steps()["src"].shape == (0, 12) and obs.step_count == 0
    a, b = _genes(3, 5), _genes(3, 6)
    delta = torch.arange(9, dtype=torch.float64).reshape(3, 3) / 100
    flags = torch.tensor([False, True, False])
    obs.add(a, b, delta, flags, ~flags)
    obs.add(a[:1], b[:1], delta[:1], flags[:1], flags[:1])  # the same pair again: twice in the steps
    steps = obs.steps()
    assert obs.step_count == 4 and len(obs) == 3
    assert torch.equal(steps["src"], torch.cat([a, a[:1]])) and torch.equal(steps["delta"], torch.cat([delta, delta[:1]]))
    assert steps["stuck"].tolist() == [False, True, False, False] and steps["fallen"].tolist() == [True, False, True, False]


def _runner(model):
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig

    data = QDSEGAConfig().to_dict()
    data["ga"]["population_size"] = 6
    data["qlearning"]["trials"] = 20
    runner = QDSEGA(QDSEGAConfig.from_dict(data), model, experiments=1, seed=3)
    runner.step(evolve=False)
    return runner


def test_the_refit_moves_the_pairs_next_to_the_observed_ones_toward_what_physics_did(learned, truth):
    """'Physics' shows every pair of the population; the refit model of the experiment then predicts pairs of
    postures one gene away from them, which nothing observed, closer to the truth than the trained model."""
    from qdsega_torch.evaluation.correction import correct_in_physics

    runner = _runner(learned)
    pop = runner.population[0].cpu()
    n = pop.shape[0]
    src_all, dst_all = pop.repeat_interleave(n, 0), pop.repeat(n, 1)

    def everything(population, q_table, start, side, start_yaw_deg):
        return 1.0, _walk(truth, src_all, dst_all)

    result = correct_in_physics(runner, rounds=1, episode=everything, refit_epochs=200)
    assert result.refit_epochs == 200 and result.to_dict()["refit_epochs"] == 200
    own = runner.model.base_of(0)
    assert own is not learned and own.metadata["refits"][-1]["epochs"] == 200
    near_src, near_dst = src_all.clone(), dst_all.clone()
    legs = torch.arange(near_src.shape[0]) % 12
    rows = torch.arange(near_src.shape[0])
    near_src[rows, legs] = (near_src[rows, legs] + 1) % 4  # one gene away: pairs never observed
    observed = set(runner.model.observations[0].keys().tolist())
    keys = (posture_index(near_src) * NUM_POSTURES + posture_index(near_dst)).tolist()
    assert observed and not observed & set(keys)
    want = truth(near_src, near_dst)["delta"].double()
    err = lambda m: float((m(near_src, near_dst)["delta"].double() - want)[:, 0].abs().mean())  # noqa: E731
    assert err(own) < 0.8 * err(learned)


def test_the_plain_correction_records_no_refit_and_a_refit_needs_a_learned_model():
    from qdsega_torch.evaluation.correction import correct_in_physics

    def still(population, q_table, start, side, start_yaw_deg):
        src = population[start][None]
        return 0.0, {"src": src, "dst": src, "delta": torch.zeros(1, 3, dtype=torch.float64),
                     "stuck": torch.zeros(1, dtype=torch.bool), "fallen": torch.zeros(1, dtype=torch.bool)}

    runner = _runner(QuasiStaticModel())
    assert "refit_epochs" not in correct_in_physics(runner, rounds=1, episode=still).to_dict()
    with pytest.raises(ValueError, match="refits a learned model; this runner's model is 'quasi-static'"):
        correct_in_physics(_runner(QuasiStaticModel()), rounds=1, episode=still, refit_epochs=5)
    with pytest.raises(ValueError, match="refit_epochs must be an int >= 0"):
        correct_in_physics(_runner(QuasiStaticModel()), rounds=1, episode=still, refit_epochs=-1)


def test_two_corrections_are_compared_by_experiment():
    from qdsega_torch.stats.correction import compare_corrections

    before = {"kept_model_gain": [10.0, 20.0, 10.0, -1.0], "kept_report_gain": [5.0, 19.0, 8.0, 1.0]}
    after = {"kept_model_gain": [8.0, 20.0, 10.0, 2.0], "kept_report_gain": [8.0, 18.0, 9.0, 1.0]}
    c = compare_corrections(after, before, seed=0)
    assert c["before"]["lowest"] == 0.5 and c["before"]["below"] == 1  # 0.5 < 0.75; the model gain <= 0 left out
    assert c["after"]["lowest"] == 0.5 and c["after"]["below"] == 1  # 1 / 2
    assert c["after"]["ratio"]["n"] == 4 and c["before"]["ratio"]["n"] == 3
    assert c["physics_change"]["mean"] == pytest.approx((3 - 1 + 1 + 0) / 4)
    assert c["ratio_change"]["n"] == 3 and c["ratio_change"]["mean"] == pytest.approx((0.5 - 0.05 + 0.1) / 3, abs=1e-4)
    with pytest.raises(ValueError, match="not the same controllers"):
        compare_corrections(after, {k: v[:3] for k, v in before.items()})


def test_the_recipe_refuses_bad_epochs_and_a_folder_without_a_run(tmp_path):
    from recipe_helpers import load_recipe

    recipe = load_recipe("refit_correction")
    with pytest.raises(SystemExit, match="--refit-epochs must be >= 1"):
        recipe.main(["--run", str(tmp_path), "--refit-epochs", "0"])
    with pytest.raises(SystemExit, match="no results.json"):
        recipe.main(["--run", str(tmp_path)])


def test_the_report_judges_both_corrections_against_the_aim_and_leaves_out_the_shaping_experiments():
    from qdsega_torch.reports.fragments.learned import REFIT_PROTOTYPE_EXPERIMENTS, correction_refit_table

    B = 100

    def record(ratio_of, model=30.0):
        return {"model_gain": [[model] * B], "kept_model_gain": [model] * B,
                "kept_report_gain": [model * ratio_of(b) for b in range(B)], "physics_steps": 1000}

    shaped = REFIT_PROTOTYPE_EXPERIMENTS["proposed"]
    plain = {m: record(lambda b: 0.6 if b in (0, 1) else 0.95) for m in ("conventional", "proposed")}
    refit = {"conventional": record(lambda b: 0.7 if b == 5 else 0.95),  # still one below 0.75
             "proposed": record(lambda b: 0.6 if b == shaped[0] else 0.96)}  # one below, shaped on: left out below
    report = {"refit_epochs": 20, "rounds": 3, "model": {"digest": "abc"}, "host": {"cpus": 2},
              "methods": {m: {"correction": refit[m], "elapsed_s": 60.0} for m in refit}}
    text = correction_refit_table(report, {"methods": {m: {"correction": plain[m]} for m in plain}})
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ")[1:] for line in text.splitlines() if line.startswith("|")}
    assert "2 of 100 below 0.75: **not met**" in rows["replay ratio, the run's correction: mean [95% t], lowest; below the aim"][0]
    with_refit = rows["replay ratio, with the refit (20 epochs a round)"]
    assert "lowest 0.700; 1 of 100 below 0.75: **not met**" in with_refit[0]
    assert "lowest 0.600; 1 of 100 below 0.75: **not met**" in with_refit[1]
    untouched = rows["the same, with the refit"]
    assert "of 92 below" in untouched[0] and "lowest 0.960; 0 of 92 below 0.75: **met**" in untouched[1]
    assert "2 min on 2 cores" in text
    report["methods"]["proposed"]["correction"] = {**refit["proposed"], "model_gain": [[29.0] * B]}
    with pytest.raises(ValueError, match="not the same controllers"):
        correction_refit_table(report, {"methods": {m: {"correction": plain[m]} for m in plain}})


@pytest.mark.parametrize("recipe_name", ["fixed_target", "moving_target"])
def test_the_training_recipes_take_the_refit_into_their_config_and_leave_it_out_when_off(recipe_name):
    from recipe_helpers import load_recipe

    from qdsega_torch.runs.run_config import RunConfig

    recipe = load_recipe(recipe_name)
    tiny = ["--preset", "smoke", "--model", "learned", "--correction-rounds", "2"]
    on = recipe.effective_config(recipe.parse_args([*tiny, "--correction-refit-epochs", "5"]))
    assert on.correction_refit_epochs == 5 and on.to_dict()["correction"]["refit_epochs"] == 5
    assert RunConfig.from_dict(on.to_dict()).correction_refit_epochs == 5
    off = recipe.effective_config(recipe.parse_args(tiny)).to_dict()
    assert "refit_epochs" not in off["correction"]  # runs saved before the option read as they did
    assert RunConfig.from_dict(off).correction_refit_epochs == 0
    with pytest.raises(ValueError, match="needs --model learned and --correction-rounds >= 1"):
        recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "quasi-static",
                                                   "--correction-refit-epochs", "5"]))
    with pytest.raises(ValueError, match="--correction-refit-epochs must be an int >= 0"):
        recipe.effective_config(recipe.parse_args([*tiny, "--correction-refit-epochs", "-1"]))
