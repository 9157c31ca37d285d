"""The moving-target evaluation of a trained configuration and of the reference controllers.

- :func:`evaluate_configuration`: every experiment's final greedy controller (its population and
  Q-table) on the moving target, in full physics and on the training model: the summaries Tables
  1-3 print, the per-episode record their statistics resample, and experiment 0's physics
  episodes (for the trajectory figure and, when asked, the video frames).
- :func:`evaluate_reference_controllers`: the stationary, straight, random and oracle controllers
  (:mod:`qdsega_torch.evaluation.references`) on the same target, episodes and sides, summarised
  the same way.

Logging the result (TensorBoard, figures, GIF) is run plumbing:
:func:`qdsega_torch.runs.tensorboard.log_evaluation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch

from envs import LeggedRobotEnv, PostureModelEnv
from envs.posture import NUM_LEGS
from envs.task import TaskConfig

from envs.transitions.corrected import CorrectedModel

from envs.posture import start_individual
from .measures import EPISODE_YAW_DEG, LABELS, episode_record, evaluate_controller, evaluation_episodes, summarize
from .references import REFERENCES, evaluate_references

__all__ = ["ConfigurationEvaluation", "model_minus_physics", "evaluate_configuration",
           "evaluate_reference_controllers"]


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
                           sides: Sequence[int] | None = None) -> ConfigurationEvaluation:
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
    """
    starts = start_individual(population, torch.zeros(NUM_LEGS, dtype=torch.int64))
    physics_env = LeggedRobotEnv(target="moving", reward=reward, task_config=task_config)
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
                                   yaw_deg: float = EPISODE_YAW_DEG, device: str = "cpu", bar=None) -> dict:
    """The reference controllers (stationary, straight, random, oracle) on the moving target, with
    experiment 0's episodes of :func:`evaluate_configuration` (the same ``seed`` and ``yaw_deg``), in
    physics and on ``model``: ``{name: summary}``, each summary shaped like
    :attr:`ConfigurationEvaluation.result` (physics at the top, ``"model"``, ``"model_minus_physics"``;
    no per-episode record). The measures do not depend on the reward; the envs compute the adjusted
    one. ``seed`` also seeds the random controller."""
    if isinstance(model, CorrectedModel):  # the references learn nothing: the model as measured
        model = model.base
    physics_env = LeggedRobotEnv(target="moving", reward="adjusted", task_config=task_config)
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
