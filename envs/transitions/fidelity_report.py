"""The fidelity report: both transition models against full physics, per gait and random walk.

The comparison maths (rollouts, the gap of one sequence, per-pair agreement) is
:mod:`envs.transitions.fidelity`; this module runs it over whole posture sequences and formats
the result (``recipes/fidelity.py`` prints it):

- :func:`measure_fidelity`: posture sequences through physics and a model (measured, and
  optionally quasi-static), one physics rollout each; the gap per sequence.
- :func:`quasi_static_pairs`: the quasi-static model against every pair measured and cached.
- :func:`fidelity_report` / :func:`format_report`: the canonical gaits (with targets), the speed
  gaits and given random walks, on both models; its text table.

The random walks are drawn by the caller (``qdsega_torch.evaluation.fidelity.random_walks``
draws them over a random GA population): this layer knows no GA.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from ..gaits import gait_sequence
from ..posture import NUM_LEGS
from ..robot import LeggedRobot, RobotConfig
from .fidelity import (
    HEADING_TARGET_DEG, POSITION_TARGET_PCT, cached_pairs, check_sequence, default_denominator, model_rollout,
    pair_agreement, physics_rollout, sequence_metrics,
)
from .quasi_static import QuasiStaticModel

__all__ = [
    "CANONICAL_GAITS", "SPEED_GAITS", "measure_fidelity", "quasi_static_pairs", "canonical_sequences",
    "walks_summary", "fidelity_report", "format_report",
]

CANONICAL_GAITS = ("forward", "turn_left", "turn_right")
"""The gaits held to the targets (``POSITION_TARGET_PCT``, ``HEADING_TARGET_DEG``) on the measured model."""
SPEED_GAITS = ("wave3", "fastest")
"""Reported beside the canonical gaits, without targets: the 3-phase wave (the fastest gait
the quasi-static model walks; its slip is fitted on it and the forward gait) and the fastest gait
found (``envs.gaits.fastest_cycle``, 40 units of the default task), which pushes with landing legs."""


def measure_fidelity(sequences: Mapping[str, torch.Tensor], config: RobotConfig | None = None, *,
                     denominators: Mapping[str, str] | None = None, start=None, model=None, workers: int = 1,
                     cache_dir: str | None = None, robot: LeggedRobot | None = None,
                     quasi_static: QuasiStaticModel | None = None) -> dict:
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
        quasi_static: also compare this model with the same physics rollouts.

    Returns name -> :func:`sequence_metrics` plus ``physics_ms_per_step``,
    ``physics_cpu_ms_per_step``, ``belly_steps_physics`` and ``stuck_steps_model``; with
    ``quasi_static``, also ``"quasi_static"``: the same for that model.
    """
    from .measured_model import PostureTransitionModel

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
        seqs = {name: check_sequence(seq) for name, seq in sequences.items()}
        # measure every pair the sequences need in one call (one settle per source, pooled with workers)
        if seqs:
            start_t = torch.as_tensor(start).reshape(1, NUM_LEGS)
            src = torch.cat([torch.cat([start_t, s[:-1]]) for s in seqs.values()])
            dst = torch.cat(list(seqs.values()))
            model.prefetch(src, dst)
            model.flush()
        for name, seq in seqs.items():
            phys = physics_rollout(robot, seq, start)
            denominator = denominators.get(name, default_denominator(name))

            def compare(m) -> dict:
                mod = model_rollout(m, seq, start, phys["poses"][0])
                out = sequence_metrics(phys["poses"], mod["poses"], head_offset=config.head_offset,
                                       denominator=denominator, model_deltas=mod["deltas"])
                out.update(belly_steps_physics=int(phys["belly"].sum()), stuck_steps_model=int(mod["stuck"].sum()))
                return out

            m = compare(model)
            n = len(seq)
            m.update(physics_ms_per_step=1e3 * phys["step_seconds"] / n,
                     physics_cpu_ms_per_step=1e3 * phys["step_cpu_seconds"] / n)
            if quasi_static is not None:
                m["quasi_static"] = compare(quasi_static)
            results[name] = m
    finally:
        if own_robot:
            robot.close()
        if own_model:
            model.close()
    return results


