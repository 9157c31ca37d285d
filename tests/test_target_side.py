"""``target_side``: one target path per experiment (``per-experiment``) or a side per trial (``per-trial``, the
default, unchanged): the draws, both Q-learning backends, the generation loop, the evaluation and correction
episodes, the options and a quasi-static moving-target run."""

from __future__ import annotations

import json

import pytest
import torch

from envs.task import TARGET_SIDES, Task, TaskConfig, experiment_side
from qdsega_torch.learning.qlearning import QLearningConfig, fast_backend_available, learn
from qdsega_torch.learning.qlearning_inputs import draw_block

TASK = TaskConfig()
needs_fast = pytest.mark.skipif(not fast_backend_available(), reason="no working C compiler")


def gens(B, seed=100):
    return [torch.Generator().manual_seed(seed + b) for b in range(B)]


def two_blocks(sides=None, B=3, trials=8, steps=4):
    g = gens(B)
    u = torch.empty(B, trials, steps, dtype=torch.float64)
    side = torch.empty(B, trials, dtype=torch.int64)
    out = []
    for _ in range(2):
        draw_block(g, trials, steps, True, u, side, sides)
        out.append((u.clone(), side.clone()))
    return out


# --------------------------------------------------------------------------- the draws
def test_experiment_side_alternates_even_left_odd_right():
    assert TARGET_SIDES == ("per-trial", "per-experiment")
    assert [experiment_side(b) for b in range(6)] == [1, -1, 1, -1, 1, -1]
    for bad in (-1, True, 1.5, "0"):
        with pytest.raises(ValueError, match="experiment must be an int >= 0"):
            experiment_side(bad)


def test_per_trial_draws_are_todays():
    """Pinned: the second block of draws of generators seeded 100, 101, 102 (8 trials x 4 steps), as the code
    before the option drew them (commit 3e641e2)."""
    (_, _), (u, side) = two_blocks()
    assert side.tolist() == [[1, 1, -1, -1, -1, -1, 1, 1], [1, 1, 1, -1, 1, 1, -1, -1], [1, -1, 1, 1, 1, 1, -1, 1]]
    assert u[:, 0, 0].tolist() == [0.9259122734095158, 0.7244209477726546, 0.851610917814807]


def test_per_experiment_draws_one_side_per_experiment_and_the_same_uniforms():
    sides = torch.tensor([experiment_side(b) for b in range(3)])
    fixed, free = two_blocks(sides), two_blocks()
    for (u_fixed, side_fixed), (u_free, _) in zip(fixed, free):
        assert side_fixed.tolist() == [[1] * 8, [-1] * 8, [1] * 8]  # constant within b, alternating over b
        assert torch.equal(u_fixed, u_free)  # the per-trial sides are drawn and discarded: common random numbers


# --------------------------------------------------------------------------- Q-learning
def random_tables(B, n, seed=1):
    unit = TASK.unit_m
    g = torch.Generator().manual_seed(seed)
    delta = torch.empty(B, n, n, 3)
    delta[..., 0] = (torch.randn(B, n, n, generator=g) * 0.4 + 0.3) * unit
    delta[..., 1] = torch.randn(B, n, n, generator=g) * 0.2 * unit
    delta[..., 2] = torch.randn(B, n, n, generator=g) * 0.1
    stuck = torch.rand(B, n, n, generator=g) < 0.05
    fallen = torch.rand(B, n, n, generator=g) < 0.01
    start = torch.randint(0, n, (B,), generator=g)
    return delta, stuck, fallen, start


def run(tables, backend, reward="adjusted", sides=None, q0=None):
    delta, stuck, fallen, start = tables
    B, n = delta.shape[:2]
    q = torch.zeros(B, n, n) if q0 is None else q0.clone()
    cfg = QLearningConfig(trials=20, steps=30, temperature_decay=0.25, block_trials=8)
    return learn(q, delta, stuck, fallen, start, config=cfg,
                 task=Task(target="moving", reward=reward, config=TASK, head_offset_m=0.15),
                 generators=gens(B), backend=backend, sides=sides)


