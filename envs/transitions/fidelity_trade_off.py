"""Speed vs fidelity of RobotConfig variants: does the robot still walk, and how well do its models follow?

For each variant (:func:`parse_variants`): the physics speed (ms per env step), the measured
model's canonical-gait fidelity (:func:`envs.transitions.fidelity_report.measure_fidelity`) and
the walking requirements (:func:`walking_requirements`); :func:`format_trade_off` prints the rows
(``recipes/fidelity.py --trade-off``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping

from ..robot import RobotConfig
from .fidelity_report import CANONICAL_GAITS, canonical_sequences, measure_fidelity

__all__ = ["DEFAULT_VARIANTS", "walking_requirements", "parse_variants", "trade_off", "format_trade_off"]

DEFAULT_VARIANTS = "default;substeps=30;substeps=45;global_cfm=8e-3;solver_iterations=30"
"""Default variants of ``recipes/fidelity.py --trade-off`` (5 variants, ~15 s each)."""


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
    """The rows of :func:`trade_off` as a text table."""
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
