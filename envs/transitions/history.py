"""How much of a step's motion is in the steps before it: sequences walked by order-k physics.

A pair model answers a step ``src -> dst`` with what physics does from a settle in ``src``: the motion
given one posture of history. Full physics carries the whole history (feet where the last steps left
them, a body still swaying). Between the two, the *order-k* motion of step ``t`` is what full physics
does when the robot is settled in the posture ``k`` steps back, walks the ``k - 1`` postures after it,
then takes step ``t``::

    sequence            p0 (the start, settled)  p1   p2   p3   p4
    order 1, step 4                                  [p3] -> p4          the measured pair
    order 2, step 4                             [p2] -> p3 -> p4
    order k >= 4, step 4        [p0] -> p1 -> p2 -> p3 -> p4             full physics, bit for bit

(``[p]``: a canonical settle in ``p``, :meth:`envs.robot.LeggedRobot.reset`; a history reaching back
past the start stops at the start, as full physics does.) Composing a sequence's order-k motions gives
the walk of the best model that knows ``k`` postures of history and nothing else: its distance from
full physics is what any order-k model (measured, learned, or in a Q-table over (posture, previous
postures)) must keep at least, and the order at which it vanishes is how much history the task needs.

*At the heading*: PyBullet's friction is not rotation invariant (:mod:`envs.transitions.heading`), so
a turning gait's step also depends on where the body faces in the world, which a settle at the origin
(facing +x) does not reproduce. With ``headings`` (the world yaw of every posture of the sequence in
full physics) each history is settled facing where full physics faced at its first posture: what a
model of ``k`` postures *and the world heading* could know. The two rows side by side separate the
two causes of a turn's loss: history and heading.

- :func:`motion_after`: one step's motion after a given history (and world heading).
- :func:`order_k_motions`: the order-k motion of every step of one sequence, ``[N, 3]``.
- :func:`history_walks`: the named gaits walked at several orders beside full physics, each the
  :func:`~envs.transitions.fidelity.walk_summary` of its 100 steps (``recipes/fidelity.py --history``).
- :func:`format_history_walks`: that table as Markdown, with each order's gap to full physics.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import torch

from ..frames import relative
from ..posture import NUM_LEGS
from ..robot import LeggedRobot
from .fidelity import check_sequence, composed_poses, walk_summary

__all__ = ["motion_after", "order_k_motions", "history_walks", "format_history_walks", "HISTORY_ORDERS", "HEADING_ORDERS"]

HISTORY_ORDERS = (1, 2, 3, 4, 8, 16, 48)
"""The orders :func:`history_walks` walks settled facing +x by default [ours]: 1 is the measured pair,
2-4 what a model of a few previous postures could know, 8-48 how far back the named gaits' motion still
depends (a 12-posture arc needs more than one cycle)."""
HEADING_ORDERS = (1, 2, 4)
"""The orders walked settled at the full-physics heading by default [ours] (each step its own settle:
the costly rows)."""


def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be an int >= 1 (1 = the measured pair), got {order!r}")
    return int(order)


def motion_after(robot: LeggedRobot, history, dst, yaw: float = 0.0) -> np.ndarray:
    """The body-frame motion ``[3]`` float64 of the step to ``dst`` (``[12]``) after a canonical settle in
    ``history[0]`` (``[k, 12]``) facing ``yaw`` (rad) and steps through ``history[1:]``; ``k = 1`` is the
    measured model's pair."""
    history = np.asarray(history, dtype=np.int64).reshape(-1, NUM_LEGS)
    robot.reset(history[0], pose=(0.0, 0.0, float(yaw)))
    for genes in history[1:]:
        robot.step_posture(genes)
    info = robot.step_posture(dst)
    return relative(torch.tensor(info.pose_before, dtype=torch.float64),
                    torch.tensor(info.pose_after, dtype=torch.float64)).numpy()