@needs_fast
@pytest.mark.parametrize("reward", ["progress", "adjusted"])
def test_fast_matches_reference_per_experiment(reward):
    tables = random_tables(4, 6)
    q0 = torch.randn(4, 6, 6, generator=torch.Generator().manual_seed(5)) * 10
    sides = [experiment_side(b) for b in range(4)]
    fast = run(tables, "fast", reward, sides=sides, q0=q0)
    ref = run(tables, "reference", reward, sides=sides, q0=q0)
    for name in ("q_table", "action_counts", "trial_steps", "trial_terminated", "bearing_counts", "trial_return",
                 "trial_gain"):
        assert torch.equal(getattr(fast, name), getattr(ref, name)), name
    per_trial = run(tables, "fast", reward, q0=q0)
    assert not torch.equal(per_trial.q_table, fast.q_table)  # the sides did change the learning


def test_a_left_side_in_every_trial_is_the_mirror_of_its_task():
    """Every trial of the experiment to one side: a robot that never turns sees the target on that side."""
    B, n = 2, 3
    delta = torch.zeros(B, n, n, 3)  # standing still
    stuck = torch.zeros(B, n, n, dtype=torch.bool)
    res = run((delta, stuck, stuck.clone(), torch.zeros(B, dtype=torch.int64)), "reference", sides=[1, -1])
    left, ahead, right = res.bearing_counts.unbind(-1)
    assert int(right[0]) == 0 and int(left[0]) > 0 and int(left[1]) == 0 and int(right[1]) > 0
    assert torch.equal(ahead[0], ahead[1])


def test_learn_checks_sides():
    tables = random_tables(2, 4)
    for bad, match in (([1], r"sides must be None or 2 integer target sides"), ([1, 0], r"\+1 \(left\) or -1"),
                       ([1.0, -1.0], "integer target sides")):
        with pytest.raises(ValueError, match=match):
            run(tables, "reference", sides=bad)


# --------------------------------------------------------------------------- the generation loop
def _config(**kw):
    from qdsega_torch.qdsega import QDSEGAConfig

    data = QDSEGAConfig(target="moving", reward="adjusted", **kw).to_dict()
    data["ga"]["population_size"] = 6
    data["qlearning"]["trials"] = 20
    return QDSEGAConfig.from_dict(data)


def test_the_config_checks_and_records_the_option():
    from qdsega_torch.qdsega import QDSEGAConfig

    with pytest.raises(ValueError, match=r"unknown QDSEGAConfig.target_side 'random'; valid choices: per-trial, "
                                         r"per-experiment"):
        QDSEGAConfig(target="moving", target_side="random").validate()
    with pytest.raises(ValueError, match="is for the moving target, got target 'fixed'"):
        QDSEGAConfig(target="fixed", target_side="per-experiment").validate()
    with pytest.raises(ValueError, match="the target-aware state keeps 'per-trial'"):
        QDSEGAConfig(target="moving", state="posture+target", target_side="per-experiment").validate()
    assert "target_side" not in QDSEGAConfig(target="moving").to_dict()  # per-trial configs read as before
    data = _config(target_side="per-experiment").to_dict()
    assert data["target_side"] == "per-experiment"
    assert QDSEGAConfig.from_dict(data).target_side == "per-experiment"


