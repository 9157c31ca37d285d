"""The measured overlay (a model answering its measured pairs by their measurements), active measurement with
``exact`` (``--active-exact``), and the replay gap's split into pair and context factors; a quasi-static model
with another slip stands in for physics."""

from __future__ import annotations

import pytest
import torch

from envs.posture import NUM_POSTURES, posture_from_index
from envs.task import Task
from envs.transitions.active import PairSource
from envs.transitions.learned_training import pairs_from_model
from envs.transitions.overlay import MeasuredOverlay
from qdsega_torch.active_measurement import ActiveConfig, ActiveMeasurement
from qdsega_torch.evaluation.replay_gap import pair_exact_gains, replay_factors
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.learning.qlearning import QLearningConfig, greedy_trial
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
from recipe_helpers import load_recipe
from synthetic_models import random_pairs, stand_in_truth, tiny_fit

KEYS = ("delta", "stuck", "fallen", "belly_contact")


@pytest.fixture(scope="module")
def world():
    """(the tiny fit, the physics stand-in), once for the module."""
    return tiny_fit(), stand_in_truth()


def small_config(**overrides) -> QDSEGAConfig:
    return QDSEGAConfig(ga=GAConfig(population_size=6), qlearning=QLearningConfig(trials=20, steps=15),
                        generations=3, **overrides)


# ----------------------------------------------------------------------------- the overlay
def test_the_overlay_answers_measured_pairs_by_their_measurement_and_the_rest_by_the_base(world):
    model, truth = world
    population = posture_from_index(torch.randint(0, NUM_POSTURES, (2, 5), generator=torch.Generator().manual_seed(3)))
    # measure three pairs of experiment 0 (i -> j) and one of experiment 1
    chosen = [(0, 0, 1), (0, 2, 2), (0, 4, 3), (1, 1, 0)]
    src = torch.stack([population[b, i] for b, i, _ in chosen])
    dst = torch.stack([population[b, j] for b, _, j in chosen])
    overlay = MeasuredOverlay(model, pairs_from_model(truth, src, dst))
    table, base, exact = overlay.table(population), model.table(population), truth.table(population)
    for b in range(2):
        for i in range(5):
            for j in range(5):
                want = exact if (b, i, j) in chosen else base
                assert torch.allclose(table["delta"][b, i, j], want["delta"][b, i, j].float(), atol=1e-6), (b, i, j)
                for k in KEYS[1:]:
                    assert torch.equal(table[k][b, i, j], want[k][b, i, j]), (b, i, j, k)
    called = overlay(src, dst)  # the pairwise call agrees with the table
    assert torch.allclose(called["delta"], truth(src, dst)["delta"])
    assert overlay.kind == model.kind and overlay.config == model.config and overlay.digest != model.digest
    assert overlay.stats()["overlay"]["measured_pairs"] == 4
    with pytest.raises(ValueError, match="every pair once"):
        MeasuredOverlay(model, merge_pairs_twice(pairs_from_model(truth, src, dst)))
    assert torch.equal(MeasuredOverlay(model, pairs_from_model(truth, src[:0], dst[:0])).table(population)["delta"],
                       base["delta"])


def merge_pairs_twice(pairs):
    from envs.transitions.learned_training import MeasuredPairs

    return MeasuredPairs(*(torch.cat((getattr(pairs, f), getattr(pairs, f)))
                           for f in ("src", "dst", "delta", "belly", "fallen")))


