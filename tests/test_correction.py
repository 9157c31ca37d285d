"""The in-context correction: the corrected model, the on-policy errors, the correction loop."""

from __future__ import annotations

import math

import pytest
import torch

from envs.frames import compose
from envs.transitions.corrected import CorrectedModel
from envs.transitions.on_policy import error_table, step_errors
from envs.transitions.quasi_static import QuasiStaticConfig, QuasiStaticModel


def _path(steps: int = 12, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 4, (steps + 1, 12), generator=g)


def _truth_steps(truth, path):
    """The steps of a walk along ``path`` as a 'physics' that is another model (the known truth)."""
    src, dst = path[:-1], path[1:]
    out = truth(src, dst)
    return {"src": src, "dst": dst, "delta": out["delta"].to(torch.float64), "stuck": out["stuck"],
            "fallen": out["fallen"]}


@pytest.fixture(scope="module")
def base_and_truth():
    # the truth slips less than the base model: every stance push goes 1.5x as far
    return QuasiStaticModel(), QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=0.62))


def test_replacing_observed_pairs_removes_the_error_on_them_and_only_on_them(base_and_truth):
    base, truth = base_and_truth
    path = _path()
    steps = _truth_steps(truth, path)
    model = CorrectedModel(base, experiments=1)
    before = error_table(step_errors([steps], base))["all"]
    assert before["forward_mae_mm"] > 0.5  # the two models differ on this path
    model.observations[0].add(steps["src"], steps["dst"], steps["delta"], steps["stuck"], steps["fallen"])
    after = error_table(step_errors([steps], model.for_experiment(0)))["all"]
    assert after["forward_mae_mm"] < 1e-3 and after["yaw_mae_deg"] < 1e-3
    other = _path(seed=1)
    assert torch.equal(model.for_experiment(0)(other[:-1], other[1:])["delta"], base(other[:-1], other[1:])["delta"])


def test_a_blend_weight_keeps_that_share_of_the_base_error(base_and_truth):
    base, truth = base_and_truth
    steps = _truth_steps(truth, _path())
    model = CorrectedModel(base, experiments=1, weight=0.25)
    model.observations[0].add(steps["src"], steps["dst"], steps["delta"], steps["stuck"], steps["fallen"])
    got = model.for_experiment(0)(steps["src"], steps["dst"])["delta"].to(torch.float64)
    expected = 0.75 * base(steps["src"], steps["dst"])["delta"].to(torch.float64) + 0.25 * steps["delta"]
    assert torch.allclose(got, expected, atol=1e-6)


def test_repeated_observations_are_averaged_and_flags_go_by_majority(base_and_truth):
    base, _ = base_and_truth
    path = _path(1)
    model = CorrectedModel(base, experiments=1)
    obs = model.observations[0]
    for d, stuck in (([0.1, 0.0, 0.0], True), ([0.3, 0.0, 0.0], False), ([0.2, 0.03, 0.0], True)):
        obs.add(path[:1], path[1:], torch.tensor([d]), torch.tensor([stuck]), torch.tensor([False]))
    out = model.for_experiment(0)(path[:1], path[1:])
    assert torch.allclose(out["delta"][0].double(), torch.tensor([0.2, 0.01, 0.0], dtype=torch.float64), atol=1e-6)
    assert bool(out["stuck"][0]) and not bool(out["fallen"][0])


def test_tables_correct_each_experiment_with_its_own_observations(base_and_truth):
    base, truth = base_and_truth
    pop = torch.stack([_path(4, seed=s)[:5] for s in (3, 4)])  # [2, 5, 12]
    model = CorrectedModel(base, experiments=2)
    src, dst = pop[1, 1:2], pop[1, 3:4]
    model.observations[1].add(src, dst, torch.tensor([[0.5, 0.0, 0.1]]), torch.tensor([False]), torch.tensor([False]))
    table, plain = model.table(pop), base.table(pop)
    changed = (table["delta"] != plain["delta"]).any(-1)
    assert changed.nonzero().tolist() == [[1, 1, 3]]
    assert torch.equal(model.for_experiment(1).table(pop[1])["delta"], table["delta"][1])
    assert model.kind == "quasi-static+corrected" and model.config == base.config


