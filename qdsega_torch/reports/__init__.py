"""Result text generated from the results it quotes.

Every table of numbers (and every sentence stating a finding) that the README or ``docs/`` quote
from a committed run is a *fragment*: a function of that run's committed JSON, registered by name
in :mod:`.registry` and placed in a Markdown file between markers::

    <!-- report: fig2-qs -->
    | ... the table, as the fragment renders it ... |
    <!-- /report -->

``python -m qdsega_torch.reports`` rewrites every marked block from its JSON; ``--check`` writes
nothing and fails (exit 1, with a diff) where a committed block differs from what its JSON
generates, which ``tests/test_reports.py`` runs on every document. So a number, or a finding's
word ("holds", "is not established"), cannot outlive the results it came from.

Imports: :mod:`qdsega_torch.stats` (summaries, verdicts) and the studies' pure summaries; never
the run plumbing (``qdsega_torch.runs``).
"""

from .registry import FRAGMENTS, Fragment, fragment, render_fragment
from .markdown import DOCUMENTS, render_document, stale_blocks

from . import fragments as _fragments  # noqa: F401  (registers every fragment)

__all__ = ["FRAGMENTS", "Fragment", "fragment", "render_fragment", "DOCUMENTS", "render_document", "stale_blocks"]
