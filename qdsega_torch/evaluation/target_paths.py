"""Choosing the moving target's path by what the reference controllers score on it, in full physics [ours].

The paper gives neither the moving target's path, speed nor start. Tables 1-2 only mean something on
a path where not following scores low, so a path is chosen by three reference controllers
(:mod:`qdsega_torch.evaluation.references`) in full physics::

    every candidate (speed, sweep, hold) --stationary, straight, oracle in PyBullet--> Ahead %, max gain,
                                                                                   beyond +/-45 deg %
    feasible:  stationary beyond >= MIN_IDLE_BEYOND and stationary <= MAX_IDLE_AHEAD
               and straight <= MAX_IDLE_AHEAD and oracle >= MIN_ORACLE_AHEAD
    chosen:    the feasible candidate with the largest oracle max gain (ties: the first in the grid)

so the learned controllers' "Ahead" has room between what not following and what following score,
standing still costs (eq. 6's -100 applies to a robot that stands still), and their max gain has the
largest range a candidate path allows. The posture-only optimum's criterion needs its search
(:func:`posture_optimum_report`), run on the chosen path.

:func:`score_candidate_paths` runs that choice (``recipes/calibrate_target.py --paths``);
:func:`reference_scores`, what the references score on one named path (``--references``).

Issue 26's criteria for a path on which standing still costs and following is possible, with the
posture-only optimum (:func:`~qdsega_torch.evaluation.references.posture_only_optimum`) as a
reference: :func:`path_criteria` (each criterion's value, threshold and verdict)::

    stationary: |L_z| > 45 deg (eq. 6 applies) >= MIN_IDLE_BEYOND % of the steps, Ahead <= MAX_IDLE_AHEAD %
    straight:   Ahead <= MAX_IDLE_AHEAD %                                  (ours: the criterion of feasible)
    posture-only optimum: Ahead >= MIN_POSTURE_OPTIMUM_AHEAD %
    oracle:     Ahead >= MIN_ORACLE_AHEAD %

:func:`posture_optimum_report` runs the search for both sides in full physics on a path and gives the
verdicts (``recipes/calibrate_target.py --posture-optimum``).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence

from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel
from envs.task import TaskConfig
from envs.transitions.quasi_static import QuasiStaticModel

from .measures import Episode, evaluation_episodes
from .references import (
    POSTURE_OPTIMUM_K2S, POSTURE_OPTIMUM_KS, POSTURE_OPTIMUM_WALKS, evaluate_references, posture_only_optimum,
    posture_optimum_summary,
)

__all__ = ["MAX_IDLE_AHEAD", "MIN_ORACLE_AHEAD", "MIN_IDLE_BEYOND", "MIN_POSTURE_OPTIMUM_AHEAD", "SPEEDS", "SWEEPS",
           "HOLDS", "path_grid", "score_paths", "feasible", "choose_path", "path_criteria", "score_candidate_paths",
           "reference_scores", "posture_optimum_report"]

MAX_IDLE_AHEAD = 35.0
"""Standing still and walking straight score at most this Ahead % on the chosen path (issue 26: standing still)."""
MIN_ORACLE_AHEAD = 80.0
"""The bearing-following oracle scores at least this Ahead % on the chosen path (issue 26 too)."""
MIN_IDLE_BEYOND = 25.0
"""Issue 26: a robot that stands still has the target beyond +/-45 deg (``|L_z| > side_bin_deg``, where
eq. (6)'s -100 applies) at least this % of the measured steps: standing still is not free."""
MIN_POSTURE_OPTIMUM_AHEAD = 60.0
"""Issue 26: the posture-only optimum (the best fixed posture sequence per side,
:func:`~qdsega_torch.evaluation.references.posture_only_optimum`) scores at least this Ahead %: a
posture-only controller can follow."""
CRITERIA = (
    # (name, controller, measure, "<=" / ">=", threshold, source)
    ("stationary_beyond_side_bin", "stationary", "beyond_side_bin", ">=", MIN_IDLE_BEYOND, "issue 26"),
    ("stationary_ahead", "stationary", "ahead", "<=", MAX_IDLE_AHEAD, "issue 26"),
    ("straight_ahead", "straight", "ahead", "<=", MAX_IDLE_AHEAD, "ours"),
    ("posture_optimum_ahead", "posture_optimum", "ahead", ">=", MIN_POSTURE_OPTIMUM_AHEAD, "issue 26"),
    ("oracle_ahead", "oracle", "ahead", ">=", MIN_ORACLE_AHEAD, "issue 26"),
)
"""The criteria of :func:`path_criteria`, in its order."""
SPEEDS = (0.3, 0.35, 0.4, 0.5)
"""Candidate target speeds (units per step; the fastest gait walks 0.40)."""
SWEEPS = (30.0, 45.0, 60.0)
"""Candidate sweep angles (deg about the head's start)."""
HOLDS = (5,)
"""Candidate hold times (steps the target waits before it moves)."""
NAMES = ("stationary", "straight", "oracle")


def path_grid(*, speeds: Sequence[float] = SPEEDS, sweeps: Sequence[float] = SWEEPS,
              holds: Sequence[int] = HOLDS, base: TaskConfig | None = None) -> list[TaskConfig]:
    """The candidate tasks: ``base`` (default ``TaskConfig()``: the new unit) on the ``sweep`` path at each
    (speed, sweep, hold)."""
    base = base or TaskConfig()
    return [dataclasses.replace(base, moving_path="sweep", target_speed=float(v), sweep_deg=float(s), hold_steps=int(h))
            for v, s, h in itertools.product(speeds, sweeps, holds)]


def score_paths(tasks: Sequence[TaskConfig], *, physics_env_factory: Callable, model_env_factory: Callable,
                episodes: Sequence[Episode] = (Episode(1, 0.0), Episode(-1, 0.0)),
                log: Callable[[str], None] | None = None) -> list[dict]:
    """The references' scores on each task: ``[{"hold_steps", "target_speed", "sweep_deg", "physics":
    {name: {"ahead", "max_gain"}}, "model": {...}}]``. ``physics_env_factory(task)`` -> ``LeggedRobotEnv``
    (closed here); ``model_env_factory(task)`` -> a ``(batch, start_genes) -> PostureModelEnv`` factory."""
    log = log or (lambda _msg: None)
    rows = []
    for i, task in enumerate(tasks):
        env = physics_env_factory(task)
        try:
            refs = evaluate_references(physics_env=env, model_env_factory=model_env_factory(task),
                                       episodes=list(episodes), hold_steps=task.hold_steps, names=NAMES,
                                       side_bin_share=True)
        finally:
            env.close()
        keys = ("ahead", "max_gain", "beyond_side_bin")
        row = {"hold_steps": task.hold_steps, "target_speed": task.target_speed, "sweep_deg": task.sweep_deg,
               "physics": {n: {k: r[k] for k in keys} for n, r in refs.items()},
               "model": {n: {k: r["model"][k] for k in keys} for n, r in refs.items()}}
        row["feasible"] = feasible(row)
        row["criteria"] = path_criteria(row)
        rows.append(row)
        p = row["physics"]
        log(f"[{i + 1}/{len(tasks)}] speed {task.target_speed}, sweep {task.sweep_deg:g}, hold {task.hold_steps}: "
            f"stationary {p['stationary']['ahead']:.1f} %, straight {p['straight']['ahead']:.1f} %, "
            f"oracle {p['oracle']['ahead']:.1f} % (max gain {p['oracle']['max_gain']:.2f})")
    return rows


def feasible(row: dict) -> bool:
    """Whether a scored candidate meets the criteria of the module docstring (physics); a row scored
    before the stationary robot's share beyond +/-45 deg was recorded does not."""
    p = row["physics"]
    return (p["stationary"].get("beyond_side_bin", -1.0) >= MIN_IDLE_BEYOND
            and p["stationary"]["ahead"] <= MAX_IDLE_AHEAD and p["straight"]["ahead"] <= MAX_IDLE_AHEAD
            and p["oracle"]["ahead"] >= MIN_ORACLE_AHEAD)


def path_criteria(row: dict, *, where: str = "physics") -> dict:
    """Issue 26's path criteria on a scored path ``row`` (``row[where][controller][measure]``, as
    :func:`score_paths`, :func:`reference_scores` and :func:`posture_optimum_report` write them):
    ``{name: {"controller", "measure", "value", "op", "threshold", "pass", "source"}}`` for each of
    :data:`CRITERIA`, and ``"all"``: True when every criterion passes, False when one fails, None when
    none fails but one is not measured (its controller or measure missing from the row: ``value`` and
    ``pass`` None; e.g. :func:`score_paths` does not search the posture-only optimum). A value passes at
    its threshold (``>=`` / ``<=``)."""
    scores = row.get(where) or {}
    out: dict = {}
    for name, controller, measure, op, threshold, source in CRITERIA:
        value = (scores.get(controller) or {}).get(measure)
        ok = None if value is None else (value >= threshold if op == ">=" else value <= threshold)
        out[name] = {"controller": controller, "measure": measure, "value": value, "op": op,
                     "threshold": threshold, "pass": ok, "source": source}
    verdicts = [c["pass"] for c in out.values()]
    out["all"] = False if False in verdicts else (None if None in verdicts else True)
    return out


def choose_path(rows: Sequence[dict]) -> dict | None:
    """The feasible row with the largest physics oracle max gain (ties: the first); ``None`` if none is."""
    best = None
    for row in rows:
        if feasible(row) and (best is None or row["physics"]["oracle"]["max_gain"] > best["physics"]["oracle"]["max_gain"]):
            best = row
    return best


def score_candidate_paths(log: Callable[[str], None] = lambda msg: None) -> dict:
    """The references' physics (and quasi-static model) scores on every path of :func:`path_grid`
    and the path the criteria choose (docs/algorithm.md section 0); ``log`` gets the progress."""
    quasi = QuasiStaticModel()

    def model_factory(task):
        return lambda batch, start: PostureModelEnv(batch, model=quasi, target="moving", reward="adjusted",
                                                    start_posture=start.tolist(), task_config=task)

    rows = score_paths(path_grid(), physics_env_factory=lambda task: LeggedRobotEnv(
        target="moving", reward="adjusted", task_config=task), model_env_factory=model_factory,
        log=log)
    base = TaskConfig()
    return {"model": "quasi-static", "calibration": base.calibration, "target_distance_m": base.target_distance_m,
            "rows": rows, "chosen": choose_path(rows)}


def reference_scores(path: str, *, episodes: int, physics: bool, cache_dir: str | None) -> dict:
    """``{controller: {"model": shares and max gain, "physics": ...}}`` on the moving target ``path``."""
    task = TaskConfig.for_moving_path(path)
    model = PostureTransitionModel(workers=1, cache_dir=cache_dir)

    def model_env(batch, start_genes):
        return PostureModelEnv(batch, model=model, target="moving", reward="adjusted",
                               start_posture=start_genes.tolist(), task_config=task)

    env = LeggedRobotEnv(target="moving", reward="adjusted", task_config=task) if physics else None
    try:
        summaries = evaluate_references(physics_env=env, model_env_factory=model_env, episodes=episodes,
                                        hold_steps=task.hold_steps, side_bin_share=True)
    finally:
        if env is not None:
            env.close()
        model.close()
    keys = ("left", "ahead", "right", "max_gain", "max_gain_min", "max_gain_max", "beyond_side_bin")
    out = {}
    for name, s in summaries.items():
        out[name] = {"model": {k: s["model"][k] for k in keys}}
        if physics:
            out[name]["physics"] = {k: s[k] for k in keys}
    return {"path": path, "task": {k: getattr(task, k) for k in ("hold_steps", "target_speed", "sweep_deg")},
            "episodes": episodes, "references": out}


def posture_optimum_report(*, task: TaskConfig | None = None, ks: Sequence[int] = POSTURE_OPTIMUM_KS,
                           walks: Sequence[int] = POSTURE_OPTIMUM_WALKS, k2s: Sequence[int] = POSTURE_OPTIMUM_K2S,
                           episodes: int = 1, seed: int = 0, yaw_deg: float = 0.0,
                           log: Callable[[str], None] | None = None) -> dict:
    """The posture-only optimum of both sides and the references in full physics on the moving target
    ``task`` (default ``TaskConfig()``: the current default path), and :func:`path_criteria`'s verdicts.

    Each side's search (:func:`~qdsega_torch.evaluation.references.posture_only_optimum`, the space
    ``ks``, ``walks``, ``k2s``) and the stationary, straight and oracle controllers play the same
    ``episodes`` episodes per side, :func:`~qdsega_torch.evaluation.measures.evaluation_episodes`
    ``(episodes, seed=seed, side=side, yaw_deg=yaw_deg)`` (default one per side, no start yaw: the
    protocol of :func:`score_paths`). About ``2 (len(candidates) + 3) episodes`` physics episodes.

    Returns ``{"task", "episodes", "posture_optimum": {"left", "right"}, "row", "criteria"}``: ``row``
    as :func:`score_paths` writes one (``"physics"``: each controller's ``ahead``, ``max_gain``,
    ``beyond_side_bin``, with ``"posture_optimum"`` the two sides' best pooled,
    :func:`~qdsega_torch.evaluation.references.posture_optimum_summary`)."""
    task = task or TaskConfig()
    log = log or (lambda _msg: None)
    sides = {1: evaluation_episodes(episodes, seed=seed, side=1, yaw_deg=yaw_deg),
             -1: evaluation_episodes(episodes, seed=seed, side=-1, yaw_deg=yaw_deg)}

    def physics(_batch, _start):
        return LeggedRobotEnv(target="moving", reward="adjusted", task_config=task)

    optimum = {side: posture_only_optimum(side, physics, ks=ks, walks=walks, k2s=k2s, episodes=eps, log=log)
               for side, eps in sides.items()}
    env = physics(1, None)
    try:
        refs = evaluate_references(physics_env=env, model_env_factory=None, episodes=sides[1] + sides[-1],
                                   hold_steps=task.hold_steps, names=NAMES, side_bin_share=True)
    finally:
        env.close()
    keys = ("left", "ahead", "right", "max_gain", "beyond_side_bin")
    scores = {n: {k: r[k] for k in keys} for n, r in refs.items()}
    scores["posture_optimum"] = posture_optimum_summary(optimum.values())
    row = {"hold_steps": task.hold_steps, "target_speed": task.target_speed, "sweep_deg": task.sweep_deg,
           "physics": scores}
    for name in NAMES:
        log(f"{name}: Ahead {scores[name]['ahead']:.1f} %, max gain {scores[name]['max_gain']:.2f}, "
            f"beyond 45 deg {scores[name]['beyond_side_bin']:.1f} %")
    return {"task": {"calibration": task.calibration, "moving_path": task.moving_path,
                     "hold_steps": task.hold_steps, "target_speed": task.target_speed, "sweep_deg": task.sweep_deg},
            "episodes": {"per_side": episodes, "seed": seed, "yaw_deg": yaw_deg},
            "posture_optimum": {"left": optimum[1], "right": optimum[-1]},
            "row": row, "criteria": path_criteria(row)}
