"""Training and judging the learned transition model: measured pairs, the split by posture, the fit, the
held-out error table.

:mod:`envs.transitions.learned` is the model; this module makes one from data and says how good it is.
``recipes/train_transition_model.py`` is its command line.

- :class:`MeasuredPairs` and :func:`read_measured_pairs`: the pairs of a measured store (a cache
  directory's shards, read without writing anything), or :func:`pairs_from_model`: any model's
  answers used as the "measured" data (a synthetic truth in the tests).
- :func:`split_by_posture`: held-out *postures*, not held-out pairs: a pair shares its postures with
  many others, so a random pair split would test on postures the model has seen. The held-out set
  is closed under the mirror (a posture and its mirror image are held out together), so the mirror
  augmentation cannot bring a test posture into training.
- :class:`TrainingConfig` and :func:`train_model`: the ensemble fitted by AdamW with a cosine
  learning rate, every draw from one seeded ``torch.Generator``.
- :func:`refit_model`: a trained model fitted further to new pairs (warm start from its weights, its
  standardisation kept, a few epochs): what active measurement does after it measured
  (:mod:`envs.transitions.active`); :func:`merge_pairs` joins measured pairs, each pair once.
- :func:`error_table` / :func:`format_error_table`: dx, dy, dyaw MAE and R², and the stuck accuracy
  against the base rate, of several predictors on the same test pairs.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..posture import NUM_LEGS, NUM_POSTURES, posture_from_index, posture_index
from ..robot import RobotConfig
from ..task import is_stuck
from .learned import FEATURE_VERSION, FEATURES, LearnedTransitionModel, PairEnsemble, mirror_motion, mirror_pairs, \
    pair_codes
from .protocol import TransitionModel
from .store import FLAG_BELLY, FLAG_FALLEN, SHARD_SUFFIX, CorruptShard, read_shard

__all__ = [
    "MeasuredPairs", "read_measured_pairs", "pairs_from_model", "with_mirrors", "PostureSplit", "split_by_posture",
    "TrainingConfig", "LOSSES", "train_model", "REFIT_LR_SCALE", "refit_model", "merge_pairs", "mean_predictor", "error_metrics", "error_table",
    "format_error_table",
]

LOSSES = ("huber", "mse")
"""Motion losses on the standardised targets: Huber (quadratic within one standard deviation, linear
beyond: the rare large motions of a falling robot do not dominate) or squared error."""


# =============================================================================== data
@dataclass(frozen=True)
class MeasuredPairs:
    """Steps ``src[i] -> dst[i]`` (``[N, 12]`` int64 genes) with what they did: ``delta`` ``[N, 3]``
    float64 (dx, dy [m], dyaw [rad], body frame) and the ``belly`` / ``fallen`` flags ``[N]``."""

    src: torch.Tensor
    dst: torch.Tensor
    delta: torch.Tensor
    belly: torch.Tensor
    fallen: torch.Tensor

    def __post_init__(self):
        n = self.src.shape[0]
        if self.src.shape != (n, NUM_LEGS) or self.dst.shape != (n, NUM_LEGS) or self.delta.shape != (n, 3) \
                or self.belly.shape != (n,) or self.fallen.shape != (n,):
            raise ValueError(f"MeasuredPairs: src, dst [N, 12], delta [N, 3], belly, fallen [N] describe the same "
                             f"N pairs; got {tuple(self.src.shape)}, {tuple(self.dst.shape)}, "
                             f"{tuple(self.delta.shape)}, {tuple(self.belly.shape)}, {tuple(self.fallen.shape)}")

    def __len__(self) -> int:
        return self.src.shape[0]

    @property
    def stuck(self) -> torch.Tensor:
        return is_stuck(self.belly, self.fallen)

    def subset(self, index: torch.Tensor) -> "MeasuredPairs":
        return MeasuredPairs(self.src[index], self.dst[index], self.delta[index], self.belly[index],
                             self.fallen[index])

    def keys(self) -> torch.Tensor:
        """``posture_index(src) * 4**12 + posture_index(dst)``, the store's pair key ``[N]``."""
        return posture_index(self.src) * NUM_POSTURES + posture_index(self.dst)

    def fingerprint(self) -> str:
        """sha256 (16 hex digits) of the sorted pair keys: which pairs, whatever their order."""
        keys = np.sort(self.keys().numpy()).astype("<i8")
        return hashlib.sha256(keys.tobytes()).hexdigest()[:16]


