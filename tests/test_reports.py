"""Result text generated from the results it quotes: every generated block of the README and docs/
matches what its committed JSON renders, an edited copy is caught, and the verdict words follow the
statistics."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from qdsega_torch.reports import DOCUMENTS, FRAGMENTS, render_document, stale_blocks
from qdsega_torch.reports.markdown import blocks
from qdsega_torch.stats.verdict import HOLDS, NOT_ESTABLISHED, REVERSED, evidence, verdict

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_generated_block_matches_its_json(document):
    path = ROOT / document
    if not path.exists():
        pytest.skip(f"{document} does not exist")
    stale = stale_blocks(path, ROOT)
    assert not stale, ("stale generated blocks (run `python -m qdsega_torch.reports` to regenerate):\n"
                       + "\n\n".join(stale))


def test_every_fragment_is_used_and_reads_committed_files():
    used = {b.name for d in DOCUMENTS if (ROOT / d).exists() for b in blocks((ROOT / d).read_text())}
    assert set(FRAGMENTS) <= used, f"fragments no document shows: {sorted(set(FRAGMENTS) - used)}"
    for frag in FRAGMENTS.values():
        for source in frag.sources:
            assert (ROOT / source).is_file(), f"{frag.name} reads {source}, which is not committed"


def test_an_edited_copy_of_a_document_is_caught(tmp_path):
    readme = (ROOT / "README.md").read_text()
    found = blocks(readme)
    if not found:
        pytest.skip("the README has no generated block yet")
    (tmp_path / "docs").mkdir()
    shutil.copytree(ROOT / "docs" / "results", tmp_path / "docs" / "results")
    for name in ("bench-2core.json", "bench-qlearning-2core.json", "bench-models-2core.json",
                 "bench-episodes-2core.json"):
        if (ROOT / "docs" / name).exists():
            shutil.copy(ROOT / "docs" / name, tmp_path / "docs" / name)
    copy = tmp_path / "README.md"
    copy.write_text(readme)
    assert stale_blocks(copy, tmp_path) == []
    body = found[0].body
    digit = next(i for i, ch in enumerate(body) if ch.isdigit())
    edited = body[:digit] + str((int(body[digit]) + 1) % 10) + body[digit + 1:]
    copy.write_text(readme.replace(body, edited, 1))
    stale = stale_blocks(copy, tmp_path)
    assert len(stale) == 1 and found[0].name in stale[0]
    assert render_document(copy.read_text(), tmp_path) == readme  # regenerating mends it


def test_markers_must_pair_up_and_unknown_fragments_are_named(tmp_path):
    with pytest.raises(ValueError, match="has no '<!-- /report -->'"):
        blocks("<!-- report: fig2-qs -->\n| a |\n")
    doc = tmp_path / "doc.md"
    doc.write_text("<!-- report: no-such-fragment -->\nx\n<!-- /report -->\n")
    with pytest.raises(KeyError, match="no fragment named 'no-such-fragment'"):
        stale_blocks(doc, tmp_path)


@pytest.mark.parametrize("difference, ci, p, expected", [
    (3.2, (2.5, 3.9), 0.0002, HOLDS),
    (-3.2, (-3.9, -2.5), 0.0002, REVERSED),
    (1.8, (-0.3, 3.9), 0.09, NOT_ESTABLISHED),
    (1.4, (1.1, 1.8), 0.5, NOT_ESTABLISHED),   # interval above 0, but the test says nothing
    (0.5, (-0.1, 1.0), 0.01, NOT_ESTABLISHED),  # the test, but the interval reaches 0
    (None, None, None, NOT_ESTABLISHED),
])
def test_the_verdict_follows_the_interval_and_the_test(difference, ci, p, expected):
    assert verdict(difference, ci, p) == expected


def test_evidence_says_when_the_exact_test_cannot_decide():
    assert evidence(0.125, 4) == "paired permutation p = 0.12, 4 experiments; the exact test cannot go below 0.12 with so few"
    assert evidence(0.0002, 100) == "paired permutation p = 0.0002, 100 experiments"


def test_the_correction_ablation_states_the_recipes_default_rounds():
    from qdsega_torch.reports.fragments.correction import DEFAULT_ROUNDS
    from qdsega_torch.runs.options import CORRECTION_ROUNDS  # every preset's but smoke's

    assert DEFAULT_ROUNDS == CORRECTION_ROUNDS
