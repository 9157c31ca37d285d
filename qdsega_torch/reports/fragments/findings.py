"""Generated finding sentences that sit between the tables: what the task-sensitivity grid says about
canonical-80 and the unit, how Fig. 2's quasi-static mean curves rise and where the model's ceiling is,
what the on-policy fidelity tables say, and the quasi-static model's slip and wave3 reach.

Each sentence is a function of the committed JSON it quotes (through the helpers of the study modules:
:func:`.ga_studies._difference` / :func:`.ga_studies._relearned` for the verdict words,
:func:`.robot._reach` for the model's distances), so a rerun that changes a number changes the
sentence, and one that changes a verdict changes its word.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from ...stats.task_sensitivity import CROSSOVERS
from ...stats.verdict import HOLDS, NOT_ESTABLISHED
from ..registry import fragment
from .fixed_target import METHODS, QS_100x200, require
from .ga_studies import (ABLATION, CEILING_SHARE, FIG2_QS_C80, SENSITIVITY, _by_p, _difference, _keep_start, _mm, _metres,
                         _relearned)
from .robot import FIDELITY, MODEL_NAMES, ON_POLICY, _reach, field, model_distance_m, shared_start

__all__ = ["RISE_SHARE", "HISTORY_SHARE", "FLAT_UNITS", "rise_generation", "canonical_80_words", "task_sensitivity_unit",
           "task_sensitivity_reach", "fig2_qs_curves", "qs_ceiling", "robot_qs_slip", "robot_on_policy_findings"]

CALIBRATION_UNITS = 40.0
"""The paper's maximum gain: what the calibration gait walks in 100 physics steps."""
RISE_SHARE = 0.9
"""A mean curve "has climbed" at the first generation where it covers this share of its rise (generation 1
to the mean of the last 10 generations)."""
FLAT_UNITS = 2.0
"""A curve "stays flat" when its range over the generations is under this many units (5 % of 40)."""
CANONICAL = "canonical-80"
WHO = {"proposed": "neighboring (proposed) crossover's", "conventional": "conventional crossover's"}


# ================================================================================ task sensitivity
def _cell_of(results: Mapping, calibration: str) -> str:
    tasks = require(results, "config.tasks")
    found = [c for c in require(results, "cells") if require(tasks, c).get("calibration") == calibration
             and not _keep_start(results, c)]
    if not found:
        raise KeyError(f"{SENSITIVITY}: no cell at the {calibration!r} calibration")
    return found[0]


def _curve_range(curve: Sequence[float]) -> tuple[float, float]:
    return min(curve), max(curve)


def canonical_80_words(results: Mapping) -> str:
    """The canonical-80 cell in one sentence: where its gain starts (in the default's unit and in its own),
    whether both crossovers' mean curves stay flat, and the crossover and relearned verdicts."""
    name = _cell_of(results, CANONICAL)
    cell = require(results, f"cells.{name}")
    own_unit = require(results, f"config.tasks.{name}.unit_m")
    scale = require(results, "config.report_unit_m") / own_unit
    start = require(cell, "conventional.gain_at_1.mean")
    curves = {m: require(cell, f"{m}.gain_curve") for m in CROSSOVERS}
    lo = min(_curve_range(c)[0] for c in curves.values())
    hi = max(_curve_range(c)[1] for c in curves.values())
    flat = hi - lo < FLAT_UNITS
    word, numbers = _difference(cell)
    relearned = {m: _relearned(cell, m) for m in CROSSOVERS}
    better = [m for m in CROSSOVERS if relearned[m][0] == HOLDS]
    head = "nothing is selected" if flat and word == NOT_ESTABLISHED and not better else "the GA does select"
    shape = (f"stays flat with both crossovers (mean curves {lo:.2f} to {hi:.2f})" if flat else
             f"moves by up to {hi - lo:.1f} units (mean curves {lo:.2f} to {hi:.2f})")
    relearn = ("the final populations relearn better than the initial ones with neither crossover" if not better else
               f"the final populations relearn better with the {' and '.join(better)} crossover")
    return (f"**At {CANONICAL} {head}**: the gain starts at {start:.2f} in the default's unit ({start * scale:.1f} "
            f"of that calibration's own 40) and {shape}; the neighboring crossover's lead {word} ({numbers}), and "
            f"{relearn} ("
            + "; ".join(f"{m} {relearned[m][1]:+.2f}, p = {relearned[m][2]:.2g}" for m in CROSSOVERS) + ").")