def test_bad_options_are_named(base_and_truth):
    base, _ = base_and_truth
    with pytest.raises(ValueError, match="weight"):
        CorrectedModel(base, experiments=1, weight=0.0)
    with pytest.raises(ValueError, match="experiments"):
        CorrectedModel(base, experiments=0)
    model = CorrectedModel(base, experiments=2)
    with pytest.raises(ValueError, match="population must have shape"):
        model.table(_path(4)[:5])
    with pytest.raises(ValueError, match="same steps"):
        model.observations[0].add(_path(2)[:2], _path(2)[:1], torch.zeros(2, 3), torch.zeros(2, dtype=torch.bool),
                                  torch.zeros(2, dtype=torch.bool))


def test_on_policy_contexts_on_a_tiny_case(base_and_truth):
    base, _ = base_and_truth
    a, b, c = (torch.full((12,), v) for v in (0, 1, 2))
    src = torch.stack([a, b, c, a, b])
    dst = torch.stack([b, c, a, b, c])  # steps 3 and 4 repeat steps 0 and 1
    turn = math.radians(5.0)
    delta = torch.tensor([[0.01, 0, 0], [0.01, 0, turn], [0.01, 0, 0], [0.01, 0, 0], [0.01, 0, 0]], dtype=torch.float64)
    steps = {"src": src, "dst": dst, "delta": delta, "stuck": torch.zeros(5, dtype=torch.bool),
             "fallen": torch.zeros(5, dtype=torch.bool)}
    rows = step_errors([steps], base)
    assert [r["contexts"] for r in rows] == [
        ["all", "first", "no_turn"], ["all", "no_turn"], ["all", "after_turn_1"],
        ["all", "revisit", "after_turn_2-4"], ["all", "revisit", "after_turn_2-4"]]
    table = error_table(rows)
    assert table["all"]["steps"] == 5 and table["revisit"]["steps"] == 2 and "after_turn_5+" not in table
    predicted = base(src, dst)["delta"].to(torch.float64)
    assert table["all"]["forward_bias_mm"] == pytest.approx(1e3 * float((delta[:, 0] - predicted[:, 0]).mean()), abs=1e-3)


def _tiny_runner(experiments: int, seed: int):
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig

    data = QDSEGAConfig().to_dict()
    data["ga"]["population_size"] = 6
    data["qlearning"]["trials"] = 20
    runner = QDSEGA(QDSEGAConfig.from_dict(data), QuasiStaticModel(), experiments=experiments, seed=seed)
    runner.step(evolve=False)
    return runner


def test_where_the_correction_cannot_help_the_reported_change_is_about_zero_not_positive_by_construction():
    """A world where the controller does not matter: every episode's gain is fresh noise. Choosing the best
    of 4 rounds on the selection episodes always 'rises' there; on the report episodes the change is noise
    about 0, and negative for many experiments."""
    from qdsega_torch.evaluation.correction import correct_in_physics
    from qdsega_torch.stats.correction import correction_summary

    g = torch.Generator().manual_seed(11)
    empty = {"src": torch.zeros(0, 12, dtype=torch.int64), "dst": torch.zeros(0, 12, dtype=torch.int64),
             "delta": torch.zeros(0, 3, dtype=torch.float64), "stuck": torch.zeros(0, dtype=torch.bool),
             "fallen": torch.zeros(0, dtype=torch.bool)}

    def noise(population, q_table, start, side, start_yaw_deg):
        return float(torch.randn((), generator=g, dtype=torch.float64)), empty

    B = 64
    result = correct_in_physics(_tiny_runner(B, seed=5), rounds=3, episode=noise, seed=2)
    assert result.selection_gain.shape == result.report_gain.shape == (4, B)
    chosen = result.kept_selection_gain - result.selection_gain[0]
    reported = result.kept_report_gain - result.report_gain[0]
    assert bool((chosen >= 0).all()) and float(chosen.mean()) > 0.5  # the selection bias, by construction
    se = float(reported.std()) / B ** 0.5
    assert abs(float(reported.mean())) < 3 * se  # about 0
    assert int((reported < 0).sum()) >= B // 4  # and it can, and does, come out negative
    summary = correction_summary(result.to_dict(), seed=0)
    change = summary["physics_gain_change"]
    assert change["ci95"][0] < 0 < change["ci95"][1] and change["test"]["p_value"] > 0.01
    assert summary["selection_gain_change"]["mean"] > 0.5


