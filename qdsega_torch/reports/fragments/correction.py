"""Generated blocks: the in-context correction's ablation on the fixed target (``docs/algorithm.md`` section 11).

From one ``recipes/fixed_target.py --correction-rounds R`` run, what ``--correction-rounds k`` would have
kept for every ``k <= R`` (the round with the largest selection gain among rounds ``0..k``, ties to the
later one, as :func:`qdsega_torch.evaluation.correction.correct_in_physics` keeps it), measured on the
report episodes, which neither corrected the model nor chose the round::

    selection_gain [R + 1][B] --last argmax over rounds 0..k--> kept_k [B]
    report_gain    [R + 1][B] --at kept_k--> physics gain of k rounds --minus round 0, paired--> the change

and, beside it, round ``k`` itself (a number of rounds fixed in advance, no choice at all).
"""

from __future__ import annotations

from ...stats.resampling import mean_ci, paired_permutation_test
from ...stats.verdict import evidence, signed_ci, verdict
from ..registry import fragment

__all__ = ["kept_by_round", "ablation_rows", "ablation_table"]

RUNS = {"physics-measured": "docs/results/fixed_target-physics-4x3-correction/results.json",
        "quasi-static": "docs/results/fixed_target-qs-8x20-correction/results.json"}

DEFAULT_ROUNDS = 3
"""The recipes' default ``--correction-rounds`` (``QDSEGARunArgs.correction_rounds``; a test holds them equal)."""
AIMS = {"physics-measured": (0.95, 0.85), "quasi-static": (0.80, None)}
"""Issue 19's aims for the kept controllers' physics / model ratio at the default rounds: (mean at least,
no experiment below)."""


def kept_by_round(selection: list[list[float]], k: int) -> list[int]:
    """Per experiment, the round among ``0..k`` with the largest selection gain (ties: the later round)."""
    experiments = len(selection[0])
    return [max(range(k + 1), key=lambda r: (selection[r][b], r)) for b in range(experiments)]


def _ratio(physics: list[float], model: list[float]) -> tuple[dict, float | None]:
    ratios = [p / m for p, m in zip(physics, model) if m > 0]
    return mean_ci(ratios), (min(ratios) if ratios else None)


def _change_cells(after: list[float], before: list[float], *, seed: int) -> str:
    diff = mean_ci([a - b for a, b in zip(after, before)])
    p = paired_permutation_test(after, before, seed=seed)["p_value"] if len(after) > 1 else None
    return (f"{signed_ci(diff['mean'], diff['ci95'])} | {evidence(p, len(after))} | "
            f"{verdict(diff['mean'], diff['ci95'], p)}")


def _kept_gains(correction: dict, k: int) -> tuple[list[float], list[float], list[float]]:
    """What ``--correction-rounds k`` keeps: per experiment (report gain, model gain, selection gain)."""
    kept = kept_by_round(correction["selection_gain"], k)
    return ([correction["report_gain"][r][b] for b, r in enumerate(kept)],
            [correction["model_gain"][r][b] for b, r in enumerate(kept)],
            [correction["selection_gain"][r][b] for b, r in enumerate(kept)])


def ablation_rows(correction: dict, *, label: str, seed: int) -> list[str]:
    """One Markdown row per ``k`` of one configuration's correction record (``CorrectionResult.to_dict``)."""
    if "report_gain" not in correction:
        raise KeyError(f"{label}: the correction record has no 'report_gain' (a run from before the report "
                       "episodes, whose rounds were chosen on the episodes that report them)")
    report, selection = correction["report_gain"], correction["selection_gain"]
    rows = []
    for k in range(len(report)):
        phys, mod, sel = _kept_gains(correction, k)
        ratio, lowest = _ratio(phys, mod)
        ratio_txt = "n/a" if ratio["mean"] is None else signed_ci(ratio["mean"], ratio["ci95"], ".2f")
        low_txt = "n/a" if lowest is None else f"{lowest:.2f}"
        cells = (f"| {label if k == 0 else ''} | {k} | {sum(mod) / len(mod):.2f} | {sum(phys) / len(phys):.2f} | "
                 f"{ratio_txt} | {low_txt} | ")
        if k == 0:
            rows.append(cells + "- | | | - | - |")
            continue
        alone = [report[k][b] - report[0][b] for b in range(len(phys))]
        rows.append(cells + _change_cells(phys, report[0], seed=seed)
                    + f" | {sum(s - s0 for s, s0 in zip(sel, selection[0])) / len(sel):+.2f} | "
                      f"{sum(alone) / len(alone):+.2f} |")
    return rows


