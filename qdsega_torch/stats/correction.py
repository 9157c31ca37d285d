"""What the in-context correction did, with its uncertainty over experiments (the independent units).

Input: :meth:`qdsega_torch.evaluation.correction.CorrectionResult.to_dict` (rounds x experiments).
Output, JSON-able::

    {"experiments": B, "rounds": R, "physics_steps": ...,
     "uncorrected": {"model_gain", "physics_gain", "ratio"}, "corrected": {...}   each a mean_ci dict
     "physics_gain_change": {mean_ci of corrected - uncorrected, paired permutation test},
     "ratio_min": {"uncorrected", "corrected"}}

``ratio`` is per experiment ``physics gain / model gain`` (the share of what the controller gained on
its training model that it keeps in full physics; experiments with a model gain <= 0 are left out of
the ratio and counted in ``ratio_excluded``).
"""

from __future__ import annotations

from .resampling import mean_ci, paired_permutation_test, rounded

__all__ = ["correction_summary", "correction_line"]


def _ratios(physics: list[float], model: list[float]) -> tuple[list[float], int]:
    kept = [p / m for p, m in zip(physics, model) if m > 0]
    return kept, len(physics) - len(kept)


def correction_summary(result: dict, *, seed: int = 0) -> dict:
    """The summary of the module docstring for one configuration's correction ``result``."""
    model0, phys0 = result["model_gain"][0], result["physics_gain"][0]
    model1, phys1 = result["kept_model_gain"], result["kept_physics_gain"]
    r0, x0 = _ratios(phys0, model0)
    r1, x1 = _ratios(phys1, model1)
    change = [b - a for a, b in zip(phys0, phys1)]
    test = paired_permutation_test(phys1, phys0, seed=seed) if len(phys0) > 1 else None
    return {
        "experiments": len(phys0),
        "rounds": len(result["model_gain"]) - 1,
        "physics_steps": result["physics_steps"],
        "uncorrected": {"model_gain": mean_ci(model0), "physics_gain": mean_ci(phys0), "ratio": mean_ci(r0),
                        "ratio_excluded": x0},
        "corrected": {"model_gain": mean_ci(model1), "physics_gain": mean_ci(phys1), "ratio": mean_ci(r1),
                      "ratio_excluded": x1, "best_round": result["best_round"]},
        "physics_gain_change": {**mean_ci(change), "test": test},
        "ratio_min": {"uncorrected": rounded(min(r0)) if r0 else None, "corrected": rounded(min(r1)) if r1 else None},
    }


def correction_line(summary: dict) -> str:
    """One printed line of :func:`correction_summary`: physics / model gains and their ratio, before and after."""
    def part(s):
        r = s["ratio"]
        ratio = "n/a" if r["mean"] is None else f"{r['mean']:.2f}" + (f" [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]"
                                                                    if r["ci95"] else "")
        return f"physics {s['physics_gain']['mean']:.2f} / model {s['model_gain']['mean']:.2f} (ratio {ratio})"
    change = summary["physics_gain_change"]
    p = change["test"]["p_value"] if change["test"] else None
    return (f"in-context correction ({summary['rounds']} rounds, {summary['experiments']} experiments): "
            f"uncorrected {part(summary['uncorrected'])} -> corrected {part(summary['corrected'])}; "
            f"physics gain {change['mean']:+.2f}" + (f" (paired p = {p:.3g})" if p is not None else "")
            + f"; lowest ratio {summary['ratio_min']['corrected']}")
