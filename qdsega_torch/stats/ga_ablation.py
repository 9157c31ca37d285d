"""The GA ablation's summaries: each variant's gains over generations, its relearned populations and
its test against the paper's GA, and the table ``recipes/ga_ablation.py`` prints and writes.

- :func:`summarize`: one variant's ``gains [G, B]`` (and ``paper-ga``'s), its proposals' gains and
  the fresh-Q-learning gains of its final and the initial populations -> the table's entries.
- :func:`format_table`: the variants' entries as a markdown table.
"""

from __future__ import annotations

import torch

from ..paper import THRESHOLD
from .resampling import generations_to_reach, mean_ci, paired_permutation_test

__all__ = ["summarize", "format_table"]


def summarize(gains: torch.Tensor, reference: torch.Tensor | None, seed: int, *, proposals: torch.Tensor,
              relearn_final: list, relearn_initial: list) -> dict:
    """``gains [G, B]`` of one variant (and of ``paper-ga``), its proposals' gains ``[G, B]`` and the
    fresh-Q-learning gains ``[B, repeats]`` of its final and the initial populations -> the table's
    entries."""
    G = gains.shape[0]
    curve = gains.mean(1)
    at = {f"gain_at_{g}": mean_ci(gains[g - 1].tolist()) for g in (1, 10, 50, 100, 200) if g <= G}
    last = gains[-min(10, G):].mean(0)
    out = {
        **at,
        "gain_last10": mean_ci(last.tolist()),
        "generations_to_mean_gain_38": generations_to_reach(curve[None], THRESHOLD)[0],
        "experiments_ever_above_38": sum(r is not None for r in generations_to_reach(gains.T, THRESHOLD)),
        "gain_curve": [round(float(x), 3) for x in curve],
        "proposal_gain_last10": mean_ci(proposals[-min(10, G):].mean(0).tolist()),
        # per experiment: mean over the repeats; then final - initial, paired by experiment
        "relearn_initial": mean_ci(torch.tensor(relearn_initial).mean(1).tolist()),
        "relearn_final": mean_ci(torch.tensor(relearn_final).mean(1).tolist()),
        "relearn_final_vs_initial": paired_permutation_test(torch.tensor(relearn_final).mean(1).tolist(),
                                                            torch.tensor(relearn_initial).mean(1).tolist(), seed=seed),
    }
    if reference is not None:
        ref_last = reference[-min(10, G):].mean(0)
        out["vs_paper_ga_last10"] = paired_permutation_test(last.tolist(), ref_last.tolist(), seed=seed)
    return out


def format_table(variants: dict, *, generations: int, experiments: int) -> str:
    """The variants' entries (:func:`summarize`) of a run of ``generations`` x ``experiments`` as the
    markdown table of ``results.md``."""
    cols = [g for g in (1, 10, 50, 100, 200) if g <= generations]
    head = ("| variant | " + " | ".join(f"gain @ {g}" for g in cols)
            + " | last 10 gens | gens to mean > 38 | experiments ever > 38 | vs paper-ga (paired p) "
              "| new controllers, last 10 | final population relearned (initial: "
            + f"{variants[next(iter(variants))]['relearn_initial']['mean']:.2f}) |")
    lines = [head, "|" + "---|" * (len(cols) + 7)]

    def cell(ci):
        return f"{ci['mean']:.2f} [{ci['ci95'][0]:.2f}, {ci['ci95'][1]:.2f}]" if ci.get("ci95") else f"{ci['mean']:.2f}"

    for name, v in variants.items():
        test = v.get("vs_paper_ga_last10")
        vs = f"{test['difference']:+.2f} (p = {test['p_value']:.2f})" if test else "-"
        lines.append(f"| {name} | " + " | ".join(cell(v[f"gain_at_{g}"]) for g in cols)
                     + f" | {cell(v['gain_last10'])} | {v['generations_to_mean_gain_38'] or 'not reached'}"
                     f" | {v['experiments_ever_above_38']} / {experiments} | {vs}"
                     f" | {cell(v['proposal_gain_last10'])}"
                     f" | {cell(v['relearn_final'])} ({v['relearn_final_vs_initial']['difference']:+.2f},"
                     f" p = {v['relearn_final_vs_initial']['p_value']:.2f}) |")
    return "\n".join(lines)
