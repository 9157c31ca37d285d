"""Generated blocks: the README's speed tables, from the committed benchmark runs.

Sources: ``docs/bench-2core.json`` (``python recipes/benchmark.py --json``: physics, ``ParallelEnv``,
transition measurement, ``PostureModelEnv``), ``docs/bench-qlearning-2core.json`` (``--only
qlearning,models``: the library's Q-learning kernel against the plain baseline kernel, same run) and
``docs/bench-models-2core.json`` (``--only models``: the computed transition models' table speed, the
learned model beside itself in the passes it used before) and ``docs/bench-episodes-2core.json`` (``--only
episodes``: the correction's physics episodes in one process and on 2 workers).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ..registry import fragment
from .robot import field

BENCH = "docs/bench-2core.json"
BENCH_QLEARNING = "docs/bench-qlearning-2core.json"
BENCH_MODELS = "docs/bench-models-2core.json"
BENCH_EPISODES = "docs/bench-episodes-2core.json"

QLEARNING_COLUMNS = ("B=1,n=50", "B=64,n=50", "B=1024,n=50", "B=64,n=20", "B=64,n=100")
"""The grid cells of ``benchmarks.qlearning`` the README shows, in its order."""
HEADLINE = "B=64,n=50"
"""The paper's setting (n = 50) at the batch QDSEGA runs: the cell printed in bold."""
SCHEDULE_SETTING = "B = 64, n = 50, moving/adjusted"
"""The setting ``benchmarks.qlearning`` runs the whole schedule at (``schedule_paper``; the JSON
records the rates, not the setting)."""
PAPER_PROTOCOL = {"methods": 2, "experiments": 100, "generations": 200, "trials": 3000, "steps": 100}
"""The paper's Fig. 2 protocol, whose Q-learning the schedule's rate is converted into minutes of."""


def _sig(value: float, digits: int = 3) -> str:
    """``value`` to ``digits`` significant figures with thousands separators (``41,700``): a rate
    measured to a few per cent has no more figures than that."""
    exponent = math.floor(math.log10(abs(value))) if value else 0
    return f"{round(value, digits - 1 - exponent):,.{max(0, digits - 1 - exponent)}f}"


def _cell_label(cell: str) -> str:
    """``"B=1024,n=50"`` -> ``"B = 1,024, n = 50"``."""
    parts = dict(p.split("=") for p in cell.split(","))
    return ", ".join(f"{k} = {int(v):,}" for k, v in parts.items())


