"""Measure a transition cache's pairs again and say how many differ from what it stores.

Every source group of ``--cache-dir`` is measured again with one robot, the groups in an order shuffled by
``--seed`` (other histories than when they were stored), and compared bit for bit
(:mod:`envs.transitions.remeasure`). A pair's measurement depends on the pair alone, so every pair should
agree; a difference names its source posture. The main job's store (39,638 pairs) takes about 10 min:

    python recipes/remeasure_pairs.py --cache-dir .cache/transitions
    python recipes/remeasure_pairs.py --cache-dir .cache/transitions --limit 100 --json /tmp/remeasure.json
"""

from __future__ import annotations

from dataclasses import dataclass

from envs.transitions.remeasure import remeasure
from qdsega_torch.runs.recipe_run import atomic_write_json, cli, parse_dataclass_args


@dataclass
class Args:
    cache_dir: str = ".cache/transitions"
    """The transition cache (the folder holding ``<robot digest>/``, as ``--cache-dir`` of the other recipes)."""
    limit: int | None = None
    """Measure at most this many source groups (drawn by ``--seed``); all of them if not given."""
    seed: int = 0
    """Seeds the order of the groups (and which, with ``--limit``)."""
    json: str | None = None
    """Also write the report as JSON to this path."""


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0])
    report = remeasure(args.cache_dir, limit=args.limit, seed=args.seed, log=lambda msg: print(msg, flush=True))
    print(f"{report['pairs']:,} pairs in {report['groups']} source groups measured again in {report['seconds']:.0f} s: "
          f"{report['pairs_differ']} differ ({report['groups_differ']} groups; largest delta difference "
          f"{report['max_abs_delta_diff']:.3g})")
    for d in report["differing"]:
        print(f"  source {d['src']}: {d['differ']} of {d['pairs']} pairs differ, by up to {d['max_abs_delta_diff']:.3g}")
    if args.json:
        atomic_write_json(args.json, report)
        print(f"wrote {args.json}")
    return report


if __name__ == "__main__":
    cli(main, "remeasure_pairs")
