"""The fragments by name: each one a function of committed JSON files that returns Markdown.

A fragment names the files it reads (paths relative to the repository root), so a reader of the
document can find the run, and so a missing or renamed run is an error naming the file::

    @fragment("fig2-qs", "docs/results/fixed_target-qs-100x200/results.json")
    def fig2_qs(results: dict) -> str:
        return "| ... |"

The function takes the parsed JSON of each source, in order, and returns the block's text without
its markers (a table, a paragraph, or both; no trailing newline needed).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Fragment", "FRAGMENTS", "fragment", "render_fragment", "load_source"]


@dataclass(frozen=True)
class Fragment:
    """One generated block: its ``name``, the JSON ``sources`` it reads, and ``render(*parsed) -> str``."""

    name: str
    sources: tuple[str, ...]
    render: Callable[..., str]


FRAGMENTS: dict[str, Fragment] = {}
"""Every registered fragment, by name."""


def fragment(name: str, *sources: str):
    """Register the decorated function as fragment ``name`` over the JSON files ``sources``."""
    if not sources:
        raise ValueError(f"fragment {name!r} names no source: every generated block quotes a committed file")

    def register(fn: Callable[..., str]) -> Callable[..., str]:
        if name in FRAGMENTS:
            raise ValueError(f"fragment {name!r} is registered twice ({FRAGMENTS[name].render.__module__} "
                             f"and {fn.__module__})")
        FRAGMENTS[name] = Fragment(name=name, sources=tuple(sources), render=fn)
        return fn

    return register


def load_source(root: Path, source: str) -> dict:
    """The parsed JSON ``root / source``, or an error naming the file."""
    path = Path(root) / source
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{source}: the committed results this fragment quotes are missing") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: not valid JSON ({exc})") from None


def render_fragment(name: str, root: Path) -> str:
    """Fragment ``name`` rendered from the files under ``root``, without a trailing newline."""
    try:
        frag = FRAGMENTS[name]
    except KeyError:
        raise KeyError(f"no fragment named {name!r}; known: {', '.join(sorted(FRAGMENTS))}") from None
    return frag.render(*(load_source(root, s) for s in frag.sources)).rstrip("\n")