# ----------------------------------------------------------------------------- active measurement, exact
def test_an_exact_run_learns_its_measured_pairs_as_measured_and_resumes(world):
    model, truth = world
    cfg = ActiveConfig(every=1, budget=2, epochs=1, exact=True)
    assert cfg.to_dict() == {"every": 1, "budget": 2, "epochs": 1, "exact": True}
    assert "exact" not in ActiveConfig(every=1).to_dict()  # configs made before the option read as before

    def run(stop_after=None, state=None):
        runner = QDSEGA(small_config(), model, experiments=2, seed=1)
        active = ActiveMeasurement(cfg, model, PairSource(truth), seed=1)
        if state is not None:
            runner.load_state_dict(state["qdsega"])
            active.load_state_dict(state["active"])
            runner.model = active.training_model
        while runner.generation < (stop_after or runner.config.generations):
            runner.step(evolve=runner.generation + 1 < runner.config.generations)
            active.after_generation(runner)
            assert isinstance(runner.model, MeasuredOverlay) and runner.model.base is active.model
            measured = active.pairs
            answered = runner.model(measured.src, measured.dst)
            assert torch.allclose(answered["delta"].double(), measured.delta.double(), atol=1e-6)
            assert torch.equal(answered["stuck"], measured.stuck)
        return runner, active

    full_runner, full_active = run()
    part_runner, part_active = run(stop_after=2)
    resumed_runner, _ = run(state={"qdsega": part_runner.state_dict(), "active": part_active.state_dict()})
    assert torch.equal(resumed_runner.q_table, full_runner.q_table)
    assert resumed_runner.model.digest == full_runner.model.digest


@pytest.mark.parametrize("name", ["fixed_target", "moving_target"])
def test_the_exact_option_needs_active_measurement(name):
    recipe = load_recipe(name)
    with pytest.raises(ValueError, match=r"--active-exact need active measurement on: --active-every G"):
        recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "learned", "--active-exact"]))
    on = recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "learned", "--active-every", "1",
                                                    "--active-budget", "0", "--active-exact"]))
    assert on.to_dict()["active"] == {"every": 1, "budget": 0, "epochs": 3, "exact": True}


# ----------------------------------------------------------------------------- the replay gap
def test_the_pair_exact_gain_is_the_controllers_gain_on_the_truths_tables(world):
    model, truth = world
    runner = QDSEGA(small_config(), model, experiments=3, seed=2)
    runner.step(evolve=False)
    task = Task.for_robot(model.config, target="fixed", reward="progress")
    start = runner.start_index()
    gains = pair_exact_gains(runner.population, runner.q_table, start, model=model, truth=truth, task=task, steps=15)
    on_model = greedy_trial(runner.q_table, *(model.table(runner.population)[k] for k in ("delta", "stuck", "fallen")),
                            start, steps=15, task=task)
    on_truth = greedy_trial(runner.q_table, *(truth.table(runner.population)[k] for k in ("delta", "stuck", "fallen")),
                            start, steps=15, task=task)
    # a posture-only controller walks the same postures on any tables: measuring its pairs is the truth's gain
    assert torch.allclose(gains.model_gain, on_model.gain.double())
    assert torch.allclose(gains.pair_exact_gain, on_truth.gain.double())
    assert not torch.allclose(gains.model_gain, gains.pair_exact_gain)  # the stand-in world differs
    assert gains.rounds == 2 and bool((gains.pairs >= 1).all())
    same = pair_exact_gains(runner.population, runner.q_table, start, model=model, truth=model, task=task, steps=15)
    assert torch.allclose(same.pair_exact_gain, same.model_gain)  # the model as its own truth: no pair error
    factors = replay_factors([10.0, 20.0, 0.0], [5.0, 20.0, 1.0], [6.0, 10.0, 2.0])
    assert factors == {"replay": [0.6, 0.5, None], "pair_factor": [0.5, 1.0, None], "context_factor": [1.2, 0.5, 2.0]}


