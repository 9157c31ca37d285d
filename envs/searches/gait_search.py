"""The search for the fastest straight gait: a family of wave gaits, screened on a transition model,
the best measured in full physics.

The family (:func:`wave_family`): :func:`envs.gaits.wave_cycle` for ``k`` in ``phases``, every
leg cycle ``g_0 .. g_{k-1}`` over the 4 genes (``4**k``) and every phase map
``phase = (a * row + b * side) mod k`` (``a, b`` in ``0..k-1``; the offset ``c`` only rotates a
cycle, so it is 0). Cycles equal up to rotation, or repeating a shorter cycle, are one gait
(:func:`canonical_cycle`); standing still (one posture) is left out.

    enumerate (k = 2, 3, 4: 4,176 gaits)  --screen on a model (instant)-->  top N  --physics-->  ranked

A gait runs from the start posture (all legs down-front, as ``LeggedRobotEnv`` resets) through
``cycle[0], cycle[1], ...`` for ``steps`` steps. Measures (:func:`trajectory_metrics`), the same
for physics (:func:`measure_cycle`, :func:`measure_sequence`: one ``LeggedRobot``, one reset, no
resets in between) and for a model (:func:`model_cycles`: composed per-pair motions):
``distance_m`` (the body centre's straight-line displacement), ``forward_m`` / ``lateral_m`` (its
components along / left of the start heading), ``yaw_deg`` (total turn, unwrapped) and
``stuck_steps`` (belly contact or fallen after the step; on a model its stuck flag).
:func:`both_models` walks a gait on the two transition models; :func:`gait_table` prints the
ranked gaits (``recipes/gait_search.py``).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import torch

from ..transitions.fidelity import check_sequence, model_rollout, physics_rollout
from ..transitions.protocol import TransitionModel
from ..frames import compose, relative, wrap_angle
from ..gaits import wave_cycle
from ..posture import NUM_GENE_VALUES, NUM_LEGS, posture_index
from ..robot import LeggedRobot, RobotConfig

__all__ = [
    "DEFAULT_PHASES", "canonical_cycle", "cycle_key", "wave_family", "cycle_sequence", "trajectory_metrics", "measure_sequence",
    "measure_cycle", "model_cycles", "model_cycle", "rank_key", "search_gaits", "periodic_part", "compact", "both_models",
    "gait_table",
]

DEFAULT_PHASES = (2, 3, 4)
"""The cycle lengths ``k`` searched by default."""
START = (0,) * NUM_LEGS
"""The start posture of every measurement (``LeggedRobotEnv``'s default)."""


# =============================================================================== the family
def canonical_cycle(cycle: torch.Tensor) -> torch.Tensor:
    """The representative of ``cycle`` (``[k, 12]``) up to rotation and repetition: its shortest
    period, rotated to start at the lexicographically smallest sequence of posture ids.

    ``[A, B, A, B]`` -> ``[A, B]``; ``[B, C, A]`` -> ``[A, B, C]`` when ``id(A)`` is the smallest.
    """
    cycle = check_sequence(cycle)
    ids = posture_index(cycle).tolist()
    k = len(ids)
    period = next(p for p in range(1, k + 1) if k % p == 0 and ids == ids[p:] + ids[:p])
    ids = ids[:period]
    best = min(range(period), key=lambda r: ids[r:] + ids[:r])
    return torch.roll(cycle[:period], -best, dims=0)


def cycle_key(cycle: torch.Tensor) -> tuple[int, ...]:
    """The posture ids of ``cycle``'s :func:`canonical_cycle`: equal keys, one gait."""
    return tuple(posture_index(canonical_cycle(cycle)).tolist())


def wave_family(*, phases: Iterable[int] = DEFAULT_PHASES) -> list[dict]:
    """Every distinct wave gait with ``k`` in ``phases`` (see the module docstring).

    Returns dicts ``{"phases": k, "phase_map": (a, b, 0), "leg_cycle": (g_0, ..), "cycle": [k', 12]}``
    in enumeration order (k, then leg cycle, then a, then b), the first parameters of each gait
    kept; ``cycle`` is :func:`canonical_cycle`'s representative (``k'`` divides ``k``).
    """
    phases = tuple(phases)
    for k in phases:
        if isinstance(k, bool) or not isinstance(k, int) or not 2 <= k <= 6:
            raise ValueError(f"phases must be ints in 2..6 (4**k leg cycles x k**2 phase maps), got {phases}")
    seen: set[tuple[int, ...]] = set()
    out = []
    for k in phases:
        for leg_cycle in itertools.product(range(NUM_GENE_VALUES), repeat=k):
            for a, b in itertools.product(range(k), repeat=2):
                cycle = canonical_cycle(wave_cycle(phases=k, phase_map=(a, b, 0), leg_cycle=leg_cycle))
                key = tuple(posture_index(cycle).tolist())
                if len(key) == 1 or key in seen:  # one posture: standing still
                    continue
                seen.add(key)
                out.append({"phases": k, "phase_map": (a, b, 0), "leg_cycle": leg_cycle, "cycle": cycle})
    return out


def cycle_sequence(cycle: torch.Tensor, steps: int) -> torch.Tensor:
    """``[steps, 12]``: ``cycle`` repeated (``cycle[t mod k]`` at step ``t``)."""
    cycle = check_sequence(cycle)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    return cycle[torch.arange(steps) % cycle.shape[0]]


def compact(cycle: torch.Tensor) -> str:
    """A cycle in one line: each posture's 12 genes (leg 0 first), postures separated by ``/``:
    ``000000000000/111111111111``."""
    return "/".join("".join(str(g) for g in posture) for posture in check_sequence(cycle).tolist())


# =============================================================================== measures
def trajectory_metrics(poses, stuck) -> dict:
    """The measures of one trajectory: ``poses`` ``[N + 1, 3]`` world poses (x, y, yaw), ``stuck``
    ``[N]`` bools. See the module docstring."""
    poses = torch.as_tensor(np.asarray(poses, dtype=np.float64))
    rel = relative(poses[0], poses[-1])
    return {
        "distance_m": float(torch.linalg.vector_norm(poses[-1, :2] - poses[0, :2])),
        "forward_m": float(rel[0]),
        "lateral_m": float(rel[1]),
        "yaw_deg": math.degrees(float(wrap_angle(poses[:, 2].diff()).sum())),
        "stuck_steps": int(np.asarray(stuck, dtype=bool).sum()),
    }


def measure_sequence(sequence, *, start=START, config: RobotConfig | None = None,
                     robot: LeggedRobot | None = None) -> dict:
    """A posture sequence ``[N, 12]`` in full physics from a reset at ``start``: the measures of
    :func:`trajectory_metrics` and ``seconds`` (wall time of the steps). ``robot``: reuse this one
    (it is reset, not closed); else one is made from ``config`` and closed."""
    own = robot is None
    robot = robot or LeggedRobot(config or RobotConfig())
    try:
        out = physics_rollout(robot, sequence, start)
    finally:
        if own:
            robot.close()
    return {**trajectory_metrics(out["poses"], out["belly"]), "seconds": out["step_seconds"]}


def measure_cycle(cycle, steps: int = 100, config: RobotConfig | None = None, *,
                  robot: LeggedRobot | None = None) -> dict:
    """``cycle`` (``[k, 12]``) walked for ``steps`` steps in full physics from the start posture
    (all down-front): ``distance_m``, ``forward_m``, ``lateral_m``, ``yaw_deg``, ``stuck_steps``,
    ``seconds``. About 2.5 s per 100 steps on one core."""
    return measure_sequence(cycle_sequence(cycle, steps), config=config, robot=robot)


def model_cycle(cycle, model: TransitionModel, steps: int = 100) -> dict:
    """``cycle`` walked for ``steps`` steps on a transition model (``PostureTransitionModel`` or
    ``QuasiStaticModel``), by :func:`envs.transitions.fidelity.model_rollout` from pose (0, 0, 0)."""
    out = model_rollout(model, cycle_sequence(cycle, steps), START, (0.0, 0.0, 0.0))
    return trajectory_metrics(out["poses"], out["stuck"])


def model_cycles(cycles: Sequence[torch.Tensor], model: TransitionModel, steps: int = 100) -> list[dict]:
    """:func:`model_cycle` for many cycles at once (one model call per cycle length: the ``k + 1``
    distinct pairs of each cycle, start -> cycle[0] and around the cycle, then composed batched)."""
    out: list[dict | None] = [None] * len(cycles)
    by_k: dict[int, list[int]] = {}
    for i, c in enumerate(cycles):
        by_k.setdefault(int(check_sequence(c).shape[0]), []).append(i)
    start = torch.tensor(START, dtype=torch.int64)
    for k, idx in by_k.items():
        cyc = torch.stack([torch.as_tensor(cycles[i], dtype=torch.int64) for i in idx])  # [M, k, 12]
        m = cyc.shape[0]
        src = torch.cat([start.expand(m, 1, NUM_LEGS), cyc], dim=1)  # pair j: src[j] -> dst[j]
        dst = torch.cat([cyc[:, :1], cyc.roll(-1, dims=1)], dim=1)  # pair 0: start -> c0; j >= 1: c_{j-1} -> c_j
        res = model(src.reshape(-1, NUM_LEGS), dst.reshape(-1, NUM_LEGS))
        delta = res["delta"].to(torch.float64).reshape(m, k + 1, 3)
        stuck = res["stuck"].reshape(m, k + 1)
        t = torch.arange(steps)
        pair = torch.where(t == 0, 0, (t - 1) % k + 1)  # the pair of step t
        pose = torch.zeros(m, 3, dtype=torch.float64)
        poses = [pose]
        for j in pair.tolist():
            pose = compose(pose, delta[:, j])
            poses.append(pose)
        poses = torch.stack(poses, dim=1)  # [M, steps + 1, 3]
        stuck_steps = stuck[:, pair]
        for row, i in enumerate(idx):
            out[i] = trajectory_metrics(poses[row], stuck_steps[row])
    return out  # type: ignore[return-value]


def rank_key(metrics: dict, *, max_yaw_deg: float) -> tuple:
    """Sort key of the ranking, best first: a straight gait (``|yaw_deg| <= max_yaw_deg``, never
    stuck) before any other, then the longer ``forward_m`` (toward a target straight ahead: half
    the family's fast gaits walk backwards as fast as the best walk forwards)."""
    straight = abs(metrics["yaw_deg"]) <= max_yaw_deg and metrics["stuck_steps"] == 0
    return (not straight, -metrics["forward_m"])


# =============================================================================== the search
def search_gaits(*, phases: Iterable[int] = DEFAULT_PHASES, screen_model: TransitionModel, measure: int = 40,
                 steps: int = 100, max_yaw_deg: float = 15.0, config: RobotConfig | None = None, extra: dict | None = None,
                 log: Callable[[str], None] | None = None) -> dict:
    """Screen the gaits of :func:`wave_family` on ``screen_model`` and measure the ``measure`` best
    (by :func:`rank_key` on the model) in full physics, plus the named ``extra`` cycles
    (``{name: [k, 12]}``, e.g. the canonical gait, always measured)::

        family --screen_model, ranked--> top ``measure`` --full physics, ranked--> gaits

    The screen should be the physics-measured ``PostureTransitionModel`` (3,850 pairs for k = 2, 3,
    4, ~5 min cold: each pair costs a settle at its source posture): the ``QuasiStaticModel`` moves
    the body by its stance legs only, so it calls the fastest physics gaits, which push with
    landing legs (up-front -> down-back), still.

    Returns ``{"family_size", "screen_model", "screen_seconds", "physics_seconds",
    "gaits": [...]}``, ``gaits`` ranked by :func:`rank_key` on physics, each ``{"name", "phases",
    "phase_map", "leg_cycle", "cycle" (list), "screen_rank", "screen": measures, "physics": measures}``.
    Deterministic: nothing is random, and ties keep the enumeration order.
    """
    if isinstance(measure, bool) or not isinstance(measure, int) or measure < 0:
        raise ValueError(f"measure must be an int >= 0 (gaits measured in physics), got {measure!r}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    log = log or (lambda _msg: None)
    t0 = time.perf_counter()
    family = wave_family(phases=phases)
    screened = model_cycles([g["cycle"] for g in family], screen_model, steps)
    order = sorted(range(len(family)), key=lambda i: rank_key(screened[i], max_yaw_deg=max_yaw_deg))
    screen_seconds = time.perf_counter() - t0
    log(f"family: {len(family)} gaits (k in {tuple(phases)}), screened on {screen_model.kind} in {screen_seconds:.1f} s")
    chosen = []
    for rank, i in enumerate(order[:measure]):
        g = family[i]
        chosen.append({"name": f"wave{g['phases']}-{rank + 1}", "phases": g["phases"], "phase_map": g["phase_map"],
                       "leg_cycle": g["leg_cycle"], "cycle": g["cycle"], "screen_rank": rank + 1,
                       "screen": screened[i]})
    keys = {cycle_key(g["cycle"]) for g in chosen}
    for name, cycle in (extra or {}).items():
        cycle = check_sequence(cycle)
        found = [g for g in chosen if cycle_key(g["cycle"]) == cycle_key(cycle)]
        if found:  # an extra gait in the measured set keeps its place and gets its name as an alias
            found[0]["alias"] = name
            continue
        keys.add(cycle_key(cycle))
        chosen.append({"name": name, "phases": int(cycle.shape[0]), "phase_map": None, "leg_cycle": None,
                       "cycle": cycle, "screen_rank": None, "screen": model_cycle(cycle, screen_model, steps)})
    t1 = time.perf_counter()
    robot = LeggedRobot(config or RobotConfig())
    try:
        for n, g in enumerate(chosen):
            g["physics"] = measure_cycle(g["cycle"], steps, robot=robot)
            log(f"[{n + 1}/{len(chosen)}] {g['name']}: {g['physics']['distance_m']:.3f} m, "
                f"yaw {g['physics']['yaw_deg']:+.1f} deg (screen {g['screen']['distance_m']:.3f} m)")
    finally:
        robot.close()
    chosen.sort(key=lambda g: rank_key(g["physics"], max_yaw_deg=max_yaw_deg))
    for g in chosen:
        g["cycle"] = g["cycle"].tolist()
    return {"family_size": len(family), "screen_model": screen_model.kind, "steps": steps, "max_yaw_deg": max_yaw_deg,
            "screen_seconds": screen_seconds, "physics_seconds": time.perf_counter() - t1, "gaits": chosen}


def periodic_part(states: Sequence[int]) -> tuple[int, int]:
    """``(start, period)`` of the cycle a deterministic walk ``states`` ends in (a greedy controller
    on a posture-only Q-table is a function of the state, so its path is a transient then a cycle):
    the last state's previous occurrence gives the period. ``(len, 0)`` if no state repeats."""
    states = list(states)
    last = states[-1]
    for j in range(len(states) - 2, -1, -1):
        if states[j] == last:
            period = len(states) - 1 - j
            start = len(states) - 1
            while start - period >= 0 and states[start - period] == states[start]:
                start -= 1
            return start - period + 1, period
    return len(states), 0


def both_models(cycle, measured: TransitionModel, quasi: TransitionModel, steps: int) -> dict:
    """``cycle`` on the physics-measured and on the quasi-static model."""
    return {"physics_model": model_cycle(cycle, measured, steps), "quasi_static": model_cycle(cycle, quasi, steps)}


def gait_table(rows: list[dict]) -> list[str]:
    """Searched gaits (each with ``name``, ``cycle`` and its ``physics``, ``physics_model`` and
    ``quasi_static`` measures) as the lines of the printed table."""
    head = f"{'gait':<16} {'k':>2} {'physics m':>9} {'yaw':>6} {'model m':>8} {'yaw':>6} {'q-s m':>6}  genes"
    lines = [head, "-" * len(head)]
    for r in rows:
        p, m, q = r["physics"], r["physics_model"], r["quasi_static"]
        lines.append(f"{r['name'][:16]:<16} {len(r['cycle']):>2} {p['distance_m']:9.3f} {p['yaw_deg']:+6.1f} "
                     f"{m['distance_m']:8.3f} {m['yaw_deg']:+6.1f} {q['distance_m']:6.3f}  {compact(torch.tensor(r['cycle']))}")
    return lines
