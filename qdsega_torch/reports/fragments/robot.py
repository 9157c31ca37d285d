"""Generated blocks: the robot, its transition models against physics, and the gait search.

Sources (all committed): ``docs/results/fidelity.json`` (``recipes/fidelity.py --cache-dir DIR``:
the canonical and speed gaits from rest, random walks, per-pair agreement of the quasi-static
model), ``docs/results/fidelity-on-policy.json`` (``recipes/fidelity.py --on-policy``: the models'
error on the steps controllers take) and ``docs/results/gait_search/results.json``
(``recipes/gait_search.py``: the wave-gait family, the best in full physics).

fidelity.json stores each sequence's final poses and the physics path's distance, not the
distance a model walked; every sequence starts from the same canonical settle, so
:func:`shared_start` recovers that start from the physics legs and :func:`model_distance_m`
measures the models from it (exact to float rounding, and checked: a report whose sequences do not
share a start is an error rather than a wrong number).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from envs.searches.gait_search import compact

from ..registry import fragment

FIDELITY = "docs/results/fidelity.json"
ON_POLICY = "docs/results/fidelity-on-policy.json"
GAIT_SEARCH = "docs/results/gait_search/results.json"

STRAIGHT_GAITS = ("forward", "wave3", "fastest")
"""fidelity.json's gaits that walk (their position error is a share of the distance)."""
TURNS = ("turn_left", "turn_right")
"""fidelity.json's gaits that turn on the spot (position error as a share of the head's path)."""
MODEL_NAMES = {"physics": "physics-measured", "quasi-static": "quasi-static", "learned": "learned"}
"""How the documents name the transition models of fidelity-on-policy.json."""


# ================================================================================ reading the JSON
def field(data: Mapping, path: str, *, source: str):
    """``data``'s value at the dotted ``path`` (``"quasi_static.forward.centre_distance_m"``), or a
    KeyError naming the source file and the missing key: a renamed field in a rerun must stop the
    rendering, not print a stale or empty cell."""
    value = data
    walked = []
    for key in path.split("."):
        walked.append(key)
        if not isinstance(value, Mapping) or key not in value:
            raise KeyError(f"{source}: no '{'.'.join(walked)}' (a fragment reads '{path}')")
        value = value[key]
    return value


def _sequences(report: Mapping, *, source: str) -> list[Mapping]:
    """Every physics path of a fidelity report: the named gaits present and the random walks."""
    named = [report[name] for name in STRAIGHT_GAITS + TURNS if name in report]
    return named + list(field(report, "random_walks.walks", source=source))


def shared_start(report: Mapping, *, source: str = FIDELITY, tolerance_m: float = 1e-6) -> tuple[float, float]:
    """The start point (x, y) every sequence of ``report`` walked from: the point at each sequence's
    ``centre_distance_m`` from its ``physics_final_pose`` (least squares over all of them).

    The fidelity recipe resets every sequence to the same canonical settle but records only final
    poses; the distances pin the start down. Raises a ValueError if fewer than three sequences are
    given or they do not share a start within ``tolerance_m``."""
    seqs = _sequences(report, source=source)
    if len(seqs) < 3:
        raise ValueError(f"{source}: {len(seqs)} sequences cannot locate their common start (3 needed)")
    ends = np.array([field(s, "physics_final_pose", source=source)[:2] for s in seqs], dtype=np.float64)
    dist = np.array([field(s, "centre_distance_m", source=source) for s in seqs], dtype=np.float64)
    # |e_i - s|^2 = d_i^2, minus the same for sequence 0: linear in s
    a = 2.0 * (ends[1:] - ends[0])
    b = (ends[1:] ** 2).sum(1) - (ends[0] ** 2).sum() - (dist[1:] ** 2 - dist[0] ** 2)
    start, *_ = np.linalg.lstsq(a, b, rcond=None)
    misfit = float(np.abs(np.linalg.norm(ends - start, axis=1) - dist).max())
    if not misfit <= tolerance_m:
        raise ValueError(f"{source}: the sequences do not share one start (misfit {misfit:.2e} m > {tolerance_m:g} m)")
    return float(start[0]), float(start[1])


