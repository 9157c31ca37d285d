"""On-policy fidelity of the training models: their error on the steps learned controllers take in physics.

:mod:`envs.transitions.on_policy` sets each step of a physics episode beside a model's motion for the
same (source, destination) pair and groups the error by what preceded the step. Here the episodes
are those of the controllers the models are used for (``recipes/fidelity.py --on-policy`` prints
the report)::

    for each model kind (physics-measured, quasi-static):
        small QDSEGA on the fixed target --final greedy controllers--> roll out in full physics
    oracle (reference_policy("oracle")) on the moving target, both sides --> roll out in full physics
    every model x every controller group: step_errors -> error_table by context

Controller groups: ``trained_on_<kind>`` (the greedy controllers QDSEGA learned on the model
``kind``, each from its start individual, as :func:`~qdsega_torch.evaluation.measures.physics_gains`
replays them) and ``oracle``. Every group is compared with every model, so the table also says how
a model predicts the steps of controllers it did not train (its own group is the one that matters
for learning; ``own`` in the result names it).

Gains per episode: a learned controller's physics gain ``d(0) - d(end)`` on the fixed target and
its final greedy gain on its training model (QDSEGA's own evaluation); the oracle's max gain
(:func:`~qdsega_torch.evaluation.measures.max_gain_after`, after the target starts moving) in
physics and on each model (a ``PostureModelEnv`` of that model, same sides).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import torch

from envs import LeggedRobotEnv, PostureModelEnv
from envs.posture import NUM_LEGS
from envs.task import default_task
from envs.transitions.on_policy import CONTEXTS, error_table, step_errors, steps_from_rollout

from ..ga.generation import GAConfig
from ..learning.qlearning import QLearningConfig
from envs.posture import start_individual

from ..qdsega import QDSEGA, QDSEGAConfig
from .measures import Episode, EpisodeLog, episode_measures, evaluate_policy, evaluation_episodes, rollout_physics
from .policy import qtable_policy
from .references import reference_policy

__all__ = ["ON_POLICY_DEFAULTS", "ORACLE_GROUP", "PhysicsRollouts", "train_controllers", "context_table",
           "episode_totals", "on_policy_report", "format_on_policy"]

ON_POLICY_DEFAULTS = {"experiments": 2, "generations": 2, "population": 20, "trials": 500, "oracle_episodes": 4}
"""The section's default sizes [ours]: small enough to run in a few minutes on 2 cores from an empty
cache (the physics-measured model measures every pair of every population in PyBullet)."""
ORACLE_GROUP = "oracle"
"""The name of the oracle reference's controller group."""

Rollout = Callable[..., object]
"""``rollout(policy, start_genes [12], *, target: "fixed" | "moving", side: +1 | -1, start_yaw_deg: float)
-> td [T]``: one
episode, a ``LeggedRobotEnv``-style rollout (``pose``, ``posture``, ``action``, ``next``: ``pose``,
``stuck``, ``terminated``, ``target_distance``)."""


def _group(kind: str) -> str:
    return f"trained_on_{kind}"


class PhysicsRollouts:
    """The default :data:`Rollout`: full physics, one ``LeggedRobotEnv`` per target (the fixed target
    with the ``progress`` reward, the moving one with ``adjusted``; default tasks), made when first used."""

    REWARDS = {"fixed": "progress", "moving": "adjusted"}

    def __init__(self, *, heading_frame: str = "world"):
        self.envs: dict[str, LeggedRobotEnv] = {}
        self.heading_frame = heading_frame  # envs.robot.LeggedRobot's: "world" (PyBullet as it is) or "body"

    def __call__(self, policy, start_genes: torch.Tensor, *, target: str, side: int, start_yaw_deg: float = 0.0):
        if target not in self.envs:
            self.envs[target] = LeggedRobotEnv(target=target, reward=self.REWARDS[target],
                                               heading_frame=self.heading_frame)
        return rollout_physics(self.envs[target], policy, start_genes, side, start_yaw_deg=start_yaw_deg)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        self.envs.clear()


