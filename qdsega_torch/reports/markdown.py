"""Generated blocks in Markdown files: find them, render them, compare them.

A block is ``<!-- report: NAME -->``, a newline, the fragment's text, a newline, ``<!-- /report -->``,
each marker on a line of its own. Everything outside the markers is left as written.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from pathlib import Path

from .registry import render_fragment

__all__ = ["DOCUMENTS", "Block", "blocks", "render_document", "stale_blocks"]

DOCUMENTS = ("README.md", "docs/algorithm.md", "docs/robot.md", "docs/architecture.md", "docs/ray.md",
             "docs/testing.md")
"""The documents whose blocks are generated (paths relative to the repository root)."""

_BLOCK = re.compile(r"^<!-- report: (?P<name>[\w.-]+) -->\n(?P<body>.*?)^<!-- /report -->$", re.M | re.S)
_OPEN = re.compile(r"^<!-- report: ", re.M)


@dataclass(frozen=True)
class Block:
    """One marked block of a document: its fragment ``name``, its text as written, and where it starts."""

    name: str
    body: str
    line: int


def blocks(text: str, *, where: str = "<text>") -> list[Block]:
    """The marked blocks of ``text``, in order; an opening marker without its closing one is an error."""
    found = [Block(m["name"], m["body"].rstrip("\n"), text.count("\n", 0, m.start()) + 1)
             for m in _BLOCK.finditer(text)]
    if len(found) != len(_OPEN.findall(text)):
        raise ValueError(f"{where}: a '<!-- report: NAME -->' marker has no '<!-- /report -->' line after it")
    return found


def render_document(text: str, root: Path) -> str:
    """``text`` with every block rendered anew from the JSON under ``root``."""
    blocks(text)  # checks the markers pair up
    return _BLOCK.sub(lambda m: f"<!-- report: {m['name']} -->\n{render_fragment(m['name'], root)}\n<!-- /report -->",
                      text)


def stale_blocks(path: Path, root: Path) -> list[str]:
    """One unified diff per block of ``path`` that differs from what its JSON under ``root`` generates
    (empty: the document says what its results say)."""
    text = Path(path).read_text()
    out = []
    for block in blocks(text, where=str(path)):
        expected = render_fragment(block.name, root)
        if block.body != expected:
            diff = difflib.unified_diff(block.body.splitlines(), expected.splitlines(), lineterm="",
                                        fromfile=f"{path}:{block.line} ({block.name}, as written)",
                                        tofile=f"{block.name}, from its JSON")
            out.append("\n".join(diff))
    return out
