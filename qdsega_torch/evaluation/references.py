"""Reference controllers for the moving-target evaluation: what the Tables 1-2 measures read for
a robot that stands still, walks straight, moves at random, or follows the target by its bearing.

A learned controller's Left / Ahead / Right shares and max gain mean little on their own: a
robot that never moves can score "Ahead" on a slow target. These four controllers bracket them:

===============  ============================================================================
``stationary``   the current posture every step (from the start posture: it never moves)
``straight``     the fastest straight gait found (``envs.gaits.fastest_cycle``), whatever the target does
``random``       uniformly random postures (12 genes in 0..3), from a seeded generator
``oracle``       the fastest gaits found (:data:`ORACLE_GAITS`) chosen by the target's bearing ``L_z``
                 every 4-step cycle::

                     L_z >  turn_deg        -> spin_left   (target on the left: turn in place)
                     |L_z| <= turn_deg      -> fastest     (walk)
                     L_z < -turn_deg        -> spin_right  (target on the right)

                 at the gait phase ``step_index % 4``, chosen when the phase is 0 and kept
                 for the cycle (:class:`OracleActor`).
===============  ============================================================================

Beside them, not yet in the Tables [ours]: the **posture-only optimum** (:func:`posture_only_optimum`,
:class:`PostureOptimumActor`), the best fixed posture sequence per target side over compositions of the
named gaits (spin k steps then walk; spin, walk, spin, walk), searched on the episodes given: the upper
bound of what the paper's posture-only state can reach on a path that goes one way per experiment.

``turn_deg`` defaults to 7.5 deg, half the paper's 15 deg "Ahead" bin [ours]: at 15 deg the
oracle would only start turning once the target has already left "Ahead"; at half the bin it
corrects while the target is still counted ahead.

Every controller is a ``TensorDictModule`` writing ``"action"`` that runs on
:class:`envs.LeggedRobotEnv` (physics) and :class:`envs.PostureModelEnv` (model) alike, and
starts from the env's start posture (all 0)::

    policy = reference_policy("oracle")
    LeggedRobotEnv(target="moving").rollout(100, policy)
    evaluate_references(physics_env=env, model_env_factory=make, episodes=4, hold_steps=5)
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from envs.gaits import GAITS, gait_sequence
from envs.posture import NUM_GENE_VALUES, NUM_LEGS

from .measures import Episode, beyond_side_bin_share, evaluate_policy, summarize

REFERENCES = ("stationary", "straight", "random", "oracle")
STRAIGHT_GAIT = "fastest"
"""The ``straight`` controller's gait (a name of ``envs.gaits.GAITS``): the fastest straight gait found."""
ORACLE_GAITS = ("spin_left", "fastest", "spin_right")
"""The ``oracle``'s gaits (turn left, walk, turn right; names of ``envs.gaits.GAITS``, cycles of one
length): the fastest turns in place and the fastest straight gait found."""
"""The reference controllers, in the order tables list them."""
ORACLE_TURN_DEG = 7.5
"""Default bearing (deg) past which the oracle turns: half the paper's 15 deg Ahead bin [ours]."""


def _phase(step_index: torch.Tensor, length: int) -> torch.Tensor:
    """``step_index [..., 1]`` -> gait phase ``[...]`` (0..length-1)."""
    return step_index.squeeze(-1).to(torch.int64) % length


class StationaryActor(nn.Module):
    """``posture [..., 12] -> action [..., 12]``: the posture the robot is in (it never moves)."""

    def forward(self, posture: torch.Tensor) -> torch.Tensor:
        return posture.clone()


class StraightActor(nn.Module):
    """``step_index [..., 1] -> action [..., 12]``: the posture of gait ``gait`` (default
    :data:`STRAIGHT_GAIT`) for that step."""

    def __init__(self, gait: str = STRAIGHT_GAIT):
        super().__init__()
        if gait not in GAITS:
            raise ValueError(f"unknown gait {gait!r}; choose one of {sorted(GAITS)}")
        self.register_buffer("cycle", GAITS[gait]())

    def forward(self, step_index: torch.Tensor) -> torch.Tensor:
        return self.cycle.to(step_index.device)[_phase(step_index, self.cycle.shape[0])]


