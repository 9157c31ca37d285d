"""Fidelity of the transition models: full physics vs composed model steps.

QDSEGA learns on a *model* of the robot. Two exist: the measured model
(:class:`envs.transitions.measured_model.PostureTransitionModel`: every step ``src -> dst`` measured once
in physics, from a canonical settle at ``src``) and the quasi-static model
(:class:`envs.transitions.quasi_static.QuasiStaticModel`: the robot as a statically stable walker, from its
geometry alone). On either, trajectories are made by composing body-frame deltas
(:func:`envs.frames.compose`). The real robot carries history from step to step (foot contacts,
slip, body sway), so model and physics drift apart. This recipe measures how far, for both
models (the comparison maths is :mod:`envs.transitions.fidelity`).

For each posture sequence ``p_1 .. p_N`` (the start posture ``p_0`` is all zeros):

- **physics**: one :class:`envs.robot.LeggedRobot`, ``reset(p_0)`` once at pose (0, 0, 0),
  then ``step_posture(p_i)`` for every posture, no resets in between;
- **model** (measured, and quasi-static): start at the physics robot's settled pose, compose the
  deltas of ``(p_0, p_1), (p_1, p_2), ...``.

Reported per sequence and model (:func:`envs.transitions.fidelity.sequence_metrics`):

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

The targets, for the measured model on the canonical gaits: ``position_error_pct <= 10`` and
``heading_error_deg <= 10``. The quasi-static model is an idealisation with one calibrated
factor (``recipes/calibrate_quasi_static.py``); its numbers are reported, not held to them.

Per pair (``quasi_static.pairs``): over every pair measured in physics that was stored in
``--cache-dir`` *before* this run (e.g. by GA runs; the pairs this run measures would only
repeat the sequences), the quasi-static model's deltas against the measured ones: Pearson
correlation of dx, dy and dyaw, the least-squares slope, RMSE, and the fraction of pairs whose
stuck flags agree (:func:`envs.transitions.fidelity.pair_agreement`). An empty cache (a fresh machine) is
reported as such and skipped.

``--trade-off`` repeats the canonical-gait check of the measured model for a few RobotConfig
variants and also reports the physics speed (ms per env step) and whether the robot still meets
its walking requirements (forward gait >= 1 body length with ``|heading| < 15`` deg, each turn
>= 90 deg the right way, no belly contact), to compare the defaults with nearby settings: speed
vs fidelity margin. ``physics_cpu_ms_per_step`` (process CPU time) is the steadier speed figure
on a loaded machine; the wall-clock one is reported too.

    python recipes/fidelity.py --json /tmp/fid.json
    python recipes/fidelity.py --trade-off --variants "default;substeps=30;substeps=45;global_cfm=8e-3"
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from envs.transitions.fidelity import (
    HEADING_TARGET_DEG, POSITION_TARGET_PCT, cached_pairs, check_sequence, default_denominator, model_rollout,
    pair_agreement, physics_rollout, sequence_metrics,
)
from envs.gaits import gait_sequence
from envs.posture import NUM_LEGS
from envs.transitions.quasi_static import QuasiStaticModel
from envs.robot import LeggedRobot, RobotConfig
from qdsega_torch.runs.recipe_run import atomic_write_json, cli, parse_dataclass_args

__all__ = [
    "Args", "CANONICAL_GAITS", "SPEED_GAITS", "DEFAULT_VARIANTS", "DEFAULT_CACHE_DIR", "POSITION_TARGET_PCT", "HEADING_TARGET_DEG",
    "default_denominator", "sequence_metrics", "measure_fidelity", "random_walks", "quasi_static_pairs",
    "fidelity_report", "walking_requirements", "parse_variants", "trade_off", "main",
]

CANONICAL_GAITS = ("forward", "turn_left", "turn_right")
SPEED_GAITS = ("wave3", "fastest")
"""Reported beside the canonical gaits, without targets: the 3-phase wave (the fastest gait
the quasi-static model walks; its slip is fitted on it and the forward gait) and the fastest gait
found (``envs.gaits.fastest_cycle``, 40 units of the default task), which pushes with landing legs."""
RANDOM_POPULATION = 50
DEFAULT_VARIANTS = "default;substeps=30;substeps=45;global_cfm=8e-3;solver_iterations=30"
"""Default ``--variants`` of ``--trade-off`` (5 variants, ~15 s each)."""
DEFAULT_CACHE_DIR = str(Path(__file__).resolve().parents[1] / ".cache" / "transitions")
"""The repository's persistent transition cache."""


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
    cache_dir: str = DEFAULT_CACHE_DIR
    """Transition cache: the measured model persists its pairs here, and the quasi-static model is
    compared per pair with every pair stored here before the run."""
    trade_off: bool = False
    """Instead of the fidelity report: speed vs canonical-gait fidelity for a few RobotConfig variants."""
    variants: str = DEFAULT_VARIANTS
    """Trade-off variants: ``;``-separated, each ``default`` or ``field=value[,field=value]`` over
    RobotConfig(); setting ``substeps`` alone also sets ``min_substeps`` to it (fixed-length steps)."""

    def validate(self) -> "Args":
        if self.steps < 1:
            raise ValueError(f"--steps must be >= 1, got {self.steps}")
        if self.random_walks < 0:
            raise ValueError(f"--random-walks must be >= 0, got {self.random_walks}")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        return self


