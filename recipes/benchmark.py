"""Speed figures of qdsega-torch, measured in one run (ratios are what to compare: the machines
these run on are shared and noisy).

    python recipes/benchmark.py                       # all sections, printed
    python recipes/benchmark.py --json bench.json     # and written as JSON
    python recipes/benchmark.py --only env,qlearning  # some sections

Sections (JSON keys):
  env          physics_substeps_per_s, env_steps_per_s, outside_pybullet_share; ParallelEnv(2) over one env:
               parallel2_speedup, parallel2_main_cpu_share (TorchRL's default), the same *_fastest with
               parallel2_fastest_kwargs (the fastest supported configuration, benchmarks/env.py)
  transitions  naive_pairs_per_s, reuse_pairs_per_s, workers2_pairs_per_s   (PostureTransitionModel)
  model_env    "1", "64", "1024": PostureModelEnv robot-steps/s at B robots (cached transitions)
  models       quasi_static_pairs_per_s, learned_pairs_per_s, learned_over_quasi_static: the computed models'
               table speed, model.table() on 16 random populations of n = 50 (nothing cached)
  episodes     here_episodes_per_s, workers2_episodes_per_s, workers2_speedup, same_results: greedy physics
               episodes (the correction's) in this process and on 2 worker processes (PhysicsEpisodes)
  qlearning    agent-steps/s, the library's kernel beside the plain baseline kernel (ratio), B = 1, 64, 1024
               (n = 50) and n = 20, 100 (B = 64), both targets and rewards; the reference; compile_s
  host         (always) the CPU, its vector extensions (AVX2, FMA, AVX-512), cores and load at the start
               (benchmarks/host.py): figures compare only between runs whose host agrees

Each section is a module of the ``benchmarks`` package, which is not installed with the library: this
recipe runs from a checkout and finds it at the checkout's root.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if (ROOT / "benchmarks" / "__init__.py").is_file() and str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # benchmarks/ lives in the checkout only (pyproject's packages leave it out)

SECTIONS = {"env": "benchmarks.env", "transitions": "benchmarks.transitions", "model_env": "benchmarks.model_env",
            "models": "benchmarks.models", "qlearning": "benchmarks.qlearning", "episodes": "benchmarks.episodes"}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections to run")
    args = parser.parse_args(argv)
    wanted = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in wanted if s not in SECTIONS]
    if unknown:
        parser.error(f"unknown section(s) {unknown}; choose from {', '.join(SECTIONS)}")
    from benchmarks.host import describe

    results = {"host": describe()}  # before the sections: the load they find
    for section in wanted:
        t0 = time.perf_counter()
        print(f"[benchmark] {section} ...", file=sys.stderr, flush=True)
        results[section] = importlib.import_module(SECTIONS[section]).run()
        print(f"[benchmark] {section}: {json.dumps(results[section])} ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr, flush=True)
    print(json.dumps(results, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
