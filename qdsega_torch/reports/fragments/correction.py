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


def ablation_rows(correction: dict, *, label: str, seed: int) -> list[str]:
    """One Markdown row per ``k`` of one configuration's correction record (``CorrectionResult.to_dict``)."""
    if "report_gain" not in correction:
        raise KeyError(f"{label}: the correction record has no 'report_gain' (a run from before the report "
                       "episodes, whose rounds were chosen on the episodes that report them)")
    model, selection, report = correction["model_gain"], correction["selection_gain"], correction["report_gain"]
    rows = []
    for k in range(len(model)):
        kept = kept_by_round(selection, k)
        phys = [report[r][b] for b, r in enumerate(kept)]
        mod = [model[r][b] for b, r in enumerate(kept)]
        sel = [selection[r][b] for b, r in enumerate(kept)]
        ratio, lowest = _ratio(phys, mod)
        ratio_txt = "n/a" if ratio["mean"] is None else signed_ci(ratio["mean"], ratio["ci95"], ".2f")
        low_txt = "n/a" if lowest is None else f"{lowest:.2f}"
        first = label if k == 0 else ""
        cells = (f"| {first} | {k} | {sum(mod) / len(mod):.2f} | {sum(phys) / len(phys):.2f} | {ratio_txt} | "
                 f"{low_txt} | ")
        if k == 0:
            rows.append(cells + "- | | | - | - |")
            continue
        alone = [report[k][b] - report[0][b] for b in range(len(phys))]
        rows.append(cells + _change_cells(phys, report[0], seed=seed)
                    + f" | {sum(s - s0 for s, s0 in zip(sel, selection[0])) / len(sel):+.2f} | "
                      f"{sum(alone) / len(alone):+.2f} |")
    return rows


def ablation_table(*runs: dict) -> str:
    """The ablation table over the runs of :data:`RUNS`, both methods each."""
    lines = ["| training model, method | rounds k | model gain | physics gain (report episodes) | ratio [95%] | "
             "lowest ratio | physics gain minus round 0 [95%] | test | verdict | on the selection episodes | "
             "round k alone minus round 0 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, results in zip(RUNS, runs):
        seed = results["config"]["seed"]
        for method, m in results["methods"].items():
            n = len(m["correction"]["report_gain"][0])
            lines += ablation_rows(m["correction"], label=f"{name}, {method} ({n} exp.)", seed=seed)
    steps = ", ".join(f"{name} {sum(m['correction']['physics_steps'] for m in r['methods'].values()):,}"
                      for name, r in zip(RUNS, runs))
    lines += ["", f"Physics steps of the correction, both methods (selection and report episodes): {steps}."]
    return "\n".join(lines)


fragment("correction-ablation", *RUNS.values())(ablation_table)
