"""Fidelity of the posture-transition model: full physics vs composed measured steps.

QDSEGA learns on a *model* of the robot (:class:`envs.transition_model.PostureTransitionModel`):
every step ``src -> dst`` is measured once, from a canonical settle at ``src``, and
trajectories are made by composing those body-frame deltas (:func:`envs.frames.compose`).
The real robot carries history from step to step (foot contacts, slip, body sway), so
the two drift apart. This recipe measures how far.

For each posture sequence ``p_1 .. p_N`` (the start posture ``p_0`` is all zeros):

- **physics**: one :class:`envs.robot.LeggedRobot`, ``reset(p_0)`` once at pose (0, 0, 0),
  then ``step_posture(p_i)`` for every posture, no resets in between;
- **model**: start at the physics robot's settled pose, compose the measured deltas of
  ``(p_0, p_1), (p_1, p_2), ...``.

Reported per sequence:

- ``centre_distance_m``: straight-line distance of the body centre, start -> end (physics);
- ``head_path_m``: path length of the head (``RobotConfig.head_offset`` ahead of the centre),
  the sum of its per-step displacements (physics); the denominator for turning on the spot,
  where the centre barely moves;
- ``position_error_m``: distance between the final centre positions, physics vs model, and
  ``position_error_pct_of_centre_distance`` / ``position_error_pct_of_head_path`` (both
  denominators); ``headline_denominator`` names the one ``position_error_pct`` uses:
  ``centre_distance`` for the forward gait, ``head_path`` for the turning gaits and for the
  random walks (a random walk's straight-line distance can be near zero);
- ``heading_physics_deg`` / ``heading_model_deg``: total yaw turned (unwrapped: the sum of
  the wrapped per-step yaw changes) and ``heading_error_deg`` = ``|physics - model|``;
- ``step_delta_rmse``: RMS over steps of (physics step delta - model delta), in the body
  frame of the step's start, (m, m, deg): how much history changes a single step;
- ``belly_steps_physics`` / ``stuck_steps_model``: steps with belly contact (physics) and
  steps the model flags stuck.

The targets, for the canonical gaits: ``position_error_pct <= 10`` and ``heading_error_deg <= 10``.

``--trade-off`` repeats the canonical-gait check for a few RobotConfig variants and also
reports the physics speed (ms per env step) and whether the robot still meets its walking
requirements (forward gait >= 1 body length with ``|heading| < 15`` deg, each turn >= 90 deg
the right way, no belly contact), to compare the defaults with nearby settings: speed vs
fidelity margin. ``physics_cpu_ms_per_step`` (process CPU time) is the steadier speed figure
on a loaded machine; the wall-clock one is reported too.

    python recipes/fidelity.py --json /tmp/fid.json
    python recipes/fidelity.py --trade-off --variants "default;substeps=30;substeps=45;global_cfm=8e-3"
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from envs.frames import compose
from envs.gaits import gait_sequence
from envs.posture import NUM_LEGS
from envs.robot import LeggedRobot, RobotConfig

__all__ = [
    "Args", "CANONICAL_GAITS", "DEFAULT_VARIANTS", "POSITION_TARGET_PCT", "HEADING_TARGET_DEG",
    "default_denominator", "sequence_metrics", "physics_rollout", "model_rollout", "measure_fidelity",
    "random_walks", "fidelity_report", "walking_requirements", "parse_variants", "trade_off", "main",
]

CANONICAL_GAITS = ("forward", "turn_left", "turn_right")
POSITION_TARGET_PCT = 10.0
"""Target: final position error <= this % of the distance travelled (headline denominator)."""
HEADING_TARGET_DEG = 10.0
"""Target: heading error <= this many degrees."""
RANDOM_POPULATION = 50
DEFAULT_VARIANTS = "default;substeps=30;substeps=45;global_cfm=8e-3;solver_iterations=30"
"""Default ``--variants`` of ``--trade-off`` (5 variants, ~15 s each)."""


@dataclass
class Args:
    steps: int = 100
    """Steps per sequence (each canonical gait and each random walk)."""
    random_walks: int = 5
    """Random walks over a random 50-individual population (0 = none)."""
    seed: int = 0
    """Seed of the random population and of the walks (torch.Generator)."""
    workers: int = 1
    """Processes that measure the model's transitions (1 = in this process)."""
    json: str | None = None
    """Write the report as JSON to this path."""
    cache_dir: str | None = None
    """Persist the model's measured transitions here (optional)."""
    trade_off: bool = False
    """Instead of the fidelity report: speed vs canonical-gait fidelity for a few RobotConfig variants."""
    variants: str = DEFAULT_VARIANTS
    """Trade-off variants: ``;``-separated, each ``default`` or ``field=value[,field=value]`` over
    RobotConfig(); setting ``substeps`` alone also sets ``min_substeps`` to it (fixed-length steps)."""