def test_qdsega_learns_and_evaluates_each_experiment_on_its_side(monkeypatch):
    from envs.transitions.quasi_static import QuasiStaticModel
    from qdsega_torch import qdsega as qd

    seen = []
    real = qd.learn

    def recording(*args, **kw):
        seen.append(kw["sides"])
        return real(*args, **kw)

    monkeypatch.setattr(qd, "learn", recording)
    model = QuasiStaticModel()
    runner = qd.QDSEGA(_config(target_side="per-experiment"), model, experiments=[0, 1, 2, 3], seed=3)
    assert runner.sides.tolist() == [1, -1, 1, -1]
    alone = qd.QDSEGA(_config(target_side="per-experiment"), model, experiments=[3], seed=3)
    assert alone.sides.tolist() == [-1]  # the side follows the experiment id, not its place in the batch
    record = runner.step()
    assert seen[-1].tolist() == [1, -1, 1, -1]
    assert record.gain.shape == (4,)
    # the greedy evaluation: the one trial to each experiment's side
    runner2 = qd.QDSEGA(_config(target_side="per-experiment"), model, experiments=[0, 1, 2, 3], seed=3)
    tables = runner2.transition_tables()
    gain, usage = runner2.evaluate_greedy(tables)
    one = runner2.greedy(tables, side=runner2.sides)
    assert torch.equal(gain, one.gain) and torch.equal(usage, one.usage)
    assert one.side.tolist() == [1, -1, 1, -1]
    per_trial = qd.QDSEGA(_config(), model, experiments=2, seed=3)
    assert per_trial.sides is None
    per_trial.step()
    assert seen[-1] is None


def test_an_experiment_alone_equals_it_inside_the_batch():
    from envs.transitions.quasi_static import QuasiStaticModel
    from qdsega_torch.qdsega import QDSEGA

    model = QuasiStaticModel()
    batch = QDSEGA(_config(target_side="per-experiment"), model, experiments=[0, 1, 2], seed=7)
    alone = QDSEGA(_config(target_side="per-experiment"), model, experiments=[1], seed=7)
    rb, ra = batch.step(), alone.step()
    assert torch.equal(rb.q_values[1], ra.q_values[0]) and torch.equal(rb.gain[1:2], ra.gain)


# --------------------------------------------------------------------------- evaluation and correction episodes
def test_evaluation_episodes_to_one_side_keep_their_start_yaws():
    from qdsega_torch.evaluation.measures import evaluation_episodes

    both = evaluation_episodes(4, seed=2, stream=1)
    right = evaluation_episodes(4, seed=2, stream=1, side=-1)
    assert [e.side for e in both] == [1, -1, 1, -1] and [e.side for e in right] == [-1] * 4
    assert [e.start_yaw_deg for e in both] == [e.start_yaw_deg for e in right]
    with pytest.raises(ValueError, match=r"side must be None, \+1 \(left\) or -1 \(right\), got 0"):
        evaluation_episodes(2, seed=0, side=0)


def test_the_correction_meets_each_experiment_on_its_side_only():
    from envs.transitions.quasi_static import QuasiStaticModel
    from qdsega_torch.evaluation.correction import correct_in_physics
    from qdsega_torch.qdsega import QDSEGA

    def tiny(target_side):
        runner = QDSEGA(_config(target_side=target_side), QuasiStaticModel(), experiments=2, seed=1)
        runner.step(evolve=False)
        return runner

    for target_side, want in (("per-experiment", [{1}, {-1}]), ("per-trial", [{1, -1}, {1, -1}])):
        def recording(population, q_table, start, side, start_yaw_deg):  # an experiment known by its population
            seen_by_pop.setdefault(int(population.sum()), set()).add(side)
            empty = {"src": torch.zeros(0, 12, dtype=torch.int64), "dst": torch.zeros(0, 12, dtype=torch.int64),
                     "delta": torch.zeros(0, 3, dtype=torch.float64), "stuck": torch.zeros(0, dtype=torch.bool),
                     "fallen": torch.zeros(0, dtype=torch.bool)}
            return 0.0, empty

        seen_by_pop: dict = {}
        runner = tiny(target_side)
        keys = [int(runner.population[b].sum()) for b in range(2)]
        assert keys[0] != keys[1]
        correct_in_physics(runner, rounds=1, report=2, episode=recording, seed=0)
        assert [seen_by_pop[k] for k in keys] == want, target_side


# --------------------------------------------------------------------------- the recipe
def _moving_target_recipe():
    """``recipes/moving_target.py`` as a module (the recipes are files of the checkout, not a package)."""
    import importlib
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    sys.path.insert(0, root)
    try:
        return importlib.import_module("recipes.moving_target")
    finally:
        sys.path.remove(root)


