"""What the in-context correction did, with its uncertainty over experiments (the independent units).

Input: :meth:`qdsega_torch.evaluation.correction.CorrectionResult.to_dict` (rounds x experiments).
Output, JSON-able::

    {"experiments": B, "rounds": R, "physics_steps", "report_steps",
     "per_round": {"model_gain", "selection_gain", "report_gain"}        each [R + 1] means over experiments
     "uncorrected": {"model_gain", "physics_gain", "ratio"}, "corrected": {...}   each a mean_ci dict
     "physics_gain_change": mean_ci of kept minus round 0 on the report episodes, with its paired test
     "last_round_change":   the same for the last round (a number of rounds fixed in advance)
     "selection_gain_change": kept minus round 0 on the selection episodes (>= 0 by construction)
     "ratio_min": {"uncorrected", "corrected"}}

``physics_gain`` is the gain on the *report* episodes, which neither corrected the model nor chose the
round (``qdsega_torch.evaluation.correction``), so its change can come out negative; the selection
gain's change cannot, and is kept only to show how much choosing the best round adds by itself.
``ratio`` is per experiment ``physics gain / model gain`` (the share of what the controller gained on
its training model that it keeps in full physics; experiments with a model gain <= 0 are left out of
the ratio and counted in ``ratio_excluded``).

A result from before the report episodes (``"physics_gain"`` and ``"best_round"`` only: the round was
chosen on the episodes that reported it) gets ``{"selected_on_reported_episodes": true, ...}`` with its
per-round means and no change estimate.
"""

from __future__ import annotations

from .resampling import mean_ci, paired_permutation_test, rounded

__all__ = ["correction_summary", "correction_line", "compare_corrections"]


def _ratios(physics: list[float], model: list[float]) -> tuple[list[float], int]:
    kept = [p / m for p, m in zip(physics, model) if m > 0]
    return kept, len(physics) - len(kept)


def _means(rows: list[list[float]]) -> list[float]:
    return [rounded(sum(row) / len(row)) for row in rows]


def _change(after: list[float], before: list[float], *, seed: int, episodes: str) -> dict:
    test = paired_permutation_test(after, before, seed=seed) if len(before) > 1 else None
    return {**mean_ci([b - a for a, b in zip(before, after)]), "test": test, "episodes": episodes}


def correction_summary(result: dict, *, seed: int = 0) -> dict:
    """The summary of the module docstring for one configuration's correction ``result``."""
    rounds = len(result["model_gain"]) - 1
    if "report_gain" not in result:  # chosen on the episodes that reported it: no estimate of a change
        return {"selected_on_reported_episodes": True, "experiments": len(result["physics_gain"][0]),
                "rounds": rounds, "physics_steps": result["physics_steps"],
                "per_round": {"model_gain": _means(result["model_gain"]),
                              "physics_gain": _means(result["physics_gain"])}}
    model0, phys0 = result["model_gain"][0], result["report_gain"][0]
    model1, phys1 = result["kept_model_gain"], result["kept_report_gain"]
    r0, x0 = _ratios(phys0, model0)
    r1, x1 = _ratios(phys1, model1)
    return {
        "experiments": len(phys0),
        "rounds": rounds,
        "physics_steps": result["physics_steps"],
        "report_steps": result["report_steps"],
        "per_round": {k: _means(result[k]) for k in ("model_gain", "selection_gain", "report_gain")},
        "uncorrected": {"model_gain": mean_ci(model0), "physics_gain": mean_ci(phys0), "ratio": mean_ci(r0),
                        "ratio_excluded": x0},
        "corrected": {"model_gain": mean_ci(model1), "physics_gain": mean_ci(phys1), "ratio": mean_ci(r1),
                      "ratio_excluded": x1, "kept_round": result["kept_round"]},
        "physics_gain_change": _change(phys1, phys0, seed=seed, episodes="report"),
        "last_round_change": _change(result["report_gain"][-1], phys0, seed=seed, episodes="report"),
        "selection_gain_change": _change(result["kept_selection_gain"], result["selection_gain"][0], seed=seed,
                                         episodes="selection (>= 0 by construction)"),
        "ratio_min": {"uncorrected": rounded(min(r0)) if r0 else None, "corrected": rounded(min(r1)) if r1 else None},
    }


