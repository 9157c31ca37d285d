"""Generated blocks: PyBullet's world-heading dependence and how much history a step needs (``docs/robot.md``,
"Physics is not rotation invariant").

Sources (committed): ``docs/results/learned_model/heading.json`` (``recipes/fidelity.py --heading``: the named
gaits from settles facing several world headings in both heading frames, random pairs measured facing each,
the oracle's moving-target steps beside their pairs), ``docs/results/learned_model/history.json`` and
``history-body.json`` (``recipes/fidelity.py --history [--heading-frame body]``: the named gaits walked by
order-k physics beside full physics) and ``docs/results/learned_model/held_out.json`` (the learned model's
error on unseen pairs, the scale the heading's effect is read against). The tables are the library's own
formatters.
"""

from __future__ import annotations

from envs.transitions.heading import format_heading_walks, format_pair_heading_errors
from envs.transitions.history import format_history_walks
from qdsega_torch.evaluation.heading_turns import format_oracle_turns

from ..registry import fragment

HEADING = "docs/results/learned_model/heading.json"
HISTORY = "docs/results/learned_model/history.json"
HISTORY_BODY = "docs/results/learned_model/history-body.json"
HELD_OUT = "docs/results/learned_model/held_out.json"
SHARE, DEGREES = 0.05, 5.0
"""Issue 25's gait aim: 100-step distance within 5 % of full physics (spins: their centre barely moves, so
heading alone), heading within 5 deg."""


def _within(walk: dict, truth: dict) -> bool:
    distance_ok = abs(truth["forward_m"]) < 0.1 or abs(walk["forward_m"] - truth["forward_m"]) <= SHARE * abs(truth["forward_m"])
    return distance_ok and abs(walk["heading_deg"] - truth["heading_deg"]) <= DEGREES


def _orders_line(table: dict) -> str:
    names = [n for n in next(iter(table.values())) if n != "full physics"]
    counts = {n: sum(_within(row[n], row["full physics"]) for row in table.values()) for n in names}
    return (f"Gaits within {100 * SHARE:.0f} % and {DEGREES:g} deg of full physics, of {len(table)}: "
            + ", ".join(f"{n}: {c}" for n, c in counts.items()) + ".")


@fragment("physics-heading-walks", HEADING)
def heading_walks(report: dict) -> str:
    """The named gaits from settles facing each world heading, PyBullet as it is and in the body frame."""
    world, body = report["gaits"]["world"], report["gaits"]["body"]
    fastest = world["fastest"]
    spread = {frame: max(abs(w["forward_m"] - t["0"]["forward_m"]) for t in table.values() for w in t.values())
              for frame, table in (("world", world), ("body", body))}
    return "\n\n".join([
        "PyBullet as it is (`heading_frame=\"world\"`):", format_heading_walks(world, steps=report["steps"]),
        "The body heading frame (`heading_frame=\"body\"`, the simulated body turned back to face +x after every step):",
        format_heading_walks(body, steps=report["steps"]),
        f"The fastest gait walks {fastest['0']['forward_m']:.3f} m facing 0 deg and {fastest['45']['forward_m']:.3f} m "
        f"facing 45 deg ({fastest['45']['heading_deg']:+.1f} deg: it veers back toward the world's x axis); facing 90 deg "
        f"it repeats 0 deg. Over every gait and heading the distance moves by up to {spread['world']:.3f} m from the "
        f"0-deg walk in the world frame and {spread['body']:.3f} m in the body frame."])


@fragment("physics-heading-pairs", HEADING, HELD_OUT)
def heading_pairs(report: dict, held_out: dict) -> str:
    """Random pairs measured facing each heading against facing +x, beside the learned model's held-out error."""
    pairs = report["pairs"]
    learned = held_out["rows"]["learned"]
    worst = max((r for h, r in pairs["rows"].items() if h != "90"), key=lambda r: r["dyaw_mae_deg"])
    return (format_pair_heading_errors(pairs)
            + f"\n\nThe learned model's error on unseen pairs (all measured facing +x, `held_out.json`): dx "
              f"{learned['dx_mae_mm']:.2f} mm, dyaw {learned['dyaw_mae_deg']:.3f} deg. Turning the settle by up to 45 deg "
              f"moves a pair's yaw by up to {worst['dyaw_mae_deg']:.3f} deg on average, "
              f"{worst['dyaw_mae_deg'] / learned['dyaw_mae_deg']:.1f} times that: no pair model can know it.")


@fragment("physics-heading-oracle", HEADING)
def heading_oracle(report: dict) -> str:
    """The oracle's moving-target steps beside their pairs, in both heading frames."""
    turns = report["oracle_turns"]
    return "\n\n".join(format_oracle_turns(turns[frame]) for frame in ("world", "body"))


@fragment("physics-history", HISTORY, HISTORY_BODY)
def history(world: dict, body: dict) -> str:
    """The named gaits walked by order-k physics beside full physics, in both heading frames."""
    for name, report, frame in (("history.json", world, "world"), ("history-body.json", body, "body")):
        if report.get("heading_frame") != frame:
            raise ValueError(f"{name}: made in the {report.get('heading_frame')!r} heading frame, not {frame!r}")
    return "\n\n".join([
        "PyBullet as it is (the world frame):", format_history_walks(world["gaits"], steps=world["steps"]),
        _orders_line(world["gaits"]),
        "The body heading frame (full physics and every history simulated facing +x):",
        format_history_walks(body["gaits"], steps=body["steps"]), _orders_line(body["gaits"])])


HEADING_REPLAY = "docs/results/fixed_target-learned-exact-paper-100x200/heading_replay.json"
"""``recipes/replay_gap.py --run <the run> --heading-frames``: the paper-protocol run's final controllers (before
the closure) replayed in full physics in both heading frames."""


@fragment("fixed-target-heading-replay", HEADING_REPLAY)
def heading_replay(report: dict) -> str:
    """The final controllers' replay ratios in both heading frames and the paired body-minus-world gain."""
    lines = ["| method | experiments | replay ratio, world frame: mean (lowest; below 0.75) | body frame | "
             "physics gain, body minus world (paired) | final heading, mean absolute: world / body |",
             "|---|---|---|---|---|---|"]
    for method, m in report["methods"].items():
        world, body = m["replay_ratio"]["world"], m["replay_ratio"]["body"]
        diff = m["body_minus_world_gain"]
        lo, hi = diff["ci"]
        body_heading = sum(abs(h) for h in m["body"]["heading_deg"]) / m["experiments"]
        lines.append(
            f"| {method} | {m['experiments']} | {world['mean']:.3f} ({world['lowest']:.2f}; {world['below_0_75']}) | "
            f"{body['mean']:.3f} ({body['lowest']:.2f}; {body['below_0_75']}) | {diff['mean']:+.2f} [{lo:+.2f}, {hi:+.2f}], "
            f"p = {diff['test']['p_value']:.2g} | {m['world_heading_abs_mean_deg']:.1f} / {body_heading:.1f} deg |")
    return "\n".join(lines) + ("\n\nThe controllers the run ended with (before its closure), each replayed once on the "
                               "fixed target from its start individual; 95 % percentile bootstrap interval over "
                               "experiments, paired permutation test.")