def test_the_options_name_the_allowed_values():
    recipe = _moving_target_recipe()
    with pytest.raises(ValueError, match=r"unknown --target-side 'both'; valid choices: per-trial, per-experiment"):
        recipe.effective_config(recipe.parse_args(["--target-side", "both", "--model", "quasi-static"]))
    with pytest.raises(ValueError, match=r"--target-side 'per-experiment' is for the paper's state \(state "
                                         r"'posture'\), got state 'posture\+target'"):
        recipe.effective_config(recipe.parse_args(["--target-side", "per-experiment", "--state", "posture+target",
                                                   "--model", "quasi-static"]))
    config = recipe.effective_config(recipe.parse_args(["--target-side", "per-experiment", "--model", "quasi-static"]))
    config = config.to_dict()  # what the run records
    assert config["target_side"] == "per-experiment"
    assert {n: c.get("target_side", "per-trial") for n, c in config["qdsega"].items()} == {
        "conventional/without_adjustment": "per-experiment", "conventional/with_adjustment": "per-experiment",
        "proposed/without_adjustment": "per-experiment", "proposed/with_adjustment": "per-experiment",
        "proposed/with_adjustment/target-aware": "per-trial"}
    # the default: one path per experiment for the paper's state, the target-aware state per trial
    default = recipe.effective_config(recipe.parse_args(["--model", "quasi-static"])).to_dict()
    assert default["target_side"] == "per-experiment"
    assert {n: c.get("target_side", "per-trial") for n, c in default["qdsega"].items()} == {
        n: c.get("target_side", "per-trial") for n, c in config["qdsega"].items()}
    aware = recipe.effective_config(recipe.parse_args(["--model", "quasi-static", "--state", "posture+target"])).to_dict()
    assert "target_side" not in aware and all("target_side" not in c for c in aware["qdsega"].values())
    # per-trial, as every run before the option: the key is left out, so configs read as before
    trial = recipe.effective_config(recipe.parse_args(["--target-side", "per-trial", "--model", "quasi-static"])).to_dict()
    assert "target_side" not in trial and all("target_side" not in c for c in trial["qdsega"].values())


def test_a_run_saved_before_the_option_resumes_per_trial(tmp_path):
    """Its options.json has no target_side: it trained per trial, and resumes so, whatever today's default."""
    from qdsega_torch.runs.recipe_run import OPTIONS_FILE

    recipe = _moving_target_recipe()
    (tmp_path / OPTIONS_FILE).write_text(json.dumps({"preset": "smoke", "model": "quasi-static"}))
    assert recipe.parse_args(["--resume", str(tmp_path)]).target_side == "per-trial"
    (tmp_path / OPTIONS_FILE).write_text(json.dumps({"preset": "smoke", "model": "quasi-static",
                                                     "target_side": "per-experiment"}))
    assert recipe.parse_args(["--resume", str(tmp_path)]).target_side == "per-experiment"


def test_a_quasi_static_run_with_one_side_per_experiment_records_the_sides(tmp_path):
    from recipe_helpers import run_recipe

    out = tmp_path / "run"
    proc = run_recipe("moving_target.py", "--preset", "smoke", "--model", "quasi-static", "--experiments", "2",
                      "--generations", "1", "--population", "6", "--trials", "40", "--episodes", "1",
                      "--correction-rounds", "0", "--target-side", "per-experiment", "--out", out, timeout=600)
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["target_side"] == "per-experiment"
    assert json.loads((out / "config.json").read_text())["target_side"] == "per-experiment"
    assert results["target_side"]["sides"] == [1, -1]
    assert (results["target_side"]["left"], results["target_side"]["right"]) == ([0], [1])
    for method in results["configs"].values():
        for summary in method.values():
            assert summary["sides"] == [1, -1]
    assert results["extension"]["proposed/with_adjustment/target-aware"]["sides"] == [1, -1]
    assert "Target side per experiment" in proc.stdout and "left [0], right [1]" in proc.stdout
    # the target-aware configuration's own table and its paired comparison with the posture-only state
    assert "Table 3 (beyond the paper)" in proc.stdout and "Target-aware minus posture-only state" in proc.stdout
    assert set(results["statistics"]["extension"]) == {"physics", "model"}