def train_controllers(model, *, experiments: int, generations: int, population: int, trials: int, seed: int,
                      log: Callable[[str], None] | None = None) -> dict:
    """A small QDSEGA (the paper's parameters but ``population``, ``trials``, ``generations``) on the
    fixed target, trained on ``model``: ``{"population" [B, n, 12], "q_table" [B, n, n], "model_gain" [B]}``
    (the final greedy controllers and their gain on ``model``; the last generation keeps its population)."""
    cfg = QDSEGAConfig(ga=GAConfig(population_size=population), qlearning=QLearningConfig(trials=trials),
                       generations=generations, target="fixed", reward="progress")
    runner = QDSEGA(cfg, model, experiments=experiments, seed=seed)
    record = None
    for g in range(generations):
        record = runner.step(evolve=g < generations - 1)
        if log is not None:
            log(f"  {model.kind}: generation {g + 1}/{generations}, greedy gain "
                f"{', '.join(f'{x:.1f}' for x in record.gain.tolist())} ({record.elapsed_s:.1f} s, "
                f"{record.pairs_measured} pairs measured)")
    return {"population": runner.population.cpu(), "q_table": runner.q_table.cpu(),
            "model_gain": [round(float(x), 4) for x in record.gain]}


def context_table(rows: Sequence[dict]) -> dict[str, dict]:
    """:func:`envs.transitions.on_policy.error_table` with ``yaw_bias_deg`` (physics - model yaw per
    step, mean, deg) added to each context: on a turning gait the heading drift, not the per-step
    size of the error, is what moves the robot off its course; and ``turn_ratio``, the yaw physics
    made in the direction the model turns over the yaw the model turns (sums over the steps; below 1,
    the model promises more turning than physics makes; ``None`` where the model turns under 1 deg in all)."""
    table = error_table(rows)
    for ctx, row in table.items():
        sel = [r for r in rows if ctx in r["contexts"]]
        row["yaw_bias_deg"] = round(math.degrees(sum(r["physics"][2] - r["model"][2] for r in sel) / len(sel)), 3)
        row["turn_ratio"] = turn_ratio([r["physics"][2] for r in sel], [r["model"][2] for r in sel])
    return table


def turn_ratio(physics_yaw: Sequence[float], model_yaw: Sequence[float]) -> float | None:
    """Over steps (yaws in rad): the yaw physics made in the direction the model turns, summed, over the
    model's summed |yaw|; ``None`` where the model turns under 1 deg in all."""
    promised = sum(abs(m) for m in model_yaw)
    made = sum(p * (1.0 if m >= 0 else -1.0) for p, m in zip(physics_yaw, model_yaw))
    return round(made / promised, 4) if promised > math.radians(1.0) else None


def episode_totals(rows: Sequence[dict]) -> dict:
    """One episode's sums along its physics path: forward (m) and yaw (deg) in physics and as the
    model predicts the same steps, and the steps' mean absolute errors (``"all"`` of :func:`_table`)."""
    phys_fwd = sum(r["physics"][0] for r in rows)
    model_fwd = sum(r["model"][0] for r in rows)
    return {
        "steps": len(rows),
        "forward_physics_m": round(phys_fwd, 4), "forward_model_m": round(model_fwd, 4),
        "yaw_physics_deg": round(math.degrees(sum(r["physics"][2] for r in rows)), 2),
        "yaw_model_deg": round(math.degrees(sum(r["model"][2] for r in rows)), 2),
        **{k: v for k, v in context_table(rows)["all"].items() if k not in ("steps", "yaw_bias_deg")},
    }


def _oracle_model_gains(model, episodes: Sequence[Episode]) -> list[float]:
    """The oracle's max gain on ``model`` (a ``PostureModelEnv``, moving target), one per episode."""
    task = default_task("moving")

    def factory(batch, start_genes):
        return PostureModelEnv(batch, model=model, target="moving", reward="adjusted",
                               start_posture=start_genes.tolist(), task_config=task)

    _, measures, _, _ = evaluate_policy(
        reference_policy(ORACLE_GROUP), torch.zeros(NUM_LEGS, dtype=torch.int64), physics_env=None,
        model_env_factory=factory, episodes=list(episodes), hold_steps=task.hold_steps)
    return [round(m["max_gain"], 4) for m in measures]