@fragment("task-sensitivity-canonical-80", SENSITIVITY)
def task_sensitivity_canonical_80(results: dict) -> str:
    """docs/algorithm.md section 0: the canonical-80 cell's finding, as a list item."""
    return "- " + canonical_80_words(results)


@fragment("task-sensitivity-unit", SENSITIVITY)
def task_sensitivity_unit(results: dict) -> str:
    """Whether the unit changes the crossover verdict: for every D0 with cells in more than one unit
    (keep_start cells aside), each unit's verdict, and whether they agree."""
    tasks = require(results, "config.tasks")
    by_d0: dict[float, list[str]] = {}
    for c in require(results, "cells"):
        if not _keep_start(results, c):
            by_d0.setdefault(require(tasks, f"{c}.target_distance_m"), []).append(c)
    parts = []
    for d0, cells in by_d0.items():
        if len(cells) < 2:
            continue
        words = {c: _difference(require(results, f"cells.{c}"))[0] for c in cells}
        same = len(set(words.values())) == 1
        detail = ", ".join(f"{words[c]} in the {_mm(require(tasks, f'{c}.unit_m'))} mm unit (`{c}`)" for c in cells)
        parts.append(f"at D0 = {_metres(d0)} m it {'does not change' if same else 'changes'} the verdict "
                     f"(the lead {detail})")
    if not parts:
        return "- **The unit**: no D0 of the grid was run in more than one unit."
    return "- **The unit** (the reward's scale against the paper's temperature schedule, fixed in reward units): " \
           + "; ".join(parts) + "."


def _max_mean(results: Mapping) -> tuple[float, str]:
    best, where = -float("inf"), ""
    for name, cell in require(results, "cells").items():
        for m in CROSSOVERS:
            top = max(require(cell, f"{m}.gain_curve"))
            if top > best:
                best, where = top, f"`{name}`, {m}"
    return best, where


def qs_ceiling(fidelity: Mapping) -> str:
    """``"wave3, its fastest gait of the search, gains 27.4 of the 40 units (1.016 m against the fastest
    gait's 1.485 m in physics)"`` and whether 40 is out of reach, from fidelity.json."""
    r = _reach(fidelity, calibration_units=CALIBRATION_UNITS, source=FIDELITY)
    reach = "out of reach" if not r["in_reach"] else "in reach"
    return (f"on the quasi-static model (slip {r['slip']:g}) {CALIBRATION_UNITS:g} units are {reach}: it walks the "
            f"fastest gait {r['walked']['fastest']:.3f} m (physics {r['fastest_physics']:.3f} m), and its fastest gait "
            f"of the search, wave3, gains {r['wave3_units']:.1f} of the {CALIBRATION_UNITS:g} units "
            f"({r['walked']['wave3']:.3f} m)")


@fragment("task-sensitivity-reach", SENSITIVITY, FIDELITY)
def task_sensitivity_reach(results: dict, fidelity: dict) -> str:
    """README, after the task table: canonical-80's finding in one sentence, the model's ceiling, and the
    highest mean curve of the grid (so "the gains stay below 38" is a number, not a claim)."""
    best, where = _max_mean(results)
    threshold = 38.0
    below = "below" if best < threshold else "not below"
    return (canonical_80_words(results) + f" For the other cells the list above gives each statistic's word. "
            f"{qs_ceiling(fidelity)[0].upper()}{qs_ceiling(fidelity)[1:]}; the highest mean curve of the grid reaches "
            f"{best:.2f} ({where}), {below} the threshold of {threshold:g}.")