def test_report_episodes_are_their_own_stream_and_never_observed():
    from qdsega_torch.evaluation.correction import correct_in_physics, report_episodes
    from qdsega_torch.evaluation.measures import evaluation_episodes

    eps = report_episodes(4, seed=0, experiment=1)
    assert [e.side for e in eps] == [1, -1, 1, -1]
    assert {e.start_yaw_deg for e in eps}.isdisjoint({e.start_yaw_deg for b in range(8)
                                                      for e in evaluation_episodes(4, seed=0, stream=b)})
    assert eps == report_episodes(4, seed=0, experiment=1) != report_episodes(4, seed=0, experiment=0)
    seen = []

    def recording(population, q_table, start, side, start_yaw_deg):  # a step only the report episodes take
        seen.append(start_yaw_deg)
        src = population[start][None]
        steps = {"src": src, "dst": src, "delta": torch.zeros(1, 3, dtype=torch.float64),
                 "stuck": torch.zeros(1, dtype=torch.bool), "fallen": torch.zeros(1, dtype=torch.bool)}
        empty = {k: v[:0] for k, v in steps.items()}
        return 0.0, (steps if start_yaw_deg != 0.0 else empty)

    runner = _tiny_runner(2, seed=1)
    result = correct_in_physics(runner, rounds=1, report=3, episode=recording, seed=4)
    assert sorted(set(seen) - {0.0}) == sorted({e.start_yaw_deg for b in range(2)
                                                for e in report_episodes(3, seed=4, experiment=b)})
    assert result.observed_pairs.tolist() == [[0, 0], [0, 0]]  # the report episodes' steps were not observed
    assert result.report_steps == 2 * 2 * 3 and result.physics_steps == result.report_steps
    with pytest.raises(ValueError, match="report must be an int >= 1"):
        correct_in_physics(runner, rounds=1, report=0, episode=recording)


@pytest.mark.slow
def test_the_correction_keeps_the_best_selection_round_and_matches_along_its_path():
    from qdsega_torch.evaluation.correction import correct_in_physics
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig

    data = QDSEGAConfig().to_dict()
    data["ga"]["population_size"] = 12
    data["qlearning"]["trials"] = 200
    runner = QDSEGA(QDSEGAConfig.from_dict(data), QuasiStaticModel(), experiments=2, seed=3)
    runner.step(evolve=False)
    result = correct_in_physics(runner, rounds=2, report=1)
    assert result.selection_gain.shape == result.report_gain.shape == result.model_gain.shape == (3, 2)
    assert bool((result.kept_selection_gain >= result.selection_gain[0]).all())
    last_max = 2 - result.selection_gain.flip(0).argmax(0)  # ties: the later round
    assert torch.equal(result.kept_round, last_max)
    assert result.observed_pairs[0].tolist() == [0, 0] and bool((result.observed_pairs[1] > 0).all())
    assert result.physics_steps > result.report_steps > 0 and isinstance(runner.model, CorrectedModel)
    # an experiment whose controller walks a path the correction has fully observed: model ~ physics (a pair
    # taken twice in an episode, from two histories, gets the mean of both, so not exactly)
    for r in range(1, 3):
        for b in range(2):
            steps = result.episodes[r][b][0]
            prior = result.episodes[r - 1][b][0]
            if torch.equal(steps["src"], prior["src"]) and torch.equal(steps["dst"], prior["dst"]):
                assert float(result.model_gain[r, b]) == pytest.approx(float(result.selection_gain[r, b]), rel=0.05)


def test_the_corrected_models_motion_composes_to_the_observed_path(base_and_truth):
    base, truth = base_and_truth
    path = _path(20, seed=7)
    steps = _truth_steps(truth, path)
    model = CorrectedModel(base, experiments=1)
    model.observations[0].add(steps["src"], steps["dst"], steps["delta"], steps["stuck"], steps["fallen"])
    pose_truth = pose_model = torch.zeros(3, dtype=torch.float64)
    corrected = model.for_experiment(0)(steps["src"], steps["dst"])["delta"].to(torch.float64)
    for t in range(20):
        pose_truth = compose(pose_truth, steps["delta"][t])
        pose_model = compose(pose_model, corrected[t])
    assert torch.allclose(pose_model, pose_truth, atol=1e-5)


