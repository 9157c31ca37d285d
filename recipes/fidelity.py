"""Fidelity of the transition models: full physics vs composed model steps.

QDSEGA learns on a *model* of the robot. Two exist: the measured model
(:class:`envs.transitions.measured_model.PostureTransitionModel`: every step ``src -> dst`` measured once
in physics, from a canonical settle at ``src``) and the quasi-static model
(:class:`envs.transitions.quasi_static.QuasiStaticModel`: the robot as a statically stable walker, from its
geometry alone). On either, trajectories are made by composing body-frame deltas
(:func:`envs.frames.compose`). The real robot carries history from step to step (foot contacts,
slip, body sway), so model and physics drift apart. This recipe measures how far, for both
models (the comparison maths is :mod:`envs.transitions.fidelity`, the report
:mod:`envs.transitions.fidelity_report`, the trade-off :mod:`envs.transitions.fidelity_trade_off`).

For each posture sequence ``p_1 .. p_N`` (the start posture ``p_0`` is all zeros):

- **physics**: one :class:`envs.robot.LeggedRobot`, ``reset(p_0)`` once at pose (0, 0, 0),
  then ``step_posture(p_i)`` for every posture, no resets in between;
- **model** (measured, and quasi-static): start at the physics robot's settled pose, compose the
  deltas of ``(p_0, p_1), (p_1, p_2), ...``.

Reported per sequence and model (:func:`envs.transitions.fidelity.sequence_metrics`):

- ``centre_distance_m``: straight-line distance of the body centre, start -> end (physics);
- ``head_path_m``: path length of the head (``RobotConfig.head_offset`` ahead of the centre),
  the sum of its per-step displacements (physics); the denominator for turning on the spot,
  where the centre barely moves;
- ``position_error_m``: distance between the final centre positions, physics vs model, and
  ``position_error_pct_of_centre_distance`` / ``position_error_pct_of_head_path`` (both
  denominators); ``headline_denominator`` names the one ``position_error_pct`` uses:
  ``centre_distance`` for the forward gait, ``head_path`` for the turning gaits and for the
  random walks (a random walk's straight-line distance can be near zero);
- ``heading_physics_deg`` / ``heading_model_deg``: total yaw turned (unwrapped: the sum of
  the wrapped per-step yaw changes) and ``heading_error_deg`` = ``|physics - model|``;
- ``step_delta_rmse``: RMS over steps of (physics step delta - model delta), in the body
  frame of the step's start, (m, m, deg): how much history changes a single step;
- ``belly_steps_physics`` / ``stuck_steps_model``: steps with belly contact (physics) and
  steps the model flags stuck.

The targets, for the measured model on the canonical gaits: ``position_error_pct <= 10`` and
``heading_error_deg <= 10``. The quasi-static model is an idealisation with one calibrated
factor (``recipes/calibrate_quasi_static.py``); its numbers are reported, not held to them.

Per pair (``quasi_static.pairs``): over every pair measured in physics that was stored in
``--cache-dir`` *before* this run (e.g. by GA runs; the pairs this run measures would only
repeat the sequences), the quasi-static model's deltas against the measured ones: Pearson
correlation of dx, dy and dyaw, the least-squares slope, RMSE, and the fraction of pairs whose
stuck flags agree (:func:`envs.transitions.fidelity.pair_agreement`). An empty cache (a fresh machine) is
reported as such and skipped.

``--trade-off`` repeats the canonical-gait check of the measured model for a few RobotConfig
variants and also reports the physics speed (ms per env step) and whether the robot still meets
its walking requirements (forward gait >= 1 body length with ``|heading| < 15`` deg, each turn
>= 90 deg the right way, no belly contact), to compare the defaults with nearby settings: speed
vs fidelity margin. ``physics_cpu_ms_per_step`` (process CPU time) is the steadier speed figure
on a loaded machine; the wall-clock one is reported too.

``--on-policy`` measures instead how far each model is from physics on the steps controllers actually
take (:mod:`qdsega_torch.evaluation.on_policy_report`, contexts of :mod:`envs.transitions.on_policy`):
a small QDSEGA trains on each model (``--on-policy-models``) on the fixed target, its final greedy
controllers and the oracle reference (moving target, both sides) are rolled out in full physics, and
every step's body-frame motion is set beside the model's prediction for its (source, destination)
pair; the error is reported by what precedes the step (the first step, a revisited pair, steps since a
turn), for every model and controller group, with each episode's physics and model gains.

    python recipes/fidelity.py --json /tmp/fid.json
    python recipes/fidelity.py --on-policy --workers 2 --json docs/results/fidelity-on-policy.json
    python recipes/fidelity.py --gaits --json /tmp/gaits.json   # the named gaits on every model and in physics
    python recipes/fidelity.py --trade-off --variants "default;substeps=30;substeps=45;global_cfm=8e-3"
    python recipes/fidelity.py --held-out --workers 2 --json docs/results/fidelity-held-out.json

``--history`` walks the named gaits by *order-k physics* (:mod:`envs.transitions.history`: each step after a
settle ``k`` postures back, ``--history-orders``; and settled where full physics faced,
``--history-heading-orders``), beside full physics: how much history and world heading a model needs to walk
what physics walks. ``--heading`` walks the named gaits in full physics from settles facing several world
headings and measures ``--heading-pairs`` random pairs facing each (:mod:`envs.transitions.heading`): PyBullet's
friction is not rotation invariant.

    python recipes/fidelity.py --history --json docs/results/learned_model/history.json
    python recipes/fidelity.py --heading --json docs/results/learned_model/heading.json

``--held-out`` measures, in a cache of its own (``--held-out-cache-dir``, which no run trains on), the
``n x n`` tables of ``--held-out-populations`` random populations (generation-1-like; seed
``--held-out-seed``) in physics, and reports each model's error on those pairs of unseen postures, its
MAE as a share of the quasi-static model's, and the aims (:mod:`envs.transitions.held_out`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from envs.robot import HEADING_FRAMES, RobotConfig
from envs.transitions.fidelity_report import CANONICAL_GAITS, format_report
from envs.transitions.fidelity_trade_off import DEFAULT_VARIANTS, format_trade_off, parse_variants, trade_off
from envs.transitions.held_out import HELD_OUT_SEED
from envs.transitions.history import HEADING_ORDERS, HISTORY_ORDERS
from envs.transitions.models import check_model_kind, make_transition_model
from qdsega_torch.evaluation.fidelity import fidelity_report
from qdsega_torch.evaluation.on_policy_report import ON_POLICY_DEFAULTS, format_on_policy, on_policy_report
from qdsega_torch.runs.recipe_run import atomic_write_json, cli, parse_dataclass_args

DEFAULT_CACHE_DIR = str(Path(__file__).resolve().parents[1] / ".cache" / "transitions")
"""The repository's persistent transition cache."""
HELD_OUT_CACHE_DIR = str(Path(__file__).resolve().parents[1] / ".cache" / "held-out")
"""The held-out pairs' own cache: no run, and no training command, reads it."""