def correction_line(summary: dict) -> str:
    """One printed line of :func:`correction_summary`: physics / model gains and their ratio, before and after,
    and the change in physics gain on the report episodes with its paired test."""
    if summary.get("selected_on_reported_episodes"):
        per = summary["per_round"]["physics_gain"]
        return (f"in-context correction ({summary['rounds']} rounds, {summary['experiments']} experiments), "
                f"physics gain per round {' / '.join(f'{g:.2f}' for g in per)}: its round was chosen on the "
                "episodes that report it, so no change is estimated")

    def part(s):
        r = s["ratio"]
        ratio = "n/a" if r["mean"] is None else f"{r['mean']:.2f}" + (f" [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]"
                                                                    if r["ci95"] else "")
        return f"physics {s['physics_gain']['mean']:.2f} / model {s['model_gain']['mean']:.2f} (ratio {ratio})"

    change, chosen = summary["physics_gain_change"], summary["selection_gain_change"]
    ci = change["ci95"]
    p = change["test"]["p_value"] if change["test"] else None
    return (f"in-context correction ({summary['rounds']} rounds, {summary['experiments']} experiments; physics on "
            f"report episodes): uncorrected {part(summary['uncorrected'])} -> corrected {part(summary['corrected'])}; "
            f"physics gain {change['mean']:+.2f}" + (f" [{ci[0]:+.2f}, {ci[1]:+.2f}]" if ci else "")
            + (f" (paired p = {p:.3g})" if p is not None else "")
            + f", on the selection episodes {chosen['mean']:+.2f} (>= 0 by construction); "
            + _lowest(summary['ratio_min']['corrected']))


def _lowest(ratio: float | None) -> str:
    """The lowest per-experiment ratio, or why there is none (no experiment's model gain was positive)."""
    return "lowest ratio n/a (no positive model gain)" if ratio is None else f"lowest ratio {ratio:.3g}"


def _kept_ratios(record: dict) -> list[float | None]:
    return [p / m if m > 0 else None for p, m in zip(record["kept_report_gain"], record["kept_model_gain"])]


def compare_corrections(after: dict, before: dict, *, seed: int = 0, lowest: float = 0.75) -> dict:
    """Two corrections of the same controllers (the same experiments, rounds, episodes and choice rule;
    ``to_dict`` records), paired by experiment: per correction the kept controllers' replay ratio
    (report gain / model gain; experiments with a model gain <= 0 left out), its lowest and how many are
    below ``lowest``, and their physics gain; then ``after`` minus ``before`` in physics gain and in ratio
    (the experiments with both ratios), each with its paired permutation test::

        {"aim_lowest", "before": {...}, "after": {"ratio", "lowest", "below", "physics_gain"},
         "physics_change": mean_ci + test, "ratio_change": mean_ci + test}"""
    if len(after["kept_report_gain"]) != len(before["kept_report_gain"]):
        raise ValueError(f"the two corrections have {len(after['kept_report_gain'])} and "
                         f"{len(before['kept_report_gain'])} experiments: not the same controllers")

    def side(record: dict) -> dict:
        ratios, _ = _ratios(record["kept_report_gain"], record["kept_model_gain"])
        return {"ratio": mean_ci(ratios), "lowest": min(ratios) if ratios else None,
                "below": sum(r < lowest for r in ratios), "physics_gain": mean_ci(record["kept_report_gain"])}

    pairs = [(a, b) for a, b in zip(_kept_ratios(after), _kept_ratios(before)) if a is not None and b is not None]
    return {"aim_lowest": lowest, "before": side(before), "after": side(after),
            "physics_change": _change(after["kept_report_gain"], before["kept_report_gain"], seed=seed,
                                      episodes="report"),
            "ratio_change": _change([a for a, _ in pairs], [b for _, b in pairs], seed=seed, episodes="report")}
