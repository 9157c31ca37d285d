"""Generated blocks of the GA studies on the quasi-static model: the task-sensitivity grid (which
calibration the fixed target uses, and whether the crossover finding depends on it) and the GA
ablation (docs/algorithm.md section 9).

The finding sentences are built from the same committed summaries as the tables, through
:func:`qdsega_torch.stats.verdict.verdict`: "the neighboring crossover is ahead" or "the final
populations relearn better" is said of a cell only where its interval and its paired test both say
so, and every other cell is named as not established.
"""

from __future__ import annotations

from collections.abc import Mapping

from ...stats.task_sensitivity import CROSSOVERS, format_table as sensitivity_table
from ...stats.verdict import HOLDS, NOT_ESTABLISHED, evidence, signed_ci, verdict
from ..registry import fragment
from .fixed_target import require

__all__ = ["task_sensitivity_readme", "task_sensitivity_full", "task_sensitivity_findings", "ga_ablation"]

SENSITIVITY = "docs/results/task_sensitivity/results.json"
ABLATION = "docs/results/ga_ablation-qs-200/results.json"
DEFAULT_CALIBRATION = "fastest-gait"
"""The cell that is the default task (``envs.task.TaskConfig()``'s calibration)."""


def _metres(x: float) -> str:
    text = f"{x:.4f}".rstrip("0")
    return text + "0" if text.endswith(".") else text


def _mm(unit_m: float) -> str:
    return f"{1000 * unit_m:.5g}"


def _keep_start(results: Mapping, cell: str) -> bool:
    return bool(require(results, f"config.qdsega.{cell}/conventional.ga").get("keep_start", False))


def _cell_label(results: Mapping, cell: str) -> str:
    """A cell's row label from its committed task (D0, unit, calibration name), not from its key."""
    task = require(results, f"config.tasks.{cell}")
    d0, unit = _metres(require(task, "target_distance_m")), _mm(require(task, "unit_m"))
    calibration = task.get("calibration", "custom")
    if _keep_start(results, cell):
        return f"{d0} m, {calibration} ({unit} mm) + `keep_start` [ours]"
    if calibration == DEFAULT_CALIBRATION:
        return f"**{d0} m, {calibration} ({unit} mm), the default**"
    if calibration != "custom":
        return f"{d0} m, {calibration} ({unit} mm)"
    return f"{d0} m, unit {unit} mm"


def _difference(cell: Mapping) -> tuple[str, str]:
    """``(verdict, "+4.14 [+2.38, +5.91], paired permutation p = 0.0006, 16 experiments")`` of a cell's
    proposed minus conventional gain over the last 10 generations."""
    d = require(cell, "proposed_minus_conventional_last10")
    p = require(d, "paired.p_value")
    word = verdict(require(d, "mean"), require(d, "ci95"), p)
    return word, f"{signed_ci(d['mean'], d['ci95'])}, {evidence(p, require(d, 'experiments'))}"


def _relearned(cell: Mapping, method: str) -> tuple[str, float, float]:
    """``(verdict, mean, p)`` of a method's final population relearned minus the initial one."""
    r = require(cell, f"{method}.relearn_final_minus_initial")
    p = require(r, "paired.p_value")
    return verdict(require(r, "mean"), require(r, "ci95"), p), r["mean"], p


def _reach_cells(results: Mapping) -> list[str]:
    """The cells whose D0 is at or beyond the default's (the fastest gait's reach), without keep_start."""
    tasks = require(results, "config.tasks")
    reach = min(t["target_distance_m"] for t in tasks.values() if t.get("calibration") == DEFAULT_CALIBRATION)
    return [c for c in require(results, "cells") if require(tasks, c)["target_distance_m"] >= reach
            and not _keep_start(results, c)]