def quasi_static_pairs(quasi_static: QuasiStaticModel, cache_dir: str | None) -> dict:
    """The quasi-static model against every pair measured in physics and stored in ``cache_dir``
    (:func:`envs.transitions.fidelity.pair_agreement`); ``{"pairs": 0, "note": ...}`` when there are none."""
    from .measured_model import PostureTransitionModel

    if cache_dir is None:
        return {"pairs": 0, "note": "no --cache-dir: per-pair agreement skipped"}
    with PostureTransitionModel(quasi_static.config, workers=1, cache_dir=cache_dir, private_cache=True) as measured:
        src, dst = cached_pairs(measured)
        where = str(measured.cache_dir)
        if len(src) == 0:
            return {"pairs": 0, "cache_dir": where,
                    "note": f"no measured pairs in {where} (a fresh machine?): per-pair agreement skipped"}
        physics = measured(src, dst)  # all cached: nothing is measured
        assert measured.misses == 0
    return {"cache_dir": where, **pair_agreement(physics, quasi_static(src, dst))}


def canonical_sequences(steps: int) -> dict[str, torch.Tensor]:
    """name -> ``[steps, 12]`` postures of each canonical gait."""
    return {name: gait_sequence(name, steps) for name in CANONICAL_GAITS}


def walks_summary(walk_list: list[dict], *, steps: int, info: Mapping | None = None) -> dict:
    """The random walks' part of the report: ``count``, ``steps``, then ``info`` (how the walks were
    drawn, e.g. ``population`` and ``seed``), the mean errors over the walks and the walks themselves."""

    def mean(key):
        return float(np.mean([w[key] for w in walk_list])) if walk_list else None

    return {
        "count": len(walk_list),
        "steps": steps,
        **dict(info or {}),
        "headline_denominator": "head_path",
        "mean_position_error_pct": mean("position_error_pct"),
        "mean_position_error_pct_of_centre_distance": mean("position_error_pct_of_centre_distance"),
        "mean_position_error_m": mean("position_error_m"),
        "mean_heading_error_deg": mean("heading_error_deg"),
        "walks": walk_list,
    }


def fidelity_report(steps: int = 100, random_walks: Mapping[str, torch.Tensor] | None = None,
                    config: RobotConfig | None = None, *, workers: int = 1, cache_dir: str | None = None,
                    walks_info: Mapping | None = None) -> dict:
    """The full report (``recipes/fidelity.py --json``): the measured model per canonical gait, speed
    gait and random walk (top level, with the targets), and ``"quasi_static"``: the same for the
    quasi-static model, plus its per-pair agreement with the pairs in ``cache_dir`` (read before this
    run measures anything).

    Args:
        steps: postures per gait sequence.
        random_walks: name -> ``[steps, 12]`` postures of each random walk (e.g.
            :func:`qdsega_torch.evaluation.fidelity.random_walks`; default none).
        config: the robot (default ``RobotConfig()``).
        workers, cache_dir: of the measured model (:func:`measure_fidelity`).
        walks_info: how the walks were drawn, recorded in the walks' summary (:func:`walks_summary`).
    """
    config = config or RobotConfig()
    rw = dict(random_walks or {})
    quasi = QuasiStaticModel(config)
    pairs = quasi_static_pairs(quasi, cache_dir)
    gaits = {**canonical_sequences(steps), **{name: gait_sequence(name, steps) for name in SPEED_GAITS}}
    res = measure_fidelity({**gaits, **rw}, config, workers=workers, cache_dir=cache_dir, quasi_static=quasi)
    qs = {name: res[name].pop("quasi_static") for name in res}
    report = {name: res[name] for name in CANONICAL_GAITS + SPEED_GAITS}
    report["random_walks"] = walks_summary([dict(name=name, **res[name]) for name in rw], steps=steps, info=walks_info)
    report["targets"] = {"position_error_pct_max": POSITION_TARGET_PCT, "heading_error_deg_max": HEADING_TARGET_DEG,
                         "applies_to": list(CANONICAL_GAITS)}
    report["targets_met"] = all(report[g]["targets_met"] for g in CANONICAL_GAITS)
    report["quasi_static"] = {
        "kind": quasi.kind,
        "config": quasi.quasi_static.to_dict(),
        "digest": quasi.digest,
        **{name: qs[name] for name in CANONICAL_GAITS + SPEED_GAITS},
        "random_walks": walks_summary([dict(name=name, **qs[name]) for name in rw], steps=steps, info=walks_info),
        "pairs": pairs,
    }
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