def model_distance_m(seq: Mapping, start: Sequence[float], *, source: str = FIDELITY) -> float:
    """How far the model walked the sequence: its final pose's distance from the shared start."""
    x, y = field(seq, "model_final_pose", source=source)[:2]
    return math.hypot(x - start[0], y - start[1])


def _denominator(seq: Mapping, *, source: str) -> str:
    return "distance" if field(seq, "headline_denominator", source=source) == "centre_distance" else "head path"


def _signed(value: float, fmt: str = "+.1f") -> str:
    return f"{value:{fmt}}"


# ================================================================================ fidelity, from rest
def _physics_cell(seq: Mapping, *, source: str, turn: bool) -> str:
    heading = _signed(field(seq, "heading_physics_deg", source=source))
    return f"{heading} deg" if turn else f"{field(seq, 'centre_distance_m', source=source):.3f} m, {heading} deg"


def _model_cell(seq: Mapping, start, *, source: str, turn: bool) -> str:
    heading = _signed(field(seq, "heading_model_deg", source=source))
    return f"{heading} deg" if turn else f"{model_distance_m(seq, start, source=source):.3f} m, {heading} deg"


def fidelity_table(report: Mapping, *, source: str = FIDELITY, model: str = "measured",
                   gaits: Sequence[str] = ("forward", "turn_left", "turn_right"),
                   walks_label: str = "random walks ({count}, random {population}-posture population)") -> str:
    """One model against physics per sequence (docs/robot.md's layout): ``model="measured"`` reads the
    top level of the report, ``"quasi-static"`` its ``quasi_static`` part. Physics is the same in both."""
    part = report if model == "measured" else field(report, "quasi_static", source=source)
    start = shared_start(report, source=source)
    title = "model" if model == "measured" else "quasi-static"
    lines = [f"| sequence | physics | {title} | position error | heading error |", "|---|---|---|---|---|"]
    for name in gaits:
        seq = field(part, name, source=source)
        turn = name in TURNS
        lines.append(f"| {name.replace('_', ' ')} | {_physics_cell(seq, source=source, turn=turn)} | "
                     f"{_model_cell(seq, start, source=source, turn=turn)} | "
                     f"{field(seq, 'position_error_pct', source=source):.1f}% of {_denominator(seq, source=source)} | "
                     f"{field(seq, 'heading_error_deg', source=source):.1f} deg |")
    walks = field(part, "random_walks", source=source)
    label = walks_label.format(count=field(walks, "count", source=source),
                               population=field(walks, "population", source=source))
    lines.append(f"| {label} | | | {field(walks, 'mean_position_error_pct', source=source):.1f}% of head path | "
                 f"{field(walks, 'mean_heading_error_deg', source=source):.1f} deg |")
    return "\n".join(lines)


@fragment("robot-fidelity-measured", FIDELITY)
def robot_fidelity_measured(report: dict) -> str:
    """docs/robot.md: the physics-measured model against physics, and whether the targets hold (the
    report's own ``targets_met``, so the word follows the numbers)."""
    source = FIDELITY
    targets = field(report, "targets", source=source)
    start = shared_start(report, source=source)
    forward = field(report, "forward", source=source)
    walked, physics = model_distance_m(forward, start), field(forward, "centre_distance_m", source=source)
    holds = "holds" if field(report, "targets_met", source=source) else "does not hold"
    travel = "over-predicts" if walked > physics else "under-predicts"
    return (fidelity_table(report, walks_label="random walks ({count}, random {population}-posture population)")
            + f"\n\nThe target ({field(targets, 'position_error_pct_max', source=source):g}% and "
              f"{field(targets, 'heading_error_deg_max', source=source):g} deg on the canonical gaits) {holds}; the "
              f"model {travel} the forward gait's travel ({walked:.3f} m against {physics:.3f} m in physics).")


