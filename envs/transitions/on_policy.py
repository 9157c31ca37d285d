"""On-policy fidelity: a transition model against full physics on the steps a controller actually takes.

:mod:`envs.transitions.fidelity` compares a model with physics on fixed gaits. A learned controller
walks its own path, and each of its steps starts from what the previous steps left behind, which a
model measured from a canonical settle cannot see. Here each step of a physics episode (a
``LeggedRobotEnv`` rollout) is set beside the model's motion for the same (source, destination)
pair, and the error is grouped by what preceded the step::

    physics rollout --steps_from_rollout--> (src, dst, motion in context) per step
                    --step_errors(model)--> physics - model per step, with its context
                    --error_table---------> mean errors by context

Contexts (:data:`CONTEXTS`) [ours]:

- ``first``: the episode's first step (from the reset's settle: the model's own semantics);
- ``revisit``: a pair the episode took before (the same step again, from another history);
- ``after_turn_1``, ``after_turn_2-4``, ``after_turn_5+``: that many steps after the last step that
  turned the body more than :data:`TURN_DEG` (in physics); ``no_turn``: no such step yet;
- ``all``: every step.

Motions are body-frame ``(forward m, left m, yaw rad)`` of the source pose, as the models give them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from ..frames import relative
from ..posture import NUM_POSTURES, posture_index

__all__ = ["TURN_DEG", "CONTEXTS", "steps_from_rollout", "step_errors", "error_table"]

TURN_DEG = 1.0
"""A step *turns* when physics rotated the body by more than this (deg) [ours]: the canonical
gait's straight steps turn the body by less than 0.5 deg, a turning step by 2 or more."""
CONTEXTS = ("all", "first", "revisit", "no_turn", "after_turn_1", "after_turn_2-4", "after_turn_5+")


def steps_from_rollout(td, *, reach_radius: float) -> dict[str, torch.Tensor]:
    """The steps of one physics episode (a ``LeggedRobotEnv`` rollout ``[T]``): ``src``, ``dst``
    ``[T, 12]`` int64, ``delta`` ``[T, 3]`` float64 (the body-frame motion of each step, from the pose
    before it), ``stuck`` and ``fallen`` ``[T]`` bool (fallen: terminated without reaching the target,
    ``reach_radius`` in paper units)."""
    nxt = td["next"]
    before = td["pose"].to(torch.float64)
    after = nxt["pose"].to(torch.float64)
    terminated = nxt["terminated"].reshape(-1)
    reached = nxt["target_distance"].reshape(-1) <= reach_radius
    return {
        "src": td["posture"].to(torch.int64),
        "dst": td["action"].to(torch.int64),
        "delta": relative(before, after),
        "stuck": nxt["stuck"].reshape(-1).to(torch.bool),
        "fallen": terminated & ~reached,
    }


def _contexts(steps: dict[str, torch.Tensor]) -> list[list[str]]:
    keys = (posture_index(steps["src"]) * NUM_POSTURES + posture_index(steps["dst"])).tolist()
    yaw = steps["delta"][:, 2].abs().numpy()
    seen, last_turn, out = set(), None, []
    for t, key in enumerate(keys):
        ctx = ["all"]
        if t == 0:
            ctx.append("first")
        if key in seen:
            ctx.append("revisit")
        if last_turn is None:
            ctx.append("no_turn")
        else:
            since = t - last_turn
            ctx.append("after_turn_1" if since == 1 else "after_turn_2-4" if since <= 4 else "after_turn_5+")
        seen.add(key)
        if yaw[t] > math.radians(TURN_DEG):
            last_turn = t
        out.append(ctx)
    return out


def step_errors(episodes: Sequence[dict[str, torch.Tensor]], model) -> list[dict]:
    """Per step of every episode (:func:`steps_from_rollout`): physics and model motion and the
    step's contexts, ``{"episode", "t", "physics" [3], "model" [3], "contexts"}`` (motions as lists)."""
    rows = []
    for e, steps in enumerate(episodes):
        predicted = model(steps["src"], steps["dst"])["delta"].to(torch.float64)
        for t, ctx in enumerate(_contexts(steps)):
            rows.append({"episode": e, "t": t, "physics": steps["delta"][t].tolist(),
                         "model": predicted[t].tolist(), "contexts": ctx})
    return rows


def error_table(rows: Sequence[dict]) -> dict[str, dict]:
    """Mean errors by context: ``{context: {"steps", "forward_mae_mm", "lateral_mae_mm", "yaw_mae_deg",
    "forward_bias_mm" (physics - model, mean), "forward_ratio" (sum of physics forward / sum of the
    model's: below 1, the model promises more progress than physics makes)}}``; contexts without steps
    are left out."""
    out = {}
    for ctx in CONTEXTS:
        sel = [r for r in rows if ctx in r["contexts"]]
        if not sel:
            continue
        phys = np.array([r["physics"] for r in sel], dtype=np.float64)
        mod = np.array([r["model"] for r in sel], dtype=np.float64)
        err = phys - mod
        model_forward = float(mod[:, 0].sum())
        out[ctx] = {
            "steps": len(sel),
            "forward_mae_mm": round(float(np.abs(err[:, 0]).mean()) * 1e3, 3),
            "lateral_mae_mm": round(float(np.abs(err[:, 1]).mean()) * 1e3, 3),
            "yaw_mae_deg": round(math.degrees(float(np.abs(err[:, 2]).mean())), 3),
            "forward_bias_mm": round(float(err[:, 0].mean()) * 1e3, 3),
            "forward_ratio": round(float(phys[:, 0].sum()) / model_forward, 4) if abs(model_forward) > 1e-9 else None,
        }
    return out