@fragment("task-sensitivity-readme", SENSITIVITY)
def task_sensitivity_readme(results: dict) -> str:
    """The README's compact task table: per cell the start, both crossovers' last 10 generations, the
    paired difference with its verdict, and the relearned populations."""
    lines = ["| D0 (unit) | gain @ 1 | conventional, last 10 gens | proposed, last 10 gens | proposed - conventional "
             "(paired) | final populations relearned, conv. / prop. (minus initial) |",
             "|---|---|---|---|---|---|"]
    for name, cell in require(results, "cells").items():
        word, numbers = _difference(cell)
        rl = " / ".join(f"{require(cell, f'{m}.relearn_final_minus_initial.mean'):+.2f}" for m in CROSSOVERS)
        lines.append(f"| {_cell_label(results, name)} | {require(cell, 'conventional.gain_at_1.mean'):.2f} | "
                     f"{require(cell, 'conventional.gain_last10.mean'):.2f} | "
                     f"{require(cell, 'proposed.gain_last10.mean'):.2f} | {numbers}: {word} | {rl} |")
    return "\n".join(lines) + "\n\n" + task_sensitivity_findings(results)


@fragment("task-sensitivity-full", SENSITIVITY)
def task_sensitivity_full(results: dict) -> str:
    """docs/algorithm.md's full calibration table: the study's own table
    (:func:`qdsega_torch.stats.task_sensitivity.format_table`, every interval), re-rendered from the cells."""
    return sensitivity_table(require(results, "config"), require(results, "cells"))


