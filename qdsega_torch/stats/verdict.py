"""The words of a finding, from its statistics: one rule, so a sentence cannot outlive its numbers.

A comparison of two paired sets of experiments (``treatment`` minus ``baseline``, experiment b of
both sharing its seed) is summarised as its mean difference, an interval and a paired test; the
verdict follows from them alone::

    difference > 0, interval above 0, p < alpha   ->  "holds"            (the treatment is ahead)
    difference < 0, interval below 0, p < alpha   ->  "is reversed"      (the baseline is ahead)
    otherwise                                     ->  "is not established"

Both the interval and the test are asked for, because with few experiments a percentile bootstrap
is too narrow (4 experiments give only 4^4 resamples), while the exact paired test is not: its p
cannot go below 2 / 2^n, which :func:`evidence` says where it bites.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["HOLDS", "REVERSED", "NOT_ESTABLISHED", "ABOVE", "BELOW", "LEVEL", "verdict", "smallest_exact_p", "evidence",
           "signed_ci", "against_reference"]

HOLDS, REVERSED, NOT_ESTABLISHED = "holds", "is reversed", "is not established"


def verdict(difference: float | None, ci: Sequence[float] | None, p_value: float | None, *,
            alpha: float = 0.05) -> str:
    """:data:`HOLDS`, :data:`REVERSED` or :data:`NOT_ESTABLISHED` by the rule of the module docstring."""
    if difference is None or p_value is None or ci is None or p_value >= alpha:
        return NOT_ESTABLISHED
    if difference > 0 and ci[0] > 0:
        return HOLDS
    if difference < 0 and ci[1] < 0:
        return REVERSED
    return NOT_ESTABLISHED


def smallest_exact_p(n: int) -> float:
    """The smallest two-sided p of the exact paired sign-flip test over ``n`` pairs: 2 / 2^n (1 for n <= 1)."""
    return 1.0 if n <= 1 else min(1.0, 2.0 / 2 ** n)


def evidence(p_value: float | None, n: int, *, test: str = "paired permutation", alpha: float = 0.05) -> str:
    """``"paired permutation p = 0.0002, 100 experiments"``, with a warning (after a semicolon) where ``n`` is
    too small for the exact test ever to reach ``alpha``."""
    words = f"{n} experiment{'s' if n != 1 else ''}"
    if p_value is None:
        return f"no test, {words}"
    text = f"{test} p = {p_value:.2g}, {words}"
    floor = smallest_exact_p(n)
    if floor >= alpha:
        text += f"; the exact test cannot go below {floor:.2g} with so few"
    return text


def signed_ci(mean: float | None, ci: Sequence[float] | None, fmt: str = "+.2f") -> str:
    """``"+3.21 [+2.47, +3.95]"`` (``"n/a"`` for no mean; no brackets for no interval)."""
    if mean is None:
        return "n/a"
    return f"{mean:{fmt}}" + ("" if ci is None else f" [{ci[0]:{fmt}}, {ci[1]:{fmt}}]")


ABOVE, BELOW, LEVEL = "above", "below", "not distinguishable from"


def against_reference(estimate: float | None, ci: Sequence[float] | None, reference: float | None) -> str:
    """Where a configuration stands against a reference controller's value (a number measured once, with no
    interval of its own): :data:`ABOVE` if the configuration's whole interval is above it, :data:`BELOW` if
    below, else :data:`LEVEL` (also with no interval or no reference)."""
    if estimate is None or ci is None or reference is None:
        return LEVEL
    if ci[0] > reference:
        return ABOVE
    if ci[1] < reference:
        return BELOW
    return LEVEL