def read_measured_pairs(cache_dir: str | os.PathLike, config: RobotConfig | None = None) -> MeasuredPairs:
    """Every pair measured for the robot ``config`` (default ``RobotConfig()``) under ``cache_dir``:
    the shards of ``cache_dir/<digest>/`` (:mod:`envs.transitions.store`), read only (nothing is
    written or moved; a corrupt shard is skipped with its name in the warning). A pair in several
    shards counts once (the first read, as the store keeps it)."""
    import warnings

    config = config if config is not None else RobotConfig()
    digest = config.digest()
    folder = Path(cache_dir) / digest
    shards = sorted(folder.glob("*" + SHARD_SUFFIX)) if folder.is_dir() else []
    if not shards:
        raise ValueError(f"no measured pairs for robot digest {digest} in {folder} (no *{SHARD_SUFFIX} files); "
                         "measure some with a --model physics run using --cache-dir "
                         f"{Path(cache_dir)}")
    parts = []
    for file in shards:
        try:
            parts.append(read_shard(file, digest))
        except CorruptShard as exc:
            warnings.warn(f"skipping corrupt transition shard {file}: {exc}", RuntimeWarning, stacklevel=2)
    records = np.concatenate(parts)
    keys = records["src"] * NUM_POSTURES + records["dst"]
    _, first = np.unique(keys, return_index=True)
    records = records[np.sort(first)]
    flags = torch.from_numpy(records["flags"].astype(np.int64))
    return MeasuredPairs(posture_from_index(torch.from_numpy(records["src"].copy())),
                         posture_from_index(torch.from_numpy(records["dst"].copy())),
                         torch.from_numpy(records["delta"].copy()), (flags & FLAG_BELLY) != 0,
                         (flags & FLAG_FALLEN) != 0)


def pairs_from_model(model: TransitionModel, src: torch.Tensor, dst: torch.Tensor) -> MeasuredPairs:
    """``model``'s answers for steps ``src[i] -> dst[i]`` as if they had been measured (e.g. a
    quasi-static model with another slip standing in for physics)."""
    out = model(src, dst)
    return MeasuredPairs(src.to(torch.int64).cpu(), dst.to(torch.int64).cpu(), out["delta"].to(torch.float64).cpu(),
                         out["belly_contact"].cpu(), out["fallen"].cpu())


def with_mirrors(pairs: MeasuredPairs) -> MeasuredPairs:
    """The pairs followed by their mirror images (legs swapped side for side, dy and dyaw negated,
    flags kept): what the symmetric robot would have measured for them."""
    msrc, mdst = mirror_pairs(pairs.src, pairs.dst)
    return MeasuredPairs(torch.cat((pairs.src, msrc)), torch.cat((pairs.dst, mdst)),
                         torch.cat((pairs.delta, mirror_motion(pairs.delta))), pairs.belly.repeat(2),
                         pairs.fallen.repeat(2))


# =============================================================================== the split
@dataclass(frozen=True)
class PostureSplit:
    """Indices into a :class:`MeasuredPairs`: ``train`` (pairs touching no held-out posture) and
    ``test`` (pairs whose source and destination are both held out); the rest (one end held out) is
    used for neither."""

    train: torch.Tensor
    test: torch.Tensor
    postures: int
    """Distinct postures in the pairs."""
    held_out_postures: int
    """Of them held out (with their mirror images)."""

    def summary(self) -> dict:
        return {"postures": self.postures, "held_out_postures": self.held_out_postures,
                "train_pairs": int(self.train.numel()), "test_pairs": int(self.test.numel())}