def on_policy_report(
    *, models: Mapping[str, object], experiments: int = ON_POLICY_DEFAULTS["experiments"],
    generations: int = ON_POLICY_DEFAULTS["generations"], population: int = ON_POLICY_DEFAULTS["population"],
    trials: int = ON_POLICY_DEFAULTS["trials"], seed: int = 0,
    oracle_episodes: int = ON_POLICY_DEFAULTS["oracle_episodes"], rollout: Rollout | None = None,
    log: Callable[[str], None] | None = None,
) -> dict:
    """The on-policy fidelity report.

    Args:
        models: ``{kind: TransitionModel}`` (e.g. :func:`envs.transitions.models.make_transition_model`
            of ``"physics"`` and ``"quasi-static"``): each trains its controllers and predicts every
            group's steps.
        experiments, generations, population, trials, seed: the QDSEGA trained on each model.
        oracle_episodes: oracle episodes on the moving target: sides left, right, left, ... and start
            yaws drawn by :func:`~qdsega_torch.evaluation.measures.evaluation_episodes` from ``seed``
            (distinct episodes; physics is deterministic).
        rollout: how an episode is made (default :class:`PhysicsRollouts`, full physics); a test can
            pass a model env's rollout.
        log: progress lines (e.g. ``print`` to stderr), or None.

    Returns ``{"errors": {model kind: {controller group: error_table}}, "own": {kind: its group},
    "gains": {group: {"physics": [...], "model": {kind: [...]}, "measure": ...}}, "per_episode":
    {kind: {group: [forward and yaw sums along each physics episode, physics and model]}}, "episodes":
    {group: count}, "steps": {group: count}, "fallen": {group: count}, "config": {...}}`` (error
    tables: :func:`envs.transitions.on_policy.error_table` with ``yaw_bias_deg`` and ``turn_ratio``).
    """
    for name, value in (("experiments", experiments), ("generations", generations), ("population", population),
                        ("trials", trials), ("oracle_episodes", oracle_episodes)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "oracle_episodes" else 1):
            raise ValueError(f"{name} must be an int >= {0 if name == 'oracle_episodes' else 1}, got {value!r}")
    if not models:
        raise ValueError("models must name at least one transition model")
    say = log or (lambda _s: None)
    own_rollout = rollout is None
    rollout = PhysicsRollouts() if own_rollout else rollout
    episodes: dict[str, list[dict]] = {}
    gains: dict[str, dict] = {}
    try:
        fixed_radius = default_task("fixed").reach_radius
        for kind, model in models.items():
            say(f"on-policy: QDSEGA on the {kind} model ({experiments} x {generations} generations, n = {population}, "
                f"{trials} trials)")
            trained = train_controllers(model, experiments=experiments, generations=generations,
                                        population=population, trials=trials, seed=seed, log=log)
            pop, q = trained["population"], trained["q_table"]
            starts = start_individual(pop, torch.zeros(NUM_LEGS, dtype=torch.int64))
            group, steps, phys = _group(kind), [], []
            for b in range(pop.shape[0]):
                td = rollout(qtable_policy(pop[b], q[b]), pop[b][starts[b]], target="fixed", side=1)
                steps.append(steps_from_rollout(td, reach_radius=fixed_radius))
                phys.append(round(float(td[0]["target_distance"]) - float(td[-1]["next", "target_distance"]), 4))
            say(f"  physics replay: gains {', '.join(f'{x:.1f}' for x in phys)} "
                f"(model {', '.join(f'{x:.1f}' for x in trained['model_gain'])})")
            episodes[group] = steps
            gains[group] = {"measure": "d(0) - d(end), fixed target", "physics": phys,
                            "model": {kind: trained["model_gain"]}}
        if oracle_episodes:
            moving = default_task("moving")
            oracle_eps = evaluation_episodes(oracle_episodes, seed=seed)
            say(f"on-policy: the oracle on the moving target in physics ({oracle_episodes} episodes)")
            steps, phys = [], []
            for ep in oracle_eps:
                td = rollout(reference_policy(ORACLE_GROUP), torch.zeros(NUM_LEGS, dtype=torch.int64),
                             target="moving", side=ep.side, start_yaw_deg=ep.start_yaw_deg)
                steps.append(steps_from_rollout(td, reach_radius=moving.reach_radius))
                phys.append(round(episode_measures(EpisodeLog.from_rollout(td), moving.hold_steps)["max_gain"], 4))
            episodes[ORACLE_GROUP] = steps
            gains[ORACLE_GROUP] = {"measure": "max gain after the target moves, moving target", "sides": [ep.side for ep in oracle_eps],
                                   "start_yaw_deg": [ep.start_yaw_deg for ep in oracle_eps],
                                   "physics": phys,
                                   "model": {kind: _oracle_model_gains(m, oracle_eps) for kind, m in models.items()}}
    finally:
        if own_rollout:
            rollout.close()
    errors, per_episode = {}, {}
    for kind, model in models.items():
        errors[kind], per_episode[kind] = {}, {}
        for group, eps in episodes.items():
            rows = step_errors(eps, model)
            errors[kind][group] = context_table(rows)
            per_episode[kind][group] = [episode_totals([r for r in rows if r["episode"] == e]) for e in range(len(eps))]
    return {
        "errors": errors,
        "own": {kind: _group(kind) for kind in models},
        "gains": gains,
        "per_episode": per_episode,
        "episodes": {group: len(eps) for group, eps in episodes.items()},
        "steps": {group: sum(int(e["src"].shape[0]) for e in eps) for group, eps in episodes.items()},
        "fallen": {group: sum(int(e["fallen"].sum()) for e in eps) for group, eps in episodes.items()},
        "config": {"experiments": experiments, "generations": generations, "population": population,
                   "trials": trials, "seed": seed, "oracle_episodes": oracle_episodes,
                   "models": list(models), "contexts": list(CONTEXTS)},
    }


