"""Pairs of generation-1-like random postures, measured in physics apart from any run: the held-out test
of the transition models, and more training data for the learned one.

A GA run's first generation is a population of uniformly random postures, and its Q-learning walks
that population's n x n table. So the pairs a model must get right before the GA has chosen anything
are the tables of random populations. Measured in a cache directory of their own (never a run's), with
a seed no training draw uses, they test a model on postures it never saw; measured with other seeds
into the training cache, they are the learned model's training data beside a run's pairs.

::

    random_populations(count, n, seed)      [count, n, 12] genes, uniform in {0..3}
            |
    measure_tables(measured, populations)   every population's n x n pairs in physics
            |                               (PostureTransitionModel.table; its cache keeps them)
    MeasuredPairs [count * n * n]
            |
    held_out_report(test, models)           dx, dy, dyaw MAE and R2, stuck accuracy, each model's
                                            MAE as a share of the quasi-static model's, the aims

The aims (issue 25): dx and dyaw MAE at most :data:`MAE_RATIO_AIM` of the quasi-static model's, and the
stuck flag better than the base rate (always the majority) by at least :data:`STUCK_MARGIN_AIM`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch

from ..posture import NUM_GENE_VALUES, NUM_LEGS, posture_index
from .learned_training import MeasuredPairs, error_table

__all__ = ["HELD_OUT_SEED", "MAE_RATIO_AIM", "STUCK_MARGIN_AIM", "random_populations", "measure_tables",
           "shared_postures", "held_out_report", "format_held_out"]

HELD_OUT_SEED = 1000
"""The seed of the held-out populations (``recipes/fidelity.py --held-out``); the training populations of
``recipes/train_transition_model.py --random-populations`` draw from seeds below it."""
MAE_RATIO_AIM = 0.4
"""[issue 25] dx and dyaw MAE at most this share of the quasi-static model's, on the held-out pairs."""
STUCK_MARGIN_AIM = 0.02
"""[ours] The stuck flag's accuracy at least this far (2 points) above the base rate: always answering the
majority (not stuck) is right in ~88 % of random pairs, so a flag that adds less tells a learner little."""


def random_populations(count: int, n: int, *, seed: int) -> torch.Tensor:
    """``count`` populations of ``n`` uniformly random postures (a GA's first generation): int64
    ``[count, n, 12]``, drawn from ``torch.Generator().manual_seed(seed)``."""
    for name, value in (("count", count), ("n", n)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    g = torch.Generator().manual_seed(int(seed))
    return torch.randint(0, NUM_GENE_VALUES, (count, n, NUM_LEGS), generator=g)


def measure_tables(measured, populations: torch.Tensor, *, log: Callable[[str], None] | None = None) -> MeasuredPairs:
    """Every population's ``n x n`` pairs (source row, destination column) from ``measured`` (a
    :class:`~envs.transitions.measured_model.PostureTransitionModel`: pairs not in its cache are measured
    in physics, and with a ``cache_dir`` written there after each population, so an interrupted call
    keeps what it measured). ``populations``: ``[count, n, 12]``."""
    if populations.ndim != 3 or populations.shape[-1] != NUM_LEGS:
        raise ValueError(f"populations must have shape [count, n, {NUM_LEGS}], got {tuple(populations.shape)}")
    count, n, _ = populations.shape
    parts = []
    for i, population in enumerate(populations):
        table = measured.table(population)
        measured.flush()
        src = population[:, None, :].expand(n, n, NUM_LEGS).reshape(-1, NUM_LEGS)
        dst = population[None, :, :].expand(n, n, NUM_LEGS).reshape(-1, NUM_LEGS)
        parts.append(MeasuredPairs(src.clone(), dst.clone(), table["delta"].reshape(-1, 3).to(torch.float64),
                                   table["belly_contact"].reshape(-1), table["fallen"].reshape(-1)))
        if log is not None:
            log(f"population {i + 1}/{count}: {(i + 1) * n * n:,} pairs")
    return MeasuredPairs(*(torch.cat([getattr(p, f) for p in parts])
                           for f in ("src", "dst", "delta", "belly", "fallen")))


def shared_postures(test: MeasuredPairs, train: MeasuredPairs) -> int:
    """How many distinct postures of ``test`` also occur in ``train`` (0: the test is of unseen postures)."""
    seen = set(posture_index(torch.cat((train.src, train.dst))).tolist())
    return len(set(posture_index(torch.cat((test.src, test.dst))).tolist()) & seen)


def held_out_report(test: MeasuredPairs, models: Mapping[str, Callable], *,
                    reference: str = "quasi-static") -> dict:
    """:func:`~envs.transitions.learned_training.error_table` of ``models`` (name -> model or callable) on
    the ``test`` pairs, with every model's dx / dyaw MAE as a share of the ``reference`` model's (which
    ``models`` must hold) and the aims (:data:`MAE_RATIO_AIM`, :data:`STUCK_MARGIN_AIM`) per model."""
    if reference not in models:
        raise ValueError(f"models must include the reference {reference!r}; got {', '.join(models)}")
    table = error_table(test, models)
    base = table["rows"][reference]
    for name, row in table["rows"].items():
        row["dx_mae_ratio"] = row["dx_mae_mm"] / base["dx_mae_mm"]
        row["dyaw_mae_ratio"] = row["dyaw_mae_deg"] / base["dyaw_mae_deg"]
        row["stuck_margin"] = row["stuck_accuracy"] - table["stuck_base_rate"]
        row["aims"] = {"mae_ratio": row["dx_mae_ratio"] <= MAE_RATIO_AIM and row["dyaw_mae_ratio"] <= MAE_RATIO_AIM,
                       "stuck_margin": row["stuck_margin"] >= STUCK_MARGIN_AIM}
    table["reference"] = reference
    table["aims"] = {"mae_ratio": MAE_RATIO_AIM, "stuck_margin": STUCK_MARGIN_AIM}
    return table


def format_held_out(report: dict) -> str:
    """The held-out table as Markdown: each model's errors, its MAE shares of the reference's, and the aims."""
    ref = report["reference"]
    lines = [f"| model, {report['test_pairs']:,} held-out pairs of random postures | dx MAE | dyaw MAE | dy MAE | "
             f"R² (dx, dy, dyaw) | dx, dyaw MAE / {ref}'s | stuck accuracy (base rate "
             f"{100 * report['stuck_base_rate']:.1f} %) |", "|---|---|---|---|---|---|---|"]
    for name, r in report["rows"].items():
        lines.append(f"| {name} | {r['dx_mae_mm']:.2f} mm | {r['dyaw_mae_deg']:.3f} deg | {r['dy_mae_mm']:.2f} mm | "
                     f"{r['dx_r2']:.2f}, {r['dy_r2']:.2f}, {r['dyaw_r2']:.2f} | {r['dx_mae_ratio']:.2f}, "
                     f"{r['dyaw_mae_ratio']:.2f} | {100 * r['stuck_accuracy']:.1f} % ({100 * r['stuck_margin']:+.1f}) |")
    aims = report["aims"]
    verdicts = "; ".join(f"{name}: MAE {'met' if r['aims']['mae_ratio'] else 'not met'}, stuck "
                         f"{'met' if r['aims']['stuck_margin'] else 'not met'}"
                         for name, r in report["rows"].items() if name != ref)
    lines.append(f"\nAims: dx and dyaw MAE at most {aims['mae_ratio']:g} of the {ref} model's; the stuck flag at "
                 f"least {100 * aims['stuck_margin']:.0f} points above the base rate. {verdicts}.")
    return "\n".join(lines)