@fragment("speed-sections", BENCH, BENCH_QLEARNING, BENCH_MODELS, BENCH_EPISODES)
def speed_sections(bench: dict, qlearning: dict, models_run: dict, episodes_run: dict) -> str:
    """README: one row per benchmark section of the quiet 2-core run."""
    env = field(bench, "env", source=BENCH)
    tr = field(bench, "transitions", source=BENCH)
    model_env = field(bench, "model_env", source=BENCH)
    threads = field(qlearning, "qlearning.threads", source=BENCH_QLEARNING)
    batches = "; ".join(f"{_sig(field(model_env, b, source=BENCH))} at B = {int(b):,}" for b in model_env)
    rows = [
        ("physics", f"{field(env, 'physics_substeps_per_s', source=BENCH):,.0f} PyBullet substeps/s; "
                    f"{field(env, 'env_steps_per_s', source=BENCH):.0f} env steps/s (one `LeggedRobotEnv`, quiet machine); "
                    f"{100 * field(env, 'outside_pybullet_share', source=BENCH):.1f}% of a step outside PyBullet"),
        ("`ParallelEnv(2)` vs one env", f"`use_buffers=False` {field(env, 'parallel2_speedup_pipes', source=BENCH):.2f}x of "
                                        f"one env, TorchRL's default (shared buffers) "
                                        f"{field(env, 'parallel2_speedup', source=BENCH):.2f}x (quiet machine)"),
        ("transitions (pairs/s)", f"{field(tr, 'naive_pairs_per_s', source=BENCH):.1f} settling afresh per pair; "
                                  f"{field(tr, 'reuse_pairs_per_s', source=BENCH):.1f} with one settle per source; "
                                  f"{field(tr, 'workers2_pairs_per_s', source=BENCH):.1f} with 2 workers "
                                  f"({field(tr, 'workers2_speedup', source=BENCH):.2f}x one)"),
        ("`PostureModelEnv` (robot-steps/s, cached)", batches),
        (f"Q-learning (agent-steps/s, {threads} threads, machine otherwise idle; `--only qlearning`)",
         "see the table below"),
    ]
    models = field(models_run, "models", source=BENCH_MODELS)  # the computed models' tables, one quiet run
    rows.append((f"computed models' tables (pairs/s, `model.table()` on {field(models, 'experiments', source=BENCH_MODELS)} "
                 f"populations of n = {field(models, 'n', source=BENCH_MODELS)}; `--only models`)",
                 f"quasi-static {_sig(field(models, 'quasi_static_pairs_per_s', source=BENCH_MODELS))}; learned "
                 f"{_sig(field(models, 'learned_pairs_per_s', source=BENCH_MODELS))} "
                 f"({field(models, 'learned_over_quasi_static', source=BENCH_MODELS):.3f}x the quasi-static model's; "
                 f"{field(models, 'learned_passes_speedup', source=BENCH_MODELS):.2f}x itself in "
                 f"{field(models, 'one_pass_pairs', source=BENCH_MODELS):,}-pair passes, the pass size it used before; same run)"))
    ep = field(episodes_run, "episodes", source=BENCH_EPISODES)  # the correction's physics episodes
    rows.append((f"greedy physics episodes (episodes/s, {field(ep, 'episodes_per_call', source=BENCH_EPISODES)} of at "
                 f"most {field(ep, 'steps', source=BENCH_EPISODES)} steps a call; `--only episodes`)",
                 f"{field(ep, 'here_episodes_per_s', source=BENCH_EPISODES):.2f} in one process; "
                 f"{field(ep, 'workers2_episodes_per_s', source=BENCH_EPISODES):.2f} on 2 worker processes "
                 f"({field(ep, 'workers2_speedup', source=BENCH_EPISODES):.2f}x, same run; the same gains: "
                 f"{'yes' if field(ep, 'same_results', source=BENCH_EPISODES) else 'no'})"))
    return "\n".join(["| section | figure |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows])


def _pair(cell: dict, *, bold: bool, source: str) -> str:
    fast = f"{field(cell, 'fast', source=source) / 1e6:.2f} M"
    return (f"{f'**{fast}**' if bold else fast} vs {field(cell, 'baseline', source=source) / 1e6:.2f} M "
            f"({field(cell, 'ratio', source=source):.2f}x)")


@fragment("speed-qlearning", BENCH_QLEARNING)
def speed_qlearning(qlearning: dict, *, columns: Sequence[str] = QLEARNING_COLUMNS, headline: str = HEADLINE,
                    protocol: dict = PAPER_PROTOCOL, schedule_setting: str = SCHEDULE_SETTING) -> str:
    """README: the kernel against the baseline per target/reward and grid cell, then the whole paper
    schedule and what its rate means for the paper's Fig. 2 protocol (``protocol``'s agent-steps)."""
    source = BENCH_QLEARNING
    q = field(qlearning, "qlearning", source=source)
    grid = field(q, "grid", source=source)
    lines = ["| target/reward | " + " | ".join(_cell_label(c) for c in columns) + " |",
             "|---|" + "---|" * len(columns)]
    for task, cells in grid.items():
        lines.append(f"| {task} | " + " | ".join(_pair(field(cells, c, source=source), bold=c == headline, source=source)
                                                  for c in columns) + " |")
    schedule = field(q, "schedule_paper", source=source)
    fast, baseline = field(schedule, "fast", source=source), field(schedule, "baseline", source=source)
    steps = math.prod(protocol.values())
    mantissa, exponent = f"{steps:.1e}".split("e")
    reference = field(q, "reference", source=source)
    return ("\n".join(lines)
            + f"\n\nThe paper's whole temperature schedule ({schedule_setting}): {fast / 1e6:.2f} M vs "
              f"{baseline / 1e6:.2f} M ({field(schedule, 'ratio', source=source):.2f}x); the plain-torch reference: "
              f"{reference / 1e3:.0f} k. At that rate the Q-learning of the paper's Fig. 2 protocol ({mantissa}e{int(exponent)} "
              f"agent-steps) takes about {steps / fast / 60:.0f} min here, against {steps / baseline / 60:.0f} min at the "
              "baseline kernel's.")


@fragment("ray-transition-rates", BENCH)
def ray_transition_rates(bench: dict) -> str:
    """docs/ray.md: the transition measurement rates ``recipes/benchmark.py`` measured on this machine."""
    tr = field(bench, "transitions", source=BENCH)
    return (f"`python recipes/benchmark.py`: about {field(tr, 'reuse_pairs_per_s', source=BENCH):.0f} pairs/s per "
            f"core with one settle per source, {field(tr, 'workers2_pairs_per_s', source=BENCH):.0f} with 2 workers "
            f"({field(tr, 'cpu_count', source=BENCH)} CPUs, `{BENCH}`).")