def order_k_motions(robot: LeggedRobot, sequence, start, order: int, *, headings=None,
                    cache: dict[bytes, np.ndarray] | None = None) -> np.ndarray:
    """The order-``order`` motion of every step of ``sequence`` (``[N, 12]`` postures) walked from a
    settle in ``start`` (``[12]``): ``[N, 3]`` float64 body-frame ``(forward m, left m, yaw rad)``, row
    ``t`` the step ``p_t -> p_{t+1}`` (``p_0`` = ``start``) after a settle in ``p_{max(0, t + 1 - order)}``.

    ``headings`` (optional, ``[N + 1]`` rad): the world yaw of ``p_0 .. p_N`` (e.g. a full-physics
    rollout's poses); each history is then settled facing the yaw of its first posture instead of +x.
    ``cache`` (optional, shared between calls of one robot): motions by (history, heading, destination),
    so a cyclic gait measures each of its distinct histories once. Order ``>= N`` without ``headings`` is
    full physics (:func:`envs.transitions.fidelity.physics_rollout`'s steps, bit for bit).
    """
    order = _check_order(order)
    seq = check_sequence(sequence).numpy()
    start = np.asarray(start, dtype=np.int64).reshape(NUM_LEGS)
    postures = np.concatenate([start[None], seq], axis=0)  # p_0 .. p_N
    if headings is None:
        yaws = np.zeros(len(postures), dtype=np.float64)
    else:
        yaws = np.asarray(headings, dtype=np.float64).reshape(-1)
        if yaws.shape[0] != len(postures) or not np.isfinite(yaws).all():
            raise ValueError(f"headings must be {len(postures)} finite yaws (one per posture, the start "
                             f"included), got shape {tuple(np.shape(headings))}")
    cache = {} if cache is None else cache
    out = np.empty((len(seq), 3), dtype=np.float64)
    for t in range(len(seq)):
        first = max(0, t + 1 - order)
        history, dst = postures[first: t + 1], postures[t + 1]
        key = np.concatenate([history.reshape(-1), dst]).tobytes() + yaws[first].tobytes()
        if key not in cache:
            cache[key] = motion_after(robot, history, dst, float(yaws[first]))
        out[t] = cache[key]
    return out


def _walk(motions: np.ndarray) -> dict:
    return walk_summary(composed_poses(motions, np.zeros(3)))


def history_walks(robot: LeggedRobot, gaits: Sequence[str], *, steps: int = 100,
                  orders: Sequence[int] = HISTORY_ORDERS, heading_orders: Sequence[int] = HEADING_ORDERS,
                  log=None) -> dict:
    """``{gait: {"order k": walk_summary, ..., "order k at heading": ..., "full physics": walk_summary}}``:
    each named gait (:data:`envs.gaits.GAITS`) walked ``steps`` steps from the all-zero posture by its
    order-k motions composed from the origin, for every ``k`` of ``orders`` (settled facing +x) and of
    ``heading_orders`` (settled facing where full physics faced), and in full physics (one reset).
    ``log`` (optional): called with a line per gait."""
    from ..gaits import gait_sequence
    from .fidelity import physics_rollout

    orders = sorted({_check_order(k) for k in orders})
    heading_orders = sorted({_check_order(k) for k in heading_orders})
    if not orders and not heading_orders:
        raise ValueError("orders and heading_orders must name at least one order")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    start = np.zeros(NUM_LEGS, dtype=np.int64)
    out = {}
    for gait in gaits:
        t0 = time.perf_counter()
        seq = gait_sequence(gait, steps)
        full = physics_rollout(robot, seq, start)["poses"]
        cache: dict[bytes, np.ndarray] = {}
        row = {f"order {k}": _walk(order_k_motions(robot, seq, start, k, cache=cache)) for k in orders}
        row.update({f"order {k} at heading": _walk(order_k_motions(robot, seq, start, k, headings=full[:, 2],
                                                                    cache=cache)) for k in heading_orders})
        row["full physics"] = walk_summary(full)
        out[gait] = row
        if log is not None:
            log(f"history: {gait} ({len(cache):,} histories measured, {time.perf_counter() - t0:.0f} s)")
    return out


def format_history_walks(table: dict, *, steps: int = 100, share: float = 0.05, degrees: float = 5.0) -> str:
    """:func:`history_walks`'s table as Markdown: per gait, full physics, then each order's distance and
    heading with its gap (distance in % of full physics' distance, heading in deg); a gap within
    ``share`` and ``degrees`` is marked with a check."""
    names = [n for n in next(iter(table.values())) if n != "full physics"]
    lines = [f"| gait ({steps} steps) | full physics | " + " | ".join(names) + " |",
             "|---" * (len(names) + 2) + "|"]
    for gait, row in table.items():
        truth = row["full physics"]
        cells = [f"{truth['forward_m']:.3f} m, {truth['heading_deg']:+.1f} deg"]
        for name in names:
            walk = row[name]
            dist = walk["forward_m"] - truth["forward_m"]
            # spins barely move their centre: their gap is in heading alone
            pct = 100 * dist / abs(truth["forward_m"]) if abs(truth["forward_m"]) >= 0.1 else None
            head = walk["heading_deg"] - truth["heading_deg"]
            ok = (pct is None or abs(pct) <= 100 * share) and abs(head) <= degrees
            gap = (f"{pct:+.0f} %" if pct is not None else f"{100 * dist:+.1f} cm") + f", {head:+.1f} deg"
            cells.append(f"{walk['forward_m']:.3f} m, {walk['heading_deg']:+.1f} deg ({gap}){' ✓' if ok else ''}")
        lines.append(f"| {gait} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