@fragment("robot-fidelity-quasi-static", FIDELITY)
def robot_fidelity_quasi_static(report: dict) -> str:
    """docs/robot.md: the quasi-static model (at the slip the report records) against physics, the
    speed gaits included: the fastest gait is where it fails."""
    return fidelity_table(report, model="quasi-static", gaits=("forward", "wave3", "fastest", "turn_left", "turn_right"),
                          walks_label="random walks ({count}, as above)")


def _readme_cell(seq: Mapping, start, *, source: str, turn: bool) -> str:
    err = f"{field(seq, 'position_error_pct', source=source):.1f}% of {_denominator(seq, source=source)}"
    return f"{_model_cell(seq, start, source=source, turn=turn)}; {err}, {field(seq, 'heading_error_deg', source=source):.1f} deg"


@fragment("robot-gaits", FIDELITY)
def robot_gaits(report: dict) -> str:
    """README: the canonical and speed gaits on both models, against physics, in one table."""
    source = FIDELITY
    start = shared_start(report, source=source)
    qs = field(report, "quasi_static", source=source)
    body_length = field(report, "robot_config.body_length", source=source)
    labels = {"forward": "forward", "wave3": "wave3 (3-phase wave)", "fastest": "fastest (`fastest_cycle()`)",
              "turn_left": "turn left", "turn_right": "turn right"}
    lines = ["| gait | physics | measured-transition model: its walk; position, heading error | quasi-static model |",
             "|---|---|---|---|"]
    for name in ("forward", "wave3", "fastest", "turn_left", "turn_right"):
        phys = field(report, name, source=source)
        turn = name in TURNS
        physics = _physics_cell(phys, source=source, turn=turn)
        if name == "forward":
            physics = physics.replace(" m,", f" m ({field(phys, 'centre_distance_m', source=source) / body_length:.2f} "
                                             "body lengths),", 1)
        if turn:
            physics = f"on the spot ({field(phys, 'centre_distance_m', source=source):.3f} m), {physics}"
        lines.append(f"| {labels[name]} | {physics} | {_readme_cell(phys, start, source=source, turn=turn)} | "
                     f"{_readme_cell(field(qs, name, source=source), start, source=source, turn=turn)} |")
    cells = []
    for part in (report, qs):
        w = field(part, "random_walks", source=source)
        cells.append(f"{field(w, 'mean_position_error_pct', source=source):.1f}% of head path, "
                     f"{field(w, 'mean_heading_error_deg', source=source):.1f} deg")
    w = field(report, "random_walks", source=source)
    lines.append(f"| {field(w, 'count', source=source)} random walks, random {field(w, 'population', source=source)}"
                 f"-posture population | | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


@fragment("robot-qs-pairs", FIDELITY)
def robot_qs_pairs(report: dict) -> str:
    """README and docs/robot.md: the quasi-static model per posture pair against every pair of the
    transition cache the report read (a sentence; with no cache the report says so and so does this)."""
    source = FIDELITY
    pairs = field(report, "quasi_static.pairs", source=source)
    if not field(pairs, "pairs", source=source):
        return f"Per pair: not measured ({field(pairs, 'note', source=source)})."
    c = field(pairs, "correlation", source=source)
    corr = ", ".join(f"{'n/a' if c[k] is None else format(c[k], '.2f')} ({k})" for k in ("dx", "dy", "dyaw"))
    corr = corr.rsplit(", ", 1)[0] + " and " + corr.rsplit(", ", 1)[1]
    return (f"Per posture pair, over the {field(pairs, 'pairs', source=source):,} pairs of the transition cache it read, "
            f"the quasi-static motions correlate {corr} with the measured ones, and the stuck flags agree on "
            f"{100 * field(pairs, 'stuck_agreement', source=source):.1f}% of the pairs (stuck: physics "
            f"{100 * field(pairs, 'stuck_reference', source=source):.1f}%, quasi-static "
            f"{100 * field(pairs, 'stuck_candidate', source=source):.1f}%).")


def _reach(report: Mapping, *, calibration_units: float, source: str) -> dict:
    """The quasi-static model's reach in the fastest-gait unit: ``calibration_units`` (40, the paper's
    maximum gain) are what the fastest gait walks in physics."""
    start = shared_start(report, source=source)
    qs = field(report, "quasi_static", source=source)
    fastest_physics = field(report, "fastest.centre_distance_m", source=source)
    walked = {name: model_distance_m(field(qs, name, source=source), start) for name in ("forward", "wave3", "fastest")}
    physics = {name: field(report, f"{name}.centre_distance_m", source=source) for name in walked}
    return {"slip": field(qs, "config.displacement_scale", source=source), "walked": walked, "physics": physics,
            "fastest_physics": fastest_physics,
            "wave3_units": calibration_units * walked["wave3"] / fastest_physics,
            "error_pct": {n: 100.0 * (walked[n] - physics[n]) / physics[n] for n in walked},
            "in_reach": max(walked.values()) >= fastest_physics}


@fragment("robot-qs-summary", FIDELITY)
def robot_qs_summary(report: dict, *, calibration_units: float = 40.0) -> str:
    """README: the quasi-static model's slip, its errors on the two gaits it is fitted on, and what it
    makes of the fastest gait (whether the task's 40 units are in its reach follows from the numbers)."""
    r = _reach(report, calibration_units=calibration_units, source=FIDELITY)
    reach = ("so on it the fixed task's {u:g} units are in reach" if r["in_reach"] else
             "so on it the fixed task's {u:g} units are out of reach").format(u=calibration_units)
    return (f"The quasi-static model's one free parameter, the foot slip ({r['slip']:g}), leaves the forward gait at "
            f"{r['error_pct']['forward']:+.1f} % ({r['walked']['forward']:.3f} m against {r['physics']['forward']:.3f} m) "
            f"and the 3-phase wave (`wave3`, {r['physics']['wave3']:.3f} m in physics) at {r['error_pct']['wave3']:+.1f} % "
            f"({r['walked']['wave3']:.3f} m). It walks the fastest gait found (`fastest_cycle()`, "
            f"{r['fastest_physics']:.3f} m per 100 physics steps, {calibration_units:g} units of the default fixed task) "
            f"{r['walked']['fastest']:.3f} m, and wave3, its fastest gait of the search, gains {r['wave3_units']:.1f} of "
            f"those units: {reach}.")


@fragment("robot-qs-reach", FIDELITY)
def robot_qs_reach(report: dict, *, calibration_units: float = 40.0) -> str:
    """docs/robot.md: the ceiling the quasi-static model puts on a gain in the fastest-gait unit."""
    r = _reach(report, calibration_units=calibration_units, source=FIDELITY)
    return (f"On it (slip {r['slip']:g}, `docs/results/fidelity.json`) `fastest_cycle()` walks {r['walked']['fastest']:.3f} m "
            f"in 100 steps and the 3-phase wave {r['walked']['wave3']:.3f} m, which physics puts at "
            f"{r['physics']['wave3']:.3f} m; so no gait of the search gains more than about {r['walked']['wave3']:.3f} / "
            f"{r['fastest_physics']:.3f} x {calibration_units:g} = {r['wave3_units']:.1f} units of the default "
            f"calibration on it, unless the model learns landing pushes.")


# ================================================================================ the gait search
GAIT_ROWS = ("wave4-1", "wave4-2", "wave4-4", "wave4-9", "wave3-12", "wave3-21", "wave3-15", "forward")
"""The search's gaits docs/robot.md shows: the fastest, the fastest of other cycles, the stance-stroke
3-phase waves and the canonical gait."""
GAIT_LABELS = {"wave4-1": "`fastest_cycle()`", "forward": "canonical forward"}
FIDELITY_TWINS = {"wave4-1": "fastest", "wave3-21": "wave3", "forward": "forward"}
"""The search's gaits that fidelity.json also walked (from the same start, so their physics agree)."""


def _phase(phase_map: Sequence[int], k: int) -> str:
    terms = [f"{'' if c == 1 else c}{v}" for c, v in zip(phase_map[:2], ("r", "s")) if c]
    body = " + ".join(terms) or "0"
    return f"({body}) mod {k}" if len(terms) > 1 else f"{body} mod {k}"


def _gait_label(gait: Mapping, labels: Mapping[str, str], *, source: str) -> str:
    name = field(gait, "name", source=source)
    if name in labels:
        return labels[name]
    k = field(gait, "phases", source=source)
    cycle = " ".join(str(g) for g in field(gait, "leg_cycle", source=source))
    return f"wave{k}, cycle {cycle}, phase {_phase(field(gait, 'phase_map', source=source), k)}"


@fragment("robot-gait-search", GAIT_SEARCH, FIDELITY)
def robot_gait_search(search: dict, report: dict, *, rows: Sequence[str] = GAIT_ROWS,
                      labels: Mapping[str, str] = GAIT_LABELS, twins: Mapping[str, str] = FIDELITY_TWINS,
                      twin_tolerance_m: float = 1e-3) -> str:
    """docs/robot.md: the search's fastest gaits in physics and on both models.

    The quasi-static column comes from fidelity.json where it walked the gait (``twins``; the two
    physics distances must agree within ``twin_tolerance_m``, so a wrong pairing is an error): that
    report records the model's slip, the search's own quasi-static walk does not and is marked ``*``."""
    gaits = {g["name"]: g for g in field(search, "search.gaits", source=GAIT_SEARCH)}
    best = field(search, "summary.best.name", source=GAIT_SEARCH)
    start = shared_start(report, source=FIDELITY)
    lines = ["| gait | k | physics | yaw | model | q-s | genes (postures of 12 genes, leg 0 first) |",
             "|---|---|---|---|---|---|---|"]
    marked = False
    for name in rows:
        if name not in gaits:
            raise KeyError(f"{GAIT_SEARCH}: no gait named {name!r} in 'search.gaits'")
        g = gaits[name]
        phys = field(g, "physics", source=GAIT_SEARCH)
        if name in twins:
            twin = field(report, twins[name], source=FIDELITY)
            gap = abs(field(twin, "centre_distance_m", source=FIDELITY) - field(phys, "distance_m", source=GAIT_SEARCH))
            if gap > twin_tolerance_m:
                raise ValueError(f"{name} of {GAIT_SEARCH} and {twins[name]} of {FIDELITY} walk {gap:.4f} m apart in "
                                 "physics: not the same gait")
            qs = f"{model_distance_m(field(report, f'quasi_static.{twins[name]}', source=FIDELITY), start):.3f} m"
        else:
            qs = f"{field(g, 'quasi_static.distance_m', source=GAIT_SEARCH):.3f} m*"
            marked = True
        distance = f"{field(phys, 'distance_m', source=GAIT_SEARCH):.3f} m"
        lines.append(f"| {_gait_label(g, labels, source=GAIT_SEARCH)} | {field(g, 'phases', source=GAIT_SEARCH)} | "
                     f"{f'**{distance}**' if name == best else distance} | "
                     f"{field(phys, 'yaw_deg', source=GAIT_SEARCH):+.1f} deg | "
                     f"{field(g, 'physics_model.distance_m', source=GAIT_SEARCH):.3f} m | {qs} | "
                     f"`{compact(torch.tensor(field(g, 'cycle', source=GAIT_SEARCH)))}` |")
    slip = field(report, "quasi_static.config.displacement_scale", source=FIDELITY)
    note = (f"q-s: `docs/results/fidelity.json`'s quasi-static model (slip {slip:g}) on the gaits it walked"
            + ("; * the search's own quasi-static walk (`docs/results/gait_search/results.json`, which records no slip)."
               if marked else "."))
    return "\n".join(lines) + "\n\n" + note


# ================================================================================ on-policy fidelity
_ERROR_COLUMNS = (("steps", "steps", "d"), ("forward_mae_mm", "forward MAE mm", ".2f"),
                  ("lateral_mae_mm", "lateral MAE mm", ".2f"), ("yaw_mae_deg", "yaw MAE deg", ".2f"),
                  ("forward_bias_mm", "forward bias mm", "+.2f"), ("forward_ratio", "forward ratio", ".2f"),
                  ("turn_ratio", "turn ratio", ".2f"))


def on_policy_table(report: Mapping, *, model: str, group: str, source: str = ON_POLICY) -> str:
    """One model's error on one controller group's physics steps, by context (the JSON's order)."""
    table = field(report, f"errors.{model}.{group}", source=source)
    lines = ["| context | " + " | ".join(title for _, title, _ in _ERROR_COLUMNS) + " |",
             "|---|" + "---|" * len(_ERROR_COLUMNS)]
    for context, row in table.items():
        cells = []
        for key, _, fmt in _ERROR_COLUMNS:
            value = field(row, key, source=source)
            cells.append("-" if value is None else format(value, fmt))
        lines.append(f"| {context} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _register_on_policy(model: str, group: str, slug: str) -> None:
    def render(report: dict) -> str:
        return on_policy_table(report, model=model, group=group)

    render.__doc__ = f"docs/robot.md: the {model} model's error on the {group} steps, by context."
    render.__name__ = f"robot_on_policy_{slug.replace('-', '_')}"
    fragment(f"robot-on-policy-{slug}", ON_POLICY)(render)


for _model, _group, _slug in (("physics", "trained_on_physics", "physics-own"), ("physics", "oracle", "physics-oracle"),
                              ("quasi-static", "trained_on_quasi-static", "qs-own"),
                              ("quasi-static", "oracle", "qs-oracle"),
                              ("learned", "trained_on_learned", "learned-own"), ("learned", "oracle", "learned-oracle")):
    _register_on_policy(_model, _group, _slug)


def _span(values: Sequence[float], fmt: str) -> str:
    low, high = format(min(values), fmt), format(max(values), fmt)
    return low if low == high else f"{low}-{high}"


@fragment("robot-on-policy-episodes", ON_POLICY)
def robot_on_policy_episodes(report: dict) -> str:
    """docs/robot.md: per episode, the physics path against each model's prediction of its steps and
    the gains; learned controllers on the model they trained on, the oracle on every model."""
    source = ON_POLICY
    kinds = list(field(report, "config.models", source=source))
    own = field(report, "own", source=source)
    per_episode = field(report, "per_episode", source=source)
    gains = field(report, "gains", source=source)
    lines = ["| controllers | " + " | ".join(f"{MODEL_NAMES.get(k, k)} model" for k in kinds)
             + " | gain: physics / own model |", "|---|" + "---|" * (len(kinds) + 1)]
    for kind in kinds:
        group = field(own, kind, source=source)
        eps = field(per_episode, f"{kind}.{group}", source=source)
        g = field(gains, group, source=source)
        for e, ep in enumerate(eps):
            cell = (f"{field(ep, 'forward_physics_m', source=source):.3f} / {field(ep, 'forward_model_m', source=source):.3f} m, "
                    f"{field(ep, 'yaw_physics_deg', source=source):+.1f} / {field(ep, 'yaw_model_deg', source=source):+.1f} deg")
            cells = [cell if k == kind else "" for k in kinds]
            lines.append(f"| trained on {MODEL_NAMES.get(kind, kind)}, exp. {e} | " + " | ".join(cells)
                         + f" | {field(g, 'physics', source=source)[e]:.1f} / {field(g, f'model.{kind}', source=source)[e]:.1f} |")
    oracle = "oracle"
    if oracle in gains:
        cells = []
        for kind in kinds:
            eps = field(per_episode, f"{kind}.{oracle}", source=source)
            fwd_p = [field(e, "forward_physics_m", source=source) for e in eps]
            fwd_m = [field(e, "forward_model_m", source=source) for e in eps]
            yaw_p = [abs(field(e, "yaw_physics_deg", source=source)) for e in eps]
            yaw_m = [abs(field(e, "yaw_model_deg", source=source)) for e in eps]
            cells.append(f"forward {_span(fwd_p, '.2f')} / {_span(fwd_m, '.2f')} m, "
                         f"\\|yaw\\| {_span(yaw_p, '.0f')} / {_span(yaw_m, '.0f')} deg")
        g = field(gains, oracle, source=source)
        model_gains = field(g, "model", source=source)
        main, *others = kinds
        extra = "".join(f" ({MODEL_NAMES.get(k, k)}: {', '.join(f'{x:.1f}' for x in field(model_gains, k, source=source))})"
                        for k in others)
        gain = (", ".join(f"{x:.1f}" for x in field(g, "physics", source=source)) + " / "
                + ", ".join(f"{x:.1f}" for x in field(model_gains, main, source=source)) + extra)
        lines.append(f"| oracle, {len(field(g, 'physics', source=source))} episodes (max gain) | " + " | ".join(cells)
                     + f" | {gain} |")
    return "\n".join(lines)


@fragment("robot-on-policy-summary", ON_POLICY)
def robot_on_policy_summary(report: dict) -> str:
    """README: where each model's error on controllers' steps lies, in the numbers of the tables of
    docs/robot.md ("exact" only where the first step's errors are all zero)."""
    source = ON_POLICY
    measured = field(report, "errors.physics", source=source)
    own = field(measured, field(report, "own.physics", source=source), source=source)
    first = field(own, "first", source=source)
    exact = all(field(first, k, source=source) == 0 for k in ("forward_mae_mm", "lateral_mae_mm", "yaw_mae_deg"))
    allc = field(own, "all", source=source)
    turn, forward = field(allc, "turn_ratio", source=source), field(allc, "forward_ratio", source=source)
    mostly = " mostly in heading" if abs(1 - turn) > abs(1 - forward) else " mostly in forward motion"
    oracle_after = field(measured, "oracle.after_turn_1.forward_ratio", source=source)
    qs = field(report, "errors.quasi-static", source=source)
    qs_own = field(qs, field(report, "own.quasi-static", source=source), source=source)
    qs_first = field(qs_own, "first.forward_mae_mm", source=source)
    head = ("The measured model is exact on an episode's first step" if exact else
            f"The measured model is off by {field(first, 'forward_mae_mm', source=source):.2f} mm already on an "
            "episode's first step")
    return (f"{head} and wrong after it,{mostly} (in context its pairs turn the body {turn:.2f} of what it predicts "
            f"and move it {forward:.2f} of the forward motion; the oracle's first forward step after a turn moves "
            f"{oracle_after:.2f} of it); the quasi-static model is wrong from the first step ({qs_first:.2f} mm forward "
            f"error there; its own controllers make {field(qs_own, 'all.forward_ratio', source=source):.2f} of the "
            "forward progress it predicts)." + _learned_on_policy_words(report))


def _learned_on_policy_words(report: dict) -> str:
    """The learned model's turn and forward ratios in context (its own controllers, the oracle), when the
    report has it."""
    source = ON_POLICY
    if "learned" not in field(report, "config.models", source=source):
        return ""
    learned = field(report, "errors.learned", source=source)
    own = field(learned, f"{field(report, 'own.learned', source=source)}.all", source=source)
    oracle = field(learned, "oracle.all", source=source)
    return (f" On the learned model's own controllers physics turns {field(own, 'turn_ratio', source=source):.2f} of "
            f"what it predicts and makes {field(own, 'forward_ratio', source=source):.2f} of the forward motion (on "
            f"the oracle's steps {field(oracle, 'turn_ratio', source=source):.2f} and "
            f"{field(oracle, 'forward_ratio', source=source):.2f}).")