def _fmt_table(report: dict, *, targeted: bool) -> list[str]:
    head = (f"{'sequence':<12} {'centre':>7} {'headpth':>7} {'pos err':>7} {'%centre':>8} {'%head':>7} {'denom':>6} "
            f"{'yaw phys':>8} {'yaw mdl':>8} {'yaw er':>6} {'belly':>5} {'stuck':>5} {'ok':>4}")
    lines = [head, "-" * len(head)]
    for g in CANONICAL_GAITS:
        lines.append(_fmt_row(g, report[g], targeted))
    for g in SPEED_GAITS:
        if g in report:  # a report saved without the speed gaits lists the canonical ones only
            lines.append(_fmt_row(g, report[g], targeted=False))
    rw = report["random_walks"]
    for w in rw["walks"]:
        lines.append(_fmt_row(w["name"].replace("random_walk_", "walk "), w, targeted=False))
    if rw["walks"]:
        lines.append(f"random walks: mean position error {rw['mean_position_error_pct']:.1f}% of head path "
                     f"({rw['mean_position_error_pct_of_centre_distance']:.1f}% of centre distance, "
                     f"{rw['mean_position_error_m']:.3f} m), mean heading error {rw['mean_heading_error_deg']:.1f} deg")
    return lines


def format_report(report: dict) -> str:
    """The report as text tables: the measured model, then the quasi-static model and its per-pair agreement."""
    lines = ["distances in m, angles in deg; pos err as % of the centre's straight-line distance and of the head's path;",
             "denom = the headline one; belly = physics steps with belly contact, stuck = model steps flagged stuck;",
             f"ok = headline err <= {POSITION_TARGET_PCT:g}% and yaw err <= {HEADING_TARGET_DEG:g} deg (canonical gaits only)",
             "", "measured model (PostureTransitionModel) vs physics:"]
    lines += _fmt_table(report, targeted=True)
    lines.append(f"canonical-gait targets met: {report['targets_met']}")
    qs = report.get("quasi_static")
    if qs is not None:
        lines += ["", f"quasi-static model (QuasiStaticModel, displacement_scale {qs['config']['displacement_scale']}) "
                      "vs physics (an idealised model: not held to the targets):"]
        lines += _fmt_table(qs, targeted=False)
        p = qs["pairs"]
        if p["pairs"] == 0:
            lines.append(f"per pair: {p['note']}")
        else:
            c = p["correlation"]
            fmt = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
            lines.append(f"per pair, over {p['pairs']} pairs measured in physics ({p['cache_dir']}): correlation "
                         f"dx {fmt(c['dx'])}, dy {fmt(c['dy'])}, dyaw {fmt(c['dyaw'])}; stuck flags agree on "
                         f"{100 * p['stuck_agreement']:.1f}% (stuck: physics {100 * p['stuck_reference']:.1f}%, "
                         f"quasi-static {100 * p['stuck_candidate']:.1f}%)")
    return "\n".join(lines)