@fragment("qs-ceiling", FIDELITY)
def qs_ceiling_sentence(fidelity: dict) -> str:
    """docs/algorithm.md: the model's ceiling in one sentence, from fidelity.json."""
    text = qs_ceiling(fidelity)
    return f"{text[0].upper()}{text[1:]} (`docs/results/fidelity.json`, `docs/robot.md`)."


# ================================================================================ Fig. 2, quasi-static
def rise_generation(curve: Sequence[float], *, share: float = RISE_SHARE, window: int = 10) -> int | None:
    """The first generation (1-based) at which ``curve`` covers ``share`` of its rise from generation 1 to
    the mean of its last ``window`` generations; None where it does not rise."""
    start, final = curve[0], sum(curve[-window:]) / min(window, len(curve))
    if final <= start:
        return None
    level = start + share * (final - start)
    return next(i + 1 for i, x in enumerate(curve) if x >= level)


@fragment("fig2-qs-curves", QS_100x200, SENSITIVITY, ABLATION, FIDELITY, FIG2_QS_C80)
def fig2_qs_curves(results: dict, sensitivity: dict, ablation: dict, fidelity: dict, c80: dict) -> str:
    """README, after the Fig. 2 quasi-static table: when each mean curve has climbed and where it stays, the
    relearned-population control of the same task (the task-sensitivity default cell: this run recorded
    only mean curves, so its rise has no paired test of its own), the model's ceiling and which ablation
    variants reach it, and the same protocol at canonical-80."""
    summary = require(results, "fig2")
    g = require(results, "config.generations")
    if require(results, "config.calibration") != require(ablation, "config.calibration"):
        raise ValueError(f"{QS_100x200} and {ABLATION} are at different calibrations")
    parts = []
    for m in ("proposed", "conventional"):
        curve = require(summary, f"methods.{m}.mean_curve")
        final = sum(curve[-10:]) / 10
        at = rise_generation(curve)
        if at is None:
            parts.append(f"the {WHO[m]} mean curve does not rise ({curve[0]:.2f} at generation 1, {final:.2f} over the "
                         f"last 10)")
            continue
        lo, hi = _curve_range(curve[at - 1:])
        parts.append(f"the {WHO[m]} mean curve covers {100 * RISE_SHARE:.0f} % of its rise ({curve[0]:.2f} to {final:.2f}, "
                     f"generation 1 to the last 10) by generation {at} and stays between {lo:.2f} and {hi:.2f} "
                     f"through generation {g}")
    default = _cell_of(sensitivity, require(results, "config.calibration"))
    cell = require(sensitivity, f"cells.{default}")
    b = require(sensitivity, "config.experiments")
    control = "; ".join(f"{m} {r[1]:+.2f}, p = {r[2]:.2g}: {r[0]}" for m, r in
                        ((m, _relearned(cell, m)) for m in CROSSOVERS))
    r = _reach(fidelity, calibration_units=CALIBRATION_UNITS, source=FIDELITY)
    variants = require(ablation, "variants")
    at_ceiling = {n: require(v, "gain_last10.mean") for n, v in variants.items()
                  if require(v, "gain_last10.mean") >= CEILING_SHARE * r["wave3_units"]}
    reach_words = ("of the GA ablation's variants " + " and ".join(f"`{n}` ({x:.2f})" for n, x in at_ceiling.items())
                   + " reach" if at_ceiling else "no variant of the GA ablation reaches")
    above = sum(require(v, "experiments_ever_above_38") for v in variants.values())
    reached = {m: require(summary, f"methods.{m}.reached") for m in METHODS}
    paper = {m: require(summary, f"paper.{m}.paper") for m in METHODS}
    threshold = require(summary, "threshold")
    c_curves = {m: require(c80, f"fig2.methods.{m}.mean_curve") for m in METHODS}
    c_lo = min(min(c) for c in c_curves.values())
    c_hi = max(max(c) for c in c_curves.values())
    c_shape = "was flat" if c_hi - c_lo < FLAT_UNITS else f"moved by up to {c_hi - c_lo:.1f} units"
    text = "; ".join(parts)
    return (f"{text[0].upper()}{text[1:]}. This run kept the mean curves, not each experiment's, so the rise has no "
            f"paired test here; the relearned-population control of the same task (`{SENSITIVITY}`, cell "
            f"`{default}`, {b} experiments x {require(sensitivity, 'config.generations')} generations, final minus "
            f"initial population) gives {control}. "
            f"{'No' if not any(reached.values()) else 'Some'} experiment reaches {threshold:g} "
            f"({reached['conventional']} and {reached['proposed']} of {require(summary, 'methods.conventional.experiments')}): "
            f"{qs_ceiling(fidelity)}; {reach_words} at least {100 * CEILING_SHARE:.0f} % of that over the last 10 "
            f"generations (`{ABLATION}`; {above} experiments of any variant ever above 38), so \"generations to {threshold:g}\", the paper's "
            f"{paper['conventional']:g} and {paper['proposed']:g}, cannot be measured on it. The same protocol at "
            f"`canonical-80` (`{FIG2_QS_C80}`, slip {require(c80, 'run.transitions.quasi_static.displacement_scale'):g}) "
            f"{c_shape} with both crossovers (mean curves {c_lo:.1f} to {c_hi:.1f}, in that calibration's unit).")