# =============================================================================== rollouts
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
    from envs.transitions.measured_model import PostureTransitionModel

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
    from envs.transitions.measured_model import PostureTransitionModel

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


# =============================================================================== the report
def random_walks(count: int, steps: int, seed: int = 0, population: int = RANDOM_POPULATION) -> dict[str, torch.Tensor]:
    """``count`` walks of ``steps`` postures, each picking uniformly random individuals of one random
    ``population``-individual population (``random_population`` with a seeded generator)."""
    from qdsega_torch.ga.operators import random_population

    gen = torch.Generator().manual_seed(seed)
    pop = random_population((), population, generator=gen)  # [population, 12]
    return {f"random_walk_{i}": pop[torch.randint(0, pop.shape[0], (steps,), generator=gen)] for i in range(count)}


def canonical_sequences(steps: int) -> dict[str, torch.Tensor]:
    return {name: gait_sequence(name, steps) for name in CANONICAL_GAITS}


def _walks_summary(walk_list: list[dict], walks: int, steps: int, seed: int) -> dict:
    def mean(key):
        return float(np.mean([w[key] for w in walk_list])) if walk_list else None

    return {
        "count": walks,
        "steps": steps,
        "population": RANDOM_POPULATION,
        "seed": seed,
        "headline_denominator": "head_path",
        "mean_position_error_pct": mean("position_error_pct"),
        "mean_position_error_pct_of_centre_distance": mean("position_error_pct_of_centre_distance"),
        "mean_position_error_m": mean("position_error_m"),
        "mean_heading_error_deg": mean("heading_error_deg"),
        "walks": walk_list,
    }


def fidelity_report(steps: int = 100, walks: int = 5, seed: int = 0, config: RobotConfig | None = None, *,
                    workers: int = 1, cache_dir: str | None = None) -> dict:
    """The full report written by ``--json``: the measured model per canonical gait and random walk
    (top level, with the targets), and ``"quasi_static"``: the same for the quasi-static model, plus
    its per-pair agreement with the pairs in ``cache_dir`` (read before this run measures anything)."""
    config = config or RobotConfig()
    quasi = QuasiStaticModel(config)
    pairs = quasi_static_pairs(quasi, cache_dir)
    gaits = {**canonical_sequences(steps), **{name: gait_sequence(name, steps) for name in SPEED_GAITS}}
    rw = random_walks(walks, steps, seed)
    res = measure_fidelity({**gaits, **rw}, config, workers=workers, cache_dir=cache_dir, quasi_static=quasi)
    qs = {name: res[name].pop("quasi_static") for name in res}
    report = {name: res[name] for name in CANONICAL_GAITS + SPEED_GAITS}
    report["random_walks"] = _walks_summary([dict(name=name, **res[name]) for name in rw], walks, steps, seed)
    report["targets"] = {"position_error_pct_max": POSITION_TARGET_PCT, "heading_error_deg_max": HEADING_TARGET_DEG,
                         "applies_to": list(CANONICAL_GAITS)}
    report["targets_met"] = all(report[g]["targets_met"] for g in CANONICAL_GAITS)
    report["quasi_static"] = {
        "kind": quasi.kind,
        "config": quasi.quasi_static.to_dict(),
        "digest": quasi.digest,
        **{name: qs[name] for name in CANONICAL_GAITS + SPEED_GAITS},
        "random_walks": _walks_summary([dict(name=name, **qs[name]) for name in rw], walks, steps, seed),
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
    args = parse_dataclass_args(Args, argv, description=__doc__).validate()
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
        atomic_write_json(args.json, out)
        print(f"wrote {args.json}", file=sys.stderr)
    return out


if __name__ == "__main__":
    cli(main, "fidelity")
