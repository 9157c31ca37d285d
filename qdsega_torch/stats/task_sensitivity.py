"""The task-sensitivity study's grid (target distance D0 x reward unit) and its summaries.

- :data:`CELLS`: each cell's :class:`envs.task.TaskConfig` fields (and the GA's ``keep_start``);
  :func:`cell_task`, a cell's task; :data:`CROSSOVERS`, the two methods each cell runs.
- :func:`summarize_cell`: one cell's gains over generations (report units) and relearned
  populations -> its table entries; :func:`format_table`, the cells as the markdown table
  ``recipes/task_sensitivity.py`` prints and writes.
"""

from __future__ import annotations

import torch

from envs.task import CALIBRATIONS, TaskConfig

from .resampling import mean_ci, paired_permutation_test

__all__ = ["OLD_UNIT_M", "CELLS", "CROSSOVERS", "GENERATIONS_REPORTED", "cell_task", "summarize_cell", "format_table"]

OLD_UNIT_M = CALIBRATIONS["canonical-80"] / 40.0  # 10.875 mm
CELLS: dict[str, dict] = {
    "canonical-80": {"target_distance_m": CALIBRATIONS["canonical-80"]},
    "fastest-D0,old-unit": {"target_distance_m": CALIBRATIONS["fastest-gait"], "unit_length_m": OLD_UNIT_M},
    "fastest-gait": {"target_distance_m": CALIBRATIONS["fastest-gait"]},
    "far,old-unit": {"target_distance_m": 2.0, "unit_length_m": OLD_UNIT_M},
    "far,own-unit": {"target_distance_m": 2.0},
    "fastest-gait+keep-start": {"target_distance_m": CALIBRATIONS["fastest-gait"], "keep_start": True},
}
"""Each cell's :class:`TaskConfig` fields (``keep_start``: :class:`GAConfig`'s [ours] option)."""
CROSSOVERS = {"conventional": "uniform", "proposed": "neighboring"}
GENERATIONS_REPORTED = (1, 10, 50, 100, 200)


def cell_task(name: str) -> TaskConfig:
    """The task of cell ``name`` (its :data:`CELLS` entry without the GA's ``keep_start``)."""
    fields = {k: v for k, v in CELLS[name].items() if k != "keep_start"}
    return TaskConfig(**fields)


def summarize_cell(gains: dict[str, torch.Tensor], relearn: dict[str, list], seed: int) -> dict:
    """``gains[method]``: ``[G, B]`` in report units; ``relearn``: ``[B, repeats]`` gains (report units) of
    the initial and each method's final population -> the cell's table entries."""
    out = {}
    last = {}
    initial = torch.tensor(relearn["initial"]).mean(1)
    for method, g in gains.items():
        G = g.shape[0]
        last[method] = g[-min(10, G):].mean(0)
        final = torch.tensor(relearn[method]).mean(1)
        out[method] = {
            **{f"gain_at_{k}": mean_ci(g[k - 1].tolist()) for k in GENERATIONS_REPORTED if k <= G},
            "gain_last10": mean_ci(last[method].tolist()),
            "gain_curve": [round(float(x), 3) for x in g.mean(1)],
            "relearn_final": mean_ci(final.tolist()),
            "relearn_final_minus_initial": {**mean_ci((final - initial).tolist()),
                                            "paired": paired_permutation_test(final.tolist(), initial.tolist(),
                                                                              seed=seed)},
        }
    out["relearn_initial"] = mean_ci(initial.tolist())
    if set(CROSSOVERS) <= set(gains):
        diff = last["proposed"] - last["conventional"]
        out["proposed_minus_conventional_last10"] = {
            **mean_ci(diff.tolist()),
            "paired": paired_permutation_test(last["proposed"].tolist(), last["conventional"].tolist(), seed=seed),
            "proposed_ahead": int((diff > 0).sum()), "experiments": int(diff.numel())}
    return out


def format_table(config: dict, cells: dict) -> str:
    """The cells' entries (:func:`summarize_cell`) as the markdown table of ``results.md``."""
    cols = [k for k in GENERATIONS_REPORTED if k <= config["generations"]]

    def ci(c):
        return f"{c['mean']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}]" if c.get("ci95") else f"{c['mean']:.2f}"

    lines = ["| cell | D0 (m) | unit (mm) | crossover | " + " | ".join(f"gain @ {k}" for k in cols)
             + " | last 10 | relearned final - initial (p) | proposed - conventional, last 10 (p; ahead) |",
             "|" + "---|" * (len(cols) + 7)]
    for cell, c in cells.items():
        task = config["tasks"][cell]
        for method in CROSSOVERS:
            if method not in c:
                continue
            m = c[method]
            rl = m["relearn_final_minus_initial"]
            cmp = "-"
            if method == "proposed" and "proposed_minus_conventional_last10" in c:
                d = c["proposed_minus_conventional_last10"]
                cmp = (f"{ci(d)} (p = {d['paired']['p_value']:.3f}; {d['proposed_ahead']} of "
                       f"{d['experiments']})")
            lines.append(f"| {cell} | {task['target_distance_m']:.4g} | {1000 * task['unit_m']:.3f} | {method} | "
                         + " | ".join(ci(m[f"gain_at_{k}"]) for k in cols)
                         + f" | {ci(m['gain_last10'])} | {rl['mean']:+.2f} (p = {rl['paired']['p_value']:.3f}) | {cmp} |")
    return "\n".join(lines)
