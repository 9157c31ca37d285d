"""Full physics is not rotation invariant: the same steps walk differently facing another way.

Every transition model here (measured, learned, quasi-static) gives a step's motion in the body frame
and composes it at whatever heading the robot has, which assumes that physics does not care where the
body faces in the world. PyBullet's contact friction does: each contact's two friction directions are
solved as separate constraints along axes fixed to the world (the ground's normal is world z, so they
are the world's x and y), coupled only by a clip to the friction cone afterwards, so a foot slides
differently along a diagonal than along an axis (bullet3 issue 2590, the unmerged pull request 4539).
The world has the symmetry of a square, not of a circle::

    settle facing   0 deg      45 deg      90 deg     (the fastest gait, 100 steps)
    walks           1.485 m    0.818 m     1.485 m    identical at 0 / 90 / 180 deg

Here it is measured, so that what a model cannot know is reported rather than guessed:

- :func:`heading_walks`: the named gaits walked in full physics from a settle facing each of a set of
  world headings (forward distance along the start heading and heading turned, per heading).
- :func:`pair_heading_errors`: random pairs each measured from a settle facing ``h`` against the same
  pair facing +x (the measured model's semantics): how far a pair's motion moves with the heading,
  beside which a model's error on unseen pairs can be read.
- :func:`pair_motion`: one pair measured facing a given heading (what a heading-aware model would know).
- :func:`format_heading_walks` / :func:`format_pair_heading_errors`: both as Markdown.

:mod:`qdsega_torch.evaluation.heading_turns` sets a controller's physics steps beside the same pairs measured
facing +x and facing where the robot faced (the oracle on the moving target).

``recipes/fidelity.py --heading`` writes them (``docs/results/learned_model/heading.json``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from ..posture import NUM_GENE_VALUES, NUM_LEGS
from ..robot import LeggedRobot
from .fidelity import physics_rollout, walk_summary
from .history import motion_after

__all__ = ["HEADINGS_DEG", "PAIR_HEADINGS_DEG", "heading_walks", "pair_motion", "pair_heading_errors", "random_pairs",
           "format_heading_walks", "format_pair_heading_errors"]

HEADINGS_DEG = (0.0, 5.0, 10.0, 15.0, 22.5, 30.0, 45.0, 60.0, 67.5, 75.0, 90.0)
"""World headings the gaits are walked from by default [ours]: a quarter turn (the world's symmetry)
in steps, 45 deg (the diagonal) and its mirror pairs (22.5 / 67.5) included."""
PAIR_HEADINGS_DEG = (0.0, 15.0, 30.0, 45.0, 90.0)
"""World headings of the pair measurements by default [ours]: 0 is the measured model's; 90 deg should
repeat 0 (the world's symmetry), the check that a gap is the heading and not noise."""


def _check_headings(headings_deg) -> list[float]:
    out = [float(h) for h in headings_deg]
    if not out or not all(math.isfinite(h) for h in out):
        raise ValueError(f"headings must be one or more finite angles in degrees, got {headings_deg!r}")
    return out


def heading_walks(robot: LeggedRobot, gaits: Sequence[str], *, steps: int = 100,
                  headings_deg: Sequence[float] = HEADINGS_DEG) -> dict:
    """``{gait: {heading (deg, as text): walk_summary}}``: each named gait (:data:`envs.gaits.GAITS`)
    walked ``steps`` steps in full physics from a settle in the all-zero posture facing each heading
    (one reset each); ``forward_m`` is along the start heading, so a rotation-invariant world would give
    every heading the same row."""
    from ..gaits import gait_sequence

    headings = _check_headings(headings_deg)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    start = np.zeros(NUM_LEGS, dtype=np.int64)
    out = {}
    for gait in gaits:
        seq = gait_sequence(gait, steps)
        out[gait] = {f"{h:g}": walk_summary(physics_rollout(robot, seq, start, pose=(0.0, 0.0, math.radians(h)))
                                            ["poses"]) for h in headings}
    return out


def random_pairs(count: int, *, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` pairs of uniformly random postures (``[count, 12]`` int64 each) from ``seed``."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    g = torch.Generator().manual_seed(seed)
    genes = torch.randint(0, NUM_GENE_VALUES, (2, count, NUM_LEGS), generator=g, dtype=torch.int64)
    return genes[0], genes[1]


def pair_motion(robot: LeggedRobot, src, dst, yaw: float = 0.0) -> np.ndarray:
    """The measured model's pair ``src -> dst`` (``[12]`` each) with the settle facing ``yaw`` (rad) instead
    of +x: the body-frame motion ``[3]`` float64 of one step from a canonical settle in ``src``."""
    return motion_after(robot, np.asarray(src, dtype=np.int64).reshape(1, NUM_LEGS), dst, yaw)


def pair_heading_errors(robot: LeggedRobot, src, dst, *, headings_deg: Sequence[float] = PAIR_HEADINGS_DEG) -> dict:
    """Each pair ``src[i] -> dst[i]`` (``[N, 12]``) measured from a settle facing every heading, against
    the same pair facing the first heading (by default 0, the measured model's).

    Returns ``{"pairs": N, "headings_deg": [...], "rows": {heading: {"dx_mae_mm", "dy_mae_mm",
    "dyaw_mae_deg", "dx_max_mm", "dyaw_max_deg"}}, "motion_mean_abs": {"dx_mm", "dy_mm", "dyaw_deg"}}``
    (the last: the mean absolute motion at the first heading, the scale of the errors).
    """
    headings = _check_headings(headings_deg)
    src = np.asarray(src, dtype=np.int64).reshape(-1, NUM_LEGS)
    dst = np.asarray(dst, dtype=np.int64).reshape(-1, NUM_LEGS)
    if src.shape != dst.shape:
        raise ValueError(f"src and dst must have the same shape, got {src.shape} and {dst.shape}")
    motions = np.stack([np.stack([pair_motion(robot, s, d, math.radians(h)) for s, d in zip(src, dst)])
                        for h in headings])  # [H, N, 3]
    scale = np.array([1e3, 1e3, 180.0 / math.pi])
    rows = {}
    for h, m in zip(headings, motions):
        err = np.abs(m - motions[0]) * scale
        rows[f"{h:g}"] = {"dx_mae_mm": float(err[:, 0].mean()), "dy_mae_mm": float(err[:, 1].mean()),
                          "dyaw_mae_deg": float(err[:, 2].mean()), "dx_max_mm": float(err[:, 0].max()),
                          "dyaw_max_deg": float(err[:, 2].max())}
    mean_abs = np.abs(motions[0]).mean(0) * scale
    return {"pairs": int(len(src)), "headings_deg": headings, "rows": rows,
            "motion_mean_abs": {"dx_mm": float(mean_abs[0]), "dy_mm": float(mean_abs[1]),
                                "dyaw_deg": float(mean_abs[2])}}


def format_heading_walks(table: dict, *, steps: int = 100) -> str:
    """:func:`heading_walks`'s table as Markdown: a row per gait, a column per start heading."""
    headings = list(next(iter(table.values())))
    lines = [f"| gait ({steps} steps), facing | " + " | ".join(f"{h} deg" for h in headings) + " |",
             "|---" * (len(headings) + 1) + "|"]
    for gait, row in table.items():
        lines.append(f"| {gait} | " + " | ".join(f"{row[h]['forward_m']:.3f} m, {row[h]['heading_deg']:+.1f} deg"
                                                   for h in headings) + " |")
    return "\n".join(lines)


def format_pair_heading_errors(report: dict) -> str:
    """:func:`pair_heading_errors`'s report as Markdown: per heading, the pairs' motion against facing the
    first heading."""
    first = report["headings_deg"][0]
    lines = [f"| facing (deg), against {first:g} deg | dx MAE | dy MAE | dyaw MAE | dx max | dyaw max |",
             "|---|---|---|---|---|---|"]
    for h, r in report["rows"].items():
        lines.append(f"| {h} | {r['dx_mae_mm']:.2f} mm | {r['dy_mae_mm']:.2f} mm | {r['dyaw_mae_deg']:.3f} deg | "
                     f"{r['dx_max_mm']:.1f} mm | {r['dyaw_max_deg']:.2f} deg |")
    scale = report["motion_mean_abs"]
    lines.append("")
    lines.append(f"{report['pairs']:,} pairs of random postures; their mean absolute motion facing {first:g} deg: "
                 f"dx {scale['dx_mm']:.2f} mm, dy {scale['dy_mm']:.2f} mm, dyaw {scale['dyaw_deg']:.3f} deg.")
    return "\n".join(lines)
