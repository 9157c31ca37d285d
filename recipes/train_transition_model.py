"""Train the learned transition model on measured pairs; report its held-out error beside the quasi-static model's.

Reads every pair measured for the default robot (``RobotConfig()``) in ``--cache-dir`` (the shards of
``<cache-dir>/<robot digest>/``; a ``--model physics`` run of ``recipes/fixed_target.py`` or
``recipes/moving_target.py`` with that ``--cache-dir`` measures them; ``--random-populations K`` first
measures there, in physics, the ``50 x 50`` tables of K random populations, generation-1-like, seed
``--random-seed``: :mod:`envs.transitions.held_out`), then

1. splits them *by posture*: ``--held-out`` of the distinct postures (each with its mirror image) are
   held out; the test pairs have both ends held out, the training pairs touch no held-out posture;
2. trains the model on the training pairs and prints the held-out error table (dx, dy, dyaw MAE and
   R², the stuck accuracy against the base rate) of the learned model, the quasi-static model
   (``envs.transitions.quasi_static.QuasiStaticModel``) and the training mean; with ``--compare`` also
   of the other architectures, features and losses tried (the comparison docs/robot.md keeps);
   and, when ``--held-out-cache-dir`` holds the held-out pairs of random postures that
   ``recipes/fidelity.py --held-out`` measures (apart from any run), the same table on them, with each
   model's MAE as a share of the quasi-static model's (the fidelity aim);
3. trains the final model on all pairs and saves it to ``--save`` (default: the weights the package
   ships for the robot, ``envs/transitions/weights/learned-<digest>.pt``).

The library code (features, split, training loop, metrics) is :mod:`envs.transitions.learned_training`.

    python recipes/train_transition_model.py --cache-dir /path/to/.cache/transitions
    python recipes/train_transition_model.py --cache-dir DIR --compare --no-final --json /tmp/compare.json
    python recipes/train_transition_model.py --random-populations 120 --workers 2  # + 300,000 random pairs (as shipped)
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from envs.robot import RobotConfig
from envs.transitions.held_out import HELD_OUT_SEED, format_held_out, held_out_report, measure_tables, \
    random_populations, shared_postures
from envs.transitions.learned import default_weights_path
from envs.transitions.learned_training import (
    TrainingConfig, error_table, format_error_table, mean_predictor, read_measured_pairs, split_by_posture,
    train_model,
)
from envs.transitions.quasi_static import QuasiStaticModel
from qdsega_torch.runs.recipe_run import atomic_write_json, cli, host_info, parse_dataclass_args

DEFAULT_CACHE_DIR = str(Path(__file__).resolve().parents[1] / ".cache" / "transitions")
"""The repository's persistent transition cache."""
HELD_OUT_CACHE_DIR = str(Path(__file__).resolve().parents[1] / ".cache" / "held-out")
"""Where ``recipes/fidelity.py --held-out`` measures the held-out pairs (read only here)."""
_DEFAULTS = TrainingConfig()

COMPARISON = {
    "no mirror": {"mirror": False, "symmetrize": False},
    "mse loss": {"loss": "mse"},
    "hidden 128": {"hidden": 128},
    "onehot+qs-residual": {"features": "onehot+qs-residual"},
}
"""``--compare``: the variants trained beside the chosen settings, each a change of them."""


@dataclass
class Args:
    cache_dir: str = DEFAULT_CACHE_DIR
    """Transition cache holding the measured pairs (``<cache-dir>/<robot digest>/*.shard``; written only by
    ``--random-populations``)."""
    random_populations: int = 0
    """Before training, measure in physics the 50 x 50 tables of this many random populations into
    ``--cache-dir`` (cached pairs are not measured again; 0 = none)."""
    random_seed: int = 0
    """Seed of the random populations (not ``HELD_OUT_SEED``, the held-out pairs')."""
    workers: int = 1
    """Processes that measure the random populations' pairs (1 = in this process)."""
    held_out_cache_dir: str = HELD_OUT_CACHE_DIR
    """The held-out pairs of random postures (``recipes/fidelity.py --held-out``): every model's error on them
    is reported too when the folder holds them."""
    held_out: float = 0.2
    """Share of the distinct postures held out (with their mirror images) for the test pairs."""
    split_seed: int = 0
    """Seed of the held-out postures (torch.Generator)."""
    features: str = _DEFAULTS.features
    """Inputs: ``onehot`` (per-leg source x destination gene) or ``onehot+qs-residual``."""
    members: int = _DEFAULTS.members
    """Networks in the ensemble."""
    hidden: int = _DEFAULTS.hidden
    """Units per hidden layer."""
    layers: int = _DEFAULTS.layers
    """Hidden layers."""
    loss: str = _DEFAULTS.loss
    """Motion loss on the standardised targets: ``huber`` or ``mse``."""
    flag_weight: float = _DEFAULTS.flag_weight
    """Weight of the belly / fallen cross-entropy beside the motion loss."""
    epochs: int = _DEFAULTS.epochs
    """Passes over the training pairs (mirrors included)."""
    batch_size: int = _DEFAULTS.batch_size
    """Pairs per step and member."""
    lr: float = _DEFAULTS.lr
    """Peak AdamW learning rate (cosine decay)."""
    weight_decay: float = _DEFAULTS.weight_decay
    """AdamW weight decay."""
    no_mirror: bool = False
    """Train without the mirror images of the pairs (and predict without the mirror average)."""
    no_symmetrize: bool = False
    """Predict without averaging the network on a pair and on its mirror image."""
    seed: int = _DEFAULTS.seed
    """Seed of the initial weights and the batch order."""
    compare: bool = False
    """Also train the variants of ``COMPARISON`` on the split and report their held-out errors."""
    no_final: bool = False
    """Only the held-out comparison: do not train and save the final model on all pairs."""
    save: str | None = None
    """Where the final model goes (default: the shipped weights of the robot, envs/transitions/weights/)."""
    json: str | None = None
    """Write the results as JSON here (default: ``runs/train_transition_model-<timestamp>.json``)."""
    threads: int = 1
    """torch CPU threads."""

    def training(self, **changes) -> TrainingConfig:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(TrainingConfig)
                  if f.name not in ("mirror", "symmetrize")}
        values.update(mirror=not self.no_mirror, symmetrize=not (self.no_symmetrize or self.no_mirror))
        values.update(changes)
        return TrainingConfig(**values).validate()