def split_by_posture(pairs: MeasuredPairs, *, held_out: float = 0.2, seed: int = 0) -> PostureSplit:
    """Hold out a share ``held_out`` of the distinct postures, each together with its mirror image
    (drawn with ``torch.Generator().manual_seed(seed)``)."""
    if isinstance(held_out, bool) or not isinstance(held_out, (int, float)) or not 0.0 < held_out < 1.0:
        raise ValueError(f"held_out must be a share in (0, 1), got {held_out!r}")
    src_id, dst_id = posture_index(pairs.src), posture_index(pairs.dst)
    postures = torch.unique(torch.cat((src_id, dst_id)))
    mirror_id = posture_index(mirror_pairs(posture_from_index(postures), posture_from_index(postures))[0])
    group = torch.minimum(postures, mirror_id)  # a posture and its mirror share a group (the smaller id)
    groups = torch.unique(group)
    g = torch.Generator().manual_seed(int(seed))
    order = torch.randperm(groups.numel(), generator=g)
    # hold out whole groups until the held-out postures reach the share
    counts = torch.bincount(torch.searchsorted(groups, group), minlength=groups.numel())
    cumulative = torch.cumsum(counts[order], 0)
    chosen = order[: int(torch.searchsorted(cumulative, held_out * postures.numel()).item()) + 1]
    out_groups = groups[chosen]
    out_postures = postures[torch.isin(group, out_groups)]
    src_out, dst_out = torch.isin(src_id, out_postures), torch.isin(dst_id, out_postures)
    return PostureSplit(train=torch.nonzero(~src_out & ~dst_out).squeeze(-1),
                        test=torch.nonzero(src_out & dst_out).squeeze(-1), postures=int(postures.numel()),
                        held_out_postures=int(out_postures.numel()))


