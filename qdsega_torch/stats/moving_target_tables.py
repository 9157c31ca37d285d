"""The moving-target job's tables as markdown: Tables 1-2 beside the paper, Table 3 (beyond the paper).

Input: the results ``recipes/moving_target.py`` writes, one summary per configuration
(:func:`qdsega_torch.evaluation.moving_target.evaluate_configuration`: physics at the top, the
model under ``"model"``) and the reference controllers' summaries in the same shape. The
statistics under the tables are :mod:`qdsega_torch.stats.tables`.

- :func:`format_tables`: Tables 1 and 2, one per method, with the reference controllers' rows
  and :func:`reference_sentence`;
- :func:`format_extension` / :func:`format_extension_statistics`: Table 3, the target-aware
  state beside the paper's posture-only state, and their paired difference;
- :func:`posture_optimum_row`, :func:`same_path`, :func:`find_posture_optimum`: the posture-only
  optimum [ours] (the best fixed posture sequence a side, searched in physics by
  ``recipes/calibrate_target.py --posture-optimum``) as the last reference row, when it was searched on
  the run's path;
- :func:`models_note`: which model made which number;
- :func:`results_markdown`: a run's whole ``results.md``, from its ``results.json`` alone (so a
  committed run's text can be re-rendered, and tested against its JSON).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..paper import METHODS, PAPER_TABLES, TABLE_REWARDS
from ..qdsega import SEED_GAITS
from .correction import correction_line
from .tables import format_statistics, tables_summary

__all__ = ["reference_rows", "reference_sentence", "PATH_KEYS", "same_path", "find_posture_optimum",
           "EXTENSION", "configurations", "posture_optimum_row", "format_tables", "format_extension",
           "format_extension_statistics", "models_note",
           "sides_line", "POSTURE_OPTIMUM_SEARCHES", "load_posture_optimum_searches",
           "posture_optimum_record", "run_posture_optimum", "results_markdown"]

PATH_KEYS = ("calibration", "moving_path", "hold_steps", "target_speed", "sweep_deg")
"""What makes two moving targets the same path (``TaskConfig`` fields, and the run's calibration)."""

POSTURE_OPTIMUM_SEARCHES = ("docs/results/posture_optimum.json", "docs/results/posture_optimum-sweep45.json")
"""The committed searches of the posture-only optimum (``recipes/calibrate_target.py --posture-optimum``),
relative to the repository: on the default path (sweep 60 deg) and on the earlier one (sweep 45 deg)."""

POSTURE_OPTIMUM_LABEL = "reference: posture-only optimum [ours], best fixed posture sequence a side"


def same_path(task: dict, other: dict) -> bool:
    """Whether two ``TaskConfig`` dicts (with ``"calibration"``) move the target along the same path
    (:data:`PATH_KEYS`)."""
    return all(task.get(k) == other.get(k) for k in PATH_KEYS)


def find_posture_optimum(config: dict, *searches: dict) -> dict | None:
    """The posture-only optimum's search (of ``searches``, each a ``posture_optimum*.json``:
    :func:`qdsega_torch.evaluation.target_paths.posture_optimum_report`) made on the path of a run whose
    ``config.json`` is ``config``; None when none was."""
    run_task = {**config["task"], "calibration": config.get("calibration")}
    return next((s for s in searches if same_path(run_task, s["task"])), None)


def load_posture_optimum_searches(root) -> dict[str, dict]:
    """The searches of :data:`POSTURE_OPTIMUM_SEARCHES` under the repository ``root`` that exist (an
    installed package without the repository has none), by relative path."""
    files = {rel: Path(root) / rel for rel in POSTURE_OPTIMUM_SEARCHES}
    return {rel: json.loads(f.read_text()) for rel, f in files.items() if f.is_file()}


def posture_optimum_record(config: dict, searches: dict[str, dict]) -> dict | None:
    """What a run's ``results.json`` records of the posture-only optimum on its path: ``{"source", "physics"}``
    (the search's file, :func:`load_posture_optimum_searches`, and its pooled physics row), or None when no
    search of ``searches`` was made on the path of the run's ``config`` (its ``config.json``)."""
    for source, search in searches.items():
        if find_posture_optimum(config, search) is not None:
            return {"source": source, "physics": search["row"]["physics"]["posture_optimum"]}
    return None


def posture_optimum_row(optimum: dict | None, *, columns: int = 6) -> str:
    """The posture-only optimum's reference row: its physics scores (``optimum``: the search's
    ``row["physics"]["posture_optimum"]``, pooled over its own episodes, one a side), or a row that says
    it was not searched on this path. ``columns``: the table's (the run's results.md has 6, the README's 7)."""
    if optimum is None:
        return f"| {POSTURE_OPTIMUM_LABEL} | not searched on this run's path |" + " |" * (columns - 2)
    head = (f"| {POSTURE_OPTIMUM_LABEL} (searched in physics, its own {optimum['episodes']} episodes) | "
            f"{optimum['left']:.1f} | {optimum['ahead']:.1f} | {optimum['right']:.1f} | {optimum['max_gain']:.2f} |")
    return head + " - |" + " |" * (columns - 6)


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


def format_tables(configs: dict, references: dict | None = None, *, posture_optimum: dict | None = None) -> str:
    """Tables 1 and 2 (physics; paper in brackets), each with the reference controllers' rows and, last,
    the posture-only optimum's (:func:`posture_optimum_row` of ``posture_optimum``: None says it was not
    searched on this path).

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
        if references:  # the optimum is a reference too: runs from before the references have neither
            lines.append(posture_optimum_row(posture_optimum))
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


def sides_line(record: dict, *, target_aware: bool) -> str:
    """One line for results.md: which experiments went which way (``record``: results.json's
    ``"target_side"`` under ``--target-side per-experiment``)."""
    aware = ("; the target-aware configuration trains on per-trial sides, evaluated on the same episodes"
             if target_aware else "")
    return (f"Target side per experiment (--target-side per-experiment{aware}): left {record['left']}, "
            f"right {record['right']}; Left / Ahead / Right pool both groups.")


EXTENSION = "proposed/with_adjustment/target-aware"
"""The configuration beyond the paper in a moving-target run (``results["extension"]``'s key)."""


def configurations(results: dict) -> dict[str, dict]:
    """A moving-target run's configurations by name (``<method>/<column>``, the target-aware one last)."""
    return ({f"{m}/{c}": results["configs"][m][c] for m in METHODS for c in TABLE_REWARDS}
            | results.get("extension", {}))


def start_population_line(results: dict) -> str:
    """One line for results.md where the run's configurations started from a seeded population
    (``--start-population``, :data:`qdsega_torch.qdsega.START_POPULATIONS`); "" for random starts (the paper)."""
    found = sorted({c.get("start_population", "random") for c in results["config"]["qdsega"].values()})
    if found == ["random"]:
        return ""
    return (f"Start population (--start-population {', '.join(found)}) [ours]: generation 1 held the cycles of "
            f"{', '.join(SEED_GAITS)} (12 postures) in its first rows, the rest random.")


def run_posture_optimum(results: dict, *searches: dict) -> dict | None:
    """The posture-only optimum of a run's tables: the one its ``results.json`` recorded
    (``"posture_optimum"``: ``{"source", "physics"}``, or None when none was searched on its path), else,
    for a run saved before it recorded one, the search of ``searches`` on its path
    (:func:`find_posture_optimum`). Returns the physics row (:func:`posture_optimum_row`'s input) or None."""
    if "posture_optimum" in results:
        return (results["posture_optimum"] or {}).get("physics")
    search = find_posture_optimum(results["config"], *searches)
    return None if search is None else search["row"]["physics"]["posture_optimum"]


def results_markdown(results: dict, *searches: dict, episode_yaw_deg: float) -> str:
    """A moving-target run's ``results.md`` from its ``results.json`` (``recipes/moving_target.py`` writes
    both): which model made which number, Tables 1-2 with the references and the posture-only optimum
    (:func:`run_posture_optimum` of ``searches``), the sides, the correction per configuration, the
    evaluation episodes, Table 3 and the paired statistics. ``episode_yaw_deg``: the spread of the
    episodes' start yaws (:data:`qdsega_torch.evaluation.measures.EPISODE_YAW_DEG`)."""
    configs, references = results["configs"], results["references"]
    extension = results.get("extension", {})
    per_config = configurations(results)
    text = models_note(results["model"]) + "\n\n" + format_tables(
        configs, references, posture_optimum=run_posture_optimum(results, *searches))
    if "target_side" in results:
        text += "\n" + sides_line(results["target_side"], target_aware=bool(extension)) + "\n"
    seeded = start_population_line(results)
    if seeded:
        text += "\n" + seeded + "\n"
    corrected = {n: r["correction"]["summary"] for n, r in per_config.items() if "correction" in r}
    if corrected:
        text += "\n\n" + "\n".join(f"- {n}: {correction_line(s)}" for n, s in corrected.items()) + "\n"
    text += ("\nPhysics evaluation episodes (all, distinct): "
             + "; ".join(f"{n} {r['episodes']}, {r['distinct_episodes']}" for n, r in per_config.items())
             + f" (each experiment's start yaws drawn within +/-{episode_yaw_deg:g} deg)\n")
    for row in extension.values():
        text += "\n" + format_extension(configs["proposed"]["with_adjustment"], row, references)
    statistics = results.get("statistics")
    if statistics is not None:
        text += "\n" + format_statistics(statistics["physics"])
        if "extension" in statistics:
            text += "\n" + format_extension_statistics(statistics["extension"]["physics"])
    return text


def run_statistics(configs: dict, references: dict, extension: dict | None = None, *, seed: int) -> dict | None:
    """A moving-target run's ``results["statistics"]``: Tables 1-2's paired statistics (:func:`tables_summary`) in
    physics and on the model, from ``configs[method][column]["per_episode"]`` and the reference controllers'
    summaries, and with ``extension`` (``{EXTENSION: result}``) the target-aware state minus the posture-only one
    (paired by experiment). ``None`` where a configuration kept no per-episode record."""
    if not all("per_episode" in configs[m][c] for m in METHODS for c in TABLE_REWARDS):
        return None
    out = {where: tables_summary({m: {c: configs[m][c]["per_episode"][where] for c in TABLE_REWARDS} for m in METHODS},
                                 paper=PAPER_TABLES, seed=seed,
                                 references={n: r if where == "physics" else r["model"] for n, r in references.items()})
           for where in ("physics", "model")}
    if extension is not None:
        out["extension"] = {
            where: tables_summary({"proposed": {"with_adjustment": configs["proposed"]["with_adjustment"]["per_episode"][
                where], "target_aware": extension[EXTENSION]["per_episode"][where]}},
                baseline="with_adjustment", treatment="target_aware", seed=seed)
            for where in ("physics", "model")}
    return out
