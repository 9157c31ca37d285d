"""Active measurement [ours]: the selection (exactly the visited pairs and the K most uncertain unmeasured
ones), the warm-start refit, the per-generation orchestration and its state, and the recipes' options.

The synthetic truth is the quasi-static model with another slip (``displacement_scale=0.62``) standing
in for physics; the learned model is a tiny ensemble trained here (the shipped weights are not used).
"""

from __future__ import annotations

import pytest
import torch

from envs.posture import NUM_LEGS, NUM_POSTURES, posture_from_index, posture_index
from envs.transitions.active import PairSource, path_pairs, select_pairs
from envs.transitions.learned_training import (
    TrainingConfig, error_metrics, merge_pairs, pairs_from_model, refit_model, split_by_posture, train_model,
)
from qdsega_torch.active_measurement import ActiveConfig, ActiveMeasurement, greedy_paths
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.learning.qlearning import QLearningConfig
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
from synthetic_models import TINY, random_pairs, stand_in_truth, tiny_fit



@pytest.fixture(scope="module")
def truth():
    return stand_in_truth()


@pytest.fixture(scope="module")
def model(truth):
    return tiny_fit()


def keys_of(src, dst):
    return posture_index(src) * NUM_POSTURES + posture_index(dst)


# ----------------------------------------------------------------------------- the selection
def test_the_selection_is_exactly_the_visited_pairs_and_the_k_most_uncertain_unmeasured_ones(model):
    g = torch.Generator().manual_seed(5)
    B, n, K = 2, 6, 5
    population = torch.randint(0, 4, (B, n, NUM_LEGS), generator=g)
    population[1, 3] = population[1, 0]  # a duplicate individual: its pairs count once
    paths = [torch.tensor([[0, 2], [2, 4], [4, 2], [2, 4]]), torch.tensor([[1, 1], [1, 5]])]
    known_keys = set(keys_of(population[0, 1:2], population[0, 3:4]).tolist()
                     + keys_of(population[1, 2:3], population[1, 4:5]).tolist())

    def known(src, dst):
        return torch.tensor([k in known_keys for k in keys_of(src, dst).tolist()])

    sel = select_pairs(population, paths, model, budget=K, known=known)
    for b in range(B):  # the visited pairs, exactly
        want = {(tuple(population[b, i].tolist()), tuple(population[b, j].tolist())) for i, j in paths[b].tolist()}
        got = {(tuple(s.tolist()), tuple(d.tolist())) for s, d in
               zip(posture_from_index(sel.visited[b] // NUM_POSTURES), posture_from_index(sel.visited[b] % NUM_POSTURES))}
        assert got == want
        # the K most uncertain by brute force: every distinct pair, minus measured and visited
        src = population[b].repeat_interleave(n, 0)
        dst = population[b].repeat(n, 1)
        keys = keys_of(src, dst)
        score = model.uncertainty(src, dst)["score"]
        candidates = {}
        for k, s in zip(keys.tolist(), score.tolist()):
            if k not in known_keys and k not in set(sel.visited[b].tolist()):
                candidates[k] = s
        ranked = sorted(candidates, key=lambda k: (-candidates[k], k))[:K]
        assert sel.uncertain[b].tolist() == ranked
        assert sel.scores[b].tolist() == pytest.approx([candidates[k] for k in ranked])
    assert sel.keys.tolist() == sorted(set(torch.cat([*sel.visited, *sel.uncertain]).tolist()))
    src, dst = sel.pairs()
    assert keys_of(src, dst).tolist() == sel.keys.tolist()


def test_ties_go_to_the_smaller_key_and_budget_zero_is_the_visited_pairs_only():
    class Flat:  # every pair equally uncertain
        def uncertainty(self, src, dst):
            return {"score": torch.zeros(src.shape[0])}

    population = posture_from_index(torch.arange(4)).unsqueeze(0)  # 4 distinct postures
    sel = select_pairs(population, [torch.tensor([[0, 1]])], Flat(), budget=3)
    all_keys = sorted(keys_of(population[0].repeat_interleave(4, 0), population[0].repeat(4, 1)).tolist())
    visited = keys_of(population[0, :1], population[0, 1:2]).tolist()
    assert sel.visited[0].tolist() == visited
    assert sel.uncertain[0].tolist() == [k for k in all_keys if k not in visited][:3]
    none = select_pairs(population, [torch.tensor([[0, 1]])], Flat(), budget=0)
    assert none.uncertain[0].numel() == 0 and none.keys.tolist() == visited
    more = select_pairs(population, [torch.zeros(0, 2, dtype=torch.int64)], Flat(), budget=100)
    assert more.uncertain[0].numel() == 16  # fewer left than the budget: all of them
    with pytest.raises(ValueError, match="budget must be an int >= 0"):
        select_pairs(population, [torch.tensor([[0, 1]])], Flat(), budget=-1)
    with pytest.raises(ValueError, match="outside 0..3"):
        path_pairs(population, [torch.tensor([[0, 4]])])


def test_a_pair_source_remembers_what_it_measured_and_counts_the_new_ones(truth):
    source = PairSource(truth)
    src, dst = random_pairs(10, 2)
    assert not source.known(src, dst).any()
    got = source.measure(src[:6], dst[:6])
    assert torch.equal(got.delta, pairs_from_model(truth, src[:6], dst[:6]).delta)
    assert source.known(src, dst).tolist() == [True] * 6 + [False] * 4
    source.measure(src[4:], dst[4:])
    assert source.pairs_measured == 10 and source.pairs_asked == 12 and len(source) == 10


def test_a_physics_source_counts_only_the_pairs_its_cache_lacks(tmp_path):
    from envs.transitions.measured_model import PostureTransitionModel

    physics = PostureTransitionModel(private_cache=True, cache_dir=tmp_path)
    try:
        src = torch.zeros(2, NUM_LEGS, dtype=torch.int64)
        dst = torch.stack([torch.zeros(NUM_LEGS, dtype=torch.int64), torch.ones(NUM_LEGS, dtype=torch.int64)])
        physics(src[:1], dst[:1])  # one pair in the cache already
        assert physics.is_cached(src, dst).tolist() == [True, False]
        source = PairSource(physics)
        source.measure(src, dst)
        assert source.pairs_measured == 1 and physics.is_cached(src, dst).all()
        assert any(tmp_path.rglob("*.shard"))  # written to the cache directory
    finally:
        physics.close()


# ----------------------------------------------------------------------------- the refit
def test_refitting_on_the_truths_pairs_lowers_the_held_out_error(truth, model):
    pairs = pairs_from_model(truth, *random_pairs(4000, 3))
    split = split_by_posture(pairs, held_out=0.2, seed=0)
    train, test = pairs.subset(split.train), pairs.subset(split.test)
    before = model(test.src, test.dst)
    refit = refit_model(model, train, epochs=4, lr=3e-3, seed=0)
    after = refit(test.src, test.dst)
    untrained = train_model(train, TrainingConfig(**{**TINY.to_dict(), "epochs": 0}))
    e_before = error_metrics(before["delta"], before["stuck"], test)
    e_after = error_metrics(after["delta"], after["stuck"], test)
    e_untrained = error_metrics(*(lambda o: (o["delta"], o["stuck"]))(untrained(test.src, test.dst)), test)
    for key in ("dx_mae_mm", "dyaw_mae_deg"):
        assert e_after[key] < e_before[key]
        assert e_after[key] < e_untrained[key]
    # a warm start: the old model is unchanged, the refit is recorded and names a new digest
    assert model._weights_digest() == model.digest and torch.equal(model(test.src, test.dst)["delta"], before["delta"])
    assert refit.digest != model.digest and refit.metadata["refits"][-1]["pairs"] == len(train)
    assert refit.metadata["target_mean"] == model.metadata["target_mean"]
    again = refit_model(model, train, epochs=4, lr=3e-3, seed=0)
    assert again.digest == refit.digest  # seeded


def test_refit_settings_are_checked(model, truth):
    pairs = pairs_from_model(truth, *random_pairs(20, 4))
    with pytest.raises(ValueError, match="epochs must be an int >= 1"):
        refit_model(model, pairs, epochs=0)
    with pytest.raises(ValueError, match="lr must be a finite number > 0"):
        refit_model(model, pairs, epochs=1, lr=0.0)
    with pytest.raises(TypeError, match="LearnedTransitionModel"):
        refit_model(truth, pairs, epochs=1)


def test_merge_pairs_keeps_each_pair_once(truth):
    a = pairs_from_model(truth, *random_pairs(6, 5))
    b = pairs_from_model(truth, *random_pairs(4, 6))
    merged = merge_pairs(a, b.subset(torch.arange(2)), a.subset(torch.tensor([1, 3])), b)
    assert merged.keys().tolist() == torch.cat((a.keys(), b.keys())).tolist()


# ----------------------------------------------------------------------------- the orchestration
def small_config(target: str = "fixed") -> QDSEGAConfig:
    return QDSEGAConfig(ga=GAConfig(population_size=6), qlearning=QLearningConfig(trials=20, steps=15),
                        generations=3, target=target, reward="progress" if target == "fixed" else "adjusted")


def test_greedy_paths_are_the_steps_the_greedy_trials_take(model):
    runner = QDSEGA(small_config("moving"), model, experiments=2, seed=0)
    runner.step()
    population, results = runner.last_greedy
    paths = greedy_paths(results)
    for b in range(2):
        expected = []
        for r in results:
            for t in range(int(r.steps_taken[b])):
                expected.append([int(r.states[b, t]), int(r.actions[b, t])])
                assert int(r.states[b, t + 1]) == int(r.actions[b, t])  # the next state is the chosen posture
        assert paths[b].tolist() == expected


def test_a_run_measures_where_it_goes_refits_and_resumes(model, truth):
    cfg = ActiveConfig(every=1, budget=4, epochs=1)

    def run(stop_after: int | None = None, state=None):
        runner = QDSEGA(small_config(), model, experiments=2, seed=1)
        active = ActiveMeasurement(cfg, model, PairSource(truth), seed=1)
        if state is not None:
            runner.load_state_dict(state["qdsega"])
            active.load_state_dict(state["active"])
            runner.model = active.model
        rounds = []
        while runner.generation < (stop_after or runner.config.generations):
            runner.step(evolve=runner.generation + 1 < runner.config.generations)
            population, results = runner.last_greedy
            expected = select_pairs(population, greedy_paths(results), active.model, budget=cfg.budget,
                                    known=active.source.known)
            before = set(active.source.keys().tolist())
            r = active.after_generation(runner)
            # measured: exactly the visited and the most uncertain pairs of the selection
            assert set(active.source.keys().tolist()) == before | set(expected.keys.tolist())
            assert r["visited"] == expected.counts()["visited"] and r["uncertain"] == 2 * cfg.budget
            assert runner.model is active.model
            rounds.append(r)
        return runner, active, rounds

    full_runner, full_active, rounds = run()
    assert [r["generation"] for r in rounds] == [1, 2, 3]
    assert full_active.model.digest != model.digest and len(full_active.model.metadata["refits"]) == 3
    assert len(full_active.pairs) == len(full_active.source) == full_active.source.pairs_measured
    # resume after generation 2 from the state: the same refitted weights and the same end
    part_runner, part_active, _ = run(stop_after=2)
    state = {"qdsega": part_runner.state_dict(), "active": part_active.state_dict()}
    resumed_runner, resumed_active, _ = run(state=state)
    assert resumed_active.model.digest == full_active.model.digest
    assert torch.equal(resumed_runner.q_table, full_runner.q_table)
    untimed = lambda rounds: [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rounds]  # noqa: E731
    assert untimed(resumed_active.rounds) == untimed(full_active.rounds)


def test_active_measurement_off_is_never_due_and_needs_a_learned_model(model, truth):
    off = ActiveMeasurement(ActiveConfig(), model, PairSource(truth))
    assert not any(off.due(g) for g in range(1, 10))
    every3 = ActiveMeasurement(ActiveConfig(every=3), model, PairSource(truth))
    assert [g for g in range(1, 10) if every3.due(g)] == [3, 6, 9]
    assert ActiveConfig(every=3).measuring_generations(10) == 3
    with pytest.raises(TypeError, match="--model learned"):
        ActiveMeasurement(ActiveConfig(every=1), truth, PairSource(truth))


@pytest.mark.parametrize("field, value, match", [
    ("every", -1, r"--active-every must be an int >= 0 \(0: off\)"),
    ("budget", 1.5, r"--active-budget must be an int >= 0"),
    ("epochs", True, r"--active-epochs must be an int >= 0"),
])
def test_the_active_config_is_checked(field, value, match):
    with pytest.raises(ValueError, match=match):
        ActiveConfig(**{field: value}).validate()


# ----------------------------------------------------------------------------- the recipes' options
def _recipe(name: str):
    import importlib
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    sys.path.insert(0, root)
    try:
        return importlib.import_module(f"recipes.{name}")
    finally:
        sys.path.remove(root)


@pytest.mark.parametrize("name", ["fixed_target", "moving_target"])
def test_active_measurement_is_off_by_default_and_leaves_the_config_as_it_was(name):
    recipe = _recipe(name)
    config = recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "learned"]))
    assert config.active is None and "active" not in config.to_dict()
    on = recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "learned", "--active-every", "2"]))
    assert on.to_dict()["active"] == {"every": 2, "budget": 64, "epochs": 3}
    given = recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "learned", "--active-every",
                                                       "1", "--active-budget", "0", "--active-epochs", "5"]))
    assert given.to_dict()["active"] == {"every": 1, "budget": 0, "epochs": 5}