class RandomActor(nn.Module):
    """``posture [..., 12] -> action [..., 12]``: uniform random genes from ``generator`` (CPU)."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.generator = generator

    def forward(self, posture: torch.Tensor) -> torch.Tensor:
        genes = torch.randint(0, NUM_GENE_VALUES, posture.shape, generator=self.generator, dtype=torch.int64)
        return genes.to(posture.device)


class OracleActor(nn.Module):
    """``(target_bearing [..., 1], step_index [..., 1], posture [..., 12]) -> action [..., 12]``:
    turn toward the target while it is more than ``turn_deg`` off the heading, walk otherwise.

    ``gaits``: (turn left, walk, turn right), names of ``envs.gaits.GAITS`` with cycles of one
    length ``k`` (default :data:`ORACLE_GAITS`; ``("turn_left", "forward", "turn_right")``: the
    canonical gaits). The gait is chosen at the start of each ``k``-step cycle (``step_index % k == 0``)
    and kept for the cycle: the current posture tells which gait's previous phase it is. Choosing every step
    chatters between turn and walk steps near the threshold, and in physics a walk step right
    after a turn step barely moves the robot (one left episode, default target: max gain 18.5
    choosing per step, 20.6 per cycle; about 33 either way on the model).
    """

    def __init__(self, turn_deg: float = ORACLE_TURN_DEG, gaits: tuple[str, str, str] = ORACLE_GAITS):
        super().__init__()
        if not 0.0 <= turn_deg < 180.0:
            raise ValueError(f"turn_deg must be in [0, 180), got {turn_deg}")
        unknown = [g for g in gaits if g not in GAITS]
        if len(gaits) != 3 or unknown:
            raise ValueError(f"gaits must be 3 names of envs.gaits.GAITS (turn left, walk, turn right), got {gaits!r}; "
                             f"choose from {sorted(GAITS)}")
        cycles = [GAITS[g]() for g in gaits]
        if len({c.shape[0] for c in cycles}) != 1:
            raise ValueError(f"the oracle's gaits must have cycles of one length, got {[c.shape[0] for c in cycles]}")
        self.turn_deg = float(turn_deg)
        self.gaits = tuple(gaits)
        # gait g's posture at phase p: cycles[g, p]; g = 0 turn left, 1 walk, 2 turn right
        self.register_buffer("cycles", torch.stack(cycles))

    def gait_of(self, bearing_deg: torch.Tensor) -> torch.Tensor:
        """``[...]`` gait index for a bearing: 0 turn left (``L_z > turn_deg``), 1 forward, 2 turn right."""
        left = bearing_deg > self.turn_deg
        right = bearing_deg < -self.turn_deg
        return torch.where(left, 0, torch.where(right, 2, 1))

    def forward(self, target_bearing: torch.Tensor, step_index: torch.Tensor, posture: torch.Tensor) -> torch.Tensor:
        cycles = self.cycles.to(posture.device)
        phase = _phase(step_index, cycles.shape[1])
        chosen = self.gait_of(target_bearing.squeeze(-1))
        # the gait whose previous phase is the current posture (-1: none, e.g. at the start)
        previous = cycles[:, (phase - 1) % cycles.shape[1]]                    # [3, ..., 12]
        in_gait = (previous == posture.unsqueeze(0)).all(-1)                  # [3, ...]
        current = torch.where(in_gait.any(0), in_gait.to(torch.int64).argmax(0), -1)
        keep = (phase != 0) & (current >= 0)
        gait = torch.where(keep, current, chosen)
        return cycles[gait, phase]


def reference_policy(name: str, *, seed: int = 0, turn_deg: float = ORACLE_TURN_DEG,
                     oracle_gaits: tuple[str, str, str] = ORACLE_GAITS, straight_gait: str = STRAIGHT_GAIT,
                     ) -> TensorDictModule:
    """The reference controller ``name`` (one of :data:`REFERENCES`) as a ``TensorDictModule``.

    ``seed`` seeds the ``random`` controller's generator (the others draw nothing); ``turn_deg``
    is the ``oracle``'s turning threshold.
    """
    if name == "stationary":
        return TensorDictModule(StationaryActor(), in_keys=["posture"], out_keys=["action"])
    if name == "straight":
        return TensorDictModule(StraightActor(straight_gait), in_keys=["step_index"], out_keys=["action"])
    if name == "random":
        actor = RandomActor(torch.Generator().manual_seed(int(seed)))
        return TensorDictModule(actor, in_keys=["posture"], out_keys=["action"])
    if name == "oracle":
        return TensorDictModule(
            OracleActor(turn_deg, oracle_gaits), in_keys=["target_bearing", "step_index", "posture"], out_keys=["action"]
        )
    raise ValueError(f"unknown reference controller {name!r}; valid choices: {', '.join(REFERENCES)}")


def evaluate_references(
    *, physics_env, model_env_factory, episodes: int, hold_steps: int, names=REFERENCES, seed: int = 0,
    turn_deg: float = ORACLE_TURN_DEG, side_bin_share: bool = False,
) -> dict[str, dict]:
    """Evaluate the reference controllers ``names`` on the moving target, like a learned controller.

    Each runs ``episodes`` episodes with the sides of :func:`~qdsega_torch.evaluation.measures.alternating_sides`
    from the all-0 start posture, in physics (``physics_env``, a ``LeggedRobotEnv``; ``None`` to
    skip physics) and on the model (``model_env_factory(batch, start_genes)`` -> ``PostureModelEnv``).

    Returns ``{name: summary}``, each summary the structure a learned configuration's result has:
    :func:`~qdsega_torch.evaluation.measures.summarize` of the physics episodes (``left``, ``ahead``,
    ``right`` in percent, ``max_gain`` mean / std / min / max, ``episodes``) with the model's
    summary under ``"model"``; without physics only ``{"model": ...}``; ``model_env_factory=None``
    skips the model (no ``"model"``). The ``random`` controller's generator is seeded with ``seed``
    for physics and again for the model. ``side_bin_share``: each summary also holds
    ``"beyond_side_bin"``, the percent of measured steps with the target beyond +/-45 deg
    (:func:`~qdsega_torch.evaluation.measures.beyond_side_bin_share`: eq. (6)'s -100 applies).
    """
    start = torch.zeros(NUM_LEGS, dtype=torch.int64)
    out = {}
    for name in names:
        phys_policy = reference_policy(name, seed=seed, turn_deg=turn_deg)
        model_policy = reference_policy(name, seed=seed, turn_deg=turn_deg)
        phys, model, _, _ = evaluate_policy(
            phys_policy, start, physics_env=physics_env, model_env_factory=model_env_factory, episodes=episodes,
            hold_steps=hold_steps, model_policy=model_policy,
        )
        summary = summarize(phys) if phys else {}
        if side_bin_share and phys:
            summary["beyond_side_bin"] = beyond_side_bin_share(phys)
        if model_env_factory is not None:
            summary["model"] = summarize(model)
            if side_bin_share:
                summary["model"]["beyond_side_bin"] = beyond_side_bin_share(model)
        out[name] = summary
    return out


# ------------------------------------------------------------------ the posture-only optimum [ours]
POSTURE_OPTIMUM_KS = tuple(range(0, 33, 4))
"""Default (first) spin lengths ``k`` (steps) of :func:`posture_only_optimum`: 0 (no first spin) to 32 in
whole 4-step cycles of the spins (about 2.1 deg a step in physics). On the default path one spin then
the walk was best at k = 28 in physics (30 % Ahead over both sides); longer single spins (32 to 48)
had the target Ahead 5-7 % of the steps."""
POSTURE_OPTIMUM_WALKS = (8, 16, 24)
"""Default walk lengths ``j`` (steps) between two spins: ``spin k, walk j, spin k2, walk``."""
POSTURE_OPTIMUM_K2S = (16, 24, 32)
"""Default second spin lengths ``k2`` (steps). With them the search has ``9 + 9 x 3 x 3 = 90`` candidates
a side; in physics two spins reached twice one spin's Ahead share on the default path
(docs/algorithm.md section 10)."""

Segment = tuple[str, "int | None"]
"""One part of a gait composition: ``(gait, steps)``, a name of ``envs.gaits.GAITS`` played from its phase 0
for ``steps`` steps; the last part's ``steps`` is ``None`` (to the episode's end)."""


def _check_side(side) -> int:
    if isinstance(side, bool) or side not in (1, -1):
        raise ValueError(f"side must be +1 (left) or -1 (right), got {side!r}")
    return int(side)


def _check_segments(segments) -> tuple[Segment, ...]:
    segs = tuple((g, n) for g, n in segments)
    if not segs:
        raise ValueError("segments must hold at least one (gait, steps) pair")
    for i, (gait, steps) in enumerate(segs):
        if gait not in GAITS:
            raise ValueError(f"unknown gait {gait!r}; choose one of {sorted(GAITS)}")
        if i == len(segs) - 1:
            if steps is not None:
                raise ValueError(f"the last segment plays to the episode's end: its steps must be None, got {steps!r}")
        elif isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"segment {i}'s steps must be an int >= 0 (only the last one is None), got {steps!r}")
    return segs


def _composition_table(segments: tuple[Segment, ...]) -> tuple[torch.Tensor, int, int]:
    """(the finite parts' postures then one cycle of the last gait ``[F + C, 12]``, F, C)."""
    parts = [gait_sequence(g, n) for g, n in segments[:-1]]
    last = GAITS[segments[-1][0]]()
    finite = sum(n for _, n in segments[:-1])
    return torch.cat(parts + [last]), finite, last.shape[0]


def _composition_index(t: torch.Tensor, finite, cycle) -> torch.Tensor:
    return torch.where(t < finite, t, finite + (t - finite) % cycle)


def gait_composition(segments, steps: int) -> torch.Tensor:
    """``[steps, 12]`` int64: the postures of a composition of named gaits, step by step.

    ``segments``: ``[(gait, n), ..., (gait, None)]``: each part plays ``n`` steps of the named gait
    (``envs.gaits.GAITS``) from its phase 0; the last one plays from its phase 0 to the end, cycled::

        gait_composition([("spin_left", 8), ("fastest", None)], 100)   # spin 8 steps, then walk
    """
    table, finite, cycle = _composition_table(_check_segments(segments))
    return table[_composition_index(torch.arange(int(steps)), finite, cycle)]


class PostureOptimumActor(nn.Module):
    """``(target_side [..., 1], step_index [..., 1]) -> action [..., 12]``: a fixed open-loop posture
    sequence for each target side, ``sequences = {+1: segments, -1: segments}`` (compositions of named
    gaits, :func:`gait_composition`; one side is enough), e.g. the posture-only optimum's
    (:func:`posture_only_optimum`).

    It reads the target's side only to pick which side's sequence it replays; on a path that goes one
    way per experiment (``target_side="per-experiment"``) that is one sequence per experiment, whatever
    the target does: what a controller of the paper's posture-only state can do. A side it has no
    sequence for is a ``ValueError``.
    """

    def __init__(self, sequences):
        super().__init__()
        sequences = dict(sequences)
        if not sequences:
            raise ValueError("sequences must give the segments of at least one side (+1 left, -1 right)")
        tables, finite, cycle, present = [], [], [], []
        for side in (1, -1):
            if side in sequences:
                table, f, c = _composition_table(_check_segments(sequences[side]))
            else:
                table, f, c = torch.zeros(1, NUM_LEGS, dtype=torch.int64), 0, 1
            tables.append(table)
            finite.append(f)
            cycle.append(c)
            present.append(side in sequences)
        for side in sequences:
            _check_side(side)
        self.sequences = {int(s): tuple(sequences[s]) for s in sequences}
        length = max(t.shape[0] for t in tables)
        padded = torch.stack([torch.cat((t, t[-1:].expand(length - t.shape[0], NUM_LEGS))) for t in tables])
        self.register_buffer("tables", padded)                       # [2, L, 12]: row 0 left, 1 right
        self.register_buffer("finite", torch.tensor(finite))
        self.register_buffer("cycle", torch.tensor(cycle))
        self.register_buffer("present", torch.tensor(present))

    def forward(self, target_side: torch.Tensor, step_index: torch.Tensor) -> torch.Tensor:
        side = target_side.reshape(step_index.shape).squeeze(-1).to(torch.int64).cpu()
        if bool(((side != 1) & (side != -1)).any()):
            raise ValueError(f"target_side must be +1 or -1, got {side.unique().tolist()}")
        row = (side == -1).to(torch.int64)
        if not bool(self.present[row].all()):
            missing = sorted({int(s) for s, r in zip(side.reshape(-1), row.reshape(-1)) if not self.present[r]})
            raise ValueError(f"no posture sequence for side(s) {missing}; it has {sorted(self.sequences)}")
        t = step_index.squeeze(-1).to(torch.int64).cpu()
        index = _composition_index(t, self.finite[row], self.cycle[row])
        return self.tables[row, index].to(step_index.device)


def posture_optimum_policy(sequences) -> TensorDictModule:
    """:class:`PostureOptimumActor` of ``sequences`` (``{side: segments}``) as a ``TensorDictModule``
    reading ``"target_side"`` and ``"step_index"`` and writing ``"action"``."""
    return TensorDictModule(PostureOptimumActor(sequences), in_keys=["target_side", "step_index"],
                            out_keys=["action"])


def _check_steps(name: str, values, minimum: int) -> tuple[int, ...]:
    values = tuple(values)
    if any(isinstance(v, bool) or not isinstance(v, int) or v < minimum for v in values):
        raise ValueError(f"{name} must be ints >= {minimum}, got {list(values)}")
    if len(set(values)) != len(values):
        raise ValueError(f"{name} must not repeat a value, got {list(values)}")
    return values


def posture_optimum_candidates(side: int, *, ks=POSTURE_OPTIMUM_KS, walks=POSTURE_OPTIMUM_WALKS,
                               k2s=POSTURE_OPTIMUM_K2S, gaits: tuple[str, str, str] = ORACLE_GAITS) -> list[dict]:
    """The search space of :func:`posture_only_optimum` for ``side``, in its order.

    ``gaits``: (turn left, walk, turn right), names of ``envs.gaits.GAITS`` (default
    :data:`ORACLE_GAITS`: the spins and the fastest gait); the turn toward ``side`` is the spin.
    For every ``k`` in ``ks``: ``spin k, walk`` (``k = 0``: the walk alone); with ``walks`` and
    ``k2s`` (both or neither) also, for every ``(k, j, k2)``: ``spin k, walk j, spin k2, walk``.
    Each candidate: ``{"name", "k", "walk", "k2", "segments"}`` (``walk``, ``k2``: ``None`` for the
    one-spin ones; ``segments``: ``[[gait, steps], ..., [gait, None]]``, :func:`gait_composition`).
    """
    side = _check_side(side)
    unknown = [g for g in gaits if g not in GAITS]
    if len(gaits) != 3 or unknown:
        raise ValueError(f"gaits must be 3 names of envs.gaits.GAITS (turn left, walk, turn right), got {gaits!r}; "
                         f"choose from {sorted(GAITS)}")
    ks = _check_steps("ks", ks, 0)
    if not ks:
        raise ValueError("ks must hold at least one spin length (steps >= 0)")
    walks, k2s = _check_steps("walks", walks, 1), _check_steps("k2s", k2s, 1)
    if bool(walks) != bool(k2s):
        raise ValueError(f"walks and k2s go together (spin k, walk j, spin k2, walk): give both or neither, "
                         f"got walks={list(walks)}, k2s={list(k2s)}")
    spin, walk = (gaits[0] if side == 1 else gaits[2]), gaits[1]
    out = [{"name": f"{spin} {k} + {walk}", "k": k, "walk": None, "k2": None, "segments": [[spin, k], [walk, None]]}
           for k in ks]
    out += [{"name": f"{spin} {k} + {walk} {j} + {spin} {k2} + {walk}", "k": k, "walk": j, "k2": k2,
             "segments": [[spin, k], [walk, j], [spin, k2], [walk, None]]}
            for k in ks for j in walks for k2 in k2s]
    return out


def best_candidate(candidates) -> int:
    """Index of the candidate with the largest ``"ahead"`` (the Tables' Ahead share), ties: the largest
    ``"max_gain"``, then the first."""
    if not candidates:
        raise ValueError("no candidates to choose from")
    best = 0
    for i, c in enumerate(candidates):
        b = candidates[best]
        if (c["ahead"], c["max_gain"]) > (b["ahead"], b["max_gain"]):
            best = i
    return best


def _scores(measures: list[dict]) -> dict:
    counts = torch.stack([m["counts"] for m in measures]).sum(0)
    return {**summarize(measures), "counts": [int(c) for c in counts], "beyond_side_bin": beyond_side_bin_share(measures)}


def posture_only_optimum(side: int, env_factory, *, ks=POSTURE_OPTIMUM_KS, walks=POSTURE_OPTIMUM_WALKS,
                         k2s=POSTURE_OPTIMUM_K2S, gaits: tuple[str, str, str] = ORACLE_GAITS, episodes=None,
                         log=None) -> dict:
    """The posture-only optimum for one target side [ours]: the best fixed posture sequence of a small
    search space of compositions of named gaits (:func:`posture_optimum_candidates`: ``spin k, walk``
    for ``k`` in ``ks``; optionally ``spin k, walk j, spin k2, walk``), each candidate played from the
    all-0 start posture on ``episodes`` and scored by the Tables 1-2 measures; the best has the largest
    Ahead share (ties: the largest max gain, then the first in the search order; :func:`best_candidate`).

    It is the upper bound, within this search space, of what a controller of the paper's posture-only
    state can reach on that path: such a controller replays one open-loop posture sequence whatever the
    target does, so on a path that goes one way per experiment nothing it learns can beat the best fixed
    sequence, and the search gives a lower estimate of that best [ours].

    Args:
        side: +1 (the target goes left) or -1 (right).
        env_factory: ``(batch, start_genes) -> env``, called once per candidate (and the env closed
            after it): a one-robot env (``batch_size == ()``, a ``LeggedRobotEnv``: full physics)
            plays the episodes one after another, a batched one (``PostureModelEnv``) all at once.
            The env's task holds the path (its ``hold_steps`` starts the measures).
        ks, walks, k2s, gaits: the search space (keyword-only; :func:`posture_optimum_candidates`).
        episodes: :class:`~qdsega_torch.evaluation.measures.Episode` s, all to ``side`` (e.g.
            ``evaluation_episodes(n, seed=s, side=side)``); default one episode with no start yaw
            (physics is deterministic), the protocol of the path table (``target_paths.score_paths``).
        log: called with a line per candidate, or ``None``.

    Returns ``{"side", "gaits", "search": {"ks", "walks", "k2s"}, "episodes": [[side, start_yaw_deg]],
    "hold_steps", "k", "best", "candidates"}``: ``candidates`` every candidate of the search order with
    its scores (:func:`~qdsega_torch.evaluation.measures.summarize`'s ``left`` / ``ahead`` / ``right``
    and max gain, ``counts`` [left, ahead, right], ``beyond_side_bin`` %); ``best`` the chosen one
    (its ``segments`` rebuild it: :func:`posture_optimum_policy` ``({side: best["segments"]})``);
    ``k`` its first spin's length. Deterministic: the same inputs give the same result.
    """
    side = _check_side(side)
    candidates = posture_optimum_candidates(side, ks=ks, walks=walks, k2s=k2s, gaits=gaits)
    episodes = [Episode(side, 0.0)] if episodes is None else list(episodes)
    if not episodes or any(not isinstance(ep, Episode) or ep.side != side for ep in episodes):
        raise ValueError(f"episodes must be a non-empty list of Episode, all to side {side:+d}, got {episodes!r}")
    start = torch.zeros(NUM_LEGS, dtype=torch.int64)
    records, hold = [], None
    for i, candidate in enumerate(candidates):
        policy = posture_optimum_policy({side: candidate["segments"]})
        env = env_factory(len(episodes), start)
        try:
            hold = env.task_config.hold_steps
            if env.batch_size == torch.Size([]):
                measures = evaluate_policy(policy, start, physics_env=env, model_env_factory=None,
                                           episodes=episodes, hold_steps=hold)[0]
            else:
                measures = evaluate_policy(policy, start, physics_env=None, model_env_factory=lambda _b, _s: env,
                                           episodes=episodes, hold_steps=hold)[1]
        finally:
            env.close()
        records.append({**candidate, **_scores(measures)})
        if log is not None:
            r = records[-1]
            log(f"[{i + 1}/{len(candidates)}] side {side:+d} {r['name']}: Ahead {r['ahead']:.1f} %, "
                f"max gain {r['max_gain']:.2f}")
    best = best_candidate(records)
    return {"side": side, "gaits": list(gaits), "search": {"ks": list(ks), "walks": list(walks), "k2s": list(k2s)},
            "episodes": [[ep.side, ep.start_yaw_deg] for ep in episodes], "hold_steps": hold,
            "k": records[best]["k"], "best": records[best], "candidates": records}


def posture_optimum_summary(results) -> dict:
    """The posture-only optimum over both sides, as the Tables pool the left- and right-going episodes:
    from each side's :func:`posture_only_optimum` result, its best's counts pooled (``left``,
    ``ahead``, ``right`` %), its max gain averaged over all the episodes, and each side's ``k``."""
    results = list(results)
    if not results:
        raise ValueError("no posture-only optimum results to pool")
    counts = torch.tensor([r["best"]["counts"] for r in results], dtype=torch.float64).sum(0)
    pct = 100.0 * counts / counts.sum().clamp_min(1.0)
    episodes = sum(r["best"]["episodes"] for r in results)
    gain = sum(r["best"]["max_gain"] * r["best"]["episodes"] for r in results) / episodes
    beyond = sum(r["best"]["beyond_side_bin"] * sum(r["best"]["counts"]) for r in results) / counts.sum().clamp_min(1.0)
    out = {label: round(float(p), 2) for label, p in zip(("left", "ahead", "right"), pct)}
    out.update(max_gain=round(float(gain), 3), beyond_side_bin=round(float(beyond), 2), episodes=episodes,
               k={("left" if r["side"] == 1 else "right"): r["k"] for r in results},
               best={("left" if r["side"] == 1 else "right"): r["best"]["name"] for r in results})
    return out