def control_rows(correction: dict, control: dict, *, label: str, seed: int) -> list[str]:
    """The correction's own effect: the kept controllers' report gain, corrected minus the choose-only control
    (the same rounds and choice on a model that never observed a step), paired by experiment."""
    rounds = len(correction["report_gain"]) - 1
    corrected, _, _ = _kept_gains(correction, rounds)
    chosen, _, _ = _kept_gains(control, rounds)
    first = control["report_gain"][0]
    if first != correction["report_gain"][0]:
        raise ValueError(f"{label}: the control's round 0 differs from the correction's: they must start from the "
                         "same trained controllers")
    return [f"| {label} | {rounds} | {sum(first) / len(first):.2f} | {sum(chosen) / len(chosen):.2f} | "
            f"{sum(corrected) / len(corrected):.2f} | " + _change_cells(corrected, chosen, seed=seed) + " |"]


def aim_line(correction: dict, *, label: str, model: str) -> str:
    """Whether the controllers kept at :data:`DEFAULT_ROUNDS` meet the model's aim of :data:`AIMS`."""
    k = min(DEFAULT_ROUNDS, len(correction["report_gain"]) - 1)
    phys, mod, _ = _kept_gains(correction, k)
    ratio, lowest = _ratio(phys, mod)
    mean_aim, low_aim = AIMS[model]
    if ratio["mean"] is None:
        return f"- {label}: no experiment has a positive model gain at {k} rounds, so no ratio."
    met = ratio["mean"] >= mean_aim and (low_aim is None or lowest >= low_aim)
    aim = f"mean >= {mean_aim:g}" + ("" if low_aim is None else f", none below {low_aim:g}")
    return (f"- {label}, {k} rounds: the kept controllers keep {signed_ci(ratio['mean'], ratio['ci95'], '.2f')} of "
            f"their model gain in physics (lowest {lowest:.2f}): the aim ({aim}) is **{'met' if met else 'not met'}**.")


def ablation_table(*runs: dict) -> str:
    """The ablation table over the runs of :data:`RUNS`, both methods each, then the choose-only control."""
    lines = ["| training model, method | rounds k | model gain | physics gain (report episodes) | ratio [95%] | "
             "lowest ratio | physics gain minus round 0 [95%] | test | verdict | on the selection episodes | "
             "round k alone minus round 0 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    controls, aims = [], []
    for name, results in zip(RUNS, runs):
        seed = results["config"]["seed"]
        for method, m in results["methods"].items():
            label = f"{name}, {method} ({len(m['correction']['report_gain'][0])} exp.)"
            lines += ablation_rows(m["correction"], label=label, seed=seed)
            aims.append(aim_line(m["correction"], label=label, model=name))
            if "correction_control" in m:
                controls += control_rows(m["correction"], m["correction_control"], label=label, seed=seed)
    steps = ", ".join(f"{name} {sum(m['correction']['physics_steps'] for m in r['methods'].values()):,}"
                      for name, r in zip(RUNS, runs))
    lines += ["", f"Physics steps of the correction, both methods (selection and report episodes): {steps}.",
              "", "Against issue 19's aims (the kept controllers' physics / model ratio, report episodes):", "", *aims]
    if controls:
        lines += ["", "The correction's own effect: the kept controllers' physics gain (report episodes), corrected "
                      "minus the choose-only control, which relearns and chooses in the same rounds on a model that "
                      "never observes a step:", "",
                  "| training model, method | rounds | round 0 | control, kept | corrected, kept | "
                  "corrected minus control [95%] | test | verdict |", "|---|---|---|---|---|---|---|---|", *controls]
    return "\n".join(lines)


fragment("correction-ablation", *RUNS.values())(ablation_table)
