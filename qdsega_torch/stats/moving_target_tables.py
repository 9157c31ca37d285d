"""The moving-target job's tables as markdown: Tables 1-2 beside the paper, Table 3 (beyond the paper).

Input: the results ``recipes/moving_target.py`` writes, one summary per configuration
(:func:`qdsega_torch.evaluation.moving_target.evaluate_configuration`: physics at the top, the
model under ``"model"``) and the reference controllers' summaries in the same shape. The
statistics under the tables are :mod:`qdsega_torch.stats.tables`.

- :func:`format_tables`: Tables 1 and 2, one per method, with the reference controllers' rows
  and :func:`reference_sentence`;
- :func:`format_extension` / :func:`format_extension_statistics`: Table 3, the target-aware
  state beside the paper's posture-only state, and their paired difference;
- :func:`models_note`: which model made which number.
"""

from __future__ import annotations

from ..paper import METHODS, PAPER_TABLES, TABLE_REWARDS

__all__ = ["reference_rows", "reference_sentence", "format_tables", "format_extension",
           "format_extension_statistics", "models_note"]


def reference_rows(references: dict) -> list[str]:
    """Table rows of the reference controllers, in the columns of the learned configurations'."""
    rows = []
    for name, r in references.items():
        m = r["model"]
        rows.append(f"| reference: {name} | {r['left']:.1f} | {r['ahead']:.1f} | {r['right']:.1f} | "
                    f"{r['max_gain']:.2f} ± {r['max_gain_std']:.2f} | {m['left']:.1f} / {m['ahead']:.1f} / "
                    f"{m['right']:.1f} (max gain {m['max_gain']:.2f}) |")
    return rows


def reference_sentence(references: dict) -> str:
    """What the Ahead shares of a table mean: the reference controllers' Ahead and max gain."""
    parts = "; ".join(f"{name} {r['ahead']:.1f} % Ahead, max gain {r['max_gain']:.2f}"
                      for name, r in references.items())
    return (f"On this target (physics), the reference controllers score: {parts}. A learned controller whose "
            "Ahead and max gain are near the stationary row's moves little; near the straight row's, it walks "
            "without following; the oracle is what following with the canonical gaits reaches.")


def format_tables(configs: dict, references: dict | None = None) -> str:
    """Tables 1 and 2 (physics; paper in brackets), each with the reference controllers' rows.

    ``configs[method][column]``: a configuration's summary, ``column`` one of ``paper.TABLE_REWARDS``."""
    lines = []
    for i, method in enumerate(METHODS, start=1):
        lines.append(f"Table {i}. {method} method, moving target (physics evaluation; paper in brackets)")
        lines.append("| reward | Left % | Ahead % | Right % | max gain | model Left/Ahead/Right |")
        lines.append("|---|---|---|---|---|---|")
        for column in TABLE_REWARDS:
            r = configs[method][column]
            p = PAPER_TABLES[method][column]
            m = r["model"]
            lines.append(
                f"| {column} | {r['left']:.1f} [{p['left']}] | {r['ahead']:.1f} [{p['ahead']}] | "
                f"{r['right']:.1f} [{p['right']}] | {r['max_gain']:.2f} ± {r['max_gain_std']:.2f} | "
                f"{m['left']:.1f} / {m['ahead']:.1f} / {m['right']:.1f} (max gain {m['max_gain']:.2f}) |"
            )
        lines += reference_rows(references or {})
        lines.append("")  # whether "Ahead" rose: the statistics' words, which always quote max gain
    if references:
        lines += [reference_sentence(references), ""]
    return "\n".join(lines)


def format_extension(posture_only: dict, extension: dict, references: dict | None) -> str:
    """Table 3 (beyond the paper): proposed + adjusted with the target-aware state, beside the same
    configuration with the paper's posture-only state and the reference controllers."""
    lines = ["Table 3 (beyond the paper). proposed method, adjusted reward, state = (target sector, posture) "
             "(physics evaluation)",
             "| state | Left % | Ahead % | Right % | max gain | model Left/Ahead/Right |", "|---|---|---|---|---|---|"]
    for label, r in (("posture (the paper)", posture_only), ("posture+target [ours]", extension)):
        m = r["model"]
        lines.append(f"| {label} | {r['left']:.1f} | {r['ahead']:.1f} | {r['right']:.1f} | {r['max_gain']:.2f} ± "
                     f"{r['max_gain_std']:.2f} | {m['left']:.1f} / {m['ahead']:.1f} / {m['right']:.1f} "
                     f"(max gain {m['max_gain']:.2f}) |")
    lines += reference_rows(references or {})
    return "\n".join(lines) + "\n"


def format_extension_statistics(summary: dict) -> str:
    """The target-aware state's rows and its paired difference from the posture-only state
    (``summary``: :func:`qdsega_torch.stats.tables.tables_summary` with ``treatment="target_aware"``)."""
    diff = summary["differences"]["proposed"]["target_aware"]
    rows = summary["configs"]["proposed"]

    def est(x):
        return f"{x['estimate']:.1f}" + ("" if x["ci"] is None else f" [{x['ci'][0]:.1f}, {x['ci'][1]:.1f}]")

    return (f"Target-aware minus posture-only state (physics, {diff['experiments']} experiments, paired): Ahead "
            f"{est(diff['ahead'])} points (p = {diff['ahead']['paired_test']['p_value']:.3f}), max gain "
            f"{est(diff['max_gain'])} (p = {diff['max_gain']['paired_test']['p_value']:.3f}); target-aware Ahead "
            f"{est(rows['target_aware']['ahead'])} %, max gain {est(rows['target_aware']['max_gain'])} "
            f"(95% bootstrap intervals over experiments).\n")


def models_note(model: str) -> str:
    """Which model made which number (heads results.md and the printed tables)."""
    return (f"Trained on the {model} transition model (per-generation gains and the 'model' columns); "
            "Left / Ahead / Right % and max gain: the final controllers replayed in full physics (PyBullet).")
