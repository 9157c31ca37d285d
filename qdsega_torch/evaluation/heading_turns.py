"""The oracle's turn on the moving target: physics in context, the pairs facing +x, the pairs facing where it faced.

The moving-target controllers lose most of the turn their model promised (``run_turns``: net yaw ratio
0.14-0.40). A pair model is measured from a settle facing +x; PyBullet's friction depends on the world
heading (:mod:`envs.transitions.heading`), and the moving target turns the robot through 45 deg, the
heading where it differs most, and beyond. Here the oracle reference (the best follower of the moving target
there is) walks physics episodes, and each of its steps is set beside the same pair measured twice::

    physics episode --steps--> (src, dst, motion in context, world yaw before the step)
    pair facing +x             (the measured model's semantics)                 -> "pair"
    pair facing that yaw       (what a heading-aware pair model would know)       -> "pair at heading"
    the step after its previous one, from a settle in the previous posture      -> "order 2", "order 2 at heading"
    net yaw ratio, turn ratio  of physics against each (``run_turns``' definitions)

(order 2: :mod:`envs.transitions.history`.) Where the ratios against the rows "at heading" are nearer 1 than
the others, the turn is lost to the world heading; what the order-2 rows add is the steps before it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import torch

from envs.posture import NUM_LEGS
from envs.robot import LeggedRobot
from envs.task import default_task
from envs.transitions.history import order_k_motions
from envs.transitions.on_policy import steps_from_rollout

from .measures import evaluation_episodes
from .on_policy_report import ORACLE_GROUP, PhysicsRollouts, turn_ratio
from .references import reference_policy
from .run_turns import net_yaw_ratio

__all__ = ["MODELS", "LABELS", "oracle_turns", "format_oracle_turns"]

MODELS = {"pair": (1, False), "pair at heading": (1, True), "order 2": (2, False), "order 2 at heading": (2, True)}
"""The measurements each physics step is set beside: name -> (order of history, settled at the world heading)."""


LABELS = {"pair": "pairs facing +x (the measured model)", "pair at heading": "pairs facing where the robot faced",
          "order 2": "each after its previous step, facing +x",
          "order 2 at heading": "each after its previous step, facing where the robot faced"}


def oracle_turns(robot: LeggedRobot, *, episodes: int, seed: int, rollout=None, models: Sequence[str] | None = None,
                 log: Callable[[str], None] | None = None) -> dict:
    """``episodes`` oracle episodes on the moving target in full physics (sides and start yaws of
    :func:`~.measures.evaluation_episodes` with ``seed``), each step measured again on ``robot`` as every
    model of :data:`MODELS` has it: from a settle in its source (order 1) or in the posture before (order 2),
    facing +x or facing the world yaw the robot had there.

    Returns ``{"heading_frame", "models", "episodes": [{"side", "start_yaw_deg", "steps", "max_abs_heading_deg",
    "yaw_physics_deg", "forward_physics_m", and per model "yaw_<model>_deg" and "forward_<model>_m" (spaces as
    underscores)}], "net_yaw_ratio": {model: ratio}, "turn_ratio": {model: ratio}, "forward_ratio": {model:
    ratio}}`` (ratios: physics over the model; ``None`` where undefined).
    ``rollout`` (optional): as :class:`~.on_policy_report.PhysicsRollouts` (made and closed here by default, in
    ``robot``'s heading frame: the physics episodes and the pairs are then the same physics). ``models``
    (optional): names of :data:`MODELS` to measure (default all; in the body frame the rows "at heading" repeat
    the others: every step is simulated facing +x).
    """
    models = list(MODELS) if models is None else list(models)
    unknown = [m for m in models if m not in MODELS]
    if unknown or not models:
        raise ValueError(f"models must name some of {list(MODELS)}, got {models!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    moving = default_task("moving")
    own = rollout is None
    rollout = PhysicsRollouts(heading_frame=robot.heading_frame) if own else rollout
    rows, per_step = [], {name: ([], []) for name in models}
    try:
        for i, ep in enumerate(evaluation_episodes(episodes, seed=seed)):
            td = rollout(reference_policy(ORACLE_GROUP), torch.zeros(NUM_LEGS, dtype=torch.int64), target="moving",
                         side=ep.side, start_yaw_deg=ep.start_yaw_deg)
            steps = steps_from_rollout(td, reach_radius=moving.reach_radius)
            yaw = td["pose"][:, 2].to(torch.float64).reshape(-1).numpy()
            src, dst = steps["src"].numpy(), steps["dst"].numpy()
            physics = steps["delta"].numpy()
            # the world yaw of every posture of the episode, its last (after the last step) included
            headings = np.append(yaw, float(td["next", "pose"][-1, 2]))
            measured = {name: order_k_motions(robot, dst, src[0], order, headings=headings if at_heading else None)
                        for name, (order, at_heading) in ((m, MODELS[m]) for m in models)}
            row = {"side": ep.side, "start_yaw_deg": ep.start_yaw_deg, "steps": int(len(src)),
                   "max_abs_heading_deg": round(math.degrees(float(np.abs(yaw).max())), 2),
                   "yaw_physics_deg": round(math.degrees(float(physics[:, 2].sum())), 3),
                   "forward_physics_m": round(float(physics[:, 0].sum()), 4)}
            for name, motion in measured.items():
                key = name.replace(" ", "_")
                row[f"yaw_{key}_deg"] = round(math.degrees(float(motion[:, 2].sum())), 3)
                row[f"forward_{key}_m"] = round(float(motion[:, 0].sum()), 4)
                per_step[name][0].append(physics[:, 2])
                per_step[name][1].append(motion[:, 2])
            rows.append(row)
            if log is not None:
                log(f"heading turns ({robot.heading_frame} frame): oracle episode {i + 1}/{episodes} (side {ep.side:+d}, "
                    f"{len(src)} steps): net yaw physics {row['yaw_physics_deg']:+.1f}, "
                    + ", ".join(f"{m} {row['yaw_' + m.replace(' ', '_') + '_deg']:+.1f}" for m in models) + " deg")
    finally:
        if own:
            rollout.close()
    out = {"heading_frame": robot.heading_frame, "models": models, "episodes": rows, "net_yaw_ratio": {},
           "turn_ratio": {}, "forward_ratio": {}}
    for name in models:
        key = name.replace(" ", "_")
        out["net_yaw_ratio"][name] = net_yaw_ratio([{"yaw_physics_deg": r["yaw_physics_deg"],
                                                     "yaw_model_deg": r[f"yaw_{key}_deg"]} for r in rows])
        out["turn_ratio"][name] = turn_ratio(np.concatenate(per_step[name][0]), np.concatenate(per_step[name][1]))
        promised = sum(r[f"forward_{key}_m"] for r in rows)
        out["forward_ratio"][name] = (round(sum(r["forward_physics_m"] for r in rows) / promised, 4)
                                      if abs(promised) > 1e-9 else None)
    return out


def format_oracle_turns(report: dict) -> str:
    """:func:`oracle_turns`' report as Markdown: per model of :data:`LABELS`, the net yaw over
    episodes and the ratios."""
    eps = report["episodes"]
    lines = [f"| the oracle's steps ({report['heading_frame']} frame), measured as | episodes | net yaw per episode, "
             "physics / the pairs (mean absolute, deg) | net yaw ratio | per-step turn ratio | forward ratio |",
             "|---|---|---|---|---|---|"]
    phys = sum(abs(r["yaw_physics_deg"]) for r in eps) / len(eps)

    def cell(value):
        return "-" if value is None else f"{value:.2f}"

    for name in report["models"]:
        label = LABELS[name]
        key = name.replace(" ", "_")
        model = sum(abs(r[f"yaw_{key}_deg"]) for r in eps) / len(eps)
        lines.append(f"| {label} | {len(eps)} | {phys:.1f} / {model:.1f} | {cell(report['net_yaw_ratio'][name])} | "
                     f"{cell(report['turn_ratio'][name])} | {cell(report['forward_ratio'][name])} |")
    headings = [r["max_abs_heading_deg"] for r in eps]
    lines.append("")
    lines.append(f"The oracle's episodes face up to {min(headings):.0f}-{max(headings):.0f} deg from +x "
                 f"({sum(r['steps'] for r in eps):,} steps).")
    return "\n".join(lines)
