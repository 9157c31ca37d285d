"""Where a fast model's controllers lose their gain in physics: the pairs, or the context.

A controller learned on a fast model (learned, quasi-static) keeps part of its model gain when it is
replayed in full physics. Two things can take the rest:

- **pair error**: the model is wrong about the steps the controller takes, each measured alone (from a
  settled posture, as the physics-measured model measures every pair), so measuring those pairs fixes it
  (active measurement does);
- **context error**: each step is right alone, but in the controller's gait the robot arrives at a posture
  moving, not settled, and moves differently; only physics in context fixes it (the in-context correction).

:func:`pair_exact_gains` splits the replay so, for ``B`` controllers at once::

    model gain      greedy trial on the model's tables                          G_model
    pair-exact gain the same controller on the same tables with every pair it   G_pairs
                    takes measured alone in physics (iterated until its path
                    takes no unmeasured pair: a path that changes meets new ones)
    physics gain    the controller replayed in full physics (the caller's)      G_physics

    G_physics / G_model  =  (G_pairs / G_model)  x  (G_physics / G_pairs)
                             pair factor            context factor

A posture-only controller's path is the argmax of its Q-table row by row, so it does not depend on the
tables; the pair-exact trial then walks the same postures (up to an earlier stop where a measured pair
is stuck or fallen) and differs only in how far each step goes.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

import torch

from envs.posture import start_individual
from envs.task import Task, TaskConfig
from envs.transitions.active import PairSource
from envs.transitions.protocol import TransitionModel

from ..active_measurement import ActiveConfig, ActiveMeasurement, greedy_paths
from ..learning.qlearning import greedy_trial
from ..qdsega import QDSEGAConfig

__all__ = ["PairExactGains", "pair_exact_gains", "replay_factors", "check_run_model", "fixed_target_replay_gap",
           "heading_frame_replays"]

TABLE_KEYS = ("delta", "stuck", "fallen")


@dataclass(frozen=True)
class PairExactGains:
    """What :func:`pair_exact_gains` measured, per experiment."""

    model_gain: torch.Tensor        # [B] float64 greedy gain on the model's tables
    pair_exact_gain: torch.Tensor   # [B] float64 the same controller with its pairs measured in physics
    pairs: torch.Tensor             # [B] int64 distinct pairs of its path, measured (all rounds)
    rounds: int                     # greedy trials run: 2 where the first paths' pairs were all the paths took


def _visited(result, B: int) -> list[set[tuple[int, int]]]:
    return [{(int(i), int(j)) for i, j in path.tolist()} for path in greedy_paths([result])[:B]]


def pair_exact_gains(population: torch.Tensor, q_table: torch.Tensor, start: torch.Tensor, *, model: TransitionModel,
                     truth: TransitionModel, task: Task, steps: int, side: int | torch.Tensor | None = None,
                     max_rounds: int = 8) -> PairExactGains:
    """The greedy controllers ``q_table`` ``[B, S*n, n]`` of populations ``[B, n, 12]`` (trials from ``start``
    ``[B]``) on ``model``'s tables, and on the same tables with every pair they take answered by ``truth``
    (physics: a :class:`~envs.transitions.measured_model.PostureTransitionModel`). ``side``: the moving
    target's (:func:`~qdsega_torch.learning.qlearning.greedy_trial`). Raises ``RuntimeError`` if the
    paths still meet unmeasured pairs after ``max_rounds`` trials."""
    population = population.to(torch.int64).cpu()
    B = population.shape[0]
    tables = model.table(population)
    base = {k: tables[k].clone() for k in TABLE_KEYS}
    first = greedy_trial(q_table, base["delta"], base["stuck"], base["fallen"], start, steps=steps, task=task, side=side)
    patched = {k: v.clone() for k, v in base.items()}
    measured: list[set[tuple[int, int]]] = [set() for _ in range(B)]
    result = first
    for rounds in range(1, max_rounds + 1):
        new = [v - m for v, m in zip(_visited(result, B), measured)]
        if not any(new):
            return PairExactGains(first.gain.cpu().to(torch.float64), result.gain.cpu().to(torch.float64),
                                  torch.tensor([len(m) for m in measured], dtype=torch.int64), rounds)
        owner = [(b, i, j) for b, pairs in enumerate(new) for i, j in sorted(pairs)]
        src = torch.stack([population[b, i] for b, i, _ in owner])
        dst = torch.stack([population[b, j] for b, _, j in owner])
        truth.prefetch(src, dst)
        out = truth(src, dst)
        for row, (b, i, j) in enumerate(owner):
            for k in TABLE_KEYS:
                patched[k][b, i, j] = out[k][row].to(patched[k].dtype)
            measured[b].add((i, j))
        result = greedy_trial(q_table, patched["delta"], patched["stuck"], patched["fallen"], start, steps=steps,
                              task=task, side=side)
    raise RuntimeError(f"the greedy paths still took unmeasured pairs after {max_rounds} trials")


def replay_factors(model_gain, pair_exact_gain, physics_gain, *, floor: float = 1e-6) -> dict[str, list[float | None]]:
    """Per experiment: the replay ratio ``physics / model`` and its two factors, ``pairs / model`` (the pair
    error) and ``physics / pairs`` (the context error); None where a denominator is below ``floor``."""
    return {"replay": floored_ratios(physics_gain, model_gain, floor=floor),
            "pair_factor": floored_ratios(pair_exact_gain, model_gain, floor=floor),
            "context_factor": floored_ratios(physics_gain, pair_exact_gain, floor=floor)}


def floored_ratios(numerators, denominators, *, floor: float = 1e-6) -> list[float | None]:
    """``a / b`` element by element; None where ``|b| < floor`` (a gain too small to be a ratio's base)."""
    return [None if abs(float(b)) < floor else float(a) / float(b) for a, b in zip(numerators, denominators)]


def check_run_model(results: dict, model, *, run: str = "") -> None:
    """``ValueError`` unless ``results`` is a fixed-target run's ``results.json`` and ``model`` the model it
    trained on (by digest)."""
    if "methods" not in results or "fig2" not in results:
        raise ValueError(f"{run or 'results'}: not a fixed-target run's results.json (no 'methods' and 'fig2')")
    ran_on = results["run"]["transitions"].get("digest")
    if model.digest != ran_on:
        raise ValueError(f"{run or 'the run'} ran on model {ran_on}, this model is {model.digest}: pass the weights "
                         "it ran on")


def fixed_target_replay_gap(results: dict, state: dict, *, model, truth, run: str = "", steps: int | None = None) -> dict:
    """The replay gap of a finished ``recipes/fixed_target.py`` run, from its ``results.json`` (``results``) and
    its checkpoint's state (``state``; ``recipes/replay_gap.py`` reads both from the run's folder ``run``), per
    method: every final controller's model, pair-exact and physics gains (the uncorrected replay the run
    recorded) and :func:`replay_factors`, with their means, the ratios of the means and the medians.

    ``model``: the fast model the run trained on (its digest must be the run's; a run with active measurement
    gets its own refitted, or with ``exact`` its overlaid, model back from the state, and its model gains
    are the recorded ones: its last measuring round measured the final controllers' paths after they learned);
    ``truth``: physics (a :class:`~envs.transitions.measured_model.PostureTransitionModel`). ``ValueError``
    naming what differs."""
    check_run_model(results, model, run=run)
    config = results["config"]
    task = Task.for_robot(model.config, target="fixed", reward="progress", config=TaskConfig(**config["task"]))
    out = {"run": run, "model": {"kind": model.kind, "digest": model.digest}, "truth": truth.kind,
           "methods": {}}
    for method, progress in state["configs"].items():
        qdsega = QDSEGAConfig.from_dict(config["qdsega"][method])
        trained_on = model
        if progress.get("active") is not None:
            active = ActiveMeasurement(ActiveConfig(**progress["active"]["config"]), model, PairSource(truth))
            active.load_state_dict(progress["active"])
            trained_on = active.training_model
        population, q_table = progress["qdsega"]["population"], progress["qdsega"]["q_table"]
        start = start_individual(population, torch.tensor(qdsega.start_posture, dtype=torch.int64))
        gains = pair_exact_gains(population, q_table, start, model=trained_on, truth=truth, task=task,
                                 steps=steps or qdsega.qlearning.steps)
        physics = results["methods"][method]["final_physics_gain"]
        recorded = torch.tensor(results["methods"][method]["final_model_gain"], dtype=torch.float64)
        if progress.get("active") is not None:
            # the run's last measuring round came after its final controllers learned (it measured their paths),
            # so the model they learned on is the one before it: their model gain is the one the run recorded
            model_gain = recorded
        elif torch.allclose(gains.model_gain, recorded, atol=1e-3):
            model_gain = gains.model_gain
        else:
            raise ValueError(f"{run or 'the run'}: the {method} controllers' gains on this model differ from the run's "
                             f"final_model_gain: not the model (or the state) the run ended with")
        factors = replay_factors(model_gain.tolist(), gains.pair_exact_gain.tolist(), physics)
        means = {"model_gain": float(model_gain.mean()), "pair_exact_gain": float(gains.pair_exact_gain.mean()),
                 "physics_gain": sum(physics) / len(physics)}
        out["methods"][method] = {
            "experiments": len(physics), "model_gain": model_gain.tolist(),
            "pair_exact_gain": gains.pair_exact_gain.tolist(), "physics_gain": list(physics),
            "pairs_measured": gains.pairs.tolist(), "rounds": gains.rounds, **factors,
            "mean": means,
            # a ratio of two small gains is unstable, so the summary is the ratio of the means and the median ratio
            "factors_of_means": {k: v[0] for k, v in replay_factors(
                [means["model_gain"]], [means["pair_exact_gain"]], [means["physics_gain"]]).items()},
            "median": {k: _median(v) for k, v in factors.items()},
            "below_0_75": {k: sum(x is not None and x < 0.75 for x in v) for k, v in factors.items()},
        }
    return out


def _median(values) -> float | None:
    """The median of the values that are not None (None if none are)."""
    kept = [x for x in values if x is not None]
    return statistics.median(kept) if kept else None


def heading_frame_replays(results: dict, state: dict, *, run: str = "", log=None) -> dict:
    """Every final controller of a finished fixed-target run replayed in full physics in both heading frames
    (:class:`envs.robot.LeggedRobot`'s ``heading_frame``): PyBullet as it is (``world``, which must repeat the
    run's recorded ``final_physics_gain``) and turned back to face +x after every step (``body``, where the
    world heading changes nothing). Per method: both replays' gains and final headings, the replay ratios
    against the recorded model gains, and body minus world paired over experiments (bootstrap interval,
    paired permutation test). ``ValueError`` if the world replay does not repeat the run's."""
    from ..stats.resampling import bootstrap_ci, paired_permutation_test
    from .measures import physics_replays

    out = {"run": run, "methods": {}}
    for method, progress in state["configs"].items():
        population, q_table = progress["qdsega"]["population"], progress["qdsega"]["q_table"]
        recorded = results["methods"][method]["final_physics_gain"]
        world = physics_replays(population, q_table)
        if not torch.allclose(torch.tensor(world["gain"], dtype=torch.float64), torch.tensor(recorded, dtype=torch.float64),
                              atol=2e-4):
            raise ValueError(f"{run or 'the run'}: the {method} controllers' world-frame replay differs from the run's "
                             "final_physics_gain: not the state the run ended with")
        body = physics_replays(population, q_table, heading_frame="body")
        model_gain = results["methods"][method]["final_model_gain"]
        ratios = {frame: floored_ratios(r["gain"], model_gain) for frame, r in (("world", world), ("body", body))}
        diff = [b - w for b, w in zip(body["gain"], world["gain"])]

        def summary(values):
            kept = [v for v in values if v is not None]
            return {"mean": sum(kept) / len(kept), "lowest": min(kept), "below_0_75": sum(v < 0.75 for v in kept),
                    "n": len(kept)}

        out["methods"][method] = {
            "experiments": len(model_gain), "model_gain": model_gain, "world": world, "body": body,
            "replay_ratio": {frame: {"per_experiment": r, **summary(r)} for frame, r in ratios.items()},
            "body_minus_world_gain": {**bootstrap_ci(diff), "test": paired_permutation_test(body["gain"], world["gain"])},
            "world_heading_abs_mean_deg": sum(abs(h) for h in world["heading_deg"]) / len(model_gain),
        }
        if log is not None:
            m = out["methods"][method]
            log(f"heading replay: {method}: replay ratio world {m['replay_ratio']['world']['mean']:.3f} (lowest "
                f"{m['replay_ratio']['world']['lowest']:.2f}), body {m['replay_ratio']['body']['mean']:.3f} (lowest "
                f"{m['replay_ratio']['body']['lowest']:.2f})")
    return out