def test_the_correction_option_is_checked_and_costed():
    import dataclasses
    from types import SimpleNamespace

    from qdsega_torch.runs.options import check_run_options, run_cost
    from qdsega_torch.runs.run_config import RunConfig

    args = SimpleNamespace(model="quasi-static", backend="local", address=None, workers=None, qlearning_backend="auto",
                           device="cpu", correction_rounds=-1)
    with pytest.raises(ValueError, match="--correction-rounds must be an int >= 0"):
        check_run_options(args)
    args.correction_rounds = 2
    check_run_options(args)
    config = RunConfig(target="moving", preset="smoke", model="quasi-static", experiments=2, generations=2,
                       population=8, trials=10, seed=0, qdsega={}, episodes=2, start_yaw_deg=5.0, correction_rounds=2)
    cost = run_cost(config, configurations=5, target="moving", reward="adjusted", episodes=2)
    # 5 configurations x 2 experiments x 3 controllers x (2 sides + 2 report episodes) x 100 steps x 20 ms
    assert cost["correction_physics_core_hours"] == round(5 * 2 * 3 * 4 * 100 * 0.02 / 3600, 2)
    assert "correction_learn_hours" in cost
    assert "correction_physics_core_hours" not in run_cost(dataclasses.replace(config, correction_rounds=0),
                                                           configurations=5, target="moving", reward="adjusted",
                                                           episodes=2)


def test_the_summary_reports_the_report_episodes_and_flags_the_old_selection():
    from qdsega_torch.stats.correction import correction_line, correction_summary

    result = {"model_gain": [[10.0, 20.0, 8.0], [9.0, 19.0, 9.0]], "selection_gain": [[5.0, 10.0, 8.0], [9.0, 18.0, 7.0]],
              "report_gain": [[6.0, 12.0, 8.0], [5.0, 19.0, 6.0]], "kept_round": [1, 1, 0],
              "kept_model_gain": [9.0, 19.0, 8.0], "kept_selection_gain": [9.0, 18.0, 8.0],
              "kept_report_gain": [5.0, 19.0, 8.0], "physics_steps": 1500, "report_steps": 900,
              "observed_pairs": [[0, 0, 0], [3, 3, 3]]}
    s = correction_summary(result, seed=0)
    assert s["uncorrected"]["ratio"]["mean"] == pytest.approx((0.6 + 0.6 + 1.0) / 3, abs=1e-4)
    assert s["corrected"]["ratio"]["mean"] == pytest.approx((5 / 9 + 1.0 + 1.0) / 3, abs=1e-4)
    assert s["physics_gain_change"]["mean"] == pytest.approx((-1 + 7 + 0) / 3, abs=1e-4)  # report episodes
    assert s["selection_gain_change"]["mean"] == pytest.approx((4 + 8 + 0) / 3, abs=1e-4)
    assert s["last_round_change"]["mean"] == pytest.approx((-1 + 7 - 2) / 3, abs=1e-4)
    assert s["per_round"]["report_gain"] == [pytest.approx(26 / 3, abs=1e-4), 10.0]
    assert s["ratio_min"]["corrected"] == pytest.approx(5 / 9, abs=1e-4) and s["rounds"] == 1
    line = correction_line(s)
    assert "in-context correction (1 rounds, 3 experiments; physics on report episodes)" in line
    assert "(>= 0 by construction)" in line
    old = {"model_gain": [[10.0, 20.0]], "physics_gain": [[5.0, 10.0]], "best_round": [0, 0], "physics_steps": 200}
    legacy = correction_summary(old)
    assert legacy["selected_on_reported_episodes"] and "physics_gain_change" not in legacy
    assert "no change is estimated" in correction_line(legacy)


def test_loading_a_state_never_aliases_it_so_the_correction_and_its_control_start_alike():
    from qdsega_torch.evaluation.correction import correct_in_physics

    runner = _tiny_runner(2, seed=7)
    state = runner.state_dict()
    before = state["q_table"].clone()
    runner.load_state_dict(state)
    runner.step(evolve=False)  # learning updates the runner's table in place
    assert torch.equal(state["q_table"], before)

    def constant(population, q_table, start, side, start_yaw_deg):
        src = population[start][None]
        return 1.0, {"src": src, "dst": src, "delta": torch.zeros(1, 3, dtype=torch.float64),
                     "stuck": torch.zeros(1, dtype=torch.bool), "fallen": torch.zeros(1, dtype=torch.bool)}

    results = []
    for observe in (True, False):
        r = _tiny_runner(2, seed=7)
        r.load_state_dict(state)
        results.append(correct_in_physics(r, rounds=1, episode=constant, observe=observe))
    corrected, control = results
    assert torch.equal(corrected.model_gain[0], control.model_gain[0])  # the same round 0
    assert control.observed_pairs.sum() == 0 and corrected.observed_pairs[1].sum() > 0