_COLUMNS = (("steps", "steps", "{:d}"), ("forward_mae_mm", "fwd MAE mm", "{:.2f}"),
            ("lateral_mae_mm", "lat MAE mm", "{:.2f}"), ("yaw_mae_deg", "yaw MAE deg", "{:.3f}"),
            ("forward_bias_mm", "fwd bias mm", "{:+.2f}"), ("forward_ratio", "fwd ratio", "{:.3f}"),
            ("yaw_bias_deg", "yaw bias deg", "{:+.3f}"), ("turn_ratio", "turn ratio", "{:.3f}"))


def format_on_policy(report: dict) -> str:
    """The report as text: a table per (model, controller group), contexts as rows, then the gains."""
    lines = []
    header = f"{'context':<16}" + "".join(f"{title:>13}" for _, title, _ in _COLUMNS)
    for kind, groups in report["errors"].items():
        for group, table in groups.items():
            mark = " (its own controllers)" if report["own"].get(kind) == group else ""
            lines += ["", f"{kind} model vs full physics, {group} steps{mark}", header]
            for ctx, row in table.items():
                cells = "".join(f"{'-' if row[key] is None else fmt.format(row[key]):>13}" for key, _, fmt in _COLUMNS)
                lines.append(f"{ctx:<16}{cells}")
    lines += ["", "per episode, along its physics path: forward m and yaw deg, physics / model"]
    for kind, groups in report.get("per_episode", {}).items():
        for group, eps in groups.items():
            cells = "; ".join(f"{e['forward_physics_m']:.3f}/{e['forward_model_m']:.3f} m, "
                              f"{e['yaw_physics_deg']:+.1f}/{e['yaw_model_deg']:+.1f} deg" for e in eps)
            lines.append(f"  {kind} model, {group}: {cells}")
    lines += ["", "gains per episode (physics | model)"]
    for group, g in report["gains"].items():
        models = "; ".join(f"{kind}: {', '.join(f'{x:.1f}' for x in v)}" for kind, v in g["model"].items())
        phys = ", ".join(f"{x:.1f}" for x in g["physics"])
        lines.append(f"  {group} ({g['measure']}): physics {phys} | {models}")
    return "\n".join(lines).lstrip("\n")