def _field_docs(cls) -> dict[str, str]:
    """The docstring under each field of a dataclass (what tyro shows as ``--help``)."""
    import ast
    import inspect

    try:
        body = ast.parse(inspect.getsource(cls)).body[0].body
    except (OSError, TypeError):  # pragma: no cover - no source available
        return {}
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def parse_args(argv=None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    docs = _field_docs(Args)
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        text = docs.get(f.name, "").replace("%", "%%") + f" (default: {default})"
        if f.type in ("bool", bool):
            parser.add_argument(flag, action="store_true", default=default, help=text)
        elif f.type in ("int", int):
            parser.add_argument(flag, type=int, default=default, help=text)
        else:
            parser.add_argument(flag, type=str, default=default, help=text)
    ns = parser.parse_args(argv)
    args = Args(**vars(ns))
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    if args.random_walks < 0:
        parser.error(f"--random-walks must be >= 0, got {args.random_walks}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    return args


# =============================================================================== metrics
def default_denominator(name: str) -> str:
    """The headline denominator of a sequence: ``centre_distance`` for forward walking, ``head_path``
    for turning on the spot (the centre barely moves) and for anything else (random walks)."""
    if name.startswith("forward"):
        return "centre_distance"
    return "head_path"


def _as_poses(poses) -> np.ndarray:
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise ValueError(f"poses must have shape [N + 1, 3] (x, y, yaw), got {arr.shape}")
    return arr


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def _relative_np(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    c, s = np.cos(p0[..., 2]), np.sin(p0[..., 2])
    dx, dy = p1[..., 0] - p0[..., 0], p1[..., 1] - p0[..., 1]
    return np.stack((c * dx + s * dy, -s * dx + c * dy, _wrap(p1[..., 2] - p0[..., 2])), axis=-1)


def sequence_metrics(physics_poses, model_poses, *, head_offset: float, denominator: str = "centre_distance",
                     model_deltas=None) -> dict:
    """The fidelity gap of one sequence from its pose trajectories (no physics).

    ``physics_poses`` and ``model_poses``: ``[N + 1, 3]`` world poses (x, y, yaw), row 0 the start
    (the same pose for both). ``denominator``: ``centre_distance`` or ``head_path``, the one
    ``position_error_pct`` uses. ``model_deltas`` (``[N, 3]``, optional): the model's body-frame
    deltas, for ``step_delta_rmse``; by default they are recovered from ``model_poses``.
    """
    if denominator not in ("centre_distance", "head_path"):
        raise ValueError(f"denominator must be 'centre_distance' or 'head_path', got {denominator!r}")
    phys, model = _as_poses(physics_poses), _as_poses(model_poses)
    if phys.shape != model.shape:
        raise ValueError(f"physics and model trajectories differ in shape: {phys.shape} vs {model.shape}")
    steps = phys.shape[0] - 1
    centre_distance = float(np.hypot(*(phys[-1, :2] - phys[0, :2])))
    head = phys[:, :2] + head_offset * np.stack((np.cos(phys[:, 2]), np.sin(phys[:, 2])), axis=-1)
    head_path = float(np.hypot(*np.diff(head, axis=0).T).sum()) if steps else 0.0
    heading_phys = float(_wrap(np.diff(phys[:, 2])).sum())
    heading_model = float(_wrap(np.diff(model[:, 2])).sum())
    position_error = float(np.hypot(*(phys[-1, :2] - model[-1, :2])))

    def pct(den: float) -> float:
        if den > 0:
            return 100.0 * position_error / den
        return 0.0 if position_error == 0 else math.inf

    pct_centre, pct_head = pct(centre_distance), pct(head_path)
    headline = pct_centre if denominator == "centre_distance" else pct_head
    heading_error = abs(math.degrees(heading_phys - heading_model))

    if steps:
        phys_deltas = _relative_np(phys[:-1], phys[1:])
        md = _relative_np(model[:-1], model[1:]) if model_deltas is None else np.asarray(model_deltas, np.float64)
        diff = phys_deltas - md
        diff[:, 2] = np.degrees(_wrap(diff[:, 2]))
        rmse = np.sqrt((diff**2).mean(axis=0)).tolist()
    else:
        rmse = [0.0, 0.0, 0.0]
    return {
        "steps": steps,
        "physics_final_pose": phys[-1].tolist(),
        "model_final_pose": model[-1].tolist(),
        "centre_distance_m": centre_distance,
        "head_path_m": head_path,
        "forward_m": float(_relative_np(phys[0], phys[-1])[0]),
        "position_error_m": position_error,
        "position_error_pct_of_centre_distance": pct_centre,
        "position_error_pct_of_head_path": pct_head,
        "headline_denominator": denominator,
        "position_error_pct": headline,
        "heading_physics_deg": math.degrees(heading_phys),
        "heading_model_deg": math.degrees(heading_model),
        "heading_error_deg": heading_error,
        "step_delta_rmse": {"dx_m": rmse[0], "dy_m": rmse[1], "dyaw_deg": rmse[2]},
        "targets_met": bool(headline <= POSITION_TARGET_PCT and heading_error <= HEADING_TARGET_DEG),
    }


# =============================================================================== rollouts
def _check_sequence(seq) -> torch.Tensor:
    seq = torch.as_tensor(seq, dtype=torch.int64)
    if seq.ndim != 2 or seq.shape[1] != NUM_LEGS or seq.shape[0] < 1:
        raise ValueError(f"a posture sequence must have shape [steps, {NUM_LEGS}], got {tuple(seq.shape)}")
    return seq


def physics_rollout(robot: LeggedRobot, sequence, start) -> dict:
    """Reset ``robot`` once at ``start`` and step through ``sequence`` without resets.

    Returns ``poses`` ``[N + 1, 3]`` (row 0 the settled start), ``belly`` ``[N]`` bool and
    ``step_seconds`` / ``step_cpu_seconds`` (the ``step_posture`` calls only).
    """
    robot.reset(np.asarray(start, dtype=np.int64))
    poses = [robot.pose()]
    belly = []
    wall = cpu = 0.0
    for genes in _check_sequence(sequence).numpy():
        w0, c0 = time.perf_counter(), time.process_time()
        info = robot.step_posture(genes)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        poses.append(info.pose_after)
        belly.append(bool(info.belly_contact or info.fallen))
    return {"poses": np.asarray(poses, dtype=np.float64), "belly": np.asarray(belly, dtype=bool),
            "step_seconds": wall, "step_cpu_seconds": cpu}


def model_rollout(model, sequence, start, start_pose) -> dict:
    """Compose the model's deltas of ``(start, s_0), (s_0, s_1), ...`` from ``start_pose``.

    Returns ``poses`` ``[N + 1, 3]`` (float64), ``deltas`` ``[N, 3]`` and ``stuck`` ``[N]`` bool.
    """
    seq = _check_sequence(sequence)
    start = torch.as_tensor(np.asarray(start), dtype=torch.int64).reshape(1, NUM_LEGS)
    src = torch.cat([start, seq[:-1]], dim=0)
    out = model(src, seq)
    deltas = out["delta"].to(torch.float64)
    pose = torch.as_tensor(start_pose, dtype=torch.float64)
    poses = [pose]
    for d in deltas:
        pose = compose(pose, d)
        poses.append(pose)
    return {"poses": torch.stack(poses).numpy(), "deltas": deltas.numpy(), "stuck": out["stuck"].numpy().astype(bool)}


def measure_fidelity(sequences: Mapping[str, torch.Tensor], config: RobotConfig | None = None, *,
                     denominators: Mapping[str, str] | None = None, start=None, model=None, workers: int = 1,
                     cache_dir: str | None = None, robot: LeggedRobot | None = None) -> dict:
    """Roll every sequence through full physics and through the transition model; the gap per sequence.

    Args:
        sequences: name -> ``[steps, 12]`` postures (the start posture is not part of them).
        config: the robot (default ``RobotConfig()``); ignored for the model when ``model`` is given.
        denominators: name -> ``centre_distance`` / ``head_path`` for the headline percentage
            (default :func:`default_denominator`).
        start: the start posture (default all zeros).
        model: a :class:`PostureTransitionModel` to use (default: a new one with ``workers`` and
            ``cache_dir``, closed afterwards).
        robot: a LeggedRobot to reuse for the physics (default: a new one, closed afterwards).

    Returns name -> :func:`sequence_metrics` plus ``physics_ms_per_step``,
    ``physics_cpu_ms_per_step``, ``belly_steps_physics`` and ``stuck_steps_model``.
    """
    from envs.transition_model import PostureTransitionModel

    config = config or RobotConfig()
    start = np.zeros(NUM_LEGS, dtype=np.int64) if start is None else np.asarray(start, dtype=np.int64)
    denominators = dict(denominators or {})
    own_model = model is None
    own_robot = robot is None
    if own_model:
        model = PostureTransitionModel(config, workers=workers, cache_dir=cache_dir)
    if own_robot:
        robot = LeggedRobot(config)
    results = {}
    try:
        seqs = {name: _check_sequence(seq) for name, seq in sequences.items()}
        # measure every pair the sequences need in one call (one settle per source, pooled with workers)
        if seqs:
            start_t = torch.as_tensor(start).reshape(1, NUM_LEGS)
            src = torch.cat([torch.cat([start_t, s[:-1]]) for s in seqs.values()])
            dst = torch.cat(list(seqs.values()))
            model.prefetch(src, dst)
            model.flush()
        for name, seq in seqs.items():
            phys = physics_rollout(robot, seq, start)
            mod = model_rollout(model, seq, start, phys["poses"][0])
            m = sequence_metrics(phys["poses"], mod["poses"], head_offset=config.head_offset,
                                 denominator=denominators.get(name, default_denominator(name)),
                                 model_deltas=mod["deltas"])
            n = len(seq)
            m.update(physics_ms_per_step=1e3 * phys["step_seconds"] / n,
                     physics_cpu_ms_per_step=1e3 * phys["step_cpu_seconds"] / n,
                     belly_steps_physics=int(phys["belly"].sum()), stuck_steps_model=int(mod["stuck"].sum()))
            results[name] = m
    finally:
        if own_robot:
            robot.close()
        if own_model:
            model.close()
    return results


# =============================================================================== the report
def random_walks(count: int, steps: int, seed: int = 0, population: int = RANDOM_POPULATION) -> dict[str, torch.Tensor]:
    """``count`` walks of ``steps`` postures, each picking uniformly random individuals of one random
    ``population``-individual population (``random_population`` with a seeded generator)."""
    from qdsega_torch.operators import random_population

    gen = torch.Generator().manual_seed(seed)
    pop = random_population((), population, generator=gen)  # [population, 12]
    return {f"random_walk_{i}": pop[torch.randint(0, pop.shape[0], (steps,), generator=gen)] for i in range(count)}


def canonical_sequences(steps: int) -> dict[str, torch.Tensor]:
    return {name: gait_sequence(name, steps) for name in CANONICAL_GAITS}


def fidelity_report(steps: int = 100, walks: int = 5, seed: int = 0, config: RobotConfig | None = None, *,
                    workers: int = 1, cache_dir: str | None = None) -> dict:
    """The full report written by ``--json``."""
    config = config or RobotConfig()
    gaits = canonical_sequences(steps)
    rw = random_walks(walks, steps, seed)
    res = measure_fidelity({**gaits, **rw}, config, workers=workers, cache_dir=cache_dir)
    walk_list = [dict(name=name, **res[name]) for name in rw]
    report = {name: res[name] for name in CANONICAL_GAITS}
    report["random_walks"] = {
        "count": walks,
        "steps": steps,
        "population": RANDOM_POPULATION,
        "seed": seed,
        "headline_denominator": "head_path",
        "mean_position_error_pct": float(np.mean([w["position_error_pct"] for w in walk_list])) if walk_list else None,
        "mean_position_error_pct_of_centre_distance":
            float(np.mean([w["position_error_pct_of_centre_distance"] for w in walk_list])) if walk_list else None,
        "mean_position_error_m": float(np.mean([w["position_error_m"] for w in walk_list])) if walk_list else None,
        "mean_heading_error_deg": float(np.mean([w["heading_error_deg"] for w in walk_list])) if walk_list else None,
        "walks": walk_list,
    }
    report["targets"] = {"position_error_pct_max": POSITION_TARGET_PCT, "heading_error_deg_max": HEADING_TARGET_DEG,
                         "applies_to": list(CANONICAL_GAITS)}
    report["targets_met"] = all(report[g]["targets_met"] for g in CANONICAL_GAITS)
    report["robot_config"] = config.to_dict()
    report["digest"] = config.digest()
    return report


def _fmt_row(name: str, m: dict, targeted: bool = True) -> str:
    den = "centre" if m["headline_denominator"] == "centre_distance" else "head"
    ok = ("yes" if m["targets_met"] else "no") if targeted else "-"
    return (f"{name:<12} {m['centre_distance_m']:>7.3f} {m['head_path_m']:>7.3f} {m['position_error_m']:>7.3f} "
            f"{m['position_error_pct_of_centre_distance']:>7.1f}% {m['position_error_pct_of_head_path']:>6.1f}% "
            f"{den:>6} {m['heading_physics_deg']:>+8.1f} {m['heading_model_deg']:>+8.1f} {m['heading_error_deg']:>6.1f} "
            f"{m['belly_steps_physics']:>5d} {m['stuck_steps_model']:>5d} {ok:>4}")


def format_report(report: dict) -> str:
    head = (f"{'sequence':<12} {'centre':>7} {'headpth':>7} {'pos err':>7} {'%centre':>8} {'%head':>7} {'denom':>6} "
            f"{'yaw phys':>8} {'yaw mdl':>8} {'yaw er':>6} {'belly':>5} {'stuck':>5} {'ok':>4}")
    lines = ["distances in m, angles in deg; pos err as % of the centre's straight-line distance and of the head's path;",
             "denom = the headline one; belly = physics steps with belly contact, stuck = model steps flagged stuck;",
             f"ok = headline err <= {POSITION_TARGET_PCT:g}% and yaw err <= {HEADING_TARGET_DEG:g} deg (canonical gaits only)",
             head, "-" * len(head)]
    for g in CANONICAL_GAITS:
        lines.append(_fmt_row(g, report[g]))
    rw = report["random_walks"]
    for w in rw["walks"]:
        lines.append(_fmt_row(w["name"].replace("random_walk_", "walk "), w, targeted=False))
    if rw["walks"]:
        lines.append(f"random walks: mean position error {rw['mean_position_error_pct']:.1f}% of head path "
                     f"({rw['mean_position_error_pct_of_centre_distance']:.1f}% of centre distance, "
                     f"{rw['mean_position_error_m']:.3f} m), mean heading error {rw['mean_heading_error_deg']:.1f} deg")
    lines.append(f"canonical-gait targets met: {report['targets_met']}")
    return "\n".join(lines)


# =============================================================================== trade-off
def walking_requirements(gaits: Mapping[str, dict], config: RobotConfig) -> dict:
    """Does the robot still walk? Forward gait >= 1 body length forward with ``|heading| < 15`` deg,
    each turning gait >= 90 deg the right way, no belly contact in any canonical gait (physics)."""
    fwd, left, right = gaits["forward"], gaits["turn_left"], gaits["turn_right"]
    checks = {
        "forward_ge_body_length": fwd["forward_m"] >= config.body_length,
        "forward_heading_lt_15deg": abs(fwd["heading_physics_deg"]) < 15.0,
        "turn_left_ge_90deg": left["heading_physics_deg"] >= 90.0,
        "turn_right_ge_90deg": right["heading_physics_deg"] <= -90.0,
        "no_belly_contact": all(gaits[g]["belly_steps_physics"] == 0 for g in CANONICAL_GAITS),
    }
    checks = {k: bool(v) for k, v in checks.items()}
    checks["all"] = all(checks.values())
    return checks


def parse_variants(spec: str, base: RobotConfig | None = None) -> list[tuple[str, RobotConfig]]:
    """``"default;substeps=30;global_cfm=8e-3,solver_iterations=30"`` -> [(label, RobotConfig), ...]."""
    base = base or RobotConfig()
    types = {f.name: f.type for f in dataclasses.fields(RobotConfig)}
    out = []
    for item in (s.strip() for s in spec.split(";")):
        if not item:
            continue
        if item == "default":
            out.append(("default", base))
            continue
        changes = {}
        for kv in item.split(","):
            key, sep, value = kv.partition("=")
            key = key.strip()
            if not sep or key not in types:
                raise ValueError(f"bad variant {kv!r}: expected field=value with a RobotConfig field")
            typ = types[key]
            changes[key] = int(value) if typ in ("int", int) else float(value)
        if "substeps" in changes and "min_substeps" not in changes:
            changes["min_substeps"] = changes["substeps"]
        cfg = dataclasses.replace(base, **changes)
        cfg.validate()
        out.append((item, cfg))
    if not out:
        raise ValueError("no variants given")
    return out


def trade_off(variants: list[tuple[str, RobotConfig]], steps: int = 100, *, workers: int = 1,
              cache_dir: str | None = None, log=None) -> list[dict]:
    """For each variant: physics speed, canonical-gait fidelity and the walking requirements."""
    rows = []
    for label, cfg in variants:
        t0 = time.perf_counter()
        gaits = measure_fidelity(canonical_sequences(steps), cfg, workers=workers, cache_dir=cache_dir)
        n = steps * len(CANONICAL_GAITS)
        row = {
            "variant": label,
            "is_default": cfg == RobotConfig(),
            "digest": cfg.digest(),
            "changes": {k: v for k, v in cfg.to_dict().items() if v != getattr(RobotConfig(), k)},
            "physics_ms_per_step": sum(g["physics_ms_per_step"] for g in gaits.values()) * steps / n,
            "physics_cpu_ms_per_step": sum(g["physics_cpu_ms_per_step"] for g in gaits.values()) * steps / n,
            "fidelity": {g: {k: gaits[g][k] for k in ("position_error_pct", "headline_denominator", "position_error_m",
                                                      "heading_physics_deg", "heading_model_deg", "heading_error_deg",
                                                      "forward_m", "belly_steps_physics")} for g in CANONICAL_GAITS},
            "fidelity_met": all(gaits[g]["targets_met"] for g in CANONICAL_GAITS),
            "walking": walking_requirements(gaits, cfg),
            "seconds": time.perf_counter() - t0,
        }
        rows.append(row)
        if log:
            log(f"  {label}: {row['seconds']:.1f} s")
    return rows


def format_trade_off(rows: list[dict]) -> str:
    head = (f"{'variant':<34} {'ms/step':>7} {'cpu ms':>6} {'fwd m':>6} {'fwd err':>7} {'fwd yaw':>7} {'L deg':>6} "
            f"{'L err':>6} {'R deg':>6} {'R err':>6} {'max yaw er':>10} {'fidelity':>8} {'walks':>5}")
    lines = ["(ms/step, cpu ms: physics wall / CPU ms per env step; fwd/L/R err: position error % (fwd: of centre distance, turns: "
             "of head path); yaw in deg)", head, "-" * len(head)]
    for r in rows:
        f = r["fidelity"]
        fw, le, ri = f["forward"], f["turn_left"], f["turn_right"]
        label = r["variant"] + (" (*)" if r["is_default"] else "")
        lines.append(
            f"{label:<34} {r['physics_ms_per_step']:>7.2f} {r['physics_cpu_ms_per_step']:>6.2f} {fw['forward_m']:>6.3f} "
            f"{fw['position_error_pct']:>6.1f}% {fw['heading_physics_deg']:>+7.1f} {le['heading_physics_deg']:>+6.1f} "
            f"{le['position_error_pct']:>5.1f}% {ri['heading_physics_deg']:>+6.1f} {ri['position_error_pct']:>5.1f}% "
            f"{max(g['heading_error_deg'] for g in f.values()):>10.1f} {'yes' if r['fidelity_met'] else 'no':>8} "
            f"{'yes' if r['walking']['all'] else 'no':>5}")
        failed = [k for k, v in r["walking"].items() if k != "all" and not v]
        if failed:
            lines.append(f"{'':<34}   walking fails: {', '.join(failed)}")
    lines.append("(*) = current RobotConfig() defaults; walks = forward >= 1 body length with |yaw| < 15 deg, "
                 "each turn >= 90 deg, no belly contact")
    return "\n".join(lines)


# =============================================================================== main
def main(argv=None) -> dict:
    args = parse_args(argv)
    if args.trade_off:
        variants = parse_variants(args.variants)
        print(f"trade-off: {len(variants)} variants x {len(CANONICAL_GAITS)} gaits x {args.steps} steps",
              file=sys.stderr)
        rows = trade_off(variants, args.steps, workers=args.workers, cache_dir=args.cache_dir,
                         log=lambda s: print(s, file=sys.stderr))
        print(format_trade_off(rows))
        out = {"steps": args.steps, "variants": rows, "robot_config": RobotConfig().to_dict()}
    else:
        out = fidelity_report(args.steps, args.random_walks, args.seed, workers=args.workers,
                              cache_dir=args.cache_dir)
        print(format_report(out))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}", file=sys.stderr)
    return out


if __name__ == "__main__":
    main()
