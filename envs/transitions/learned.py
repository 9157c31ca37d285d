"""The learned transition model [ours]: an ensemble of small networks fitted to measured pairs.

:class:`LearnedTransitionModel` answers the :class:`~envs.transitions.protocol.TransitionModel`
questions (for a step ``src -> dst``: the body-frame motion and the belly, fallen and stuck flags)
with a torch ensemble trained on the pairs physics measured (the
:class:`~envs.transitions.measured_model.PostureTransitionModel`'s store of one robot digest). It
measures nothing (its tables cost far more compute than the quasi-static model's, an ensemble of 5
MLPs per pair; ``recipes/benchmark.py`` does not time it yet), but it is a *fit*, not physics:
a result made on it says ``kind = "learned"`` and names the exact weights (``digest``, and in
``stats()`` the robot digest and pair count it was trained on).

Why a learned model: the quasi-static model moves the body with stance legs only, so it cannot walk
the gaits that push with landing legs; the measured model is faithful but every new pair costs
physics. A network trained on the measured pairs predicts pairs of postures it never saw
(docs/robot.md, "The learned model [ours]", has the held-out comparison).

Features. One code per leg: ``16 * leg + 4 * src_gene + dst_gene``, i.e. a one-hot of the leg's
(source gene, destination gene) among 12 x 16. The first layer is an embedding summed over the
legs (exactly a linear layer on the 192-wide one-hot, without building it). With
``features = "onehot+qs-residual"`` the quasi-static model's prediction of the pair is also an
input and the network predicts the motion's residual on it.

Outputs. Per member: the motion ``(dx, dy, dyaw)`` (standardised with the training targets' mean
and spread) and two logits, belly contact and fallen. ``stuck`` is not a head of its own: it is
:func:`envs.task.is_stuck` of the two, the definition every model shares, so the three flags never
contradict each other. The prediction is the members' mean motion and mean flag probability
(> 0.5); :meth:`LearnedTransitionModel.uncertainty` is their spread, for choosing what to measure.

Mirror. The robot is left-right symmetric: leg ``2k`` is the k-th left leg, ``2k + 1`` the k-th
right, and a gene means the same on both sides (:mod:`envs.posture`, :func:`envs.robot.joint_targets`).
Swapping every leg with its partner mirrors a step: ``dx`` stays, ``dy`` and ``dyaw`` change sign,
the flags stay (:func:`mirror_pairs`, :func:`mirror_motion`; ``tests/test_learned_model.py`` checks
the identity on the quasi-static model). Training adds each pair's mirror; with ``symmetrize`` the
prediction averages the network on a pair and (mirrored back) on its mirror, so the model itself is
exactly mirror-symmetric and a mirror-symmetric gait cannot drift in heading.

Reproducibility: the predictions are float32 matrix products, repeatable on one machine but not
bit-identical across CPUs (the quasi-static model's are, README "Reproducibility").

Files: :meth:`LearnedTransitionModel.save` writes one ``torch.save`` file (float32 weights and JSON
metadata: robot digest, pair count and fingerprint, training settings, seed, feature version);
:meth:`LearnedTransitionModel.load` refuses a file made for another robot digest. The package ships
the default robot's weights in ``envs/transitions/weights/`` (:func:`default_weights_path`), made by
``recipes/train_transition_model.py``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from ..posture import NUM_GENE_VALUES, NUM_LEGS, validate_genes
from ..robot import RobotConfig
from ..task import is_stuck
from .protocol import ComputedModel

__all__ = [
    "FEATURE_VERSION", "FEATURES", "FILE_FORMAT", "MIRROR_LEGS", "PairEnsemble", "LearnedTransitionModel",
    "mirror_pairs", "mirror_motion", "pair_codes", "default_weights_path", "WEIGHTS_DIR",
]

FEATURE_VERSION = 1
"""Version of the input encoding (:func:`pair_codes` and the quasi-static inputs); a file of another
version is refused."""
FEATURES = ("onehot", "onehot+qs-residual")
"""The input encodings: per-leg (source, destination) gene one-hots; the same plus the quasi-static
model's prediction, the network predicting the residual on it."""
FILE_FORMAT = "qdsega-learned-transition-model"
"""The ``"format"`` entry of a weights file."""
CODES_PER_LEG = NUM_GENE_VALUES * NUM_GENE_VALUES  # 16 (src gene, dst gene) combinations
MIRROR_LEGS = tuple(leg ^ 1 for leg in range(NUM_LEGS))
"""Leg permutation of the left-right mirror: ``2k <-> 2k + 1`` (the k-th left and right legs)."""
_MOTION_MIRROR = (1.0, -1.0, -1.0)  # dx stays, dy and dyaw change sign
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""Where the package's shipped weights live (one file per robot digest)."""
_NOT_DIGESTED = ("train_seconds", "torch")
"""Metadata that says how the training went, not what the model is: left out of the digest, so the
same seed and data give the same digest."""
_QS_INPUTS = 4  # quasi-static dx, dy, dyaw (standardised) and belly contact
_CHUNK_PAIRS = 1024
"""Pairs per forward pass of a large query. Small enough that a member's activations ([1024, hidden],
1 MB at 256 hidden units) stay in cache between the layers: 1.4x the pairs/s of 32,768-pair passes on
a 2-core AVX2 host, in one run (``recipes/benchmark.py --only models``). On the tables the recipes make (B x 50 x 50
pairs) the bits are those of one pass, checked by ``tests/test_learned_model.py`` (a matrix product's
rounding can depend on its row count, so a pass of a few odd rows may differ in the last bit)."""