# =============================================================================== training
@dataclass(frozen=True)
class TrainingConfig:
    """How the learned model is trained (every field is recorded with the weights)."""

    features: str = "onehot"
    """Inputs: ``onehot`` (per-leg source x destination gene) or ``onehot+qs-residual`` (also the
    quasi-static prediction, the network predicting the residual on it)."""
    members: int = 5
    """Networks in the ensemble (their spread is the model's uncertainty)."""
    hidden: int = 256
    """Units per hidden layer."""
    layers: int = 2
    """Hidden layers."""
    loss: str = "huber"
    """Motion loss on the standardised targets: ``huber`` or ``mse``."""
    flag_weight: float = 0.5
    """Weight of the flags' binary cross-entropy beside the motion loss."""
    epochs: int = 20
    """Passes over the training pairs (mirrors included)."""
    batch_size: int = 512
    """Pairs per step and member."""
    lr: float = 2e-3
    """Peak AdamW learning rate (cosine decay to 0 over the run)."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    mirror: bool = True
    """Train on every pair and its mirror image."""
    symmetrize: bool = True
    """Predict the mean of the network on a pair and (mirrored back) on its mirror image."""
    seed: int = 0
    """Seed of the initial weights and the batch order."""

    def validate(self) -> "TrainingConfig":
        if self.features not in FEATURES:
            raise ValueError(f"features {self.features!r} is unknown; choose one of {', '.join(FEATURES)}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss {self.loss!r} is unknown; choose one of {', '.join(LOSSES)}")
        for name, low in (("members", 1), ("hidden", 1), ("layers", 1), ("epochs", 0), ("batch_size", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"TrainingConfig.{name} must be an int >= {low}, got {value!r}")
        for name in ("lr", "weight_decay", "flag_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"TrainingConfig.{name} must be a finite number >= 0, got {value!r}")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _quasi_static_inputs(config: RobotConfig, src: torch.Tensor, dst: torch.Tensor):
    from .quasi_static import QuasiStaticModel

    out = QuasiStaticModel(config)(src, dst)
    return out["delta"].to(torch.float32), out["belly_contact"].to(torch.float32)


def _training_inputs(data: MeasuredPairs, mean: torch.Tensor, std: torch.Tensor, features: str,
                     config: RobotConfig) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor, torch.Tensor]:
    """The network's inputs and targets for ``data``: per-leg codes, the extra (quasi-static) inputs or
    ``None``, the motion standardised with ``mean`` / ``std`` (on the quasi-static motion for the
    residual features), and the (belly, fallen) flags as floats ``[N, 2]``."""
    target = data.delta.to(torch.float32)
    extra = None
    centre = mean.expand_as(target)
    if features != "onehot":
        qs_delta, qs_belly = _quasi_static_inputs(config, data.src, data.dst)
        extra = torch.cat(((qs_delta - mean) / std, qs_belly.unsqueeze(-1)), dim=-1)
        centre = qs_delta
    z = (target - centre) / std
    flags = torch.stack((data.belly, data.fallen), dim=-1).to(torch.float32)
    return pair_codes(data.src, data.dst), extra, z, flags


def _fit(network: PairEnsemble, codes: torch.Tensor, extra: torch.Tensor | None, z: torch.Tensor,
         flags: torch.Tensor, training: TrainingConfig, *, epochs: int, lr: float, generator: torch.Generator,
         log: Callable[[str], None] | None, t0: float) -> None:
    """``epochs`` passes of AdamW (cosine learning rate from ``lr`` to 0) over the pairs (``codes``, ``extra``)
    with standardised motion targets ``z`` and flags ``[N, 2]``; every member its own batch order drawn
    from ``generator``; ``network`` is trained in place."""
    optimiser = torch.optim.AdamW(network.parameters(), lr=lr, weight_decay=training.weight_decay)
    n, m, bs = codes.shape[0], network.members, min(training.batch_size, codes.shape[0])
    steps_per_epoch = math.ceil(n / bs)
    total = steps_per_epoch * epochs
    step = 0
    for epoch in range(epochs):
        order = torch.stack([torch.randperm(n, generator=generator) for _ in range(m)])  # [members, n]: own orders
        running = 0.0
        for lo in range(0, n, bs):
            idx = order[:, lo: lo + bs]
            for group in optimiser.param_groups:
                group["lr"] = lr * 0.5 * (1.0 + math.cos(math.pi * step / total))
            out = network(codes[idx], extra[idx] if extra is not None else None)
            if training.loss == "huber":
                motion_loss = torch.nn.functional.huber_loss(out[..., :3], z[idx], delta=1.0)
            else:
                motion_loss = torch.nn.functional.mse_loss(out[..., :3], z[idx])
            flag_loss = torch.nn.functional.binary_cross_entropy_with_logits(out[..., 3:], flags[idx])
            loss = m * (motion_loss + training.flag_weight * flag_loss)  # members are independent: sum, not mean
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            running += loss.item() / m
            step += 1
        if log is not None:
            log(f"epoch {epoch + 1}/{epochs}: loss {running / steps_per_epoch:.4f} "
                f"({time.perf_counter() - t0:.0f} s)")


def train_model(pairs: MeasuredPairs, training: TrainingConfig | None = None, robot_config: RobotConfig | None = None,
                *, log: Callable[[str], None] | None = None) -> LearnedTransitionModel:
    """A :class:`LearnedTransitionModel` fitted to ``pairs`` (measured for ``robot_config``, default
    ``RobotConfig()``). ``training.epochs = 0`` gives the untrained model (initial weights, the
    targets' standardisation). ``log``: called with a line per epoch."""
    training = (training if training is not None else TrainingConfig()).validate()
    config = robot_config if robot_config is not None else RobotConfig()
    if len(pairs) == 0:
        raise ValueError("train_model needs at least one measured pair")
    t0 = time.perf_counter()
    data = with_mirrors(pairs) if training.mirror else pairs
    target = data.delta.to(torch.float32)
    mean, std = target.mean(0), target.std(0, unbiased=False).clamp_min(1e-6)
    codes, extra, z, flags = _training_inputs(data, mean, std, training.features, config)

    g = torch.Generator().manual_seed(int(training.seed))
    network = PairEnsemble(members=training.members, hidden=training.hidden, layers=training.layers,
                           extra=extra.shape[-1] if extra is not None else 0, generator=g)
    _fit(network, codes, extra, z, flags, training, epochs=training.epochs, lr=training.lr, generator=g, log=log,
         t0=t0)
    metadata = {
        "robot_digest": config.digest(), "robot_config": config.to_dict(), "pairs": len(pairs),
        "pairs_sha256": pairs.fingerprint(), "training": training.to_dict(), "seed": training.seed,
        "feature_version": FEATURE_VERSION, "features": training.features, "symmetrize": training.symmetrize,
        "architecture": {"members": training.members, "hidden": training.hidden, "layers": training.layers,
                         "extra": network.extra},
        "target_mean": [float(v) for v in mean], "target_std": [float(v) for v in std],
        "train_seconds": round(time.perf_counter() - t0, 1), "torch": torch.__version__,
    }
    return LearnedTransitionModel(network, metadata, config)


REFIT_LR_SCALE = 0.25
"""[ours] A refit's peak learning rate as a share of the model's training rate (when not given): the warm
start is already near a minimum, so a smaller step keeps what it learned from the earlier pairs."""


def refit_model(model: LearnedTransitionModel, pairs: MeasuredPairs, *, epochs: int, lr: float | None = None,
                seed: int = 0, log: Callable[[str], None] | None = None) -> LearnedTransitionModel:
    """``model`` fitted further to ``pairs``: a new :class:`LearnedTransitionModel` whose ensemble starts from
    ``model``'s weights (warm start; ``model`` itself is not changed) and takes ``epochs`` passes of the
    training's optimiser (AdamW, cosine learning rate from ``lr``, default :data:`REFIT_LR_SCALE` x the
    training's rate) over the pairs (with their mirrors if the training used them), batch orders drawn
    from ``torch.Generator().manual_seed(seed)``. The motion's standardisation is the model's (the
    inputs and outputs keep their meaning); the loss, batch size, weight decay and flag weight are its
    training's. The new model's metadata appends ``{"pairs", "pairs_sha256", "epochs", "lr", "seed"}``
    to ``"refits"``, so its digest names the refits too. Deterministic on one machine (float32 CPU
    arithmetic, like the training)."""
    if not isinstance(model, LearnedTransitionModel):
        raise TypeError(f"refit_model refits a LearnedTransitionModel, got {type(model).__name__}")
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
        raise ValueError(f"refit epochs must be an int >= 1, got {epochs!r}")
    if len(pairs) == 0:
        raise ValueError("refit_model needs at least one measured pair")
    meta = model.metadata
    training = TrainingConfig(**meta["training"]).validate()
    lr = training.lr * REFIT_LR_SCALE if lr is None else lr
    if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not math.isfinite(lr) or lr <= 0:
        raise ValueError(f"refit lr must be a finite number > 0, got {lr!r}")
    t0 = time.perf_counter()
    network = copy.deepcopy(model.network).to("cpu")
    for p in network.parameters():
        p.requires_grad_(True)
    network.train()
    mean = torch.tensor(meta["target_mean"], dtype=torch.float32)
    std = torch.tensor(meta["target_std"], dtype=torch.float32)
    data = with_mirrors(pairs) if training.mirror else pairs
    codes, extra, z, flags = _training_inputs(data, mean, std, meta["features"], model.config)
    _fit(network, codes, extra, z, flags, training, epochs=epochs, lr=float(lr),
         generator=torch.Generator().manual_seed(int(seed)), log=log, t0=t0)
    metadata = dict(meta)
    metadata["refits"] = [*meta.get("refits", []), {"pairs": len(pairs), "pairs_sha256": pairs.fingerprint(),
                                                    "epochs": epochs, "lr": float(lr), "seed": int(seed)}]
    return LearnedTransitionModel(network, metadata, model.config, device=model.device, source=model.source)


def merge_pairs(*parts: MeasuredPairs) -> MeasuredPairs:
    """The pairs of ``parts`` in order, each pair (store key) once: its first occurrence is kept."""
    parts = [p for p in parts if p is not None]
    if not parts:
        raise ValueError("merge_pairs needs at least one MeasuredPairs")
    joined = MeasuredPairs(*(torch.cat([getattr(p, f) for p in parts]) for f in
                             ("src", "dst", "delta", "belly", "fallen")))
    _, inverse = torch.unique(joined.keys(), return_inverse=True)
    first = torch.full((int(inverse.max()) + 1 if len(joined) else 0,), len(joined), dtype=torch.int64)
    first.scatter_reduce_(0, inverse, torch.arange(len(joined)), reduce="amin")
    return joined.subset(torch.sort(first).values)


# =============================================================================== judging
def mean_predictor(train: MeasuredPairs) -> Callable[[torch.Tensor, torch.Tensor], dict]:
    """The baseline that knows only the training data's averages: the mean motion, and the majority
    stuck flag, for every pair."""
    mean = train.delta.mean(0)
    stuck = bool(train.stuck.float().mean() > 0.5)

    def predict(src: torch.Tensor, dst: torch.Tensor) -> dict:
        n = src.shape[0]
        return {"delta": mean.expand(n, 3), "stuck": torch.full((n,), stuck)}

    return predict


def error_metrics(predicted_delta: torch.Tensor, predicted_stuck: torch.Tensor, truth: MeasuredPairs) -> dict:
    """MAE (mm, mm, deg) and R² of dx, dy, dyaw, and the stuck accuracy, of predictions for ``truth``'s
    pairs. R² is against the test pairs' own mean (0: no better than knowing it)."""
    y = truth.delta.to(torch.float64)
    p = predicted_delta.to(torch.float64).reshape(y.shape)
    err = (p - y).abs().mean(0)
    ss_res = ((p - y) ** 2).sum(0)
    ss_tot = ((y - y.mean(0)) ** 2).sum(0)
    r2 = 1.0 - ss_res / ss_tot.clamp_min(1e-300)
    return {"dx_mae_mm": float(err[0]) * 1e3, "dy_mae_mm": float(err[1]) * 1e3,
            "dyaw_mae_deg": math.degrees(float(err[2])), "dx_r2": float(r2[0]), "dy_r2": float(r2[1]),
            "dyaw_r2": float(r2[2]),
            "stuck_accuracy": float((predicted_stuck.reshape(-1).cpu() == truth.stuck).float().mean())}


def error_table(test: MeasuredPairs, predictors: Mapping[str, Callable], *, train: MeasuredPairs | None = None) -> dict:
    """:func:`error_metrics` of every predictor (a model, or a callable ``(src, dst) -> {"delta",
    "stuck"}``) on the ``test`` pairs, with the stuck base rate: the accuracy of always answering
    the training data's majority (``train``; else the test data's)."""
    rows = {}
    for name, predict in predictors.items():
        out = predict(test.src, test.dst)
        rows[name] = error_metrics(out["delta"], out["stuck"], test)
    reference = train if train is not None else test
    majority = bool(reference.stuck.float().mean() > 0.5)
    return {"test_pairs": len(test), "stuck_rate": float(test.stuck.float().mean()),
            "stuck_base_rate": float((test.stuck == majority).float().mean()), "rows": rows}


def format_error_table(table: dict) -> str:
    """The table as Markdown (one row per predictor)."""
    lines = [f"| model, {table['test_pairs']:,} pairs of unseen postures | dx MAE | dy MAE | dyaw MAE | "
             "R² (dx, dy, dyaw) | stuck accuracy |", "|---|---|---|---|---|---|"]
    for name, r in table["rows"].items():
        lines.append(f"| {name} | {r['dx_mae_mm']:.2f} mm | {r['dy_mae_mm']:.2f} mm | {r['dyaw_mae_deg']:.3f} deg | "
                     f"{r['dx_r2']:.2f}, {r['dy_r2']:.2f}, {r['dyaw_r2']:.2f} | {100 * r['stuck_accuracy']:.1f} % |")
    lines.append(f"\nstuck base rate (always the training majority): {100 * table['stuck_base_rate']:.1f} % "
                 f"(stuck in {100 * table['stuck_rate']:.1f} % of the test pairs)")
    return "\n".join(lines)
