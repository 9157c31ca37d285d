"""Generated block: the posture-only optimum [ours] on the current moving target, and issue 26's path
criteria on it (``docs/algorithm.md`` section 10).

Source (committed): ``docs/results/posture_optimum.json``, written by
``python recipes/calibrate_target.py --posture-optimum --json docs/results/posture_optimum.json``
(:func:`qdsega_torch.evaluation.target_paths.posture_optimum_report`).
"""

from __future__ import annotations

from ..registry import fragment

POSTURE_OPTIMUM = "docs/results/posture_optimum.json"
SIDES = ("left", "right")
REFERENCES = ("stationary", "straight", "oracle")


def _best_single_spin(candidates: list[dict]) -> dict:
    """The best candidate that turns once (``spin k, fastest``), by the search's own order (Ahead, then max gain)."""
    single = [c for c in candidates if c.get("walk") is None]
    return max(single, key=lambda c: (c["ahead"], c["max_gain"]))


@fragment("posture-optimum", POSTURE_OPTIMUM)
def posture_optimum(report: dict) -> str:
    task, episodes, row = report["task"], report["episodes"], report["row"]["physics"]
    lines = [f"Measured in full physics on the current default path ({task['moving_path']}, "
             f"{task['sweep_deg']:g} deg, {task['target_speed']:g} units per step, calibration "
             f"`{task['calibration']}`; {episodes['per_side']} episode(s) per side, start yaw within "
             f"+/-{episodes['yaw_deg']:g} deg):", "",
             "| controller | side | sequence | Left % | Ahead % | Right % | max gain | target beyond +/-45 deg % |",
             "|---|---|---|---|---|---|---|---|"]
    for side in SIDES:
        search = report["posture_optimum"][side]
        best = search["best"]
        lines.append(f"| posture-only optimum [ours] | {side} | `{best['name']}` | {best['left']:.1f} | "
                     f"{best['ahead']:.1f} | {best['right']:.1f} | {best['max_gain']:.2f} | {best['beyond_side_bin']:.1f} |")
        one = _best_single_spin(search["candidates"])
        lines.append(f"| best single turn | {side} | `{one['name']}` | {one['left']:.1f} | {one['ahead']:.1f} | "
                     f"{one['right']:.1f} | {one['max_gain']:.2f} | {one['beyond_side_bin']:.1f} |")
    po = row["posture_optimum"]
    lines.append(f"| posture-only optimum, both sides | | | {po['left']:.1f} | {po['ahead']:.1f} | {po['right']:.1f} | "
                 f"{po['max_gain']:.2f} | {po['beyond_side_bin']:.1f} |")
    for name in REFERENCES:
        r = row[name]
        lines.append(f"| reference: {name} | both | | {r['left']:.1f} | {r['ahead']:.1f} | {r['right']:.1f} | "
                     f"{r['max_gain']:.2f} | {r['beyond_side_bin']:.1f} |")
    n = sum(len(report["posture_optimum"][s]["candidates"]) for s in SIDES)
    lines += ["", f"{n} candidates searched. Issue 26's criteria on this path (section 0):", ""]
    for key, c in report["criteria"].items():
        if key == "all":
            continue
        lines.append(f"- {c['controller']} {c['measure']} {c['value']:.1f} {c['op']} {c['threshold']:g} "
                     f"({c['source']}): **{'pass' if c['pass'] else 'fail'}**")
    verdict = {True: "meets every criterion", False: "fails at least one criterion", None: "is not fully measured"}
    lines += ["", f"The path {verdict[report['criteria']['all']]}."]
    return "\n".join(lines)
