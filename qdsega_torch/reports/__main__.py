"""``python -m qdsega_torch.reports [--check] [FILE ...]``: render the generated blocks of the documents.

Without ``--check`` it rewrites every block of each FILE (default: every document of
:data:`~qdsega_torch.reports.markdown.DOCUMENTS`) from the committed JSON it quotes. With
``--check`` it writes nothing, prints a diff per stale block and exits 1 if there is one.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import DOCUMENTS, render_document, stale_blocks

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m qdsega_torch.reports", description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", help="Markdown files (default: the README and docs/)")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a block is stale")
    parser.add_argument("--root", default=str(ROOT), help="the repository root the JSON paths are relative to")
    args = parser.parse_args(argv)
    root = Path(args.root)
    files = [Path(f) for f in args.files] or [root / d for d in DOCUMENTS if (root / d).exists()]
    stale = 0
    for path in files:
        if args.check:
            for diff in stale_blocks(path, root):
                print(diff)
                stale += 1
        else:
            text = path.read_text()
            new = render_document(text, root)
            if new != text:
                path.write_text(new)
                print(f"rewrote {path}")
    if args.check:
        print(f"{stale} stale block(s)" if stale else "every generated block matches its JSON")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
