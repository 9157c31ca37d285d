"""The search for the fastest turning gaits: turns in place and forward arcs, each way, measured in
full physics.

A leg steps *backwards* when its swing bit is inverted (gene ``g ^ 1`` swaps front and back), so a
straight gait turns when one side's legs step the other way (:func:`envs.gaits.turn_left_cycle`).
The candidates are built from straight gaits by inverting legs of one side [ours]::

    in place:  every leg of one side inverted            (the left side backwards -> turns left)
    arc:       a few rows of one side inverted (ARC_ROWS) (less thrust on that side -> curves to it),
               or whole cycles of the straight gait and of its in-place turn in turn (ARC_MIXES:
               F T, F F T, F T T)

Candidates come from two sources, because no one screen sees all gaits: the quasi-static model
moves the body by its stance legs only, so it calls gaits that push with *landing* legs (the fastest
straight gait does) still.

    1. the wave family (:func:`envs.searches.gait_search.wave_family`) with one side inverted, screened on the
       quasi-static model (instant), the ``screen`` best by yaw per direction;
    2. the ``base`` fastest straight gaits *in physics* (the committed straight search,
       ``docs/results/gait_search``), each with one side inverted (in place) and with the
       :data:`ARC_ROWS` of one side inverted (arcs).

Every candidate is walked for ``steps`` steps in full physics from all-down-front
(:func:`envs.searches.gait_search.measure_cycle`) and ranked by :func:`turn_rank_key` [ours]:

- ``in_place``: the largest yaw in the named direction among gaits whose body centre ends within
  ``IN_PLACE_M`` of its start (and never stuck);
- ``arc``: the longest displacement among gaits that turn at least ``ARC_MIN_DEG`` in the named
  direction and move at least ``ARC_MIN_M`` (never stuck).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import torch

from .gait_search import cycle_key, measure_cycle, model_cycles, wave_family
from ..gaits import wave_cycle
from ..posture import NUM_LEGS, leg_row, leg_side
from ..robot import LeggedRobot, RobotConfig

__all__ = ["DIRECTIONS", "KINDS", "ARC_ROWS", "ARC_MIXES", "IN_PLACE_M", "ARC_MIN_DEG", "ARC_MIN_M", "invert_legs", "side_legs",
           "turn_rank_key", "turning_candidates", "search_turning_gaits"]

DIRECTIONS = ("left", "right")
KINDS = ("in_place", "arc")
ARC_ROWS = ((0,), (5,), (0, 1), (4, 5), (2, 3), (0, 2, 4), (1, 3, 5))
"""Row subsets (0 = front) of one side inverted to make an arc [ours]: one end leg, two end legs,
the middle pair, every other leg."""
ARC_MIXES = ("FT", "FFT", "FTT")
"""Arcs that alternate whole cycles of a straight gait (F) and its in-place turn (T) [ours]."""
IN_PLACE_M = 0.25
"""A turn is *in place* when the body centre ends within this distance (m) of its start [ours]."""
ARC_MIN_DEG = 30.0
"""An *arc* turns at least this much (deg) in its direction over the walk [ours]."""
ARC_MIN_M = 0.3
"""An *arc* moves the body centre at least this far (m) over the walk [ours]."""


def side_legs(direction: str, rows: Sequence[int] | None = None) -> torch.Tensor:
    """Bool ``[12]``: the legs of the side a turn to ``direction`` slows (``left`` -> left legs), in
    ``rows`` (default all six)."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    side = 0 if direction == "left" else 1
    rows = range(NUM_LEGS // 2) if rows is None else rows
    return torch.tensor([leg_side(leg) == side and leg_row(leg) in rows for leg in range(NUM_LEGS)])


def invert_legs(cycle: torch.Tensor, legs: torch.Tensor) -> torch.Tensor:
    """``cycle`` ``[k, 12]`` with the swing bit of ``legs`` (bool ``[12]``) inverted: those legs step
    backwards where they stepped forwards."""
    return torch.where(legs, cycle ^ 1, cycle)


def turn_rank_key(metrics: dict, *, kind: str, direction: str) -> tuple:
    """Sort key, best first, of a physics measure (:func:`envs.searches.gait_search.trajectory_metrics`) as a
    ``kind`` turn to ``direction`` (see the module docstring); gaits outside the kind sort last."""
    sign = 1.0 if direction == "left" else -1.0
    yaw = sign * metrics["yaw_deg"]
    ok = metrics["stuck_steps"] == 0 and yaw > 0
    if kind == "in_place":
        return (not (ok and metrics["distance_m"] <= IN_PLACE_M), -yaw)
    if kind == "arc":
        return (not (ok and yaw >= ARC_MIN_DEG and metrics["distance_m"] >= ARC_MIN_M), -metrics["distance_m"])
    raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")


def turning_candidates(*, base: Sequence[dict], screen_model, screen: int = 15, steps: int = 100) -> list[dict]:
    """The candidates of the module docstring, deduplicated: ``{"name", "source", "direction",
    "cycle" [k, 12], "inverted" (rows of the inverted side)}``.

    ``base``: straight gaits ``{"name", "phases", "phase_map", "leg_cycle"}`` (e.g. the committed
    straight search's ranked gaits, best first); ``screen_model``: the model of source 1.
    """
    out, seen = [], set()

    def add(name, source, direction, cycle, rows):
        key = cycle_key(cycle)
        if key not in seen:
            seen.add(key)
            out.append({"name": name, "source": source, "direction": direction, "cycle": cycle,
                        "inverted": list(rows)})

    family = wave_family()
    for direction in DIRECTIONS:
        legs = side_legs(direction)
        cycles = [invert_legs(g["cycle"], legs) for g in family]
        metrics = model_cycles(cycles, screen_model, steps)
        order = sorted(range(len(cycles)), key=lambda i: turn_rank_key(metrics[i], kind="in_place", direction=direction))
        for rank, i in enumerate(order[:screen]):
            add(f"screen-{direction}-{rank + 1}", "wave family, quasi-static screen", direction, cycles[i], range(6))
    for g in base:
        cycle = wave_cycle(phases=g["phases"], phase_map=tuple(g["phase_map"]), leg_cycle=tuple(g["leg_cycle"]))
        for direction in DIRECTIONS:
            add(f"{g['name']}-{direction}", f"straight gait {g['name']}", direction,
                invert_legs(cycle, side_legs(direction)), range(6))
            for rows in ARC_ROWS:
                add(f"{g['name']}-{direction}-rows{''.join(map(str, rows))}", f"straight gait {g['name']}", direction,
                    invert_legs(cycle, side_legs(direction, rows)), rows)
            turn = invert_legs(cycle, side_legs(direction))
            for mix in ARC_MIXES:
                add(f"{g['name']}-{direction}-{mix}", f"straight gait {g['name']}", direction,
                    torch.cat([cycle if c == "F" else turn for c in mix]), range(6) if "T" in mix else ())
    return out


def search_turning_gaits(*, base: Sequence[dict], screen_model, screen: int = 15, steps: int = 100,
                         config: RobotConfig | None = None, log: Callable[[str], None] | None = None) -> dict:
    """Measure :func:`turning_candidates` in full physics and pick the best of each kind and direction.

    Returns ``{"steps", "candidates": [...] (each with ``"physics"`` measures and ``"cycle"`` as a list),
    "best": {"in_place_left": candidate, "in_place_right", "arc_left", "arc_right"}, "physics_seconds"}``.
    Deterministic (nothing is random; ties keep the candidates' order).
    """
    log = log or (lambda _msg: None)
    candidates = turning_candidates(base=base, screen_model=screen_model, screen=screen, steps=steps)
    log(f"{len(candidates)} turning candidates")
    t0 = time.perf_counter()
    robot = LeggedRobot(config or RobotConfig())
    try:
        for n, c in enumerate(candidates):
            c["physics"] = measure_cycle(c["cycle"], steps, robot=robot)
            p = c["physics"]
            log(f"[{n + 1}/{len(candidates)}] {c['name']}: yaw {p['yaw_deg']:+.1f} deg, {p['distance_m']:.3f} m, "
                f"stuck {p['stuck_steps']}")
    finally:
        robot.close()
    best = {}
    for kind in KINDS:
        for direction in DIRECTIONS:
            ranked = sorted(candidates, key=lambda c: turn_rank_key(c["physics"], kind=kind, direction=direction))
            if turn_rank_key(ranked[0]["physics"], kind=kind, direction=direction)[0]:
                best[f"{kind}_{direction}"] = None  # no candidate qualifies
            else:
                best[f"{kind}_{direction}"] = ranked[0]
    for c in candidates:
        c["cycle"] = c["cycle"].tolist()
    return {"steps": steps, "in_place_m": IN_PLACE_M, "arc_min_deg": ARC_MIN_DEG, "arc_min_m": ARC_MIN_M,
            "arc_rows": [list(r) for r in ARC_ROWS], "arc_mixes": list(ARC_MIXES), "candidates": candidates, "best": best,
            "physics_seconds": time.perf_counter() - t0}
