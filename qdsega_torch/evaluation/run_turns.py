"""How much of the turning a moving-target run's controllers expect from their model they make in physics.

For every configuration of a finished ``recipes/moving_target.py`` run, each experiment's final greedy
controller walks one physics episode to each of its sides (its one side under
``target_side="per-experiment"``, both otherwise; start yaw 0), and every step is set beside the
motion the run's training model gives the same pair (:func:`envs.transitions.on_policy.step_errors`;
for a run with active measurement the configuration's own model, its measured pairs answered by their
measurement where the run was exact)::

    final controller --physics episode--> steps (src, dst, motion in context)
                     --the training model--> the motion it promised for each step
    turn ratio    = sum over steps of the physics yaw in the model's direction / sum of the model's |yaw|
    net yaw ratio = the same over episodes' net yaws (the heading's: :func:`net_yaw_ratio`)

Below 1, physics turns the body less than the model promised: the controller's heading, and with it
where it sees the target, drifts from what it learned on (:func:`~.on_policy_report.context_table`).

``heading_frame`` is :class:`envs.robot.LeggedRobot`'s: ``"world"`` (PyBullet as it is, whose friction depends
on where the body faces) or ``"body"`` [ours] (the body turned back to face +x after every step).
:func:`frame_comparison` sets the same controllers' two reports side by side, paired by episode (the same
experiment, side and start: only the physics differs)::

    world report ┐
                 ├─> per configuration: each frame's ratios, and body minus world net yaw ratio
    body report  ┘    (a bootstrap interval over episodes, a paired permutation test)
"""

from __future__ import annotations

import numpy as np
import torch

from envs import LeggedRobotEnv
from envs.posture import start_individual
from envs.robot import HEADING_FRAMES
from envs.task import TaskConfig
from envs.transitions.active import PairSource
from envs.transitions.on_policy import steps_from_rollout, step_errors

from ..active_measurement import ActiveConfig, ActiveMeasurement
from ..qdsega import QDSEGAConfig
from ..stats.resampling import cluster_bootstrap_ci, paired_label_permutation_test, rounded
from ..stats.verdict import verdict
from .measures import rollout_physics
from .on_policy_report import context_table, episode_totals
from .policy import qtable_policy

__all__ = ["net_yaw_ratio", "run_turns", "frame_comparison"]


def net_yaw_ratio(episodes: list[dict]) -> float | None:
    """Over episodes, the net yaw physics made in the direction of the model's net yaw for the same steps, over
    the model's net |yaw| (``None`` where the model's episodes turn under 1 deg in all). A gait whose steps
    rock the body left and right has a per-step turn ratio near 1 and can still lose its net turn: the
    heading, and where the robot sees the target, follows the net one."""
    promised = sum(abs(e["yaw_model_deg"]) for e in episodes)
    made = sum(e["yaw_physics_deg"] * (1.0 if e["yaw_model_deg"] >= 0 else -1.0) for e in episodes)
    return round(made / promised, 4) if promised > 1.0 else None


