"""Generated blocks of the fixed-target runs (Fig. 2 on the quasi-static model and in physics, the
cost of the paper's protocol in physics) and of the moving target's path calibration.

Each fragment reads the ``fig2`` summary that ``recipes/fixed_target.py`` wrote
(:func:`qdsega_torch.stats.fig2.fig2_summary`) and says what it says, finding words included, through
:mod:`qdsega_torch.stats.verdict`: a sentence that calls the crossover finding established can only
appear where the committed interval and paired test say so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from ...stats.verdict import HOLDS, evidence, signed_ci, verdict
from ..registry import fragment

__all__ = ["require", "fig2_qs", "fig2_qs_finding", "fig2_physics", "physics_protocol_cost", "moving_target_paths"]

QS_100x200 = "docs/results/fixed_target-qs-100x200/results.json"
PHYSICS_4x10 = "docs/results/fixed_target-physics-4x10/results.json"
PHYSICS_CANONICAL_4x20 = "docs/results/canonical-80/fixed_target-physics-4x20/results.json"
PATHS = "docs/results/moving_target_paths.json"
METHODS = ("conventional", "proposed")


def require(data: Mapping, path: str):
    """``data[a][b]...`` for ``path = "a.b..."``, or a KeyError naming the whole path and the first key
    missing: a renamed or absent statistic must fail loudly, never render as a blank cell."""
    node = data
    done = []
    for key in path.split("."):
        if not isinstance(node, Mapping) or key not in node:
            where = ".".join(done) or "the top level"
            raise KeyError(f"{path!r}: no key {key!r} under {where}")
        node = node[key]
        done.append(key)
    return node


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values)


def _band(summary: Mapping, method: str, generation: int) -> str:
    band = require(summary, f"methods.{method}.band")
    if band is None:
        return "n/a (one experiment)"
    return f"[{band['low'][generation - 1]:.2f}, {band['high'][generation - 1]:.2f}]"


def _crossover_finding(summary: Mapping) -> tuple[str, str]:
    """``(verdict word, "+3.21 [+2.47, +3.95], paired permutation p = 0.0002, 100 experiments")`` of
    proposed minus conventional over the last generations, from the committed summary."""
    diff = require(summary, "final_gain_comparison.difference")
    paired = require(summary, "final_gain_comparison.paired")
    ci = require(diff, "ci95")
    word = verdict(require(diff, "mean"), ci, require(paired, "p_value"))
    return word, f"{signed_ci(diff['mean'], ci)}, {evidence(paired['p_value'], require(paired, 'experiments'))}"


def _threshold_row(summary: Mapping, *, per_experiment: bool) -> list[str]:
    cells = []
    for m in METHODS:
        s = require(summary, f"methods.{m}")
        first = require(s, "mean_curve_first_above")
        text = f"generation {first}" if first is not None else f"never in {require(s, 'generations')}"
        if per_experiment:
            text += f"; {require(s, 'reached')} of {require(s, 'experiments')}"
        cells.append(text)
    return cells


def _fig2_rows(results: Mapping, *, generations: Sequence[int], model_words: str) -> list[str]:
    """The rows both Fig. 2 tables share, from ``results["fig2"]`` and the final controllers' gains."""
    summary = require(results, "fig2")
    g = require(results, "config.generations")
    shown = [k for k in generations if k <= g]
    curves = {m: require(summary, f"methods.{m}.mean_curve") for m in METHODS}
    final = require(summary, "final_gain_comparison")
    window = min(10, g)
    last_words = f"the last {window} generations" if window < g else f"generations 1-{g}"
    word, numbers = _crossover_finding(summary)
    paired = require(final, "paired")
    paper = require(summary, "paper")
    model_gain = {m: _mean(require(results, f"methods.{m}.final_model_gain")) for m in METHODS}
    physics_gain = {m: _mean(require(results, f"methods.{m}.final_physics_gain")) for m in METHODS}
    b = require(summary, "methods.conventional.experiments")

    def last(m):
        c = require(final, f"{m}_last10")
        return f"{c['mean']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}]"

    return [
        "| | conventional | proposed | paper (conventional / proposed) |",
        "|---|---|---|---|",
        f"| mean gain, generation {' / '.join(map(str, shown))} ({model_words}) | "
        + " | ".join(" / ".join(f"{curves[m][k - 1]:.2f}" for k in shown) for m in METHODS) + " | rises past 38 |",
        f"| mean gain over {last_words} [95% t] | {last('conventional')} | {last('proposed')} | |",
        f"| proposed minus conventional, {last_words} (paired): the finding {word} | {numbers}, proposed ahead "
        f"in {require(paired, 'ahead')} of {require(paired, 'experiments')} | | |",
        f"| 95% band of the mean at generation {g} | {_band(summary, 'conventional', g)} | "
        f"{_band(summary, 'proposed', g)} | |",
        f"| generation at which the mean gain first exceeds {require(summary, 'threshold'):g}; experiments ever "
        f"above it | " + " | ".join(_threshold_row(summary, per_experiment=True))
        + f" | {require(paper, 'conventional.paper')} / {require(paper, 'proposed.paper')} (mean per experiment) |",
        f"| final controllers: gain on the model / replayed in full physics (mean of {b}) | "
        + " | ".join(f"{model_gain[m]:.2f} / {physics_gain[m]:.2f}" for m in METHODS) + " | |",
    ]


