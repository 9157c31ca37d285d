"""Comparing a transition model with full physics: rollouts, per-sequence gaps, per-pair agreement.

A transition model (:class:`~envs.transitions.measured_model.PostureTransitionModel`, measured in
physics, or :class:`~envs.transitions.quasi_static.QuasiStaticModel`, from geometry) predicts one step
``src -> dst`` as a body-frame delta; a trajectory on the model composes those deltas
(:func:`envs.frames.compose`). Full physics carries history from step to step. The functions
here measure the gap; ``recipes/fidelity.py`` and ``recipes/calibrate_quasi_static.py`` report it.

- :func:`physics_rollout` / :func:`model_rollout`: one posture sequence, in physics (one reset,
  no resets in between) and on a model (composed deltas); ``[N + 1, 3]`` world poses each.
- :func:`sequence_metrics`: the gap of one sequence from the two pose trajectories.
- :func:`pair_agreement`: per-pair agreement of two models' tables (correlation of dx, dy,
  dyaw and agreement of the stuck flag), e.g. the quasi-static model over the measured pairs.
- :func:`gait_walks` / :func:`format_gait_walks`: the named gaits walked on several models (and
  optionally in full physics), forward distance and heading after ``steps`` steps: the quick
  side-by-side of the models (``recipes/fidelity.py --gaits``).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
import torch
from tensordict import TensorDict

from ..frames import compose, point_ahead, relative, wrap_angle
from ..posture import NUM_LEGS
from ..robot import LeggedRobot
from .protocol import TransitionModel

if TYPE_CHECKING:
    from .measured_model import PostureTransitionModel

__all__ = [
    "POSITION_TARGET_PCT", "HEADING_TARGET_DEG", "default_denominator", "sequence_metrics", "check_sequence",
    "physics_rollout", "model_rollout", "composed_poses", "pair_agreement", "cached_pairs", "WALKED_GAITS", "walk_summary",
    "gait_walks", "format_gait_walks",
]

POSITION_TARGET_PCT = 10.0
"""Target: final position error <= this % of the distance travelled (headline denominator)."""
HEADING_TARGET_DEG = 10.0
"""Target: heading error <= this many degrees."""


def default_denominator(name: str) -> str:
    """The headline denominator of a sequence: ``centre_distance`` for straight walking (``forward``,
    ``wave3``, ``fastest``), ``head_path`` for turning on the spot (the centre barely moves) and for
    anything else (random walks)."""
    if name.startswith("forward") or name in ("wave3", "fastest"):
        return "centre_distance"
    return "head_path"


def _as_poses(poses) -> torch.Tensor:
    arr = torch.as_tensor(np.asarray(poses, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise ValueError(f"poses must have shape [N + 1, 3] (x, y, yaw), got {tuple(arr.shape)}")
    return arr


def sequence_metrics(physics_poses, model_poses, *, head_offset: float, denominator: str = "centre_distance",
                     model_deltas=None) -> dict:
    """The fidelity gap of one sequence from its pose trajectories (no physics).

    ``physics_poses`` and ``model_poses``: ``[N + 1, 3]`` world poses (x, y, yaw), row 0 the start
    (the same pose for both). ``denominator``: ``centre_distance`` or ``head_path``, the one
    ``position_error_pct`` uses. ``model_deltas`` (``[N, 3]``, optional): the model's body-frame
    deltas, for ``step_delta_rmse``; by default they are recovered from ``model_poses``.

    Returns floats: ``centre_distance_m`` (start -> end, physics), ``head_path_m`` (sum of the head's
    per-step displacements, physics), ``forward_m`` (physics, along the start heading),
    ``position_error_m`` and its percentages of both denominators, ``heading_physics_deg`` /
    ``heading_model_deg`` (unwrapped: the sum of the wrapped per-step yaw changes),
    ``heading_error_deg``, ``step_delta_rmse`` (m, m, deg) and ``targets_met``.
    """
    if denominator not in ("centre_distance", "head_path"):
        raise ValueError(f"denominator must be 'centre_distance' or 'head_path', got {denominator!r}")
    phys, model = _as_poses(physics_poses), _as_poses(model_poses)
    if phys.shape != model.shape:
        raise ValueError(f"physics and model trajectories differ in shape: {tuple(phys.shape)} vs {tuple(model.shape)}")
    steps = phys.shape[0] - 1
    centre_distance = float(torch.linalg.vector_norm(phys[-1, :2] - phys[0, :2]))
    head = point_ahead(phys, head_offset)
    head_path = float(torch.linalg.vector_norm(head.diff(dim=0), dim=-1).sum()) if steps else 0.0
    heading_phys = float(wrap_angle(phys[:, 2].diff()).sum())
    heading_model = float(wrap_angle(model[:, 2].diff()).sum())
    position_error = float(torch.linalg.vector_norm(phys[-1, :2] - model[-1, :2]))

    def pct(den: float) -> float:
        if den > 0:
            return 100.0 * position_error / den
        return 0.0 if position_error == 0 else math.inf

    pct_centre, pct_head = pct(centre_distance), pct(head_path)
    headline = pct_centre if denominator == "centre_distance" else pct_head
    heading_error = abs(math.degrees(heading_phys - heading_model))
    if steps:
        phys_deltas = relative(phys[:-1], phys[1:])
        md = relative(model[:-1], model[1:]) if model_deltas is None else torch.as_tensor(
            np.asarray(model_deltas, dtype=np.float64))
        diff = phys_deltas - md
        diff[:, 2] = torch.rad2deg(wrap_angle(diff[:, 2]))
        rmse = diff.square().mean(0).sqrt().tolist()
    else:
        rmse = [0.0, 0.0, 0.0]
    return {
        "steps": steps,
        "physics_final_pose": phys[-1].tolist(),
        "model_final_pose": model[-1].tolist(),
        "centre_distance_m": centre_distance,
        "head_path_m": head_path,
        "forward_m": float(relative(phys[0], phys[-1])[0]),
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
def check_sequence(seq) -> torch.Tensor:
    """A posture sequence as ``[steps, 12]`` int64 (raises a ValueError naming the shape)."""
    seq = torch.as_tensor(seq, dtype=torch.int64)
    if seq.ndim != 2 or seq.shape[1] != NUM_LEGS or seq.shape[0] < 1:
        raise ValueError(f"a posture sequence must have shape [steps, {NUM_LEGS}], got {tuple(seq.shape)}")
    return seq


def physics_rollout(robot: LeggedRobot, sequence, start, *, pose=(0.0, 0.0, 0.0)) -> dict:
    """Reset ``robot`` once at ``start`` (at world ``pose``, x y yaw) and step through ``sequence`` without resets.

    Returns ``poses`` ``[N + 1, 3]`` float64 numpy (row 0 the settled start), ``belly`` ``[N]`` bool
    (belly contact or fallen after the step) and ``step_seconds`` / ``step_cpu_seconds`` (the
    ``step_posture`` calls only).
    """
    robot.reset(np.asarray(start, dtype=np.int64), pose=tuple(float(v) for v in pose))
    poses = [robot.pose()]
    belly = []
    wall = cpu = 0.0
    for genes in check_sequence(sequence).numpy():
        w0, c0 = time.perf_counter(), time.process_time()
        info = robot.step_posture(genes)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        poses.append(info.pose_after)
        belly.append(bool(info.belly_contact or info.fallen))
    return {"poses": np.asarray(poses, dtype=np.float64), "belly": np.asarray(belly, dtype=bool),
            "step_seconds": wall, "step_cpu_seconds": cpu}


def model_rollout(model: TransitionModel, sequence, start, start_pose) -> dict:
    """Compose ``model``'s deltas of ``(start, s_0), (s_0, s_1), ...`` from ``start_pose``.

    Returns ``poses`` ``[N + 1, 3]``, ``deltas`` ``[N, 3]`` (float64 numpy) and ``stuck`` ``[N]`` bool.
    """
    seq = check_sequence(sequence)
    start = torch.as_tensor(np.asarray(start), dtype=torch.int64).reshape(1, NUM_LEGS)
    out = model(torch.cat([start, seq[:-1]], dim=0), seq)
    deltas = out["delta"].to(torch.float64)
    return {"poses": composed_poses(deltas, start_pose), "deltas": deltas.numpy(),
            "stuck": out["stuck"].numpy().astype(bool)}


def composed_poses(deltas, start_pose) -> np.ndarray:
    """World poses ``[N + 1, 3]`` float64 numpy of body-frame ``deltas`` ``[N, 3]`` composed one after the
    other from ``start_pose`` (row 0)."""
    pose = torch.as_tensor(np.asarray(start_pose, dtype=np.float64))
    poses = [pose]
    for d in torch.as_tensor(np.asarray(deltas, dtype=np.float64)):
        pose = compose(pose, d)
        poses.append(pose)
    return torch.stack(poses).numpy()


# =============================================================================== per-pair agreement
def _pearson(a: torch.Tensor, b: torch.Tensor) -> float | None:
    """Pearson correlation, ``None`` when either side is constant (undefined)."""
    a, b = a - a.mean(), b - b.mean()
    den = float(a.norm() * b.norm())
    return float((a * b).sum()) / den if den > 0 else None


def pair_agreement(reference: TensorDict, candidate: TensorDict) -> dict:
    """How well ``candidate``'s transitions match ``reference``'s on the same pairs.

    Both: TensorDicts ``[N]`` (or any batch, flattened) with ``delta`` ``[..., 3]`` and ``stuck``.
    Returns ``pairs``; ``correlation`` (Pearson, per component ``dx``, ``dy``, ``dyaw``; ``None``
    where a side is constant); ``slope`` (least-squares ``reference ~ slope * candidate`` through 0,
    per component: how much the candidate over- or under-states the motion); ``rmse`` (m, m, deg);
    ``stuck_agreement`` (fraction of pairs with the same stuck flag) and the stuck fraction of each.
    """
    ref, cand = reference["delta"].reshape(-1, 3).double(), candidate["delta"].reshape(-1, 3).double()
    if ref.shape != cand.shape:
        raise ValueError(f"reference and candidate cover different pairs: {tuple(ref.shape)} vs {tuple(cand.shape)}")
    ref_stuck, cand_stuck = reference["stuck"].reshape(-1), candidate["stuck"].reshape(-1)
    n = ref.shape[0]
    names = ("dx", "dy", "dyaw")
    diff = ref - cand
    diff[:, 2] = torch.rad2deg(wrap_angle(diff[:, 2]))
    rmse = diff.square().mean(0).sqrt().tolist() if n else [None] * 3
    slope = {}
    for k, name in enumerate(names):
        den = float(cand[:, k].square().sum())
        slope[name] = float((ref[:, k] * cand[:, k]).sum()) / den if den > 0 else None
    return {
        "pairs": n,
        "correlation": {name: (_pearson(ref[:, k], cand[:, k]) if n > 1 else None) for k, name in enumerate(names)},
        "slope": slope,
        "rmse": {"dx_m": rmse[0], "dy_m": rmse[1], "dyaw_deg": rmse[2]},
        "stuck_agreement": float((ref_stuck == cand_stuck).double().mean()) if n else None,
        "stuck_reference": float(ref_stuck.double().mean()) if n else None,
        "stuck_candidate": float(cand_stuck.double().mean()) if n else None,
    }


def cached_pairs(model: PostureTransitionModel) -> tuple[torch.Tensor, torch.Tensor]:
    """Every pair in a :class:`PostureTransitionModel`'s in-memory cache (with a ``cache_dir``: every
    pair stored there, read on construction): ``(src, dst)`` ``[N, 12]`` int64 genes, in store order
    (:meth:`PostureTransitionModel.cached_pairs`)."""
    return model.cached_pairs()


# =============================================================================== the named gaits on every model
WALKED_GAITS = ("forward", "wave3", "fastest", "spin_left", "spin_right")
"""The gaits :func:`gait_walks` walks by default: the straight ones (canonical, 3-phase wave, fastest)
and the turns on the spot."""


def walk_summary(poses) -> dict:
    """Forward distance (m, along the start heading, from the start position) and heading turned (deg,
    unwrapped: the sum of the wrapped per-step yaw changes) of a pose trajectory ``[N + 1, 3]``."""
    p = _as_poses(poses)
    c, s = math.cos(float(p[0, 2])), math.sin(float(p[0, 2]))
    d = p[-1, :2] - p[0, :2]
    turned = wrap_angle(p[1:, 2] - p[:-1, 2]).sum()
    return {"forward_m": float(c * d[0] + s * d[1]), "heading_deg": math.degrees(float(turned))}


def gait_walks(models: dict, gaits=WALKED_GAITS, steps: int = 100, *, robot: LeggedRobot | None = None) -> dict:
    """``{gait: {model name: walk_summary}}``: every gait of ``gaits`` (names of
    :data:`envs.gaits.GAITS`) walked ``steps`` steps from the all-zero posture on each model of
    ``models`` (name -> :class:`TransitionModel`, composed from the origin) and, with ``robot``, in full
    physics (one reset per gait, under ``"full physics"``)."""
    from ..gaits import gait_sequence

    start = np.zeros(NUM_LEGS, dtype=np.int64)
    out = {}
    for gait in gaits:
        seq = gait_sequence(gait, steps)
        row = {name: walk_summary(model_rollout(model, seq, start, np.zeros(3))["poses"])
               for name, model in models.items()}
        if robot is not None:
            row["full physics"] = walk_summary(physics_rollout(robot, seq, start)["poses"])
        out[gait] = row
    return out


def format_gait_walks(table: dict, steps: int = 100) -> str:
    """:func:`gait_walks`'s table as Markdown: per gait and model, forward distance and heading."""
    names = list(next(iter(table.values())))
    lines = [f"| gait ({steps} steps) | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for gait, row in table.items():
        lines.append(f"| {gait} | " + " | ".join(f"{row[n]['forward_m']:.3f} m, {row[n]['heading_deg']:+.1f} deg"
                                                   for n in names) + " |")
    return "\n".join(lines)