# ================================================================================ the quasi-static slip
@fragment("robot-qs-slip", FIDELITY)
def robot_qs_slip(report: dict) -> str:
    """docs/robot.md: the calibrated slip and what it does to the two fitted gaits, the turns (not fitted)
    and the fastest gait, from fidelity.json."""
    r = _reach(report, calibration_units=CALIBRATION_UNITS, source=FIDELITY)
    qs = field(report, "quasi_static", source=FIDELITY)
    turns = {t: (field(qs, f"{t}.heading_model_deg", source=FIDELITY), field(report, f"{t}.heading_physics_deg",
                                                                              source=FIDELITY))
             for t in ("turn_left", "turn_right")}
    return (f"At the calibrated slip **{r['slip']:g}** (the one `docs/results/fidelity.json` records) the model walks "
            f"the forward gait {r['walked']['forward']:.4f} m ({r['error_pct']['forward']:+.1f} %) and wave3 "
            f"{r['walked']['wave3']:.4f} m ({r['error_pct']['wave3']:+.1f} %); the turning gaits then turn "
            f"{turns['turn_left'][0]:+.1f} / {turns['turn_right'][0]:+.1f} deg (physics {turns['turn_left'][1]:+.1f} / "
            f"{turns['turn_right'][1]:+.1f}), which was not fitted. The fastest gait (`fastest_cycle`, "
            f"{r['fastest_physics']:.3f} m in physics) moves **{r['walked']['fastest']:.3f} m** on it, so 40 units of the "
            f"default task are {'in' if r['in_reach'] else 'out of'} reach: its fastest gait of the search, wave3, gains "
            f"{r['wave3_units']:.1f}.")


# ================================================================================ on-policy fidelity
HISTORY_SHARE = 0.25
"""A model's error "is history" when its first-step forward error is under this share of its error over
all steps; otherwise it "is in the pair" (already there on the first step)."""


def _row(report: Mapping, model: str, group: str, context: str) -> Mapping:
    return field(report, f"errors.{model}.{group}.{context}", source=ON_POLICY)


def _v(row: Mapping, key: str):
    return field(row, key, source=ON_POLICY)


def _span(values: Sequence[float], fmt: str) -> str:
    lo, hi = format(min(values), fmt), format(max(values), fmt)
    return lo if lo == hi else f"{lo}-{hi}"


