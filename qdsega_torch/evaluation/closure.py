"""The closure of a finished fixed-target run's final controllers, after the run [ours].

A run on a fast model ends with controllers whose model gain counts pairs the model may over-credit
(the replay gap's pair factor, :mod:`qdsega_torch.evaluation.replay_gap`). ``--active-close`` closes them
inside a run with ``--active-exact``; :func:`close_fixed_target_run` does the same for a run that had
no active measurement, from its ``results.json`` and checkpoint::

    final controllers (population, Q-table)  --measure the pairs their greedy paths take-->
    learn again on the model with them answered by their measurements (QDSEGA.relearn)
        --measure the new paths' unmeasured pairs--> ... (ActiveMeasurement.close, up to `rounds`)
    closed controllers  --replay in full physics-->  physics gain

Nothing is selected: every experiment's closed controller is replayed once, beside the run's own replay
of its unclosed one (the same experiments: a paired comparison).
"""

from __future__ import annotations

import torch

from envs.task import TaskConfig
from envs.transitions.active import PairSource

from ..active_measurement import ActiveConfig, ActiveMeasurement
from ..qdsega import QDSEGA, QDSEGAConfig
from ..stats.resampling import mean_ci, paired_permutation_test
from .measures import physics_gains
from .replay_gap import check_run_model, floored_ratios

__all__ = ["close_fixed_target_run", "replay_summary"]


def replay_summary(physics: list[float], model: list[float], *, floor: float = 1e-6) -> dict:
    """The physics / model gain ratios of ``B`` controllers (``None`` where the model gain is below
    ``floor``), their mean with its 95 % interval, and the lowest."""
    ratios = floored_ratios(physics, model, floor=floor)
    kept = [r for r in ratios if r is not None]
    return {"ratio": ratios, **({"mean_ci": mean_ci(kept), "lowest": min(kept)} if kept else {})}


def close_fixed_target_run(results: dict, state: dict, *, model, truth, rounds: int, run: str = "",
                           replay=physics_gains, seed: int = 0, log=None) -> dict:
    """Close every final controller of a finished ``recipes/fixed_target.py`` run (``results``: its
    ``results.json``; ``state``: its checkpoint's) for at most ``rounds`` rounds, and replay the closed
    controllers with ``replay(population, q_table) -> [B] gains`` (full physics by default).

    ``model``: the fast model the run trained on (its digest must be the run's); ``truth``: physics (a
    :class:`~envs.transitions.measured_model.PostureTransitionModel`). Per method: the run's model and
    physics gains, the closure's record, the closed controllers' model and physics gains, both replay
    summaries and the physics change (closed minus the run's replay, paired, with its test).
    ``log(message)``, if given, hears each step. ``ValueError`` for a run with active measurement (``--active-close`` closes it in the run) or a model
    that is not the run's."""
    check_run_model(results, model, run=run)
    config = results["config"]
    task = TaskConfig(**config["task"])
    out = {"run": run, "model": {"kind": model.kind, "digest": model.digest}, "truth": truth.kind, "rounds": rounds,
           "methods": {}}
    for method, progress in state["configs"].items():
        if progress.get("active") is not None:
            raise ValueError(f"{run or 'the run'} measured actively ({method}): close it in the run "
                             "(--active-exact --active-close R)")
        qdsega = QDSEGAConfig.from_dict(config["qdsega"][method])
        runner = QDSEGA(qdsega, model, experiments=list(progress["qdsega"]["experiment_ids"]), seed=config["seed"],
                        task_config=task)
        runner.load_state_dict(progress["qdsega"])
        recorded = results["methods"][method]["final_model_gain"]
        before = runner.greedy_gain()
        if not torch.allclose(before.double(), torch.tensor(recorded, dtype=torch.float64), atol=1e-3):
            raise ValueError(f"{run or 'the run'}: the {method} controllers' gains on this model differ from the run's "
                             "final_model_gain: not the model (or the state) the run ended with")
        active = ActiveMeasurement(ActiveConfig(every=1, budget=0, epochs=0, exact=True, close=rounds), model,
                                   PairSource(truth), seed=seed)
        say = (lambda msg: log(f"{method}: {msg}")) if log is not None else None
        first = active.measure_visits(runner)  # the final controllers' own paths, before they learn again
        if say:
            say(f"measured {first['physics_pairs']} pairs of the final controllers' paths")
        closure = active.close(runner, log=say)
        if say:
            say(f"replaying {len(closure['gain'])} closed controllers")
        physics = list(replay(runner.population.cpu(), runner.q_table.cpu()))
        physics_before = results["methods"][method]["final_physics_gain"]
        out["methods"][method] = {
            "experiments": len(physics),
            "model_gain_before": recorded, "physics_gain_before": physics_before,
            "first_measure": first, "closure": closure,
            "model_gain": closure["gain"], "physics_gain": physics,
            "replay_before": replay_summary(physics_before, recorded),
            "replay": replay_summary(physics, closure["gain"]),
            "physics_change": {**mean_ci([a - b for a, b in zip(physics, physics_before)]),
                               "test": paired_permutation_test(physics, physics_before, seed=seed)},
            "physics_pairs": first["physics_pairs"] + closure["physics_pairs"],
        }
    return out