def _fig2_qs_finding(results: Mapping) -> str:
    """The bold finding of Fig. 2 on the quasi-static model: the crossover's word from the paired
    last-10-generation comparison, the threshold's from how many experiments ever crossed it."""
    summary = require(results, "fig2")
    word, numbers = _crossover_finding(summary)
    reached = {m: require(summary, f"methods.{m}.reached") for m in METHODS}
    b = require(summary, "methods.conventional.experiments")
    g = require(results, "config.generations")
    threshold = require(summary, "threshold")
    curves = {m: require(summary, f"methods.{m}.mean_curve") for m in METHODS}
    crossover = "reproduces on this model" if word == HOLDS else f"{word} on this model"
    threshold_words = (f"its threshold cannot: no experiment of either method exceeds {threshold:g} in {g} "
                       f"generations" if not any(reached.values()) else
                       f"{reached['conventional']} and {reached['proposed']} of {b} experiments exceed "
                       f"{threshold:g}")
    final = {m: require(summary, f"final_gain_comparison.{m}_last10.mean") for m in METHODS}
    share = 100 * require(summary, "final_gain_comparison.difference.mean") / 40.0
    return (f"**The paper's crossover finding {crossover}; {threshold_words}.** Proposed minus conventional "
            f"over the last 10 generations: {numbers} ({share:.0f} % of the maximum gain of 40). The mean "
            f"curves go from {curves['proposed'][0]:.2f} to {final['proposed']:.2f} (proposed) and from "
            f"{curves['conventional'][0]:.2f} to {final['conventional']:.2f} (conventional; means over the last "
            f"10 generations).")


@fragment("fig2-qs", QS_100x200)
def fig2_qs(results: dict) -> str:
    """The README's Fig. 2 table on the quasi-static model and its bold finding."""
    return "\n".join(_fig2_rows(results, generations=(1, 10, 50, 100, 200), model_words="quasi-static model")
                     + ["", _fig2_qs_finding(results)])


@fragment("fig2-qs-finding", QS_100x200)
def fig2_qs_finding(results: dict) -> str:
    """The same finding alone, for docs/algorithm.md section 9."""
    return _fig2_qs_finding(results)


