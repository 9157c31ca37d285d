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
from ...stats.verdict import HOLDS, evidence, signed_ci, verdict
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
