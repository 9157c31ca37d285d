"""``start_population`` [ours]: generation 1 from random postures (the paper, the default, unchanged) or with
the named gaits' cycles seeded in (``"gaits"``): the operator, the generation loop, the config and the options."""

from __future__ import annotations

import pytest
import torch

from envs.gaits import GAITS
from envs.posture import posture_index
from envs.transitions.quasi_static import QuasiStaticModel
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.ga.operators import random_population, seed_population
from qdsega_torch.qdsega import QDSEGA, SEED_GAITS, START_POPULATIONS, QDSEGAConfig, start_population_seeds
from recipe_helpers import load_recipe


def gen(seed):
    return torch.Generator().manual_seed(seed)


def ids(population):
    return posture_index(population).tolist()


def test_seed_population_puts_the_seeds_first_and_keeps_the_rest_distinct():
    pop = random_population((3,), 10, generator=gen(0))
    seeds = pop[1, 4:7].clone()  # postures that experiment 1 already holds at rows 4-6
    out = seed_population(pop, seeds, generator=gen(1))
    assert out.shape == pop.shape
    for b in range(3):
        assert ids(out[b, :3]) == ids(seeds)  # the seeds, in order, in every experiment
        assert len(set(ids(out[b]))) == 10  # distinct
    assert torch.equal(out[0, 3:], pop[0, 3:]) and torch.equal(out[2, 3:], pop[2, 3:])  # untouched elsewhere
    # experiment 1's old copies of the seeds (rows 4-6) are redrawn: no posture twice, none of them a seed
    assert not set(ids(out[1, 3:])) & set(ids(seeds))
    assert torch.equal(out[1, 3:4], pop[1, 3:4]) and torch.equal(out[1, 7:], pop[1, 7:])
    assert torch.equal(seed_population(pop, seeds, generator=gen(1)), out)  # seeded: reproducible


def test_seed_population_refuses_seeds_that_cannot_be_placed():
    pop = random_population((), 4, generator=gen(0))
    with pytest.raises(ValueError, match=r"^5 seed postures do not fit a population of n = 4; use n >= 5$"):
        seed_population(pop, random_population((), 5, generator=gen(1)))
    with pytest.raises(ValueError, match=r"^seed postures must be distinct$"):
        seed_population(pop, torch.zeros(2, 12, dtype=torch.int64))
    with pytest.raises(ValueError, match=r"seeds must be \[k, 12\] genes, got shape \(12,\)"):
        seed_population(pop, torch.zeros(12, dtype=torch.int64))
    with pytest.raises(ValueError, match="seeds"):
        seed_population(pop, torch.full((1, 12), 4))


def test_the_gait_seeds_are_the_oracles_cycles():
    assert START_POPULATIONS == ("random", "gaits") and SEED_GAITS == ("fastest", "spin_left", "spin_right")
    assert start_population_seeds("random") is None
    seeds = start_population_seeds("gaits")
    assert torch.equal(seeds, torch.cat([GAITS["fastest"](), GAITS["spin_left"](), GAITS["spin_right"]()]))
    assert len(set(ids(seeds))) == 12
    with pytest.raises(ValueError, match=r"unknown QDSEGAConfig.start_population 'spins'; valid choices: random, gaits"):
        start_population_seeds("spins")


def test_a_seeded_run_starts_from_the_unseeded_runs_population_with_the_gaits_in_it():
    model = QuasiStaticModel()
    random_run = QDSEGA(QDSEGAConfig(ga=GAConfig(population_size=20)), model, experiments=3, seed=5)
    seeded = QDSEGA(QDSEGAConfig(ga=GAConfig(population_size=20), start_population="gaits"), model, experiments=3, seed=5)
    seeds = start_population_seeds("gaits")
    for b in range(3):
        assert ids(seeded.population[b, :12]) == ids(seeds)
        assert len(set(ids(seeded.population[b]))) == 20
        kept = [r for r in range(12, 20) if posture_index(random_run.population[b, r]) not in set(ids(seeds))]
        assert all(torch.equal(seeded.population[b, r], random_run.population[b, r]) for r in kept)
    seeded.step()  # it learns and evolves like any run
    assert seeded.generation == 1


def test_the_config_records_the_option_only_when_set():
    assert "start_population" not in QDSEGAConfig().to_dict()  # configs and fingerprints as before the option
    data = QDSEGAConfig(start_population="gaits").to_dict()
    assert data["start_population"] == "gaits"
    assert QDSEGAConfig.from_dict(data).start_population == "gaits"
    assert QDSEGAConfig.from_dict(QDSEGAConfig().to_dict()).start_population == "random"
    with pytest.raises(ValueError, match=r"seeds 12 postures, more than the population's n = 8; use n >= 12"):
        QDSEGAConfig(ga=GAConfig(population_size=8), start_population="gaits").validate()