@fragment("fig2-physics", PHYSICS_4x10)
def fig2_physics(results: dict) -> str:
    """The README's Fig. 2 table in physics and what it can and cannot say: with 4 experiments the
    generation-1 and final bands overlap, and the run kept only the mean curve and its band, so
    "the GA climbs" is stated as a rise of the mean curve, not as a tested finding."""
    summary = require(results, "fig2")
    g = require(results, "config.generations")
    b = require(summary, "methods.conventional.experiments")
    curves = {m: require(summary, f"methods.{m}.mean_curve") for m in METHODS}
    word, numbers = _crossover_finding(summary)
    ratios = {m: [p / q for p, q in zip(require(results, f"methods.{m}.final_physics_gain"),
                                        require(results, f"methods.{m}.final_model_gain"))] for m in METHODS}
    kept = {m: 100 * _mean(require(results, f"methods.{m}.final_physics_gain"))
            / _mean(require(results, f"methods.{m}.final_model_gain")) for m in METHODS}
    mid = (1, (g + 1) // 2, g) if g >= 3 else (1, g)
    rows = _fig2_rows(results, generations=mid, model_words="physics-measured model")
    rise = "; ".join(f"{m} from {curves[m][0]:.2f} to {curves[m][-1]:.2f} (band at generation 1 "
                     f"{_band(summary, m, 1)}, at {g} {_band(summary, m, g)})" for m in METHODS)
    return "\n".join(rows + [
        "",
        f"**In physics the mean curve rises, on {b} experiments per method**: {rise}. Whether the GA climbs "
        f"is not tested: the bands of generation 1 and {g} overlap, the run recorded only the mean curve and "
        f"its band (no per-experiment curves), so there is no paired last-versus-first test, and no relearned-"
        f"population control was run. The crossovers: proposed minus conventional {word}, {numbers}. The "
        f"final controllers keep {kept['conventional']:.0f} % (conventional) and {kept['proposed']:.0f} % "
        f"(proposed) of their gain when replayed in full physics (per experiment "
        + " conventional, ".join(" / ".join(f"{r:.2f}" for r in ratios[m]) for m in METHODS) + " proposed).",
    ])


def _pairs_per_experiment_generation(results: Mapping) -> tuple[int, int, float]:
    """``(pairs, experiment-generations, pairs per experiment-generation)`` of a physics Fig. 2 run:
    generation 1 is one measurement per experiment (both methods start from the same population, common
    random numbers), every later generation one per method."""
    pairs = require(results, "run.transitions.cached_pairs")
    b = require(results, "config.experiments")
    g = require(results, "config.generations")
    methods = len(require(results, "methods"))
    units = b * (1 + methods * (g - 1))
    return pairs, units, pairs / units


def _rate(results: Mapping) -> tuple[int, float, float]:
    """``(pairs measured, worker CPU-seconds, pairs per worker CPU-second)``: CPU time, not wall time,
    because the cores were shared with other runs while it measured."""
    misses = require(results, "run.transitions.misses")
    cpu = require(results, "run.transitions.worker_cpu_seconds")
    return misses, cpu, misses / cpu


def _sci(x: float) -> str:
    """``8.7e7``: two significant digits, no ``+`` or leading zero in the exponent."""
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _sig(x: float, digits: int = 2) -> float:
    return float(f"{x:.{digits}g}")


@fragment("physics-protocol-cost", PHYSICS_4x10, QS_100x200, PHYSICS_CANONICAL_4x20)
def physics_protocol_cost(physics: dict, paper_run: dict, canonical: dict) -> str:
    """What the paper's protocol would cost in physics, derived once from the 4 x 10 physics run's
    transition counts and the paper preset's size (the quasi-static 100 x 200 run's config), with the
    earlier canonical-80 run's estimate beside it so the two numbers quoted before are explained."""
    pairs, units, per = _pairs_per_experiment_generation(physics)
    measured, cpu, rate = _rate(physics)
    b = require(paper_run, "config.experiments")
    g = require(paper_run, "config.generations")
    methods = len(require(paper_run, "methods"))
    paper_units = b * (1 + methods * (g - 1))
    total = paper_units * per
    hours = total / rate / 3600
    c_pairs, c_units, c_per = _pairs_per_experiment_generation(canonical)
    c_measured, c_cpu, c_rate = _rate(canonical)
    c_hours = paper_units * c_per / c_rate / 3600
    return (
        f"The paper's protocol in physics ({methods} methods x {b} experiments x {g} generations: {paper_units:,} "
        f"experiment-generations, generation 1 shared by the methods) at the 4 x 10 run's rates, "
        f"{per:,.0f} new pairs per experiment-generation ({pairs:,} pairs over {units} experiment-generations) "
        f"and {rate:.0f} pairs per worker CPU-second ({measured:,} pairs measured in {cpu:,.0f} CPU-seconds), is "
        f"about {_sci(total)} pairs, **about {_sig(hours):,g} core-hours of measurement** (about "
        f"{_sig(hours / 64):g} hours on 64 cores). The canonical-80 4 x {require(canonical, 'config.generations')} "
        f"run measured {c_per:,.0f} pairs per experiment-generation at {c_rate:.0f} per CPU-second, which gives "
        f"about {_sig(c_hours):,g} core-hours at the same protocol; the estimate above is from the newer run, "
        f"at the default calibration.")


@fragment("moving-target-paths", PATHS)
def moving_target_paths(paths: dict) -> str:
    """The moving-target candidates in full physics, as ``score_paths`` wrote them; the chosen row in
    bold, the criteria column from the committed ``feasible`` flag."""
    chosen = require(paths, "chosen")
    lines = ["| speed (units/step) | sweep (deg) | stationary Ahead | stationary: target beyond +/-45 deg | "
             "straight Ahead, max gain | oracle Ahead, max gain | meets the criteria |", "|---|---|---|---|---|---|---|"]
    for row in require(paths, "rows"):
        ph = require(row, "physics")
        is_chosen = all(row[k] == chosen[k] for k in ("hold_steps", "target_speed", "sweep_deg"))
        feasible = "yes" if require(row, "feasible") else "no"
        cells = [f"{require(row, 'target_speed'):g}", f"{require(row, 'sweep_deg'):g}",
                 f"{require(ph, 'stationary.ahead'):.1f}",
                 "-" if "beyond_side_bin" not in ph["stationary"] else f"{ph['stationary']['beyond_side_bin']:.1f}",
                 f"{require(ph, 'straight.ahead'):.1f}, {require(ph, 'straight.max_gain'):.2f}",
                 f"{require(ph, 'oracle.ahead'):.1f}, {require(ph, 'oracle.max_gain'):.2f}",
                 feasible + (" (chosen)" if is_chosen else "")]
        if is_chosen:
            cells = [f"**{c}**" for c in cells]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


MOVING_DEFAULT = "docs/results/moving_target-default/results.json"


@fragment("moving-target-protocol-cost", PHYSICS_4x10, QS_100x200, MOVING_DEFAULT)
def moving_target_protocol_cost(physics: dict, paper_run: dict, moving: dict) -> str:
    """docs/ray.md: the moving target's paper preset in physics at the same rates and by the same model
    as :func:`physics_protocol_cost` (the one ``run_cost`` prints): generation 1 shared by the
    configurations, every later one measured per configuration."""
    _, _, per = _pairs_per_experiment_generation(physics)
    _, _, rate = _rate(physics)
    b = require(paper_run, "config.experiments")
    g = require(paper_run, "config.generations")
    configs = list(require(moving, "config.qdsega"))
    paper_configs = [c for c in configs if c.count("/") == 1]

    def hours(k: int) -> float:
        return b * (1 + k * (g - 1)) * per / rate / 3600

    return (f"The moving target's paper preset in physics ({len(configs)} configurations x {b} experiments x {g} "
            f"generations: {b * (1 + len(configs) * (g - 1)):,} experiment-generations) at the same "
            f"{per:,.0f} new pairs per experiment-generation and {rate:.0f} pairs per worker CPU-second is **about "
            f"{_sig(hours(len(configs))):,g} core-hours of measurement** (about {_sig(hours(len(paper_configs))):,g} "
            f"with the paper's {len(paper_configs)} configurations alone, `--no-target-aware`), less where pairs "
            f"repeat across configurations; the rates are the fixed target's, and the moving target's populations "
            f"may revisit fewer or more pairs.")
