"""Two moving-target runs that differ in one thing, compared per configuration: the treated run minus the
base run, paired by experiment.

Experiment b of both runs shares its seed, its target side and its evaluation episodes, so the difference is
paired by experiment as the Tables' with-minus-without is (:func:`qdsega_torch.stats.tables.tables_summary`,
the same cluster bootstrap and paired label-permutation test)::

    base run     results.json  configs[m][c].per_episode[where]  --+
                                                                    +--> per configuration: treated - base
    treated run  results.json  configs[m][c].per_episode[where]  --+     (Ahead, max gain; interval, paired p)

What may differ is the caller's: ``same(config) -> config`` removes it from both configs before they are
compared, and anything else that differs is refused.
"""

from __future__ import annotations

from typing import Callable

from .moving_target_tables import configurations
from .tables import tables_summary

__all__ = ["WHERE", "paired_run_comparison"]

WHERE = ("physics", "model")


def paired_run_comparison(base_run: dict, treated_run: dict, *, labels: tuple[str, str],
                          same: Callable[[dict], dict], what: str, confidence: float = 0.95,
                          n_resamples: int = 9999, permutations: int = 9999, seed: int = 0) -> dict:
    """Per configuration, in full physics and on the training model: each run's row (Left / Ahead / Right %,
    max gain with intervals over experiments) and treated minus base (Ahead and max gain, paired interval and
    test). ``ValueError`` naming the keys unless ``same`` of both runs' configs (their ``"run"`` entries left
    out) are equal; ``what`` names the allowed difference in that message.

    Returns ``{"labels": [base, treated], "experiments", "physics": summary, "model": summary}``, each
    summary a :func:`~qdsega_torch.stats.tables.tables_summary` whose "methods" are the configurations and
    whose columns are the two labels."""
    base, treated = labels
    if base == treated:
        raise ValueError(f"the two runs need different labels, got {base!r} twice")
    a, b = dict(base_run["config"]), dict(treated_run["config"])
    a.pop("run", None), b.pop("run", None)
    if same(a) != same(b):
        sa, sb = same(a), same(b)
        differ = sorted(k for k in set(sa) | set(sb) if k != "qdsega" and sa.get(k) != sb.get(k))
        raise ValueError(f"the runs differ in more than {what}"
                         + (f": {', '.join(differ)}" if differ else " (their QDSEGA configurations)"))
    out = {"labels": [base, treated], "experiments": a["experiments"]}
    configs_a, configs_b = configurations(base_run), configurations(treated_run)
    for where in WHERE:
        records = {name: {base: configs_a[name]["per_episode"][where], treated: configs_b[name]["per_episode"][where]}
                   for name in configs_a}
        out[where] = tables_summary(records, baseline=base, treatment=treated, confidence=confidence,
                                    n_resamples=n_resamples, permutations=permutations, seed=seed)
    return out