@pytest.mark.parametrize("recipe", ["moving_target", "fixed_target"])
def test_the_recipes_option_names_its_values(recipe):
    module = load_recipe(recipe)
    with pytest.raises(ValueError, match=r"unknown --start-population 'spins'; valid choices: random, gaits"):
        module.effective_config(module.parse_args(["--start-population", "spins", "--model", "quasi-static"]))
    with pytest.raises(ValueError, match=r"use n >= 12"):
        module.effective_config(module.parse_args(["--preset", "smoke", "--start-population", "gaits"]))
    config = module.effective_config(module.parse_args(["--start-population", "gaits", "--model", "quasi-static"]))
    assert {c.start_population for c in config.qdsega.values()} == {"gaits"}
    default = module.effective_config(module.parse_args(["--model", "quasi-static"])).to_dict()
    assert all("start_population" not in c for c in default["qdsega"].values())


# --------------------------------------------------------------------------- two runs compared
def _run_pair():
    import copy
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs/results/moving_target-reproduce-learned-16x100/results.json"
    base = json.loads(path.read_text())
    seeded = copy.deepcopy(base)
    for c in seeded["config"]["qdsega"].values():
        c["start_population"] = "gaits"
    return base, seeded


def test_the_comparison_pairs_experiments_and_finds_a_planted_difference():
    from qdsega_torch.stats.start_population import EXTENSION, start_population_comparison

    base, seeded = _run_pair()
    record = seeded["extension"][EXTENSION]["per_episode"]["physics"]
    for episodes in record["counts"]:  # every episode of the seeded target-aware runs: 10 steps moved to Ahead
        for c in episodes:
            moved = min(10, c[0])
            c[0] -= moved
            c[1] += moved
    cmp = start_population_comparison(base, seeded, n_resamples=999, permutations=999)
    assert cmp["start_populations"] == ["random", "gaits"] and cmp["experiments"] == 16
    same = cmp["physics"]["differences"]["proposed/with_adjustment"]["gaits"]["ahead"]
    assert same["estimate"] == 0 and same["paired_test"]["p_value"] == 1
    planted = cmp["physics"]["differences"][EXTENSION]["gaits"]["ahead"]
    assert planted["estimate"] > 5 and planted["ci"][0] > 0 and planted["paired_test"]["p_value"] < 0.01
    assert cmp["model"]["differences"][EXTENSION]["gaits"]["ahead"]["estimate"] == 0  # the model's episodes untouched


def test_the_comparison_refuses_runs_that_differ_in_more():
    from qdsega_torch.stats.start_population import start_population_comparison

    base, seeded = _run_pair()
    with pytest.raises(ValueError, match=r"compare a random start population with a seeded one, got 'random' and 'random'"):
        start_population_comparison(base, base)
    seeded["config"]["generations"] = 50
    with pytest.raises(ValueError, match=r"differ in more than their start population: generations"):
        start_population_comparison(base, seeded)
    seeded["config"]["generations"] = base["config"]["generations"]
    seeded["config"]["qdsega"]["proposed/with_adjustment"]["start_population"] = "random"
    with pytest.raises(ValueError, match="start from different populations"):
        start_population_comparison(base, seeded)


def test_two_runs_differing_in_their_active_measurement_compare_only_with_it_named():
    from qdsega_torch.stats.run_comparison import paired_run_comparison

    base, other = _run_pair()
    for c in other["config"]["qdsega"].values():
        c.pop("start_population")
    other["config"]["active"] = {"every": 1, "budget": 0, "epochs": 0, "exact": True, "close": 5}

    def without_active(config):
        return {k: v for k, v in config.items() if k != "active"}

    cmp = paired_run_comparison(base, other, labels=("fit", "closed"), same=without_active, what="active measurement",
                                n_resamples=99, permutations=99)
    assert cmp["labels"] == ["fit", "closed"] and set(cmp) == {"labels", "experiments", "physics", "model"}
    with pytest.raises(ValueError, match=r"differ in more than active measurement: active"):
        paired_run_comparison(base, other, labels=("fit", "closed"), same=lambda c: c, what="active measurement")
    with pytest.raises(ValueError, match="different labels"):
        paired_run_comparison(base, base, labels=("a", "a"), same=without_active, what="x")


def test_the_correction_block_compares_only_runs_that_differ_in_their_correction():
    from qdsega_torch.reports.fragments.moving_target import corrected_block

    base, other = _run_pair()
    for c in other["config"]["qdsega"].values():
        c.pop("start_population")
    other["config"]["correction"] = {**base["config"]["correction"], "rounds": 3}
    block = corrected_block(base, other)
    assert "uncorrected -> corrected" in block and "without the correction, Ahead" in block
    other["config"]["generations"] = 50
    with pytest.raises(ValueError, match=r"differ in more than the in-context correction: generations"):
        corrected_block(base, other)
