"""The GA studies' typed configurations: ``recipes/ga_ablation.py``'s options become one ``AblationConfig``,
``recipes/task_sensitivity.py``'s one ``SensitivityConfig``; each one's dict is, key for key and in order,
the dict the recipe built before the class (so saved runs keep their fingerprints), and it reads back."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from envs.task import TaskConfig
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.learning.qlearning import QLearningConfig
from qdsega_torch.paper import THRESHOLD
from qdsega_torch.qdsega import QDSEGAConfig
from qdsega_torch.runs.checkpoint import fingerprint
from qdsega_torch.runs.options import preset_values
from qdsega_torch.runs.study_config import AblationConfig, SensitivityConfig
from qdsega_torch.stats.task_sensitivity import CELLS, CROSSOVERS, cell_task
from recipe_helpers import load_recipe

ROOT = Path(__file__).resolve().parents[1]


ablation = load_recipe("ga_ablation")
sensitivity = load_recipe("task_sensitivity")


def ablation_dict_before_the_class(args) -> dict:
    """What ``ga_ablation.effective_config`` returned before :class:`AblationConfig` (commit c397174)."""
    values = preset_values(args, ablation.PRESETS)
    qdsega = {}
    for name in args.variants:
        changes = dict(ablation.VARIANTS[name])
        survival = changes.pop("survival", "generational")
        ga = GAConfig(population_size=values["population"], crossover=args.crossover, **changes)
        if ga.elites >= values["population"]:
            ga = dataclasses.replace(ga, elites=values["population"] // 2)
        cfg = QDSEGAConfig(ga=ga, qlearning=QLearningConfig(trials=values["trials"]), target="fixed",
                           reward="progress", generations=values["generations"], survival=survival)
        qdsega[name] = cfg.validate().to_dict()
    return {"preset": args.preset, **values, "seed": args.seed, "model": args.model, "crossover": args.crossover,
            "threshold": THRESHOLD, "variants": list(args.variants), "qdsega": qdsega,
            "task": dataclasses.asdict(TaskConfig()), "calibration": TaskConfig().calibration}


def sensitivity_dict_before_the_class(args) -> dict:
    """What ``task_sensitivity.effective_config`` returned before :class:`SensitivityConfig` (commit c397174)."""
    values = preset_values(args, sensitivity.PRESETS)
    runs = {}
    for cell in args.cells:
        for method, crossover in CROSSOVERS.items():
            ga = GAConfig(population_size=values["population"], crossover=crossover,
                          keep_start=CELLS[cell].get("keep_start", False))
            cfg = QDSEGAConfig(ga=ga, qlearning=QLearningConfig(trials=values["trials"]), target="fixed",
                               reward="progress", generations=values["generations"])
            runs[f"{cell}/{method}"] = cfg.validate().to_dict()
    tasks = {}
    for cell in args.cells:
        task = cell_task(cell)
        tasks[cell] = {**dataclasses.asdict(task), "unit_m": task.unit_m, "calibration": task.calibration}
    return {"preset": args.preset, **values, "seed": args.seed, "model": "quasi-static", "cells": list(args.cells),
            "report_unit_m": TaskConfig().unit_m, "tasks": tasks, "qdsega": runs}


def _same_dict_in_order(new: dict, old: dict) -> None:
    assert new == old
    assert json.dumps(new) == json.dumps(old)  # the key order too: config.json reads as before
    assert fingerprint(new) == fingerprint(old)  # a run saved before the class resumes


@pytest.mark.parametrize("kwargs", [
    dict(preset="smoke"),
    dict(preset="default", variants=["keep-path", "paper-ga", "elites-25"], crossover="neighboring", seed=5,
         model="physics"),
    dict(preset="paper", variants=["best-controller+keep-path+mutate-dups", "no-variation"], population=20,
         generations=7),
])
def test_the_ablation_config_is_typed_and_its_dict_is_the_old_one(kwargs):
    args = ablation.Args(**kwargs)
    config = ablation.effective_config(args)
    assert isinstance(config, AblationConfig) and isinstance(config.task, TaskConfig)
    assert all(isinstance(c, QDSEGAConfig) for c in config.qdsega.values())
    assert config.variants == list(args.variants)
    data = config.to_dict()
    _same_dict_in_order(data, ablation_dict_before_the_class(ablation.Args(**kwargs)))
    written = json.loads(json.dumps(data))  # config.json as the run writes it (tuples become lists)
    back = AblationConfig.from_dict(written)
    assert back == config and json.loads(json.dumps(back.to_dict())) == written


@pytest.mark.parametrize("kwargs", [
    dict(preset="smoke"),
    dict(preset="default", cells=["far,old-unit", "canonical-80", "fastest-gait+keep-start"], seed=3, trials=50),
])
def test_the_sensitivity_config_is_typed_and_its_dict_is_the_old_one(kwargs):
    args = sensitivity.Args(**kwargs)
    config = sensitivity.effective_config(args)
    assert isinstance(config, SensitivityConfig) and config.cells == list(args.cells)
    assert all(isinstance(t, TaskConfig) for t in config.tasks.values())
    assert all(isinstance(c, QDSEGAConfig) for c in config.qdsega.values())
    data = config.to_dict()
    _same_dict_in_order(data, sensitivity_dict_before_the_class(sensitivity.Args(**kwargs)))
    written = json.loads(json.dumps(data))
    back = SensitivityConfig.from_dict(written)
    assert back == config and json.loads(json.dumps(back.to_dict())) == written


@pytest.mark.parametrize("run, cls", [("ga_ablation-qs-200", AblationConfig),
                                      ("task_sensitivity", SensitivityConfig)])
def test_the_committed_study_runs_configs_read_back_to_the_same_dict(run, cls):
    """Saved runs (made with an older task: a 45 deg sweep) round-trip key for key, fingerprint included."""
    saved = json.loads((ROOT / "docs/results" / run / "config.json").read_text())
    again = json.loads(json.dumps(cls.from_dict(saved).to_dict()))
    assert again == saved and list(again) == list(saved) and fingerprint(again) == fingerprint(saved)


@pytest.mark.parametrize("recipe, kwargs, message", [
    ("ga_ablation", dict(variants=["paper-ga", "nope"]), "--variants nope unknown; choose from paper-ga, no-variation"),
    ("ga_ablation", dict(variants=[]), r"--variants \(none\) unknown; choose from paper-ga"),
    ("ga_ablation", dict(model="mujoco"), "--model 'mujoco' is unknown; choose one of physics, quasi-static, learned"),
    ("ga_ablation", dict(preset="huge"), "--preset 'huge' is unknown; choose one of smoke, default, paper"),
    ("task_sensitivity", dict(cells=["far"]), "--cells far unknown; choose from canonical-80, fastest-D0,old-unit"),
    ("task_sensitivity", dict(preset="paper"), "--preset 'paper' is unknown; choose one of smoke, default"),
])
def test_a_bad_option_is_refused_naming_the_allowed_values(recipe, kwargs, message):
    module = {"ga_ablation": ablation, "task_sensitivity": sensitivity}[recipe]
    with pytest.raises(ValueError, match=message):
        module.effective_config(module.Args(**kwargs))