@pytest.mark.parametrize("name", ["fixed_target", "moving_target"])
@pytest.mark.parametrize("argv, match", [
    (["--model", "learned", "--active-every", "-1"], r"--active-every must be an int >= 0 \(0: off\), got -1"),
    (["--model", "learned", "--active-every", "1", "--active-budget", "-3"], r"--active-budget must be an int >= 0"),
    (["--model", "learned", "--active-every", "1", "--active-epochs", "-1"], r"--active-epochs must be an int >= 0"),
    (["--model", "learned", "--active-budget", "8"], r"--active-budget 8 need active measurement on: --active-every G"),
    (["--model", "learned", "--active-epochs", "2"], r"--active-epochs 2 need active measurement on"),
    (["--model", "quasi-static", "--active-every", "1"], r"needs --model learned, got --model quasi-static"),
    (["--model", "physics", "--active-every", "1"], r"needs --model learned, got --model physics"),
    (["--model", "learned", "--active-every", "1", "--backend", "ray"], r"--backend local only"),
])
def test_active_options_are_checked_with_errors_naming_them(name, argv, match):
    recipe = _recipe(name)
    with pytest.raises(ValueError, match=match):
        recipe.effective_config(recipe.parse_args(["--preset", "smoke", *argv]))


def test_the_cost_estimate_bounds_the_active_measurements_physics():
    from qdsega_torch.runs.options import PAIRS_PER_CORE_S, run_cost

    recipe = _recipe("fixed_target")
    config = recipe.effective_config(recipe.parse_args(["--preset", "paper", "--model", "learned", "--active-every", "2",
                                                        "--active-budget", "50"]))
    cost = run_cost(config, configurations=2, target="fixed", reward="progress", episodes=1)
    pairs = 2 * 100 * (200 // 2) * (100 + 50)
    assert cost["active_measure_pairs_max"] == pairs
    assert cost["active_measure_core_hours_max"] == pytest.approx(pairs / PAIRS_PER_CORE_S / 3600, abs=0.01)
    assert cost["active_refits"] == 2 * 100 and "measure_core_hours" not in cost
    off = run_cost(recipe.effective_config(recipe.parse_args(["--preset", "paper", "--model", "learned"])),
                   configurations=2, target="fixed", reward="progress", episodes=1)
    assert not any(k.startswith("active") for k in off)


def test_the_fixed_target_recipe_runs_with_active_measurement_and_records_it(model, truth, tmp_path, monkeypatch):
    """A small run (the learned model a tiny fit, a quasi-static stand-in for the measuring physics; the
    final replay is real physics): each method refits its own model, the rounds are in the results."""
    recipe = _recipe("fixed_target")
    from qdsega_torch.runs import configuration

    monkeypatch.setattr(configuration, "make_transition_model",
                        lambda kind, **kw: model if kind == "learned" else truth)
    out = tmp_path / "run"
    results = recipe.main(["--preset", "smoke", "--model", "learned", "--experiments", "1", "--generations", "2",
                           "--population", "6", "--trials", "20", "--correction-rounds", "0", "--active-every", "1",
                           "--active-budget", "3", "--active-epochs", "1", "--out", str(out)])
    for method, m in results["methods"].items():
        active = m["active"]
        assert [r["generation"] for r in active["rounds"]] == [1, 2]
        assert all(r["uncertain"] == 3 for r in active["rounds"])
        assert active["physics_pairs"] == active["run_pairs"] > 0
    digests = {m["active"]["model_digest"] for m in results["methods"].values()}
    assert model.digest not in digests
    assert results["config"]["active"] == {"every": 1, "budget": 3, "epochs": 1}
    assert "active_transitions" in results["run"]