def test_a_fixed_target_runs_replay_gap_reads_its_state_back_and_splits_the_ratio(tmp_path, monkeypatch):
    """A small exact run (tiny fit, a quasi-static stand-in for the measuring physics; the replay is real
    physics), then its replay gap: the controllers' gains on the model the run ended with reproduce its
    final_model_gain (the overlay rebuilt from the checkpoint), and the factors multiply to the replay."""
    from qdsega_torch.evaluation.replay_gap import fixed_target_replay_gap
    from qdsega_torch.runs import configuration

    def models():  # the run closes the models it opens: the same ones again (deterministic fits) for afterwards
        return tiny_fit(), stand_in_truth()

    recipe = load_recipe("fixed_target")
    run_model, run_truth = models()
    monkeypatch.setattr(configuration, "make_transition_model",
                        lambda kind, **kw: run_model if kind == "learned" else run_truth)
    out = tmp_path / "run"
    results = recipe.main(["--preset", "smoke", "--model", "learned", "--experiments", "2", "--generations", "2",
                           "--population", "6", "--trials", "20", "--correction-rounds", "0", "--active-every", "1",
                           "--active-budget", "0", "--active-epochs", "0", "--active-exact", "--out", str(out)])
    assert results["config"]["active"]["exact"] is True
    model, truth = models()
    assert model.digest == run_model.digest
    import json

    from qdsega_torch.runs.checkpoint import load_checkpoint

    saved = json.loads((out / "results.json").read_text()), load_checkpoint(out / "checkpoint.pt", config_fingerprint=None)
    gap = fixed_target_replay_gap(*saved, model=model, truth=truth, run=str(out))
    for method, r in gap["methods"].items():
        assert r["model_gain"] == pytest.approx(results["methods"][method]["final_model_gain"], abs=1e-3)
        assert r["physics_gain"] == results["methods"][method]["final_physics_gain"]
        for b in range(2):
            if None not in (r["pair_factor"][b], r["context_factor"][b]):
                assert r["pair_factor"][b] * r["context_factor"][b] == pytest.approx(r["replay"][b])
    other = MeasuredOverlay(model, pairs_from_model(truth, *random_pairs(3, 9)))
    with pytest.raises(ValueError, match="pass the weights it ran on"):
        fixed_target_replay_gap(*saved, model=other, truth=truth)


# ----------------------------------------------------------------------------- the closure (--active-close)
def test_the_closure_leaves_controllers_whose_model_gain_is_their_gain_on_the_truths_tables(world):
    model, truth = world
    cfg = ActiveConfig(every=1, budget=0, epochs=0, exact=True, close=6)
    assert cfg.to_dict() == {"every": 1, "budget": 0, "epochs": 0, "exact": True, "close": 6}
    runner = QDSEGA(small_config(), model, experiments=3, seed=4)
    active = ActiveMeasurement(cfg, model, PairSource(truth), seed=4)
    while runner.generation < runner.config.generations:
        runner.step(evolve=runner.generation + 1 < runner.config.generations)
        active.after_generation(runner)
    before = runner.q_table.clone()
    population = runner.population.clone()
    record = active.close(runner)
    assert torch.equal(runner.population, population) and not torch.equal(runner.q_table, before)  # learned again
    assert 1 <= len(record["rounds"]) <= 6 and record["physics_pairs"] == sum(r["physics_pairs"] for r in record["rounds"])
    assert record["closed"], record  # a tiny case closes well within 6 rounds
    assert record["open_pairs"] == [0, 0, 0]
    # it stops at the first round whose paths take no unmeasured pair, else after the last round
    assert record["rounds"][-1]["open_pairs"] == [0, 0, 0] or len(record["rounds"]) == 6
    assert all(any(r["open_pairs"]) for r in record["rounds"][:-1])
    assert all(n == 0 for n in active.unmeasured_visits(runner)[0].shape)
    # closed: every pair its path takes is measured, so the model gain is the gain on the truth's tables
    task, start = runner.task, runner.start_index()
    on_truth = greedy_trial(runner.q_table, *(truth.table(runner.population)[k] for k in ("delta", "stuck", "fallen")),
                            start, steps=15, task=task)
    assert torch.allclose(torch.tensor(record["gain"], dtype=torch.float64), on_truth.gain.double(), atol=1e-3)
    assert isinstance(runner.model, MeasuredOverlay) and len(active.pairs) == len(active.source)


def test_the_closure_needs_the_exact_overlay_and_is_refused_when_off(world):
    model, truth = world
    with pytest.raises(ValueError, match="--active-close 2 needs --active-exact"):
        ActiveConfig(every=1, close=2).validate()
    with pytest.raises(ValueError, match=r"--active-close must be an int >= 0"):
        ActiveConfig(every=1, exact=True, close=-1).validate()
    assert "close" not in ActiveConfig(every=1, exact=True).to_dict()  # configs made before it read as before
    active = ActiveMeasurement(ActiveConfig(every=1, exact=True), model, PairSource(truth))
    with pytest.raises(ValueError, match="the closure is off"):
        active.close(QDSEGA(small_config(), model, experiments=1))
    recipe = load_recipe("fixed_target")
    with pytest.raises(ValueError, match=r"--active-close 3 need active measurement on"):
        recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "learned", "--active-close", "3"]))
    with pytest.raises(ValueError, match="needs --active-exact"):
        recipe.effective_config(recipe.parse_args(["--preset", "smoke", "--model", "learned", "--active-every", "1",
                                                   "--active-close", "3"]))


