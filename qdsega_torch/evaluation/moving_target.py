"""The moving-target evaluation of a trained configuration and of the reference controllers.

- :func:`evaluate_configuration`: every experiment's final greedy controller (its population and
  Q-table) on the moving target, in full physics and on the training model: the summaries Tables
  1-3 print, the per-episode record their statistics resample, and experiment 0's physics
  episodes (for the trajectory figure and, when asked, the video frames).
- :func:`evaluate_reference_controllers`: the stationary, straight, random and oracle controllers
  (:mod:`qdsega_torch.evaluation.references`) on the same target, episodes and sides, summarised
  the same way.
- :func:`reevaluate_run`: a finished run's final controllers and the references evaluated again, in another
  heading frame of the physics (``results.json``'s shape, its statistics recomputed): Tables 1-2 as the same
  controllers give them where PyBullet's friction does not depend on the world heading.

Logging the result (TensorBoard, figures, GIF) is run plumbing:
:func:`qdsega_torch.runs.tensorboard.log_evaluation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch

from envs import LeggedRobotEnv, PostureModelEnv
from envs.posture import NUM_LEGS, start_individual
from envs.robot import HEADING_FRAMES
from envs.task import TaskConfig, experiment_side
from envs.transitions.corrected import CorrectedModel

from ..paper import METHODS
from ..qdsega import QDSEGAConfig
from ..stats.moving_target_tables import EXTENSION, run_statistics
from .measures import EPISODE_YAW_DEG, LABELS, episode_record, evaluate_controller, evaluation_episodes, summarize
from .references import REFERENCES, evaluate_references

__all__ = ["ConfigurationEvaluation", "model_minus_physics", "evaluate_configuration",
           "evaluate_reference_controllers", "reevaluate_run"]


@dataclass
class ConfigurationEvaluation:
    """What :func:`evaluate_configuration` measured."""

    result: dict
    """The physics summary (:func:`~qdsega_torch.evaluation.measures.summarize`) at the top, with
    ``"model"`` (the model's summary), ``"per_episode"`` (``{"physics", "model"}`` episode records)
    and ``"model_minus_physics"``."""
    physics_logs: list = field(default_factory=list)
    """Experiment 0's physics episode logs (``EpisodeLog``), for the trajectory figure."""
    frames: list | None = None
    """Experiment 0's first physics episode as RGB frames (``video=True``), else ``None``."""


def model_minus_physics(summary: dict) -> dict:
    """Model minus physics of every measure (``left``, ``ahead``, ``right``, ``max_gain``), rounded to 2 decimals."""
    return {k: round(summary["model"][k] - summary[k], 2) for k in (*LABELS, "max_gain")}


def _model_env_factory(model, *, reward: str, task_config: TaskConfig, device: str):
    def model_env(batch, start_genes):
        return PostureModelEnv(batch, model=model, target="moving", reward=reward,
                               start_posture=start_genes.tolist(), task_config=task_config, device=device)

    return model_env


def evaluate_configuration(population: torch.Tensor, q_table: torch.Tensor, *, model, reward: str,
                           task_config: TaskConfig, episodes: int, seed: int = 0, yaw_deg: float = EPISODE_YAW_DEG,
                           device: str = "cpu", video: bool = False, bar=None, name: str = "",
                           sides: Sequence[int] | None = None, heading_frame: str = "world") -> ConfigurationEvaluation:
    """Evaluate every experiment's final greedy controller on the moving target, in physics and on ``model``.

    Args:
        population: ``[B, n, 12]`` final populations; ``q_table``: ``[B, n, n]`` their Q-tables.
        model: the training transition model (the model env's); a
            :class:`~envs.transitions.CorrectedModel` gives experiment ``b`` its own corrections.
        reward: the configuration's reward (``progress`` or ``adjusted``).
        task_config: the task both envs use.
        episodes: episodes per experiment, in physics and on the model: experiment ``b``'s are
            :func:`~qdsega_torch.evaluation.measures.evaluation_episodes` ``(episodes, seed=seed,
            stream=b, yaw_deg=yaw_deg)`` (alternating sides, a start yaw each), the same for every
            configuration (paired) and distinct between experiments.
        device: where the model env keeps its tensors.
        sides: ``[B]`` each experiment's one target side (+1 / -1; ``target_side="per-experiment"``):
            all of experiment ``b``'s episodes go to ``sides[b]`` (same start yaws); ``None``:
            alternating sides. The result then records them under ``"sides"``.
        video: record experiment 0's first physics episode as RGB frames.
        bar: a tqdm-like progress bar (``set_description``, ``update(1)`` per experiment), or None.
        name: the configuration's name, for the bar.
        heading_frame: the physics env's (:class:`envs.robot.LeggedRobot`'s): ``"world"``, PyBullet as it is, or
            ``"body"`` [ours], the body turned back to face +x after every step.
    """
    starts = start_individual(population, torch.zeros(NUM_LEGS, dtype=torch.int64))
    physics_env = LeggedRobotEnv(target="moving", reward=reward, task_config=task_config, heading_frame=heading_frame)
    experiments = population.shape[0]
    if sides is not None:
        sides = [int(s) for s in sides]
        if len(sides) != experiments or any(s not in (1, -1) for s in sides):
            raise ValueError(f"sides must hold +1 or -1 for each of the {experiments} experiments, got {sides}")
    phys_all, model_all, phys_logs_first, frames = [], [], None, [] if video else None
    try:
        for b in range(experiments):
            if bar is not None:
                bar.set_description(f"evaluate {name} experiment {b + 1}/{experiments} (physics)")
            model_b = model.for_experiment(b) if isinstance(model, CorrectedModel) else model
            model_env = _model_env_factory(model_b, reward=reward, task_config=task_config, device=device)
            phys, mod, logs, _ = evaluate_controller(
                population[b], q_table[b], int(starts[b]), physics_env=physics_env, model_env_factory=model_env,
                episodes=evaluation_episodes(episodes, seed=seed, stream=b, yaw_deg=yaw_deg,
                                             side=None if sides is None else sides[b]),
                hold_steps=task_config.hold_steps, video_frames=frames if b == 0 else None,
            )
            phys_all += phys
            model_all += mod
            if b == 0:
                phys_logs_first = logs
            if bar is not None:
                bar.update(1)
    finally:
        physics_env.close()
    result = summarize(phys_all)
    result["model"] = summarize(model_all)
    result["per_episode"] = {"physics": episode_record(phys_all, experiments=experiments),
                             "model": episode_record(model_all, experiments=experiments)}
    result["model_minus_physics"] = model_minus_physics(result)
    if sides is not None:
        result["sides"] = sides
    return ConfigurationEvaluation(result=result, physics_logs=phys_logs_first or [], frames=frames)


def evaluate_reference_controllers(*, model, task_config: TaskConfig, episodes: int, seed: int = 0,
                                   yaw_deg: float = EPISODE_YAW_DEG, device: str = "cpu", bar=None,
                                   heading_frame: str = "world") -> dict:
    """The reference controllers (stationary, straight, random, oracle) on the moving target, with
    experiment 0's episodes of :func:`evaluate_configuration` (the same ``seed`` and ``yaw_deg``), in
    physics and on ``model``: ``{name: summary}``, each summary shaped like
    :attr:`ConfigurationEvaluation.result` (physics at the top, ``"model"``, ``"model_minus_physics"``;
    no per-episode record). The measures do not depend on the reward; the envs compute the adjusted
    one. ``seed`` also seeds the random controller; ``heading_frame``: the physics env's, as in
    :func:`evaluate_configuration`."""
    if isinstance(model, CorrectedModel):  # the references learn nothing: the model as measured
        model = model.base
    physics_env = LeggedRobotEnv(target="moving", reward="adjusted", task_config=task_config, heading_frame=heading_frame)
    model_env = _model_env_factory(model, reward="adjusted", task_config=task_config, device=device)
    if bar is not None:
        bar.set_description(f"evaluate the reference controllers ({', '.join(REFERENCES)})")
    try:
        references = evaluate_references(physics_env=physics_env, model_env_factory=model_env,
                                         episodes=evaluation_episodes(episodes, seed=seed, stream=0, yaw_deg=yaw_deg),
                                         hold_steps=task_config.hold_steps, seed=seed)
    finally:
        physics_env.close()
    for r in references.values():
        r["model_minus_physics"] = model_minus_physics(r)
    return references


def reevaluate_run(results: dict, state: dict, *, model, heading_frame: str, bar=None) -> dict:
    """A finished ``recipes/moving_target.py`` run (``results``: its ``results.json``; ``state``: its checkpoint's)
    evaluated again: every configuration's final controllers and the reference controllers, on the same episodes
    and sides, in physics with ``heading_frame`` and on ``model`` (the model it trained on: its digest must be
    the run's). Returns ``results`` with ``configs``, ``references``, ``extension`` and ``statistics`` measured
    anew and ``"heading_frame"`` set; the training record (gain curves, final model gains) is kept.

    Only runs whose controllers are what their checkpoint holds: a run with the in-context correction or active
    measurement is refused (their final controllers or models are not in the checkpoint alone)."""
    if heading_frame not in HEADING_FRAMES:
        raise ValueError(f"heading_frame must be one of {HEADING_FRAMES}, got {heading_frame!r}")
    ran_on = results["run"]["transitions"].get("digest")
    if model.digest != ran_on:
        raise ValueError(f"the run ran on model {ran_on}, this model is {model.digest}: pass the weights it ran on")
    if "configs" not in results or "references" not in results:
        raise ValueError("not a moving-target run's results.json")
    config = results["config"]
    names = list(state["configs"])
    for name in names:
        if state["configs"][name].get("active") is not None or "correction" in _result_of(results, name):
            raise ValueError(f"{name}: a run with active measurement or the in-context correction cannot be evaluated "
                             "again from its checkpoint")
    task = TaskConfig(**config["task"])
    out = {**results, "heading_frame": heading_frame, "configs": {m: dict(results["configs"][m]) for m in METHODS}}
    if heading_frame != "world":  # the posture-only optimum was searched in the world frame: not this physics
        out["posture_optimum"] = None
    for name in names:
        qdsega = QDSEGAConfig.from_dict(config["qdsega"][name])
        progress = state["configs"][name]["qdsega"]
        evaluation = evaluate_configuration(
            progress["population"], progress["q_table"], model=model, reward=qdsega.reward, task_config=task,
            episodes=config["episodes"], seed=config["seed"], bar=bar, name=name,
            sides=_run_sides(config), heading_frame=heading_frame)
        kept = {k: v for k, v in _result_of(results, name).items() if k in ("gain_curve", "final_model_gain_mean")}
        fresh = {**evaluation.result, **kept}
        if name == EXTENSION:
            out["extension"] = {EXTENSION: fresh}
        else:
            method, column = name.split("/")
            out["configs"][method][column] = fresh
    out["references"] = evaluate_reference_controllers(model=model, task_config=task, episodes=config["episodes"],
                                                       seed=config["seed"], bar=bar, heading_frame=heading_frame)
    statistics = run_statistics(out["configs"], out["references"], out.get("extension"), seed=config["seed"])
    if statistics is not None:
        out["statistics"] = statistics
    return out


def _result_of(results: dict, name: str) -> dict:
    if name == EXTENSION:
        return results.get("extension", {}).get(EXTENSION, {})
    method, column = name.split("/")
    return results["configs"][method][column]


def _run_sides(config: dict) -> list[int] | None:
    """The sides the recipe evaluated every configuration on (its ``experiment_sides``; the target-aware one too,
    though it trains per trial, so that all meet the same episodes), or None (per trial: alternating)."""
    if config.get("target_side") != "per-experiment":
        return None
    return [experiment_side(b) for b in range(config["experiments"])]