def _where(report: Mapping, model: str, group: str) -> str:
    first, allc = _v(_row(report, model, group, "first"), "forward_mae_mm"), _v(_row(report, model, group, "all"),
                                                                               "forward_mae_mm")
    return "history" if first < HISTORY_SHARE * allc else "in the pair, not the history"


def _mostly(row: Mapping) -> str:
    turn, forward = _v(row, "turn_ratio"), _v(row, "forward_ratio")
    return "heading" if abs(1 - turn) > abs(1 - forward) else "forward motion"


@fragment("robot-on-policy-findings", ON_POLICY)
def robot_on_policy_findings(report: dict) -> str:
    """docs/robot.md's "What it says" under the on-policy tables: where each model's error lies, what it does
    to the gains, the oracle's error after a turn, and the run's size, every number from the JSON."""
    kinds = list(field(report, "config.models", source=ON_POLICY))
    own = field(report, "own", source=ON_POLICY)
    gains = field(report, "gains", source=ON_POLICY)
    per_episode = field(report, "per_episode", source=ON_POLICY)
    out = []
    phys, qsk = "physics", "quasi-static"
    # physics-measured model, its own controllers
    if phys in kinds:
        grp = field(own, phys, source=ON_POLICY)
        allc, first, rev = (_row(report, phys, grp, c) for c in ("all", "first", "revisit"))
        exact = all(_v(first, k) == 0 for k in ("forward_mae_mm", "lateral_mae_mm", "yaw_mae_deg"))
        eps = field(per_episode, f"{phys}.{grp}", source=ON_POLICY)
        step_mm = [1000 * _v(e, "forward_physics_m") / _v(e, "steps") for e in eps]
        g = field(gains, grp, source=ON_POLICY)
        contexts = field(report, f"errors.{phys}.{grp}", source=ON_POLICY)
        longest = [c for c in contexts if c.startswith("after_turn_")][-1]
        text = (f"- **{MODEL_NAMES[phys].capitalize()} model: the error is {_where(report, phys, grp)}, and mostly "
                f"{_mostly(allc)}.** Its first step is "
                + ("exact (0.00 mm: it is measured from the same settle)" if exact else
                   f"off by {_v(first, 'forward_mae_mm'):.2f} mm forward")
                + f", and every later step carries the error (revisit: {_v(rev, 'forward_mae_mm'):.2f} mm forward MAE, "
                f"{_v(rev, 'yaw_mae_deg'):.2f} deg yaw MAE, on steps of {_span(step_mm, '.1f')} mm forward on average "
                f"in physics). Forward progress on its own controllers has ratio {_v(allc, 'forward_ratio'):.2f}; in "
                f"context the same pairs turn the body **{_v(allc, 'turn_ratio'):.2f} of what the model says** "
                f"({_v(_row(report, phys, grp, longest), 'turn_ratio'):.2f} in `{longest}`, the longest stretches "
                f"without a physics turn).")
        for e, ep in enumerate(eps):
            text += (f" Experiment {e}'s controller turns {_v(ep, 'yaw_model_deg'):+.1f} deg over {_v(ep, 'steps')} "
                     f"steps on the model and {_v(ep, 'yaw_physics_deg'):+.1f} deg in physics, gain "
                     f"{field(g, f'model.{phys}', source=ON_POLICY)[e]:.1f} on the model, "
                     f"{field(g, 'physics', source=ON_POLICY)[e]:.1f} in physics.")
        out.append(text)
    # the oracle on the physics-measured model
    if "oracle" in gains and phys in kinds:
        contexts = field(report, f"errors.{phys}.oracle", source=ON_POLICY)
        eps = field(per_episode, f"{phys}.oracle", source=ON_POLICY)
        after = [c for c in contexts if c.startswith("after_turn_")]
        g = field(gains, "oracle", source=ON_POLICY)
        ratios = ", ".join(f"{_v(contexts[c], 'forward_ratio'):.2f} in `{c}` ({_v(contexts[c], 'steps')} steps)"
                           for c in after)
        worst = min(after, key=lambda c: _v(contexts[c], "forward_ratio"))
        out.append(
            f"- **The oracle's steps fall furthest short of the model's forward prediction in `{worst}`.** Its spins (`envs.gaits.spin_left` / "
            f"`spin_right`) turn {_v(contexts['all'], 'turn_ratio'):.2f} of the model's yaw (\\|yaw\\| "
            f"{_span([abs(_v(e, 'yaw_physics_deg')) for e in eps], '.0f')} deg per episode in physics against "
            f"{_span([abs(_v(e, 'yaw_model_deg')) for e in eps], '.0f')} predicted), and the forward ratio after a "
            f"turning step is {ratios}. Physics max gain {_span(field(g, 'physics', source=ON_POLICY), '.1f')} against "
            f"{_span(field(g, f'model.{phys}', source=ON_POLICY), '.1f')} on the model.")
    # the quasi-static model
    if qsk in kinds:
        grp = field(own, qsk, source=ON_POLICY)
        contexts = field(report, f"errors.{qsk}.{grp}", source=ON_POLICY)
        allc, first = contexts["all"], contexts["first"]
        g = field(gains, grp, source=ON_POLICY)
        after1 = contexts.get("after_turn_1")
        text = (f"- **{MODEL_NAMES[qsk].capitalize()} model: the error is {_where(report, qsk, grp)}.** It is "
                f"{_v(first, 'forward_mae_mm'):.1f} mm forward off at the first step on its own controllers")
        if "oracle" in gains:
            text += f", {_v(_row(report, qsk, 'oracle', 'first'), 'forward_mae_mm'):.1f} mm on the oracle's"
        text += (f" (forward MAE {_span([_v(r, 'forward_mae_mm') for r in contexts.values()], '.1f')} mm over the "
                 f"contexts of its own controllers). Its own controllers make {_v(allc, 'forward_ratio'):.2f} of the "
                 f"forward progress it predicts"
                 + (f" ({_v(after1, 'forward_ratio'):.2f} right after a turn)" if after1 else "")
                 + f", so their physics gains are {', '.join(f'{x:.1f}' for x in field(g, 'physics', source=ON_POLICY))} "
                 f"against {', '.join(f'{x:.1f}' for x in field(g, f'model.{qsk}', source=ON_POLICY))} on the model; "
                 f"its turn ratio is {_v(allc, 'turn_ratio'):.2f} (physics/model yaw).")
        if "oracle" in gains:
            eps = field(per_episode, f"{qsk}.oracle", source=ON_POLICY)
            text += (f" On the oracle's steps it predicts {_span([_v(e, 'forward_model_m') for e in eps], '.2f')} m "
                     f"forward and {_span([abs(_v(e, 'yaw_model_deg')) for e in eps], '.0f')} deg of yaw per episode "
                     f"against {_span([_v(e, 'forward_physics_m') for e in eps], '.2f')} m and "
                     f"{_span([abs(_v(e, 'yaw_physics_deg')) for e in eps], '.0f')} deg in physics; the oracle's max "
                     f"gain on this model is at most "
                     f"{max(field(gains, f'oracle.model.{qsk}', source=ON_POLICY)):.1f}.")
        out.append(text)
    # the run's size
    b = field(report, "config.experiments", source=ON_POLICY)
    steps = {k: field(report, f"errors.{k}.{field(own, k, source=ON_POLICY)}.all.steps", source=ON_POLICY) for k in kinds}
    revisits = [field(report, f"errors.{k}.{field(own, k, source=ON_POLICY)}.revisit.steps", source=ON_POLICY)
                for k in kinds]
    out.append(f"- **Size**: {b} controllers per model, {_span(list(steps.values()), 'd')} steps per model; "
               f"{_span(revisits, 'd')} of those steps revisit a pair the episode already took, so the "
               f"`after_turn_k` contexts partly follow the gait's phase; a larger run (`--on-policy-experiments`, "
               f"`--on-policy-generations`) would tighten the numbers.")
    return "\n".join(out)