@dataclass
class Args:
    steps: int = 100
    """Steps per sequence (each canonical gait and each random walk)."""
    random_walks: int = 5
    """Random walks over a random 50-individual population (0 = none)."""
    seed: int = 0
    """Seed of the random population and of the walks (torch.Generator)."""
    workers: int = 1
    """Processes that measure the model's transitions (1 = in this process)."""
    json: str | None = None
    """Write the report as JSON to this path."""
    cache_dir: str = DEFAULT_CACHE_DIR
    """Transition cache: the measured model persists its pairs here, and the quasi-static model is
    compared per pair with every pair stored here before the run."""
    trade_off: bool = False
    """Instead of the fidelity report: speed vs canonical-gait fidelity for a few RobotConfig variants."""
    variants: str = DEFAULT_VARIANTS
    """Trade-off variants: ``;``-separated, each ``default`` or ``field=value[,field=value]`` over
    RobotConfig(); setting ``substeps`` alone also sets ``min_substeps`` to it (fixed-length steps)."""
    on_policy: bool = False
    """Instead of the fidelity report: each model's error on the steps learned controllers (trained on
    it) and the oracle take in full physics, by what precedes the step."""
    on_policy_models: str = "physics,quasi-static"
    """On-policy: the transition models (comma-separated names among ``TRANSITION_MODELS``: physics,
    quasi-static, learned) that train controllers and are compared."""
    on_policy_experiments: int = ON_POLICY_DEFAULTS["experiments"]
    """On-policy: QDSEGA experiments per model (each one controller rolled out in physics)."""
    on_policy_generations: int = ON_POLICY_DEFAULTS["generations"]
    """On-policy: QDSEGA generations per experiment."""
    on_policy_population: int = ON_POLICY_DEFAULTS["population"]
    """On-policy: QDSEGA population size n (the physics-measured model measures its n x n pairs)."""
    on_policy_trials: int = ON_POLICY_DEFAULTS["trials"]
    """On-policy: Q-learning trials per generation."""
    gaits: bool = False
    """Instead of the fidelity report: the named gaits (``envs.transitions.fidelity.WALKED_GAITS``) walked
    ``--steps`` steps on each of ``--gait-models`` and in full physics: forward distance and heading."""
    gait_models: str = "physics,quasi-static,learned"
    """Gaits: the transition models (comma-separated names) walked beside full physics."""
    oracle_episodes: int = ON_POLICY_DEFAULTS["oracle_episodes"]
    """On-policy and heading: oracle episodes on the moving target in physics (sides left, right, ..., seeded start
    yaws; 0 = none); with ``--heading`` each step's pair is measured facing +x and facing where the robot faced."""
    held_out: bool = False
    """Instead of the fidelity report: the models' error on held-out pairs of random postures, measured in
    physics in ``--held-out-cache-dir``."""
    held_out_populations: int = 4
    """Held-out: random populations of 50 postures, each giving its 2,500 pairs."""
    held_out_seed: int = HELD_OUT_SEED
    """Held-out: seed of the populations (training populations use seeds below it)."""
    held_out_cache_dir: str = HELD_OUT_CACHE_DIR
    """Held-out: where the held-out pairs are measured and kept (apart from any run's cache)."""
    held_out_models: str = "quasi-static,learned"
    """Held-out: the models compared (comma-separated names; the quasi-static one is always included)."""
    history: bool = False
    """Instead of the fidelity report: the named gaits walked ``--steps`` steps by order-k physics (each step
    after a settle k postures back) beside full physics (``envs.transitions.history``)."""
    history_orders: str = ",".join(str(k) for k in HISTORY_ORDERS)
    """History: the orders k walked settled facing +x (comma-separated ints >= 1; 1 = the measured pair)."""
    history_heading_orders: str = ",".join(str(k) for k in HEADING_ORDERS)
    """History: the orders k walked settled facing where full physics faced (comma-separated; empty = none)."""
    heading_frame: str = "world"
    """History: the physics robot's heading frame (``envs.robot.HEADING_FRAMES``): ``world`` (PyBullet as it is) or
    ``body`` (turned back to face +x after every step, so its world heading changes nothing)."""
    heading: bool = False
    """Instead of the fidelity report: the named gaits in full physics from settles facing several world
    headings, and random pairs measured facing each (``envs.transitions.heading``)."""
    heading_pairs: int = 400
    """Heading: random pairs of random postures measured facing each of ``PAIR_HEADINGS_DEG``."""

    def validate(self) -> "Args":
        if self.steps < 1:
            raise ValueError(f"--steps must be >= 1, got {self.steps}")
        if self.random_walks < 0:
            raise ValueError(f"--random-walks must be >= 0, got {self.random_walks}")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        if self.on_policy + self.trade_off + self.gaits + self.held_out + self.history + self.heading > 1:
            raise ValueError("choose one of --on-policy, --trade-off, --gaits, --held-out, --history and --heading")
        self.orders(), self.heading_orders()
        if self.heading_frame not in HEADING_FRAMES:
            raise ValueError(f"--heading-frame must be one of {HEADING_FRAMES}, got {self.heading_frame!r}")
        if self.heading_pairs < 1:
            raise ValueError(f"--heading-pairs must be >= 1, got {self.heading_pairs}")
        if self.held_out_populations < 1:
            raise ValueError(f"--held-out-populations must be >= 1, got {self.held_out_populations}")
        for kind in self.held_out_kinds():
            check_model_kind(kind)
            if kind == "physics":
                raise ValueError("--held-out-models: the pairs are the physics model's own measurements; "
                                 "compare quasi-static, learned (or a registered computed model)")
        for kind in [k.strip() for k in self.gait_models.split(",") if k.strip()]:
            check_model_kind(kind)
        for kind in self.model_kinds():
            check_model_kind(kind)
        for name in ("on_policy_experiments", "on_policy_generations", "on_policy_population", "on_policy_trials"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.oracle_episodes < 0:
            raise ValueError(f"--oracle-episodes must be >= 0, got {self.oracle_episodes}")
        return self

    @staticmethod
    def _ints(text: str, option: str) -> list[int]:
        try:
            values = [int(k) for k in text.split(",") if k.strip()]
        except ValueError:
            raise ValueError(f"--{option} must be comma-separated ints >= 1, got {text!r}") from None
        if any(k < 1 for k in values):
            raise ValueError(f"--{option} must be comma-separated ints >= 1, got {text!r}")
        return values

    def orders(self) -> list[int]:
        return self._ints(self.history_orders, "history-orders")

    def heading_orders(self) -> list[int]:
        return self._ints(self.history_heading_orders, "history-heading-orders")

    def held_out_kinds(self) -> list[str]:
        kinds = [k.strip() for k in self.held_out_models.split(",") if k.strip()]
        return ["quasi-static"] + [k for k in kinds if k != "quasi-static"]

    def model_kinds(self) -> list[str]:
        kinds = [k.strip() for k in self.on_policy_models.split(",") if k.strip()]
        if not kinds:
            raise ValueError("--on-policy-models must name at least one model")
        return kinds


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__).validate()
    if args.on_policy:
        log = lambda s: print(s, file=sys.stderr)  # noqa: E731
        models = {kind: make_transition_model(kind, workers=args.workers, cache_dir=args.cache_dir)
                  for kind in args.model_kinds()}
        try:
            out = on_policy_report(models=models, experiments=args.on_policy_experiments,
                                   generations=args.on_policy_generations, population=args.on_policy_population,
                                   trials=args.on_policy_trials, seed=args.seed, oracle_episodes=args.oracle_episodes,
                                   log=log)
        finally:
            for model in models.values():
                model.close()
        out["robot_config"] = RobotConfig().to_dict()
        print(format_on_policy(out))
    elif args.gaits:
        from envs.robot import LeggedRobot
        from envs.transitions.fidelity import format_gait_walks, gait_walks

        models = {kind: make_transition_model(kind, workers=args.workers, cache_dir=args.cache_dir)
                  for kind in [k.strip() for k in args.gait_models.split(",") if k.strip()]}
        robot = LeggedRobot(RobotConfig())
        try:
            table = gait_walks(models, steps=args.steps, robot=robot)
            out = {"steps": args.steps, "gaits": table, "models": {k: m.stats() for k, m in models.items()},
                   "robot_config": RobotConfig().to_dict()}
        finally:
            robot.close()
            for model in models.values():
                model.close()
        print(format_gait_walks(table, args.steps))
    elif args.held_out:
        from envs.transitions.held_out import format_held_out, held_out_report, measure_tables, random_populations
        from envs.transitions.measured_model import PostureTransitionModel

        populations = random_populations(args.held_out_populations, 50, seed=args.held_out_seed)
        with PostureTransitionModel(workers=args.workers, cache_dir=args.held_out_cache_dir,
                                    private_cache=True) as measured:
            test = measure_tables(measured, populations, log=lambda s: print(f"held-out {s}", file=sys.stderr))
            physics = measured.stats()
        models = {kind: make_transition_model(kind) for kind in args.held_out_kinds()}
        try:
            out = held_out_report(test, models)
            out.update(populations=args.held_out_populations, population=50, seed=args.held_out_seed,
                       measured=physics, models={k: m.stats() for k, m in models.items()},
                       robot_config=RobotConfig().to_dict())
            if "learned" in models:
                out["learned_model"] = {k: models["learned"].metadata[k] for k in ("pairs", "pairs_sha256", "training")}
        finally:
            for model in models.values():
                model.close()
        print(format_held_out(out))
    elif args.history or args.heading:
        from envs.gaits import GAITS
        from envs.robot import LeggedRobot

        robot = LeggedRobot(RobotConfig(), heading_frame=args.heading_frame if args.history else "world")
        log = lambda s: print(s, file=sys.stderr)  # noqa: E731
        try:
            if args.history:
                from envs.transitions.history import format_history_walks, history_walks

                table = history_walks(robot, list(GAITS), steps=args.steps, orders=args.orders(),
                                      heading_orders=args.heading_orders(), log=log)
                out = {"steps": args.steps, "heading_frame": args.heading_frame, "orders": args.orders(),
                       "heading_orders": args.heading_orders(), "gaits": table}
                print(format_history_walks(table, steps=args.steps))
            else:
                from envs.transitions.heading import (
                    format_heading_walks, format_pair_heading_errors, heading_walks, pair_heading_errors, random_pairs,
                )
                from qdsega_torch.evaluation.heading_turns import format_oracle_turns, oracle_turns

                body = LeggedRobot(RobotConfig(), heading_frame="body")
                try:
                    walks = {frame: heading_walks(r, list(GAITS), steps=args.steps)
                             for frame, r in (("world", robot), ("body", body))}
                    log("heading: gaits walked in both frames")
                    src, dst = random_pairs(args.heading_pairs, seed=args.seed)
                    pairs = pair_heading_errors(robot, src, dst)
                    log("heading: pairs measured")
                    out = {"steps": args.steps, "gaits": walks, "pairs": pairs, "seed": args.seed}
                    text = "\n\n".join([format_heading_walks(walks["world"], steps=args.steps),
                                          format_heading_walks(walks["body"], steps=args.steps),
                                          format_pair_heading_errors(pairs)])
                    if args.oracle_episodes:
                        out["oracle_turns"] = {
                            "world": oracle_turns(robot, episodes=args.oracle_episodes, seed=args.seed, log=log),
                            "body": oracle_turns(body, episodes=args.oracle_episodes, seed=args.seed,
                                                 models=["pair", "order 2"], log=log)}
                        text += "".join("\n\n" + format_oracle_turns(r) for r in out["oracle_turns"].values())
                finally:
                    body.close()
                print(text)
        finally:
            robot.close()
        out["robot_config"] = RobotConfig().to_dict()
    elif args.trade_off:
        variants = parse_variants(args.variants)
        print(f"trade-off: {len(variants)} variants x {len(CANONICAL_GAITS)} gaits x {args.steps} steps",
              file=sys.stderr)
        rows = trade_off(variants, args.steps, workers=args.workers, cache_dir=args.cache_dir,
                         log=lambda s: print(s, file=sys.stderr))
        print(format_trade_off(rows))
        out = {"steps": args.steps, "variants": rows, "robot_config": RobotConfig().to_dict()}
    else:
        out = fidelity_report(args.steps, args.random_walks, args.seed, workers=args.workers,
                              cache_dir=args.cache_dir)
        print(format_report(out))
    if args.json:
        atomic_write_json(args.json, out)
        print(f"wrote {args.json}", file=sys.stderr)
    return out


if __name__ == "__main__":
    cli(main, "fidelity")
