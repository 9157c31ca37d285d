"""The fastest straight gait: a wave-gait search in full physics, and what QDSEGA finds with the target out of reach.

1. *The search* (:func:`envs.searches.gait_search.search_gaits`): every wave gait with ``k`` in ``--phases``
   (``k`` postures; leg ``l`` in row ``r``, side ``s`` runs a ``k``-step cycle of genes shifted by
   ``(a r + b s) mod k``; 1,164 distinct gaits for k = 2, 3, 4), walked 100 steps on ``--screen``
   (default the physics-measured transition model; ``quasi-static`` is instant but calls the
   fastest gaits, which push with landing legs, still), the ``--measure`` best then in full physics, ranked by
   forward distance among the straight ones (``|yaw| <= --max-yaw-deg``, never stuck).
2. *QDSEGA with the target out of reach*: ``--qdsega-experiments`` runs of the paper's QDSEGA
   (n, trials, GA as the paper; ``--qdsega-crossover``) on ``--qdsega-model`` with the fixed target
   ``--qdsega-target-m`` ahead (default 2.0 m, beyond any 100-step walk) in the unit
   ``--qdsega-unit-m`` (default the ``canonical-80`` unit, 10.875 mm, the committed run's), so only
   "stop at the target" is gone.
   Each final greedy controller's posture sequence is replayed in full physics (from its start
   individual, as ``recipes/fixed_target.py`` replays), and the cycle its path ends in
   (:func:`envs.searches.gait_search.periodic_part`) is walked like a searched gait.
3. The canonical gait, the 3-phase wave, ``envs.gaits.fastest_cycle()`` and the learned cycles on
   both transition models beside physics.

Distances are the body centre's straight-line displacement in 100 steps from the start posture
(all legs down-front), yaw the total turn; ``results.json`` has the forward and lateral parts too.

    python recipes/gait_search.py                       # about 15 min on one core (cache cold)
    python recipes/gait_search.py --qdsega-experiments 0 --measure 80
    python recipes/gait_search.py --phases 2 --measure 2 --qdsega-model quasi-static --qdsega-population 8 \\
        --qdsega-trials 50 --qdsega-generations 1 --qdsega-experiments 1       # smallest (tests), < 1 min
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from envs.searches.gait_search import DEFAULT_PHASES, both_models, compact, gait_table, search_gaits
from envs.gaits import fastest_cycle, forward_cycle, wave_cycle
from envs.robot import LeggedRobot
from envs.task import CALIBRATIONS
from envs.transitions.measured_model import PostureTransitionModel
from envs.transitions.quasi_static import QuasiStaticModel
from envs.searches.turning_search import search_turning_gaits
from qdsega_torch.evaluation.far_target import qdsega_far_target
from qdsega_torch.runs.recipe_run import atomic_write_json, cli, host_info, parse_dataclass_args, prepare_out_dir, save_options

ROOT = Path(__file__).resolve().parents[1]

MODELS = ("physics", "quasi-static")
CROSSOVERS = ("uniform", "neighboring")


@dataclass
class Args:
    """Options of the gait search."""

    out: str | None = None
    """Output folder (default ``runs/gait_search-<timestamp>``)."""
    overwrite: bool = False
    """Replace a run in ``--out``."""
    phases: tuple[int, ...] = DEFAULT_PHASES
    """Cycle lengths k of the wave-gait family (each in 2..6; k = 5, 6 are 25,600 and 147,456 candidates)."""
    screen: str = "physics"
    """Model the whole family is screened on: ``physics`` (the physics-measured transitions; ~2 min
    cold for k = 2, 3, 4) or ``quasi-static`` (instant)."""
    measure: int = 40
    """Gaits measured in full physics, the screen's best first (~2.5 s each)."""
    steps: int = 100
    """Steps per walk."""
    max_yaw_deg: float = 15.0
    """A gait is straight when it turns at most this much in ``--steps`` (and is never stuck)."""
    cache_dir: str = str(ROOT / ".cache" / "transitions")
    """Persistent cache of the physics-measured transitions ('' for none)."""
    qdsega_experiments: int = 2
    """QDSEGA experiments with the target out of reach (0 = none)."""
    qdsega_generations: int = 5
    """Their GA generations."""
    qdsega_model: str = "physics"
    """Their transition model: ``physics`` (measured, ~55 pairs/s, ~1,800 new pairs a generation) or ``quasi-static``."""
    qdsega_population: int = 50
    """Their population size n (the paper: 50)."""
    qdsega_trials: int = 3000
    """Their Q-learning trials per generation (the paper: 3000)."""
    qdsega_crossover: str = "uniform"
    """Their crossover: ``uniform`` (the paper's conventional) or ``neighboring``."""
    qdsega_target_m: float = 2.0
    """The fixed target's distance (m) from the head (out of reach of every gait found)."""
    qdsega_unit_m: float = CALIBRATIONS["canonical-80"] / 40
    """Their unit (m) of distance and reward, kept while the target moves away
    (``TaskConfig.unit_length_m``; default the ``canonical-80`` unit, 10.875 mm, that the committed
    run used)."""
    seed: int = 17
    """Base seed of the QDSEGA experiments (the search draws nothing)."""
    top: int = 15
    """Rows of the printed table."""
    turning: bool = False
    """Search the turning gaits instead (``envs.searches.turning_search``: turns in place and forward arcs, each
    way, built from the straight search's best ``--turning-base`` gaits and a quasi-static screen of the
    family with one side inverted; ~5 min in full physics): writes ``turning.json`` in ``--out``."""
    turning_base: int = 4
    """The straight gaits (the committed straight search's best, ``docs/results/gait_search``) the
    turning candidates are built from."""

    def validate(self) -> "Args":
        for name, allowed in (("screen", MODELS), ("qdsega_model", MODELS), ("qdsega_crossover", CROSSOVERS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"--{name.replace('_', '-')} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        for name in ("measure", "qdsega_experiments"):
            if getattr(self, name) < 0:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(self, name)}")
        for name in ("steps", "qdsega_generations", "qdsega_trials", "top"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        for name in ("qdsega_target_m", "qdsega_unit_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {getattr(self, name)}")
        return self


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__.split("\n\n")[0]).validate()
    torch.set_num_threads(1)
    out = prepare_out_dir(args.out, default_prefix="runs/gait_search", resume=False, overwrite=args.overwrite)
    save_options(out, args)
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    if args.turning:
        straight = json.loads((ROOT / "docs" / "results" / "gait_search" / "results.json").read_text())
        base = [g for g in straight["search"]["gaits"] if g["phase_map"] is not None][:args.turning_base]
        result = search_turning_gaits(base=base, screen_model=QuasiStaticModel(), steps=args.steps, log=log)
        result["base"] = [g["name"] for g in base]
        atomic_write_json(out / "turning.json", result)
        for kind, best in result["best"].items():
            print(f"{kind}: " + ("none qualifies" if best is None else
                                 f"{best['name']} yaw {best['physics']['yaw_deg']:+.1f} deg, "
                                 f"{best['physics']['distance_m']:.3f} m"))
        return result
    measured = PostureTransitionModel(workers=1, cache_dir=args.cache_dir or None)
    quasi = QuasiStaticModel()
    t0 = time.perf_counter()
    references = {"forward": forward_cycle(), "wave3": wave_cycle(phases=3, phase_map=(1, 1, 0), leg_cycle=(0, 1, 2)),
                  "fastest_cycle": fastest_cycle()}
    search = search_gaits(phases=args.phases, screen_model=measured if args.screen == "physics" else quasi,
                          measure=args.measure, steps=args.steps, max_yaw_deg=args.max_yaw_deg, extra=references,
                          log=log)
    for g in search["gaits"]:
        g.update(both_models(torch.tensor(g["cycle"]), measured, quasi, args.steps))
    results = {"options": dataclasses.asdict(args), "host": host_info(), "search": search}
    robot = LeggedRobot()
    try:
        if args.qdsega_experiments:
            model = measured if args.qdsega_model == "physics" else quasi
            results["qdsega"] = qdsega_far_target(
                model, measured, quasi, robot, log, population=args.qdsega_population,
                crossover=args.qdsega_crossover, trials=args.qdsega_trials, generations=args.qdsega_generations,
                experiments=args.qdsega_experiments, target_m=args.qdsega_target_m, unit_m=args.qdsega_unit_m,
                seed=args.seed, steps=args.steps)
    finally:
        robot.close()
    results["seconds"] = time.perf_counter() - t0
    named = {g.get("alias", g["name"]): g for g in search["gaits"]}
    results["summary"] = {
        "best": {k: search["gaits"][0][k] for k in ("name", "cycle", "physics")},
        "fastest_cycle_physics": named["fastest_cycle"]["physics"],
        "forward_physics": named["forward"]["physics"],
        "wave3_physics": named["wave3"]["physics"],
    }
    atomic_write_json(out / "results.json", results)
    rows = search["gaits"][: args.top]
    for name in references:
        if all(r.get("alias", r["name"]) != name for r in rows):
            rows.append(named[name])
    log("")
    log(f"{search['family_size']} wave gaits (k in {tuple(args.phases)}) screened on {search['screen_model']}, "
        f"{args.measure} measured in physics; {args.steps} steps from all-down-front:")
    for line in gait_table([{**r, "name": r.get("alias", r["name"])} for r in rows]):
        log(line)
    for e in results.get("qdsega", {}).get("experiments", []):
        log(f"QDSEGA {e['experiment']} ({results['qdsega']['model']}, target {args.qdsega_target_m} m): model "
            f"{e['model_gain_units']} units ({e['model_distance_m']:.3f} m); physics replay {e['replay']['distance_m']:.3f} m "
            f"yaw {e['replay']['yaw_deg']:+.1f}; its {e['period']}-cycle from step {e['periodic_from_step']}: "
            + (f"{e['cycle_physics']['distance_m']:.3f} m yaw {e['cycle_physics']['yaw_deg']:+.1f} "
               f"[{compact(torch.tensor(e['cycle']))}]" if e["period"] else "none"))
    log(f"wrote {out / 'results.json'} ({results['seconds']:.0f} s)")
    measured.close()
    return results


if __name__ == "__main__":
    cli(main, "gait_search")
