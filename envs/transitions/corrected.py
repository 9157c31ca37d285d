"""A transition model corrected by what physics did in context: the in-context correction [ours].

A transition model gives each (source, destination) pair one motion, measured from a canonical settle
in the source posture (the measured model) or computed statically (the quasi-static one). A robot
that walks arrives at a posture with what its previous steps left behind (feet that slipped, a body
still moving), so the same pair does something else in the middle of a gait. A controller learned on
the model is exact only where the two agree.

:class:`CorrectedModel` wraps a base model and replaces, for the pairs it has *observed*, the base
motion by the mean of what full physics did when a controller took that step in an episode::

    model(src, dst) = (1 - w) * base(src, dst) + w * mean(observed in context)   observed pairs
                    = base(src, dst)                                               other pairs

with ``w = weight`` (1: replace). The stuck / fallen flags of an observed pair are those of the
majority of its observations (ties: stuck). Observations are kept per *experiment* (one table of
observations each, by ``experiment`` index), so independent experiments stay independent:
``table(population [B, n, 12])`` corrects row ``b`` with experiment ``b``'s observations, and
:meth:`CorrectedModel.for_experiment` is the model one experiment's controller sees (for the model
env).

An experiment may also have a base of its own (:meth:`CorrectedModel.set_base`): the in-context
correction's refit (``refit_epochs``, :mod:`qdsega_torch.evaluation.correction`) fits the learned model
further to one experiment's observed steps (:meth:`Observations.steps`), so that what physics did on
the pairs it took also moves the pairs next to them, which the GA's population is full of::

    model_b(src, dst) = observed mean            observed pairs of experiment b (weight 1)
                      = base_b(src, dst)         other pairs (base_b: experiment b's own base, or the shared one)

It satisfies what the users of a transition model need (``__call__``, ``table``, ``config``, ``kind``,
``hits`` / ``misses``; anything else is the base model's), and its ``kind`` says it is corrected:
``"<base kind>+corrected"``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict

from ..posture import NUM_LEGS, NUM_POSTURES, posture_index, validate_genes

__all__ = ["CorrectedModel", "Observations"]


class Observations:
    """In-context observations of pairs for one experiment: per pair key ``src_id * 4**12 + dst_id``
    the sum of the body-frame motions (float64 ``[3]``), the count, and the stuck / fallen counts."""

    def __init__(self):
        self._sum: dict[int, np.ndarray] = {}
        self._count: dict[int, int] = {}
        self._stuck: dict[int, int] = {}
        self._fallen: dict[int, int] = {}
        self._steps: list[tuple[torch.Tensor, ...]] = []  # every step as added, in order (for a refit)

    def __len__(self) -> int:
        return len(self._count)

    def add(self, src: torch.Tensor, dst: torch.Tensor, delta: torch.Tensor, stuck: torch.Tensor,
            fallen: torch.Tensor) -> None:
        """Record steps ``src[i] -> dst[i]`` (``[N, 12]``) that moved the body by ``delta[i]`` (``[N, 3]``,
        body frame of the source pose) and ended stuck / fallen (``[N]`` bool)."""
        src = validate_genes(src, what="src").reshape(-1, NUM_LEGS)
        dst = validate_genes(dst, what="dst").reshape(-1, NUM_LEGS)
        delta = torch.as_tensor(delta, dtype=torch.float64).reshape(-1, 3)
        stuck = torch.as_tensor(stuck, dtype=torch.bool).reshape(-1)
        fallen = torch.as_tensor(fallen, dtype=torch.bool).reshape(-1)
        if not (src.shape[0] == dst.shape[0] == delta.shape[0] == stuck.shape[0] == fallen.shape[0]):
            raise ValueError(f"src, dst, delta, stuck and fallen must describe the same steps, got "
                             f"{src.shape[0]}, {dst.shape[0]}, {delta.shape[0]}, {stuck.shape[0]}, {fallen.shape[0]}")
        if not bool(torch.isfinite(delta).all()):
            raise ValueError("delta must be finite")
        self._steps.append((src.clone(), dst.clone(), delta.clone(), stuck.clone(), fallen.clone()))
        keys = (posture_index(src) * NUM_POSTURES + posture_index(dst)).tolist()
        for key, d, s, f in zip(keys, delta.numpy(), stuck.tolist(), fallen.tolist()):
            self._sum[key] = self._sum.get(key, 0.0) + d
            self._count[key] = self._count.get(key, 0) + 1
            self._stuck[key] = self._stuck.get(key, 0) + int(s)
            self._fallen[key] = self._fallen.get(key, 0) + int(f)

    def keys(self) -> np.ndarray:
        return np.fromiter(self._count, dtype=np.int64, count=len(self._count))

    @property
    def step_count(self) -> int:
        """Steps added in all (a pair taken twice counts twice)."""
        return sum(int(part[0].shape[0]) for part in self._steps)

    def steps(self) -> dict[str, torch.Tensor]:
        """Every step added, in order, each visit of a pair once: ``src``, ``dst`` ``[N, 12]`` int64,
        ``delta`` ``[N, 3]`` float64, ``stuck``, ``fallen`` ``[N]`` bool (what a refit learns from: a pair
        the controller took 25 times weighs 25 times)."""
        if not self._steps:
            return {"src": torch.zeros(0, NUM_LEGS, dtype=torch.int64), "dst": torch.zeros(0, NUM_LEGS, dtype=torch.int64),
                    "delta": torch.zeros(0, 3, dtype=torch.float64), "stuck": torch.zeros(0, dtype=torch.bool),
                    "fallen": torch.zeros(0, dtype=torch.bool)}
        names = ("src", "dst", "delta", "stuck", "fallen")
        return {name: torch.cat([part[i] for part in self._steps]) for i, name in enumerate(names)}

    def mean(self, key: int) -> tuple[np.ndarray, bool, bool]:
        """(mean motion, stuck by majority, fallen by majority) of an observed pair."""
        n = self._count[key]
        return self._sum[key] / n, 2 * self._stuck[key] >= n, 2 * self._fallen[key] > n

    def apply(self, keys: np.ndarray, out: dict[str, torch.Tensor], weight: float) -> int:
        """Correct ``out`` in place: the base model's flat tensors for pairs ``keys`` ``[N]`` (``"delta"``
        ``[N, 3]``, ``"stuck"``, ``"fallen"``, ``"belly_contact"`` ``[N]``); returns how many entries
        were corrected."""
        if not self._count:
            return 0
        rows = np.nonzero(np.isin(keys, self.keys()))[0]
        for row in rows.tolist():
            d, stuck, fallen = self.mean(int(keys[row]))
            base = out["delta"][row].to(torch.float64)
            out["delta"][row] = ((1.0 - weight) * base + weight * torch.from_numpy(d)).to(out["delta"].dtype)
            out["stuck"][row] = stuck
            out["fallen"][row] = fallen
            out["belly_contact"][row] = stuck and not fallen
        return len(rows)


def _keys(src: torch.Tensor, dst: torch.Tensor) -> np.ndarray:
    return (posture_index(src.cpu()) * NUM_POSTURES + posture_index(dst.cpu())).reshape(-1).numpy()


_FIELDS = ("delta", "stuck", "fallen", "belly_contact")


def _corrected(out: TensorDict, parts: Sequence[tuple[Observations, np.ndarray]], weight: float) -> tuple[TensorDict, int]:
    """A copy of the base model's ``out`` with consecutive blocks of its flattened entries corrected:
    ``parts`` = ``(observations, keys of the block)`` in order. Returns (copy, entries corrected)."""
    batch = out.batch_size
    flat = {k: out[k].reshape(-1, *out[k].shape[len(batch):]).clone() for k in _FIELDS}
    done, start = 0, 0
    for obs, keys in parts:
        end = start + len(keys)
        done += obs.apply(keys, {k: v[start:end] for k, v in flat.items()}, weight)
        start = end
    fields = {k: v.reshape(tuple(batch) + tuple(v.shape[1:])) for k, v in flat.items()}
    return TensorDict(fields, batch_size=batch, device=out.device), done


class CorrectedModel:
    """``base`` corrected by in-context observations, one :class:`Observations` per experiment.

    Args:
        base: the transition model to correct (``PostureTransitionModel`` or ``QuasiStaticModel``).
        experiments: how many experiments keep observations (the leading dim ``B`` of ``table``).
        weight: ``w`` of the module docstring, in (0, 1] (1: an observed pair's motion is what physics did).
    """

    def __init__(self, base, *, experiments: int, weight: float = 1.0, _only: int | None = None,
                 _observations: Sequence[Observations] | None = None, _bases: dict | None = None):
        if isinstance(experiments, bool) or not isinstance(experiments, int) or experiments < 1:
            raise ValueError(f"experiments must be an int >= 1, got {experiments!r}")
        if not 0.0 < float(weight) <= 1.0:
            raise ValueError(f"weight must be in (0, 1] (1: replace a pair's motion by the observed one), got {weight}")
        self.base = base
        self.weight = float(weight)
        self.observations = list(_observations) if _observations is not None else [
            Observations() for _ in range(experiments)]
        self._only = _only
        self.bases = _bases if _bases is not None else {}
        """Experiment index -> that experiment's own base (:meth:`set_base`); the others use :attr:`base`."""
        self.corrected_entries = 0

    # ---------------------------------------------------------------- what a model provides
    @property
    def kind(self) -> str:
        return f"{getattr(self.base, 'kind', 'model')}+corrected"

    @property
    def config(self):
        return self.base.config

    @property
    def hits(self) -> int:
        return self.base.hits + sum(m.hits for m in self.bases.values())

    @property
    def misses(self) -> int:
        return self.base.misses + sum(m.misses for m in self.bases.values())

    def __getattr__(self, name):  # prefetch, flush, stats, digest, ...: the base model's
        if name in ("base", "bases", "observations", "weight", "_only", "corrected_entries"):
            raise AttributeError(name)
        return getattr(self.base, name)

    def set_base(self, b: int, model) -> None:
        """Experiment ``b``'s pairs come from ``model`` from now on (its observed pairs stay corrected):
        a model of the same robot as :attr:`base` (``ValueError`` otherwise)."""
        self._check_experiment(b)
        if model.config != self.base.config:
            raise ValueError(f"experiment {b}'s base must model the robot the shared base models")
        self.bases[b] = model

    def base_of(self, b: int):
        """The model experiment ``b``'s unobserved pairs come from: its own (:meth:`set_base`) or :attr:`base`."""
        self._check_experiment(b)
        return self.bases.get(b, self.base)

    def _check_experiment(self, b: int) -> None:
        if isinstance(b, bool) or not isinstance(b, int) or not 0 <= b < len(self.observations):
            raise ValueError(f"experiment must be an int in 0..{len(self.observations) - 1}, got {b!r}")

    def __call__(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        """The base model's transitions for ``src[i] -> dst[i]``, corrected by the observations of the
        experiment of :meth:`for_experiment` (a model for all experiments has no one to apply here:
        use ``table`` or ``for_experiment``)."""
        if self._only is None:
            return self.base(src, dst)
        out = self.base_of(self._only)(src, dst)
        out, done = _corrected(out, [(self.observations[self._only], _keys(src, dst))], self.weight)
        self.corrected_entries += done
        return out

    def table(self, population: torch.Tensor) -> TensorDict:
        """All pairs of ``population`` ``[B, n, 12]`` (row b corrected by experiment b's observations), or
        ``[n, 12]`` for the model of :meth:`for_experiment`."""
        genes = validate_genes(population, what="population")
        if self._only is not None:
            out = self.base_of(self._only).table(genes)
        elif self.bases and genes.ndim == 3 and genes.shape[0] == len(self.observations):
            # experiments with a base of their own: a table per experiment (the others keep the shared base's)
            rows = [self.base_of(b).table(genes[b]) for b in range(genes.shape[0])]
            out = TensorDict({k: torch.stack([row[k] for row in rows]) for k in _FIELDS},
                             batch_size=(genes.shape[0], *rows[0].batch_size), device=rows[0].device)
        else:
            out = self.base.table(genes)
        n = genes.shape[-2]
        src = genes.unsqueeze(-2).expand(*genes.shape[:-1], n, NUM_LEGS)
        dst = genes.unsqueeze(-3).expand(*genes.shape[:-2], n, n, NUM_LEGS)
        if self._only is not None:
            parts = [(self.observations[self._only], _keys(src, dst))]
        else:
            if genes.ndim != 3 or genes.shape[0] != len(self.observations):
                raise ValueError(f"population must have shape [B = {len(self.observations)} experiments, n, "
                                 f"{NUM_LEGS}], got {tuple(genes.shape)}")
            parts = [(obs, _keys(src[b], dst[b])) for b, obs in enumerate(self.observations)]
        out, done = _corrected(out, parts, self.weight)
        self.corrected_entries += done
        return out

    def for_experiment(self, b: int) -> "CorrectedModel":
        """The model experiment ``b``'s controller sees: the base corrected by ``b``'s observations only
        (it shares them: observations added later show through)."""
        self._check_experiment(b)
        return CorrectedModel(self.base, experiments=len(self.observations), weight=self.weight, _only=b,
                              _observations=self.observations, _bases=self.bases)

    def __repr__(self) -> str:
        sizes = [len(o) for o in self.observations]
        return f"CorrectedModel({self.base!r}, weight={self.weight}, observed_pairs={sizes})"