def run_turns(results: dict, state: dict, *, model, truth=None, run: str = "", log=None,
              heading_frame: str = "world") -> dict:
    """The turn table of every configuration of a finished moving-target run (``results``: its
    ``results.json``; ``state``: its checkpoint's). ``model``: the model it trained on (its digest must be
    the run's); ``truth``: the physics model a run with active measurement measured with (its pairs come back
    from it: cache hits); ``heading_frame``: the physics episodes' (module docstring). Returns ``{"run", "model",
    "heading_frame", "configs": {name: {"table": context_table, "episodes": [episode_totals + "experiment",
    "side"], "turn_ratio": all steps', "net_yaw_ratio"}}}``."""
    if heading_frame not in HEADING_FRAMES:
        raise ValueError(f"heading_frame must be one of {HEADING_FRAMES}, got {heading_frame!r}")
    ran_on = results["run"]["transitions"].get("digest")
    if model.digest != ran_on:
        raise ValueError(f"{run or 'the run'} ran on model {ran_on}, this model is {model.digest}: pass the weights "
                         "it ran on")
    if "configs" not in results or "references" not in results:
        raise ValueError(f"{run or 'results'}: not a moving-target run's results.json")
    config = results["config"]
    task = TaskConfig(**config["task"])
    envs: dict[str, LeggedRobotEnv] = {}
    out = {"run": run, "model": {"kind": model.kind, "digest": model.digest}, "heading_frame": heading_frame,
           "configs": {}}
    try:
        for name, progress in state["configs"].items():
            qdsega = QDSEGAConfig.from_dict(config["qdsega"][name])
            trained_on = model
            if progress.get("active") is not None:
                if truth is None:
                    raise ValueError(f"{name} measured actively: pass the physics truth it measured with")
                active = ActiveMeasurement(ActiveConfig(**progress["active"]["config"]), model, PairSource(truth))
                active.load_state_dict(progress["active"])
                trained_on = active.training_model
            population, q_table = progress["qdsega"]["population"], progress["qdsega"]["q_table"]
            ids = list(progress["qdsega"]["experiment_ids"])
            sides = qdsega.experiment_sides(ids)
            starts = start_individual(population, torch.tensor(qdsega.start_posture, dtype=torch.int64))
            if qdsega.reward not in envs:
                envs[qdsega.reward] = LeggedRobotEnv(target="moving", reward=qdsega.reward, task_config=task,
                                                     heading_frame=heading_frame)
            env = envs[qdsega.reward]
            episodes, rows = [], []
            for b in range(population.shape[0]):
                for side in ([sides[b]] if sides is not None else [1, -1]):
                    if log is not None:
                        log(f"{name}: experiment {b + 1}/{population.shape[0]}, side {side:+d}")
                    policy = qtable_policy(population[b], q_table[b], task=task)
                    steps = steps_from_rollout(rollout_physics(env, policy, population[b][starts[b]], side),
                                               reach_radius=task.reach_radius)
                    these = step_errors([steps], trained_on)
                    for r in these:
                        r["episode"] = len(episodes)
                    rows += these
                    episodes.append({"experiment": ids[b], "side": side, **episode_totals(these)})
            table = context_table(rows)
            out["configs"][name] = {"table": table, "episodes": episodes, "turn_ratio": table["all"]["turn_ratio"],
                                    "net_yaw_ratio": net_yaw_ratio(episodes)}
    finally:
        for env in envs.values():
            env.close()
    return out


def _ratios(r: dict) -> dict:
    return {"net_yaw_ratio": r["net_yaw_ratio"], "turn_ratio": r["turn_ratio"],
            "forward_ratio": r["table"]["all"]["forward_ratio"]}


def frame_comparison(world: dict, body: dict, *, seed: int = 0) -> dict:
    """The same run's :func:`run_turns` reports in the two heading frames side by side (module docstring).

    Returns ``{"model", "configs": {name: {"episodes": int, "world": ratios, "body": ratios,
    "net_yaw_ratio_difference": {"difference", "ci", "p_value", "verdict"}}}}``, ratios ``{"net_yaw_ratio",
    "turn_ratio", "forward_ratio"}``; the difference is body minus world, its interval a percentile bootstrap
    over episodes (each episode's two frames travel together), its test the paired label permutation."""
    frames = (world.get("heading_frame", "world"), body.get("heading_frame"))
    if frames != ("world", "body"):
        raise ValueError(f"frame_comparison needs a world-frame and a body-frame report, got {frames}")
    if world["model"] != body["model"] or list(world["configs"]) != list(body["configs"]):
        raise ValueError("the two reports are not of the same run (model or configurations differ)")
    out = {"model": world["model"], "configs": {}}
    for name, w in world["configs"].items():
        b = body["configs"][name]
        keys = [(e["experiment"], e["side"]) for e in w["episodes"]]
        if keys != [(e["experiment"], e["side"]) for e in b["episodes"]]:
            raise ValueError(f"{name}: the two reports' episodes differ (experiment and side, in order)")
        eps = w["episodes"] + b["episodes"]  # row code i < n: world episode i; n + i: its body-frame twin
        made = np.array([e["yaw_physics_deg"] * (1.0 if e["yaw_model_deg"] >= 0 else -1.0) for e in eps])
        promised = np.array([abs(e["yaw_model_deg"]) for e in eps])
        n = len(keys)

        def ratio(rows: np.ndarray) -> np.ndarray:  # net_yaw_ratio over the episodes of each row
            return made[rows].sum(-1) / np.maximum(promised[rows].sum(-1), 1e-12)

        diff = None
        if w["net_yaw_ratio"] is not None and b["net_yaw_ratio"] is not None:
            d = float(ratio(np.arange(n, 2 * n)[None])[0] - ratio(np.arange(n)[None])[0])
            ci = cluster_bootstrap_ci(lambda idx: ratio(idx + n) - ratio(idx), n, seed=seed)
            test = paired_label_permutation_test(lambda u, v: ratio(v) - ratio(u), n, seed=seed)
            diff = {"difference": rounded(d), "ci": ci, "p_value": test["p_value"],
                    "verdict": verdict(d, ci, test["p_value"])}
        out["configs"][name] = {"episodes": n, "world": _ratios(w), "body": _ratios(b), "net_yaw_ratio_difference": diff}
    return out
