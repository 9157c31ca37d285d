"""Choosing the moving target's path by what the reference controllers score on it, in full physics [ours].

The paper gives neither the moving target's path, speed nor start. Tables 1-2 only mean something on
a path where not following scores low, so a path is chosen by three reference controllers
(:mod:`qdsega_torch.evaluation.references`) in full physics::

    every candidate (speed, sweep, hold) --stationary, straight, oracle in PyBullet--> Ahead %, max gain
    feasible:  stationary <= MAX_IDLE_AHEAD and straight <= MAX_IDLE_AHEAD and oracle >= MIN_ORACLE_AHEAD
    chosen:    the feasible candidate with the largest oracle max gain (ties: the first in the grid)

so the learned controllers' "Ahead" has room between what not following and what following score,
and their max gain has the largest range a candidate path allows.

:func:`score_candidate_paths` runs that choice (``recipes/calibrate_target.py --paths``);
:func:`reference_scores`, what the references score on one named path (``--references``).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence

from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel
from envs.task import TaskConfig
from envs.transitions.quasi_static import QuasiStaticModel

from .measures import Episode
from .references import evaluate_references

__all__ = ["MAX_IDLE_AHEAD", "MIN_ORACLE_AHEAD", "SPEEDS", "SWEEPS", "HOLDS", "path_grid", "score_paths",
           "choose_path",
           "score_candidate_paths", "reference_scores"]

MAX_IDLE_AHEAD = 35.0
"""Standing still and walking straight score at most this Ahead % on the chosen path."""
MIN_ORACLE_AHEAD = 80.0
"""The bearing-following oracle scores at least this Ahead % on the chosen path."""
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
                                       episodes=list(episodes), hold_steps=task.hold_steps, names=NAMES)
        finally:
            env.close()
        row = {"hold_steps": task.hold_steps, "target_speed": task.target_speed, "sweep_deg": task.sweep_deg,
               "physics": {n: {"ahead": r["ahead"], "max_gain": r["max_gain"]} for n, r in refs.items()},
               "model": {n: {"ahead": r["model"]["ahead"], "max_gain": r["model"]["max_gain"]} for n, r in refs.items()}}
        row["feasible"] = feasible(row)
        rows.append(row)
        p = row["physics"]
        log(f"[{i + 1}/{len(tasks)}] speed {task.target_speed}, sweep {task.sweep_deg:g}, hold {task.hold_steps}: "
            f"stationary {p['stationary']['ahead']:.1f} %, straight {p['straight']['ahead']:.1f} %, "
            f"oracle {p['oracle']['ahead']:.1f} % (max gain {p['oracle']['max_gain']:.2f})")
    return rows


def feasible(row: dict) -> bool:
    """Whether a scored candidate meets the criteria of the module docstring (physics)."""
    p = row["physics"]
    return (p["stationary"]["ahead"] <= MAX_IDLE_AHEAD and p["straight"]["ahead"] <= MAX_IDLE_AHEAD
            and p["oracle"]["ahead"] >= MIN_ORACLE_AHEAD)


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
                                        hold_steps=task.hold_steps)
    finally:
        if env is not None:
            env.close()
        model.close()
    keys = ("left", "ahead", "right", "max_gain", "max_gain_min", "max_gain_max")
    out = {}
    for name, s in summaries.items():
        out[name] = {"model": {k: s["model"][k] for k in keys}}
        if physics:
            out[name]["physics"] = {k: s[k] for k in keys}
    return {"path": path, "task": {k: getattr(task, k) for k in ("hold_steps", "target_speed", "sweep_deg")},
            "episodes": episodes, "references": out}
