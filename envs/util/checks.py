"""Argument checks shared by ``envs`` and ``qdsega_torch`` (which may import ``envs``, never the reverse)."""

from __future__ import annotations

from typing import Sequence

__all__ = ["check_choice"]


def check_choice(name: str, value: str, choices: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``choices``; else raise a ValueError naming the option,
    the value and the allowed values: ``unknown <name> '<value>'; valid choices: a, b``."""
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; valid choices: {', '.join(choices)}")
    return value