def test_a_closed_fixed_target_run_reports_the_closed_gains_and_resumes_to_them(tmp_path, monkeypatch):
    """A small exact run with the closure (tiny fit; a quasi-static stand-in for the measuring physics; the
    replay is real physics): its final model gains are the closure's, the closure is in results.json and
    the checkpoint, and a resumed run does not close twice."""
    from qdsega_torch.runs import configuration

    run_model, run_truth = tiny_fit(), stand_in_truth()
    monkeypatch.setattr(configuration, "make_transition_model",
                        lambda kind, **kw: run_model if kind == "learned" else run_truth)
    out = tmp_path / "run"
    argv = ["--preset", "smoke", "--model", "learned", "--experiments", "2", "--generations", "2", "--population", "6",
            "--trials", "20", "--correction-rounds", "0", "--active-every", "1", "--active-budget", "0",
            "--active-epochs", "0", "--active-exact", "--active-close", "4", "--out", str(out)]
    results = load_recipe("fixed_target").main(argv)
    assert results["config"]["active"]["close"] == 4
    for method, m in results["methods"].items():
        assert m["final_model_gain"] == m["closure"]["gain"]
        assert m["closure"]["rounds"] and len(m["closure"]["open_pairs"]) == 2
    from qdsega_torch.runs.checkpoint import load_checkpoint

    state = load_checkpoint(out / "checkpoint.pt", config_fingerprint=None)
    for method in results["methods"]:
        assert state["configs"][method]["closure"] == results["methods"][method]["closure"]


def test_a_resumed_exact_run_says_it_takes_its_measured_pairs_again_and_ends_where_a_whole_run_does(
        world, tmp_path, capsys):
    """The checkpoint holds the measured pairs' keys, not their measurements: a resume asks the truth for them
    again (physics: the cache, or measured again where the cache was lost) and says so on the progress bar."""
    import copy

    from qdsega_torch.runs.configuration import ActiveTraining, RunContext, train_configuration
    from qdsega_torch.runs.recipe_run import Interrupted

    model, truth = world
    active = ActiveTraining(ActiveConfig(every=1, budget=0, epochs=0, exact=True), truth)

    def context(out, save):
        return RunContext(script="recipes/fixed_target.py", out=out, checkpoint=out / "checkpoint.pt", save=save,
                          total=3)

    whole = {"history": [], "qdsega": None}
    with context(tmp_path / "a", lambda: None) as run:
        train_configuration(small_config(), model, name="m", experiments=2, seed=1, progress=whole,
                            writer_dir=tmp_path / "a" / "tb", run=run, active=active)
    part, saved = {"history": [], "qdsega": None}, []

    def stop():
        saved.append(copy.deepcopy(part))
        raise Interrupted("SIGTERM")

    with pytest.raises(SystemExit):
        with context(tmp_path / "b", stop) as run:
            train_configuration(small_config(), model, name="m", experiments=2, seed=1, progress=part,
                                writer_dir=tmp_path / "b" / "tb", run=run, active=active)
    capsys.readouterr()
    resumed = saved[0]
    pairs = len(resumed["active"]["keys"])
    assert pairs > 0
    with context(tmp_path / "b", lambda: None) as run:
        train_configuration(small_config(), model, name="m", experiments=2, seed=1, progress=resumed,
                            writer_dir=tmp_path / "b" / "tb", run=run, active=active)
    said = capsys.readouterr()
    assert f"m: the {pairs:,} measured pairs the checkpoint names" in said.out + said.err
    assert [h["gain"] for h in resumed["history"]] == [h["gain"] for h in whole["history"]]
    assert torch.equal(resumed["qdsega"]["q_table"], whole["qdsega"]["q_table"])
