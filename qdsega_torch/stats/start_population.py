"""Two moving-target runs that differ only in their start population (``--start-population``), compared per
configuration: the seeded run minus the random one, paired by experiment.

Experiment b of both runs shares its seed, its target side and its evaluation episodes, and the seeded
population is the random one with the seed postures written over its first rows
(:func:`qdsega_torch.ga.operators.seed_population`), so the difference is paired by experiment as the
Tables' with-minus-without is (:func:`qdsega_torch.stats.run_comparison.paired_run_comparison`)::

    random run  results.json  configs[m][c].per_episode[where]  --+
                                                                   +--> per configuration: gaits - random
    seeded run  results.json  configs[m][c].per_episode[where]  --+     (Ahead, max gain; interval, paired p)
"""

from __future__ import annotations

from .moving_target_tables import EXTENSION, configurations
from .run_comparison import paired_run_comparison

__all__ = ["EXTENSION", "TARGET_AWARE_AIMS", "configurations", "start_population_of", "start_population_comparison"]

TARGET_AWARE_AIMS = {"ahead": 70.0, "oracle_max_gain_share": 0.8}
"""Issue 26's aims for the target-aware state, in full physics: Ahead at least 70 % of the steps, and a max
gain at least 0.8 of the oracle's."""


def start_population_of(results: dict) -> str:
    """The start population a run's configurations used (``"random"`` where its config leaves the key out);
    ``ValueError`` if they differ."""
    found = {c.get("start_population", "random") for c in results["config"]["qdsega"].values()}
    if len(found) != 1:
        raise ValueError(f"the run's configurations start from different populations: {sorted(found)}")
    return found.pop()


def _comparable(config: dict) -> dict:
    return {**config, "qdsega": {name: {k: v for k, v in c.items() if k != "start_population"}
                                 for name, c in config["qdsega"].items()}}


def start_population_comparison(random_run: dict, seeded_run: dict, *, confidence: float = 0.95,
                                n_resamples: int = 9999, permutations: int = 9999, seed: int = 0) -> dict:
    """Per configuration, in full physics and on the training model: each run's row (Left / Ahead / Right %,
    max gain with intervals over experiments) and seeded minus random (Ahead and max gain, paired interval and
    test; :func:`~qdsega_torch.stats.run_comparison.paired_run_comparison`). ``ValueError`` unless the runs
    differ only in their start population.

    Returns ``{"start_populations": [random, seeded], "experiments", "physics": summary, "model": summary}``,
    each summary a :func:`~qdsega_torch.stats.tables.tables_summary` whose "methods" are the configurations and
    whose columns are the two start populations."""
    base, treated = start_population_of(random_run), start_population_of(seeded_run)
    if base != "random" or treated == "random":
        raise ValueError(f"compare a random start population with a seeded one, got {base!r} and {treated!r}")
    out = paired_run_comparison(random_run, seeded_run, labels=(base, treated), same=_comparable,
                                what="their start population", confidence=confidence, n_resamples=n_resamples,
                                permutations=permutations, seed=seed)
    return {"start_populations": out.pop("labels"), **out}