def main(argv=None) -> dict:
    args = parse_dataclass_args(Args, argv, description=__doc__)
    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    if args.random_populations < 0 or args.workers < 1:
        raise ValueError(f"--random-populations must be >= 0 and --workers >= 1, got {args.random_populations} "
                         f"and {args.workers}")
    if args.random_populations and args.random_seed == HELD_OUT_SEED:
        raise ValueError(f"--random-seed {HELD_OUT_SEED} draws the held-out populations; choose another seed")
    torch.set_num_threads(args.threads)
    log = lambda s: print(s, file=sys.stderr)  # noqa: E731
    config = RobotConfig()
    chosen = args.training()
    variants = {"learned": chosen}
    if args.compare:
        variants.update({f"learned, {name}": args.training(**change) for name, change in COMPARISON.items()})

    measured_random = None
    if args.random_populations:
        from envs.transitions.measured_model import PostureTransitionModel

        populations = random_populations(args.random_populations, 50, seed=args.random_seed)
        with PostureTransitionModel(config, workers=args.workers, cache_dir=args.cache_dir,
                                    private_cache=True) as measured:
            measure_tables(measured, populations, log=lambda s: log(f"random {s}"))
            measured_random = {"populations": args.random_populations, "population": 50, "seed": args.random_seed,
                      "measured": measured.stats()}
    pairs = read_measured_pairs(args.cache_dir, config)
    split = split_by_posture(pairs, held_out=args.held_out, seed=args.split_seed)
    train, test = pairs.subset(split.train), pairs.subset(split.test)
    log(f"{len(pairs):,} measured pairs of {split.postures:,} postures (robot digest {config.digest()}); "
        f"{split.held_out_postures:,} postures held out: {len(train):,} training pairs, {len(test):,} test pairs")
    if len(train) == 0 or len(test) == 0:
        raise ValueError(f"the split left {len(train)} training and {len(test)} test pairs; measure more pairs "
                         "or change --held-out")
    models, seconds = {}, {}
    for name, training in variants.items():
        log(f"training {name}: {training.to_dict()}")
        t0 = time.perf_counter()
        models[name] = train_model(train, training, config, log=log)
        seconds[name] = round(time.perf_counter() - t0, 1)
    predictors = {**models, "quasi-static": QuasiStaticModel(config), "training mean": mean_predictor(train)}
    table = error_table(test, predictors, train=train)
    print(format_error_table(table))
    held_out_dir = Path(args.held_out_cache_dir) / config.digest()
    random_test = None
    if held_out_dir.is_dir() and any(held_out_dir.iterdir()):
        test_random = read_measured_pairs(args.held_out_cache_dir, config)
        random_test = held_out_report(test_random, {"quasi-static": predictors["quasi-static"], **models,
                                                    "training mean": predictors["training mean"]})
        random_test["shared_postures_with_training"] = shared_postures(test_random, train)
        random_test["cache_dir"] = str(args.held_out_cache_dir)
        print("\nOn the held-out pairs of random postures (recipes/fidelity.py --held-out; "
              f"{random_test['shared_postures_with_training']} of their postures among the training pairs'):")
        print(format_held_out(random_test))
    results = {"robot_digest": config.digest(), "cache_dir": str(args.cache_dir), "pairs": len(pairs),
               "pairs_sha256": pairs.fingerprint(), "split": {**split.summary(), "held_out": args.held_out,
                                                              "seed": args.split_seed},
               "held_out": table, "held_out_random": random_test, "random_populations": measured_random, "variants": {name: t.to_dict() for name, t in variants.items()},
               "train_seconds": seconds, "threads": args.threads, "host": host_info(),
               "command": "python recipes/train_transition_model.py " + " ".join(sys.argv[1:] if argv is None else argv)}
    if not args.no_final:
        log(f"training the final model on all {len(pairs):,} pairs")
        final = train_model(pairs, chosen, config, log=log)
        path = final.save(args.save if args.save else default_weights_path(config))
        results["final"] = {"weights": str(path), "digest": final.digest, "bytes": path.stat().st_size,
                            "train_seconds": final.metadata["train_seconds"]}
        print(f"saved {path} ({path.stat().st_size / 1e6:.2f} MB, model digest {final.digest}, "
              f"{len(pairs):,} pairs)")
    out = Path(args.json) if args.json else Path("runs") / f"train_transition_model-{time.strftime('%Y%m%d-%H%M%S')}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out, results)
    log(f"wrote {out}")
    return results


if __name__ == "__main__":
    cli(main, "train_transition_model")