def _span(values: list[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:+.2f}" if f"{lo:.2f}" == f"{hi:.2f}" else f"{lo:+.2f} to {hi:+.2f}"


def _names(cells: list[str]) -> str:
    return ", ".join(f"`{c}`" for c in cells) if cells else "none"


@fragment("task-sensitivity-findings", SENSITIVITY)
def task_sensitivity_findings(results: dict) -> str:
    """What the grid says, cell by cell, in the verdict's words: the crossover difference and whether the
    final populations relearn better than the initial ones (the GA made the postures better)."""
    cells = require(results, "cells")
    reach = _reach_cells(results)
    out = []
    for name in cells:
        if name in reach:
            if name == reach[0]:
                out.append(_reach_finding(results, reach))
            continue
        word, numbers = _difference(cells[name])
        relearn = "; ".join("{} final populations relearned {:+.2f} against the initial ones (p = {:.2g}: "
                            "the improvement {})".format(m, *_relearned(cells[name], m)[1:],
                                                         _relearned(cells[name], m)[0]) for m in CROSSOVERS)
        out.append(f"- `{name}`: the neighboring crossover's lead {word}: {numbers}; {relearn}.")
    return "\n".join(out)


def _reach_finding(results: Mapping, reach: list[str]) -> str:
    """One sentence over the cells at or beyond the fastest gait's reach: in how many of them each
    finding holds, every cell's numbers quoted, the ones that do not hold named."""
    cells = require(results, "cells")
    held = [c for c in reach if _difference(cells[c])[0] == HOLDS]
    detail = "; ".join(f"`{c}` {_difference(cells[c])[1]}" for c in reach)
    summary = (f"the neighboring crossover is ahead in {len(held)} of {len(reach)} ({_names(held)})"
               if held else f"the neighboring crossover's lead is established in none of the {len(reach)}")
    not_est = [c for c in reach if c not in held]
    if not_est:
        summary += f", not established in {_names(not_est)}"
    relearn = {m: [_relearned(cells[c], m) for c in reach] for m in CROSSOVERS}
    climbs = {m: [c for c, r in zip(reach, relearn[m]) if r[0] == HOLDS] for m in CROSSOVERS}
    relearn_words = "; ".join(
        f"with the {m} crossover the final populations relearn better than the initial ones in "
        f"{len(climbs[m])} of {len(reach)} ({_span([r[1] for r in relearn[m]])} units, "
        f"p from {min(r[2] for r in relearn[m]):.2g} to {max(r[2] for r in relearn[m]):.2g})" for m in CROSSOVERS)
    return (f"- With D0 at or beyond the fastest gait's reach ({_names(reach)}): {summary} (proposed minus "
            f"conventional, last 10 generations: {detail}); {relearn_words}.")


ABLATION_LABELS = {
    "paper-ga": "the paper's GA, conventional crossover (2 elites, tournaments of 2, random duplicates)",
    "no-variation": "no crossover, no mutation (Pc = Pm = 0)",
    "keep-path": "keep the greedy controller's postures (`keep_greedy_path`)",
    "keep-start": "keep the start individual (`keep_start`)",
    "best-controller": "keep the best controller (`--survival best-controller`)",
}
"""Row labels of the ablation's variants (a variant not named here is shown by its key)."""


def _p(p: float) -> str:
    return f"p = {p:.2g}"


def _vs(test: Mapping | None) -> str:
    """The paired test against the paper's GA (``-`` for the paper's GA itself)."""
    return "-" if test is None else f"{require(test, 'difference'):+.2f}, {_p(require(test, 'p_value'))}"


@fragment("ga-ablation", ABLATION)
def ga_ablation(results: dict) -> str:
    """The ablation table (README and docs/algorithm.md section 9): the run recorded each variant's
    paired difference and p but no interval for it, so the comparison columns give p, and say so,
    rather than a verdict that would need the interval."""
    variants = require(results, "variants")
    g = require(results, "config.generations")
    b = require(results, "config.experiments")
    cols = [k for k in (1, 10, 50, 200) if k <= g]
    first = next(iter(variants.values()))
    initial = require(first, "relearn_initial.mean")
    lines = [f"| variant [ours unless the paper's] | " + " | ".join(f"gain @ {k}" for k in cols)
             + " | last 10 generations [95% t] | vs paper GA, last 10 (paired difference) | new controllers, last 10 "
             f"| final population relearned (minus the initial {initial:.2f}, paired) |",
             "|" + "---|" * (len(cols) + 5)]
    for name, v in variants.items():
        last = require(v, "gain_last10")
        vs = v.get("vs_paper_ga_last10")
        rl = require(v, "relearn_final_vs_initial")
        lines.append(f"| {ABLATION_LABELS.get(name, name)} | "
                     + " | ".join(f"{require(v, f'gain_at_{k}.mean'):.2f}" for k in cols)
                     + f" | {last['mean']:.2f} [{last['ci95'][0]:.2f}, {last['ci95'][1]:.2f}]"
                     f" | {_vs(vs)}"
                     f" | {require(v, 'proposal_gain_last10.mean'):.2f}"
                     f" | {require(v, 'relearn_final.mean'):.2f} ({rl['difference']:+.2f}, {_p(rl['p_value'])}) |")
    above = sum(require(v, "experiments_ever_above_38") for v in variants.values())
    best = max(require(v, "gain_last10.mean") for v in variants.values())
    lines += ["", f"{b} experiments per variant, {g} generations. Experiments of any variant ever above 38: "
                  f"{above}; the highest mean over the last 10 generations is {best:.2f}. The paired tests are "
                  f"permutation tests over the {b} experiments; the run recorded no interval for the paired "
                  f"differences."]
    return "\n".join(lines)


# ================================================================================ GA diagnostics and findings
DIAGNOSTICS = "docs/results/ga_diagnostics-qs.json"
DIAGNOSTICS_C80 = "docs/results/canonical-80/ga_diagnostics-qs.json"
ABLATION_C80 = "docs/results/canonical-80/ga_ablation-qs-200/results.json"
FIG2_QS_C80 = "docs/results/canonical-80/fixed_target-qs-100x200/results.json"
ALPHA = 0.05
HIGHER, LOWER = "higher", "lower"
"""The words of a paired test recorded with its p and no interval: the direction is said where p alone
rejects no difference (p < :data:`ALPHA`); :data:`~qdsega_torch.stats.verdict.verdict`'s "holds" needs an
interval too, which the ablation runs did not record."""
STRAIGHT_YAW_DEG = 5.0
"""A generation-1 controller "walks straight" when its final heading is within this many degrees."""
CEILING_SHARE = 0.99
"""A variant is "at the model's ceiling" at a generation when its mean gain is at least this share of
the gain wave3 (the quasi-static model's fastest gait of the search) makes on it."""


def _by_p(test: Mapping, experiments: int) -> tuple[str, str]:
    """``(word, "+7.83 (paired permutation p = 0.0002, 16 experiments, no interval recorded)")`` of a
    recorded paired test (``difference``, ``p_value``): :data:`HIGHER` / :data:`LOWER` where p < 0.05,
    else :data:`~qdsega_torch.stats.verdict.NOT_ESTABLISHED`."""
    d, p = require(test, "difference"), require(test, "p_value")
    word = (HIGHER if d > 0 else LOWER) if p < ALPHA and d != 0 else NOT_ESTABLISHED
    return word, f"{d:+.2f} ({evidence(p, experiments)}, no interval recorded)"


def _luck(diag: Mapping) -> tuple[float, float, bool]:
    """``(std within a population over Q-learning runs, std between populations, the population decides)``."""
    within, between = require(diag, "2_luck.mean_std"), require(diag, "2_luck.std_of_population_means")
    return within, between, between > within


def _luck_words(decides: bool) -> str:
    return ("the population decides the gain, not the luck of one Q-learning run" if decides else
            "the luck of one Q-learning run decides the gain more than the population does")


def _share_range(shares: list[float]) -> str:
    return f"{100 * min(shares):.0f}-{100 * max(shares):.0f} %"


def _measurement(diag: Mapping, key: str) -> Mapping:
    """``diag[key]`` for a key with a dot in it (``"3_gait_gamma_0.7"``), or a KeyError naming it."""
    if key not in diag:
        raise KeyError(f"{key!r}: no such measurement in the diagnostics")
    return diag[key]


def _wave3(diag: Mapping) -> tuple[Mapping, list[float]]:
    w = _measurement(diag, "3_wave3_gamma_0.7")
    if require(w, "gait") != "wave3":
        raise KeyError(f"{DIAGNOSTICS}: '3_wave3_gamma_0.7' measured {w['gait']!r}, not wave3")
    return require(w, "gain"), require(w, "gait_share_of_steps")


def _used(shares: list[float]) -> str:
    """Whether a gait put into every population is used: in most steps of every controller, of some, or not."""
    if min(shares) >= 0.5:
        return "is used"
    return "is used in part" if max(shares) > 0 else "is not used"


def _check_calibration(diag: Mapping, source: str) -> None:
    if require(diag, "calibration") != DEFAULT_CALIBRATION:
        raise ValueError(f"{source}: measured at {diag['calibration']!r}, the text quotes it as the default "
                         f"calibration {DEFAULT_CALIBRATION!r}")


@fragment("ga-diagnostics-readme", DIAGNOSTICS, DIAGNOSTICS_C80)
def ga_diagnostics_readme(diag: dict, c80: dict) -> str:
    """The README's summary of the diagnostics: who decides a generation's gain (the spread between
    populations against the spread within one over Q-learning runs, here and at canonical-80) and
    whether a faster gait put into the populations is used."""
    _check_calibration(diag, DIAGNOSTICS)
    within, between, decides = _luck(diag)
    c_within, c_between, c_decides = _luck(c80)
    gain, shares = _wave3(diag)
    was = "the same" if c_decides == decides else "the other way round"
    return (f"At the default calibration {_luck_words(decides)} (std {between:.2f} between "
            f"{require(diag, 'experiments')} populations, {within:.2f} within one over Q-learning runs; at "
            f"canonical-80 it was {was}, {c_between:.2f} between against {c_within:.2f} within), and a faster gait "
            f"put into every population {_used(shares)} (wave3: gain {signed_ci(gain['mean'], gain['ci95'], '.2f')}, "
            f"{_share_range(shares)} of the greedy controller's steps).")


@fragment("ga-diagnostics", DIAGNOSTICS, DIAGNOSTICS_C80, "docs/results/fidelity.json")
def ga_diagnostics(diag: dict, c80: dict, fidelity: dict) -> str:
    """docs/algorithm.md section 9's list of what a generation-1 controller is and what a GA step does
    to it, every number from the diagnostics' JSON (the gaits' own gains from ``fidelity.json``)."""
    from .robot import FIDELITY, _reach

    _check_calibration(diag, DIAGNOSTICS)
    n = require(diag, "experiments")
    t = require(diag, "1_trajectories")
    gain, speed = require(t, "gain"), require(t, "speed_units_per_step")
    yaw = [abs(y) for y in require(t, "final_yaw_deg")]
    straight = [y for y in yaw if y <= STRAIGHT_YAW_DEG]
    lateral = max(abs(y) for y in require(t, "final_lateral_units"))
    distance = require(t, "final_distance")
    reached = require(t, "reached")
    reach_words = ("none reaches the target" if reached == 0 else f"{reached} of {n} reach the target")
    heading = (f"the final heading is within {max(straight):.1f} deg in {len(straight)} of {n}"
               + (f", up to {max(yaw):.1f} deg in the others" if len(straight) < n else "")
               if straight else f"none ends within {STRAIGHT_YAW_DEG:g} deg of straight (up to {max(yaw):.1f} deg)")
    within, between, decides = _luck(diag)
    c_within, c_between, c_decides = _luck(c80)
    means, stds = require(diag, "2_luck.per_population_mean"), require(diag, "2_luck.per_population_std")
    zero = sum(1 for s in stds if s == 0)
    r = _reach(fidelity, calibration_units=40.0, source=FIDELITY)
    forward_units = 40.0 * r["walked"]["forward"] / r["fastest_physics"]
    w_gain, w_shares = _wave3(diag)
    fwd = {g: _measurement(diag, f"3_gait_gamma_{g}") for g in ("0.7", "0.95")}
    for g, f in fwd.items():
        if require(f, "gait") != "forward":
            raise KeyError(f"{DIAGNOSTICS}: '3_gait_gamma_{g}' measured {f['gait']!r}, not the forward gait")
    steps = require(diag, "4_ga_steps")
    curve = require(steps, "gain_by_generation")
    window = min(10, len(curve))
    c_gain = require(c80, "1_trajectories.gain")
    return "\n".join([
        f"- Its greedy gain is {signed_ci(gain['mean'], gain['ci95'], '.1f')} of 40, at "
        f"{signed_ci(speed['mean'], speed['ci95'], '.3f')} units per step; {reach_words} (final distance "
        f"{min(distance):.1f} to {max(distance):.1f} units), the final lateral offset is within {lateral:.1f} units, "
        f"and {heading}.",
        f"- **{_luck_words(decides)[0].upper() + _luck_words(decides)[1:]}**: the same {n} populations, Q-learning "
        f"run again with other random streams, give a spread *within* a population of std {within:.2f} (0 in {zero} "
        f"of {n}) against std {between:.2f} *between* populations (means {min(means):.1f} to {max(means):.1f}). At "
        f"canonical-80 (`{DIAGNOSTICS_C80}`, generation-1 gain {c_gain['mean']:.1f} of that calibration's 40) it was "
        f"{'the same' if c_decides == decides else 'the other way round'} ({c_within:.2f} within, {c_between:.2f} "
        f"between).",
        f"- **A better gait in the population {_used(w_shares)}**: with `wave3` put into each population, the gain is "
        f"{signed_ci(w_gain['mean'], w_gain['ci95'], '.2f')} (the gait's own {r['wave3_units']:.1f} on this model) and "
        f"the greedy controller spends {_share_range(w_shares)} of its steps in it. The canonical forward gait "
        f"({forward_units:.1f} units per 100 steps on this model) is used in {_share_range(fwd['0.7']['gait_share_of_steps'])} "
        f"of the steps and the gain is {require(fwd['0.7'], 'gain.mean'):.1f} (gamma 0.95: "
        f"{require(fwd['0.95'], 'gain.mean'):.1f}, {_share_range(fwd['0.95']['gait_share_of_steps'])} of the steps).",
        f"- **A GA step** (conventional crossover, {len(curve)} generations): "
        f"{100 * require(steps, 'path_postures_surviving_a_ga_step.mean'):.0f} % of the postures the greedy controller "
        f"used survive into the next population, and after "
        f"{100 * require(steps, 'share_of_ga_steps_after_which_the_gain_fell'):.0f} % of GA steps the next controller "
        f"gains less; the mean gain wanders between {min(curve):.1f} and {max(curve):.1f} (first {window} generations "
        f"{sum(curve[:window]) / window:.1f}, last {window} {sum(curve[-window:]) / window:.1f}; one run of "
        f"{n} experiments, no test of last against first).",
    ])


def _relearned_by_p(results: Mapping) -> dict[str, tuple[str, str]]:
    b = require(results, "config.experiments")
    return {name: _by_p(require(v, "relearn_final_vs_initial"), b) for name, v in require(results, "variants").items()}


def _listing(names: list[str], tests: Mapping[str, tuple[str, str]]) -> str:
    return "; ".join(f"`{n}` {tests[n][1]}" for n in names)


@fragment("ga-climbs", ABLATION)
def ga_climbs(results: dict) -> str:
    """The answer to "does the GA climb?" on the speed task, from the relearned-population control
    (fresh Q-learning on the final population against the initial one, paired over the experiments):
    the run recorded p and no interval, so the words are p's alone."""
    tests = _relearned_by_p(results)
    paper = tests.get("paper-ga")
    others = [n for n in tests if n != "paper-ga"]
    by_word = {w: [n for n in others if tests[n][0] == w] for w in (HIGHER, LOWER, NOT_ESTABLISHED)}
    out = []
    if paper is not None:
        head = ("the climb is not established" if paper[0] == NOT_ESTABLISHED else
                f"the final populations relearn {paper[0]} than the initial ones")
        out.append(f"**With the paper's GA (conventional crossover) {head}**: its final populations relearned "
                   f"{paper[1]} over the initial ones.")
    if by_word[HIGHER]:
        out.append(f"The final populations relearn higher than the initial ones with {_listing(by_word[HIGHER], tests)}.")
    if by_word[LOWER]:
        out.append(f"They relearn lower with {_listing(by_word[LOWER], tests)}.")
    if by_word[NOT_ESTABLISHED]:
        out.append(f"Not established with {_listing(by_word[NOT_ESTABLISHED], tests)}.")
    return " ".join(out)


@fragment("ga-ablation-findings", ABLATION, DIAGNOSTICS, "docs/results/fidelity.json")
def ga_ablation_findings(results: dict, diag: dict, fidelity: dict) -> str:
    """What the ablation says, variant by variant, from its JSON: the relearned-population control and
    the paired test against the paper's GA (p alone: no interval recorded), and when a variant's mean
    reaches the model's ceiling (wave3's gain on it, ``fidelity.json``)."""
    from .robot import FIDELITY, _reach

    variants = require(results, "variants")
    b = require(results, "config.experiments")
    g = require(results, "config.generations")
    tests = _relearned_by_p(results)
    ceiling = _reach(fidelity, calibration_units=40.0, source=FIDELITY)["wave3_units"]
    cols = [k for k in (1, 10, 50, 100, 200) if k <= g]
    within, between, decides = _luck(diag)
    out = [f"Relearned: fresh Q-learning on each experiment's final population against its initial one, "
           f"paired over the {b} experiments: whether the GA made the *postures* better. The run recorded each "
           f"paired difference and its permutation p but no interval, so a direction is said only where p < "
           f"{ALPHA:g}, and no verdict is given."]
    for name, v in variants.items():
        word, numbers = tests[name]
        relearn = ("the climb is not established" if word == NOT_ESTABLISHED
                   else f"the final populations relearn {word} than the initial ones")
        text = f"- `{name}`: {relearn}, {numbers}"
        vs = v.get("vs_paper_ga_last10")
        if vs is not None:
            vs_word, vs_numbers = _by_p(vs, b)
            text += (f"; against the paper's GA over the last 10 generations "
                     + ("not established" if vs_word == NOT_ESTABLISHED else vs_word) + f", {vs_numbers}")
        at = next((k for k in cols if require(v, f"gain_at_{k}.mean") >= CEILING_SHARE * ceiling), None)
        if at is not None:
            text += (f"; at the model's ceiling (wave3 gains {ceiling:.1f} on it) by generation {at} "
                     f"({require(v, f'gain_at_{at}.mean'):.2f})")
        out.append(text + ".")
    climbing = [n for n in variants if tests[n][0] == HIGHER]
    if climbing:
        out.append(f"A generation's luck is {'small' if decides else 'large'} at this calibration (std {within:.2f} "
                   f"within a population against {between:.2f} between populations, `{DIAGNOSTICS}`), so where the "
                   f"final populations relearn higher ({_names(climbing)}) "
                   + ("that is accumulated progress in the postures, not kept luck." if decides else
                      "kept luck is not ruled out."))
    return "\n".join(out)


@fragment("ga-canonical-80", DIAGNOSTICS_C80, ABLATION_C80, FIG2_QS_C80)
def ga_canonical_80(diag: dict, ablation: dict, fig2: dict) -> str:
    """docs/algorithm.md section 9: what the same studies measured at canonical-80 (D0 = 0.435 m)."""
    within, between, decides = _luck(diag)
    tests = _relearned_by_p(ablation)
    higher = [n for n, t in tests.items() if t[0] == HIGHER]
    lower = [n for n, t in tests.items() if t[0] == LOWER]
    diffs = [require(v, "relearn_final_vs_initial.difference") for v in require(ablation, "variants").values()]
    ps = [require(v, "relearn_final_vs_initial.p_value") for v in require(ablation, "variants").values()]
    last10 = {n: require(v, "gain_last10.mean") for n, v in require(ablation, "variants").items()}
    top = max(last10, key=last10.get)
    curves = {m: require(fig2, f"fig2.methods.{m}.mean_curve") for m in METHODS_QS}
    firsts = " and ".join(f"{require(fig2, f'fig2.methods.{m}.first_above_mean_reached_only'):.2f}" for m in METHODS_QS)
    reached = " and ".join(f"{require(fig2, f'fig2.methods.{m}.reached')} of "
                           f"{require(fig2, f'fig2.methods.{m}.experiments')}" for m in METHODS_QS)
    spread = max(max(c) - min(c) for c in curves.values())
    flat = "stayed flat" if spread < FLAT_UNITS else f"moved by up to {spread:.1f} units"
    relearn = (f"the final populations relearned higher in {_names(higher)}" if higher else
               f"no GA variant of the {len(tests)} made the final populations relearn higher")
    relearn += (f" ({min(diffs):+.1f} to {max(diffs):+.1f} units, paired permutation p from {min(ps):.2g} to "
                f"{max(ps):.2g}, {require(ablation, 'config.experiments')} experiments, no interval recorded")
    relearn += f"; lower by p alone in {_names(lower)})" if lower else ")"
    return (f"The generation-1 controller gained {require(diag, '1_trajectories.gain.mean'):.1f} of that "
            f"calibration's 40, {_luck_words(decides)} (std {within:.2f} within a population against {between:.2f} "
            f"between populations), {relearn}, the highest mean over the last 10 generations was `{top}`'s "
            f"{last10[top]:.2f} (`paper-ga` {last10.get('paper-ga', float('nan')):.2f}), and Fig. 2 at the paper's "
            f"protocol {flat} with both crossovers (mean curves "
            + "; ".join(f"{m} {min(c):.1f} to {max(c):.1f}" for m, c in curves.items())
            + f"; first generation above 38, mean over the experiments that reached it: {firsts}, reached by "
            f"{reached}).")


METHODS_QS = ("conventional", "proposed")
FLAT_UNITS = 2.0
"""A mean curve "stayed flat" when its range over the generations is under this many units (5 % of 40)."""