def default_weights_path(config: RobotConfig) -> Path:
    """The shipped weights file for the robot ``config``: ``weights/learned-<digest>.pt``."""
    return WEIGHTS_DIR / f"learned-{config.digest()}.pt"


# =============================================================================== features and mirror
def mirror_pairs(src: torch.Tensor, dst: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The mirror images of steps ``src -> dst`` (``[..., 12]``): every leg swapped with its partner
    on the other side (:data:`MIRROR_LEGS`)."""
    index = torch.tensor(MIRROR_LEGS, device=src.device)
    return src.index_select(-1, index), dst.index_select(-1, index)


def mirror_motion(delta: torch.Tensor) -> torch.Tensor:
    """The body-frame motion ``[..., 3]`` of a mirrored step: ``(dx, -dy, -dyaw)``."""
    return delta * torch.tensor(_MOTION_MIRROR, dtype=delta.dtype, device=delta.device)


def pair_codes(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """``[..., 12]`` codes ``16 * leg + 4 * src_gene + dst_gene`` in ``0..191``: which of the 12 x 16
    one-hot inputs is 1 for each leg."""
    legs = torch.arange(NUM_LEGS, device=src.device, dtype=torch.int64) * CODES_PER_LEG
    return legs + src.to(torch.int64) * NUM_GENE_VALUES + dst.to(torch.int64)


# =============================================================================== the network
class PairEnsemble(torch.nn.Module):
    """``members`` independent MLPs evaluated together (weights stacked on a leading member axis).

    Input: per-leg codes (:func:`pair_codes`) and optionally ``extra`` float inputs; output
    ``[members, N, 5]``: standardised ``(dx, dy, dyaw)``, then the belly and fallen logits::

        h0 = ReLU(sum_leg E[code_leg] + extra @ A + b0)          E: [members, 192, hidden]
        h  = ReLU(h @ W + b)  (layers - 1 times)                 W: [members, hidden, hidden]
        out = h @ V + c                                          V: [members, hidden, 5]

    Members differ by their initial weights (drawn from ``generator``) and, in training, by the order
    of their batches, so their spread says where the data do not pin the answer down.
    """

    OUTPUTS = 5

    def __init__(self, *, members: int, hidden: int, layers: int, extra: int = 0,
                 generator: torch.Generator | None = None):
        super().__init__()
        for name, value, low in (("members", members, 1), ("hidden", hidden, 1), ("layers", layers, 1),
                                 ("extra", extra, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"PairEnsemble {name} must be an int >= {low}, got {value!r}")
        self.members, self.hidden, self.layers, self.extra = members, hidden, layers, extra
        g = generator if generator is not None else torch.Generator().manual_seed(0)

        def draw(*shape: int, fan_in: int) -> torch.nn.Parameter:  # He initialisation, from the generator
            return torch.nn.Parameter(torch.randn(members, *shape, generator=g) * math.sqrt(2.0 / fan_in))

        inputs = NUM_LEGS + extra  # active inputs per pair: one code per leg, plus the extra ones
        self.embed = draw(NUM_LEGS * CODES_PER_LEG, hidden, fan_in=inputs)
        self.extra_weight = draw(extra, hidden, fan_in=inputs) if extra else None
        self.bias0 = torch.nn.Parameter(torch.zeros(members, 1, hidden))
        self.weights = torch.nn.ParameterList([draw(hidden, hidden, fan_in=hidden) for _ in range(layers - 1)])
        self.biases = torch.nn.ParameterList([torch.nn.Parameter(torch.zeros(members, 1, hidden))
                                              for _ in range(layers - 1)])
        self.head = torch.nn.Parameter(torch.randn(members, hidden, self.OUTPUTS, generator=g) / math.sqrt(hidden))
        self.head_bias = torch.nn.Parameter(torch.zeros(members, 1, self.OUTPUTS))

    def forward(self, codes: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
        """``codes`` ``[N, 12]`` (the same pairs for every member) or ``[members, N, 12]`` (each
        member its own batch); ``extra`` ``[N, k]`` / ``[members, N, k]``. Returns ``[members, N, 5]``."""
        m = self.members
        if codes.ndim == 2:
            codes = codes.unsqueeze(0).expand(m, -1, -1)
        n = codes.shape[1]
        # member e's rows of E are rows e * 192 + code of the stacked table; one bag of 12 rows per pair
        offset = (torch.arange(m, device=codes.device) * (NUM_LEGS * CODES_PER_LEG)).view(m, 1, 1)
        table = self.embed.reshape(m * NUM_LEGS * CODES_PER_LEG, self.hidden)
        h = torch.nn.functional.embedding_bag((codes + offset).reshape(m * n, NUM_LEGS), table, mode="sum")
        # in place where autograd allows it (no input of a later backward is overwritten): a pass over
        # the activations less per operation, the same values
        h = h.view(m, n, self.hidden).add_(self.bias0)
        if self.extra_weight is not None:
            if extra is None:
                raise ValueError(f"this ensemble takes {self.extra} extra inputs per pair; none were given")
            if extra.ndim == 2:
                extra = extra.unsqueeze(0).expand(m, -1, -1)
            h = h + torch.bmm(extra, self.extra_weight)
        h = h.relu_()
        for weight, bias in zip(self.weights, self.biases):
            h = torch.baddbmm(bias, h, weight).relu_()
        return torch.baddbmm(self.head_bias, h, self.head)


# =============================================================================== the model
class LearnedTransitionModel(ComputedModel):
    """Posture transitions ``(src, dst) -> (delta, stuck, fallen, belly_contact)`` predicted by a
    trained :class:`PairEnsemble` (see the module's docstring); a labelled fast model, not physics.

    Build one with :meth:`load` (a weights file), :meth:`default` (the shipped weights of the robot)
    or ``envs.transitions.learned_training.train_model`` (from measured pairs).

    Args:
        network: the trained ensemble.
        metadata: JSON-able facts about it; must hold ``robot_digest`` (checked against
            ``robot_config``), ``features`` (one of :data:`FEATURES`), ``symmetrize`` (bool) and
            ``target_mean`` / ``target_std`` (3 floats each: the motion's standardisation).
        robot_config: the robot (default ``RobotConfig()``).
        device: where the network runs (default CPU); results are returned on the input's device.
    """

    kind = "learned"

    def __init__(self, network: PairEnsemble, metadata: dict, robot_config: RobotConfig | None = None, *,
                 device: torch.device | str | None = None, source: str | None = None):
        self.config = robot_config if robot_config is not None else RobotConfig()
        if not isinstance(self.config, RobotConfig):
            raise TypeError(f"robot_config must be a RobotConfig, got {type(self.config).__name__}")
        self.config.validate()
        if metadata.get("robot_digest") != self.config.digest():
            raise ValueError(
                f"learned transition weights{' ' + source if source else ''} were trained for robot digest "
                f"{metadata.get('robot_digest')!r}, but this robot's digest is {self.config.digest()!r}; "
                "train weights for this robot with recipes/train_transition_model.py")
        if metadata.get("feature_version") != FEATURE_VERSION:
            raise ValueError(f"learned transition weights have feature version {metadata.get('feature_version')!r}; "
                             f"this code reads version {FEATURE_VERSION}: retrain them")
        if metadata.get("features") not in FEATURES:
            raise ValueError(f"metadata features {metadata.get('features')!r} is unknown; "
                             f"choose one of {', '.join(FEATURES)}")
        if (network.extra != 0) != (metadata["features"] != "onehot"):
            raise ValueError(f"features {metadata['features']!r} need an ensemble with "
                             f"{_QS_INPUTS if metadata['features'] != 'onehot' else 0} extra inputs, got {network.extra}")
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.network = network.to(self.device).eval()
        for p in self.network.parameters():
            p.requires_grad_(False)
        self.metadata = dict(metadata)
        self.features = metadata["features"]
        self.symmetrize = bool(metadata["symmetrize"])
        self._mean = torch.tensor(metadata["target_mean"], dtype=torch.float32, device=self.device)
        self._std = torch.tensor(metadata["target_std"], dtype=torch.float32, device=self.device)
        if self._mean.shape != (3,) or self._std.shape != (3,) or not bool((self._std > 0).all()):
            raise ValueError(f"metadata target_mean / target_std must be 3 numbers (std > 0), got "
                             f"{metadata['target_mean']!r} / {metadata['target_std']!r}")
        self._quasi_static = None
        if self.features != "onehot":
            from .quasi_static import QuasiStaticModel

            self._quasi_static = QuasiStaticModel(self.config)
        self.source = source
        self.digest = self._weights_digest()
        """Hash of the weights and metadata (names the exact model in results)."""
        self.hits = 0
        self.misses = 0
        self.compute_seconds = 0.0
        self._closed = False

    # ------------------------------------------------------------ construction from files
    @classmethod
    def load(cls, path: str | os.PathLike, robot_config: RobotConfig | None = None, *,
             device: torch.device | str | None = None) -> "LearnedTransitionModel":
        """The model saved in ``path`` by :meth:`save`; ``ValueError`` if it was made for another robot
        digest than ``robot_config``'s (default ``RobotConfig()``), naming both."""
        path = Path(path)
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict) or blob.get("format") != FILE_FORMAT:
            raise ValueError(f"{path} is not a learned transition model file (format {FILE_FORMAT!r})")
        meta = json.loads(blob["metadata"])
        arch = meta["architecture"]
        network = PairEnsemble(members=arch["members"], hidden=arch["hidden"], layers=arch["layers"],
                               extra=arch["extra"])
        network.load_state_dict(blob["state"])
        return cls(network, meta, robot_config, device=device, source=str(path))

    @classmethod
    def default(cls, robot_config: RobotConfig | None = None, *,
                device: torch.device | str | None = None) -> "LearnedTransitionModel":
        """The weights the package ships for ``robot_config`` (default ``RobotConfig()``);
        ``ValueError`` if it ships none for that robot digest (naming the ones it has)."""
        config = robot_config if robot_config is not None else RobotConfig()
        path = default_weights_path(config)
        if not path.exists():
            shipped = sorted(p.stem.removeprefix("learned-") for p in WEIGHTS_DIR.glob("learned-*.pt"))
            raise ValueError(
                f"no shipped learned transition weights for robot digest {config.digest()!r} (shipped: "
                f"{', '.join(shipped) or 'none'}); measure pairs for this robot (e.g. a --model physics run) and "
                "train them with python recipes/train_transition_model.py --cache-dir DIR --save PATH")
        return cls.load(path, config, device=device)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the weights (float32) and the metadata to ``path`` as one file; returns the path."""
        from ..util.atomic_write import atomic_write_bytes
        import io

        path = Path(path)
        state = {k: v.detach().to("cpu", torch.float32).contiguous() for k, v in self.network.state_dict().items()}
        buffer = io.BytesIO()
        torch.save({"format": FILE_FORMAT, "metadata": json.dumps(self.metadata, sort_keys=True), "state": state},
                   buffer)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, buffer.getvalue())
        return path

    # ------------------------------------------------------------ the protocol
    def __call__(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        """Transitions for pairs ``src[i] -> dst[i]`` (int gene tensors ``[..., 12]`` of one shape): a
        TensorDict of batch size ``src.shape[:-1]`` on ``src``'s device (``delta`` float32 ``[..., 3]``,
        ``stuck``, ``fallen``, ``belly_contact`` bool)."""
        src, dst = self._pairs(src, dst)
        return self._predict(src, dst)

    def table(self, population: torch.Tensor) -> TensorDict:
        """All pairs of a population ``[..., n, 12]``: TensorDict ``[..., n, n]``, entry ``[..., i, j]``
        the step from individual ``i`` to individual ``j``."""
        self._check_open()
        genes = validate_genes(population, what="population")
        if genes.ndim < 2:
            raise ValueError(f"population must have shape [..., n, {NUM_LEGS}], got shape {tuple(genes.shape)}")
        n = genes.shape[-2]
        src = genes.unsqueeze(-2).expand(*genes.shape[:-1], n, NUM_LEGS)
        dst = genes.unsqueeze(-3).expand(*genes.shape[:-2], n, n, NUM_LEGS)
        return self._predict(src, dst)

    def uncertainty(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        """How much the members disagree on steps ``src[i] -> dst[i]``: a TensorDict of batch size
        ``src.shape[:-1]`` with ``delta_std`` float32 ``[..., 3]`` (m, m, rad: the members' standard
        deviation of the motion), ``belly_std`` and ``fallen_std`` (of the flag probabilities), and
        ``score``: the motion spread in units of the training targets' spread, summed, plus the flag
        spreads (one number to rank pairs by, e.g. for choosing what to measure)."""
        src, dst = self._pairs(src, dst)
        batch = tuple(src.shape[:-1])
        motion, probs = self._members(src.reshape(-1, NUM_LEGS), dst.reshape(-1, NUM_LEGS))
        delta_std = motion.std(0, unbiased=False) if motion.shape[0] > 1 else torch.zeros_like(motion[0])
        prob_std = probs.std(0, unbiased=False) if probs.shape[0] > 1 else torch.zeros_like(probs[0])
        score = (delta_std / self._std).sum(-1) + prob_std.sum(-1)
        return TensorDict({"delta_std": delta_std.reshape(batch + (3,)), "belly_std": prob_std[:, 0].reshape(batch),
                           "fallen_std": prob_std[:, 1].reshape(batch), "score": score.reshape(batch)},
                          batch_size=batch).to(src.device)

    def prefetch(self, src: torch.Tensor, dst: torch.Tensor) -> int:
        """Nothing to measure: checks the inputs and returns 0 (the pairs measured)."""
        self._pairs(src, dst)
        return 0

    def stats(self) -> dict:
        meta = self.metadata
        return {
            "kind": self.kind, "digest": self.digest, "robot_digest": meta["robot_digest"],
            "hits": self.hits, "misses": self.misses, "hit_rate": self.hit_rate, "measure_seconds": 0.0,
            "compute_seconds": self.compute_seconds,
            "computed_pairs_per_s": self.hits / self.compute_seconds if self.compute_seconds > 0 else 0.0,
            "weights": self.source, "pairs": meta.get("pairs"), "pairs_sha256": meta.get("pairs_sha256"),
            "features": self.features, "feature_version": meta["feature_version"], "symmetrize": self.symmetrize,
            "architecture": meta.get("architecture"), "training": meta.get("training"),
        }

    def close(self) -> None:
        """Mark the model closed (later queries raise). Idempotent."""
        self._closed = True

    def __enter__(self) -> "LearnedTransitionModel":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        arch = self.metadata.get("architecture", {})
        return (f"LearnedTransitionModel(digest={self.digest}, robot_digest={self.metadata['robot_digest']}, "
                f"pairs={self.metadata.get('pairs')}, features={self.features!r}, members={arch.get('members')}, "
                f"hidden={arch.get('hidden')}, layers={arch.get('layers')})")

    # ------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("LearnedTransitionModel is closed")

    def _pairs(self, src, dst) -> tuple[torch.Tensor, torch.Tensor]:
        self._check_open()
        src = validate_genes(src, what="src")
        dst = validate_genes(dst, what="dst")
        if src.shape != dst.shape:
            raise ValueError(
                f"src and dst must have the same shape [N, {NUM_LEGS}], got {tuple(src.shape)} and {tuple(dst.shape)}")
        return src, dst

    def _weights_digest(self) -> str:
        facts = {k: v for k, v in self.metadata.items() if k not in _NOT_DIGESTED}
        h = hashlib.sha256(json.dumps({"model": self.kind, **facts}, sort_keys=True).encode())
        for name, value in sorted(self.network.state_dict().items()):
            h.update(name.encode())
            h.update(value.detach().to("cpu", torch.float32).contiguous().numpy().tobytes())
        return h.hexdigest()[:16]

    def _one_side(self, src: torch.Tensor, dst: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every member's motion ``[members, N, 3]`` (m, m, rad) and flag probabilities ``[members, N, 2]``
        (belly, fallen) for flat pairs ``[N, 12]`` on the model's device, without the mirror average."""
        extra, base = None, None
        if self._quasi_static is not None:
            qs = self._quasi_static(src, dst)
            base = qs["delta"].to(self.device)
            extra = torch.cat(((base - self._mean) / self._std,
                               qs["belly_contact"].to(self.device, torch.float32).unsqueeze(-1)), dim=-1)
        out = self.network(pair_codes(src, dst), extra)
        centre = self._mean if base is None else base  # the residual on the quasi-static motion
        return out[..., :3] * self._std + centre, torch.sigmoid(out[..., 3:])

    def _members(self, src: torch.Tensor, dst: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`_one_side`, averaged with the mirror image when ``symmetrize``; in chunks."""
        motions, probs = [], []
        src, dst = src.to(self.device), dst.to(self.device)
        with torch.no_grad():
            for lo in range(0, max(src.shape[0], 1), _CHUNK_PAIRS):
                s, d = src[lo: lo + _CHUNK_PAIRS], dst[lo: lo + _CHUNK_PAIRS]
                motion, prob = self._one_side(s, d)
                if self.symmetrize:
                    ms, md = mirror_pairs(s, d)
                    m_motion, m_prob = self._one_side(ms, md)
                    motion = 0.5 * (motion + mirror_motion(m_motion))
                    prob = 0.5 * (prob + m_prob)
                motions.append(motion)
                probs.append(prob)
        return torch.cat(motions, dim=1), torch.cat(probs, dim=1)

    def _predict(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        t0 = time.perf_counter()
        out_device = src.device
        batch = tuple(src.shape[:-1])
        motion, probs = self._members(src.reshape(-1, NUM_LEGS), dst.reshape(-1, NUM_LEGS))
        delta = motion.mean(0).reshape(batch + (3,))
        p = probs.mean(0)
        belly = (p[:, 0] > 0.5).reshape(batch)
        fallen = (p[:, 1] > 0.5).reshape(batch)
        out = TensorDict({"delta": delta.to(torch.float32), "stuck": is_stuck(belly, fallen), "fallen": fallen,
                          "belly_contact": belly}, batch_size=batch).to(out_device)
        self.compute_seconds += time.perf_counter() - t0
        self.hits += int(np.prod(batch, dtype=np.int64))
        return out
