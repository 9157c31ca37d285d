"""Active measurement [ours]: which posture pairs a run on the learned model measures next, and measuring them.

A run on :class:`~envs.transitions.learned.LearnedTransitionModel` learns on a fit; where its controllers
go, the fit may be wrong (the GA finds those places). Active measurement measures, in physics,

- the pairs a controller *visits*: the steps ``(posture_t, posture_t+1)`` of its greedy path on the
  model (from the start individual), and
- a budget of *uncertain* pairs: among the population's ``n x n`` pairs not measured yet, those the
  ensemble disagrees on most (:meth:`LearnedTransitionModel.uncertainty`, ``score``),

adds them to the measured-pair store and lets the caller refit the model on them
(:func:`envs.transitions.learned_training.refit_model`). This module knows populations, paths through
them and models; it knows no GA (``qdsega_torch.active_measurement`` runs it once per generation).

- :func:`path_pairs` and :func:`select_pairs`: the pure selection. Given the populations ``[B, n, 12]``,
  the paths (individual index pairs per experiment) and the model, it returns exactly the visited pairs
  and, per experiment, the ``budget`` most uncertain pairs that are neither measured already nor
  visited, ranked by score, ties broken by the smaller store key (``src_index * 4**12 + dst_index``).
- :class:`PairSource`: measures pairs with a "truth" model and remembers what it measured ("already
  measured" means measured by this source, i.e. this run's configuration). With a
  :class:`~envs.transitions.measured_model.PostureTransitionModel` (``cache_dir`` given) that is
  physics, and the pairs go to the same on-disk cache ``.cache/transitions/<digest>/`` that
  ``--model physics`` runs read and write; in the tests a quasi-static model with another slip stands
  in for physics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from ..posture import NUM_LEGS, NUM_POSTURES, posture_from_index, posture_index, validate_genes
from .learned_training import MeasuredPairs, pairs_from_model
from .protocol import TransitionModel

__all__ = ["PairSelection", "path_pairs", "select_pairs", "PairSource"]


@dataclass(frozen=True)
class PairSelection:
    """What :func:`select_pairs` chose. Keys are store keys ``src_index * 4**12 + dst_index`` (int64)."""

    visited: list[torch.Tensor]
    """Per experiment: the distinct pairs its paths take, sorted by key."""
    uncertain: list[torch.Tensor]
    """Per experiment: its budget of most uncertain unmeasured, unvisited pairs, most uncertain first."""
    scores: list[torch.Tensor]
    """Per experiment: the uncertainty scores of ``uncertain``, in the same order."""

    @property
    def keys(self) -> torch.Tensor:
        """Every chosen pair once (visited and uncertain, all experiments), sorted by key."""
        parts = [*self.visited, *self.uncertain]
        return torch.unique(torch.cat(parts)) if parts else torch.empty(0, dtype=torch.int64)

    def pairs(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(src, dst)`` ``[M, 12]`` int64 genes of :attr:`keys`."""
        keys = self.keys
        return posture_from_index(keys // NUM_POSTURES), posture_from_index(keys % NUM_POSTURES)

    def counts(self) -> dict:
        return {"visited": int(sum(v.numel() for v in self.visited)),
                "uncertain": int(sum(u.numel() for u in self.uncertain)), "distinct": int(self.keys.numel())}


def _keys(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    return posture_index(src.cpu()) * NUM_POSTURES + posture_index(dst.cpu())


def _check_population(population: torch.Tensor) -> torch.Tensor:
    genes = validate_genes(population, what="population")
    if genes.ndim != 3 or genes.shape[-1] != NUM_LEGS:
        raise ValueError(f"population must have shape [B, n, {NUM_LEGS}], got {tuple(genes.shape)}")
    return genes.cpu().to(torch.int64)


def path_pairs(population: torch.Tensor, paths: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """Per experiment ``b``: the distinct store keys (sorted) of the steps ``paths[b][t, 0] -> paths[b][t, 1]``,
    indices into ``population[b]`` (``[B, n, 12]``); ``paths[b]`` is ``[T_b, 2]`` int (``T_b`` may be 0)."""
    genes = _check_population(population)
    if len(paths) != genes.shape[0]:
        raise ValueError(f"one path per experiment: population has {genes.shape[0]}, got {len(paths)} paths")
    n = genes.shape[1]
    out = []
    for b, path in enumerate(paths):
        path = torch.as_tensor(path, dtype=torch.int64).cpu().reshape(-1, 2)
        if path.numel() and (int(path.min()) < 0 or int(path.max()) >= n):
            raise ValueError(f"path {b} has individual indices outside 0..{n - 1}")
        out.append(torch.unique(_keys(genes[b][path[:, 0]], genes[b][path[:, 1]])))
    return out


def select_pairs(population: torch.Tensor, paths: Sequence[torch.Tensor], model, *, budget: int,
                 known: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None) -> PairSelection:
    """The pairs to measure: every pair the ``paths`` visit (:func:`path_pairs`), and per experiment the
    ``budget`` pairs of its population's ``n x n`` table (distinct pairs) with the highest
    ``model.uncertainty(src, dst)["score"]`` that ``known(src, dst)`` (bool, default: none known) does
    not mark as measured and its paths do not visit; ties go to the smaller store key. Fewer when fewer
    are left. ``budget = 0``: the visited pairs only (no uncertainty is computed)."""
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 0:
        raise ValueError(f"budget must be an int >= 0, got {budget!r}")
    genes = _check_population(population)
    visited = path_pairs(genes, paths)
    uncertain, scores = [], []
    n = genes.shape[1]
    for b in range(genes.shape[0]):
        if budget == 0:
            uncertain.append(torch.empty(0, dtype=torch.int64))
            scores.append(torch.empty(0, dtype=torch.float32))
            continue
        src = genes[b].unsqueeze(1).expand(n, n, NUM_LEGS).reshape(-1, NUM_LEGS)
        dst = genes[b].unsqueeze(0).expand(n, n, NUM_LEGS).reshape(-1, NUM_LEGS)
        keys = torch.unique(_keys(src, dst))  # distinct pairs, ascending key
        src, dst = posture_from_index(keys // NUM_POSTURES), posture_from_index(keys % NUM_POSTURES)
        keep = ~torch.isin(keys, visited[b])
        if known is not None:
            keep &= ~torch.as_tensor(known(src, dst), dtype=torch.bool).reshape(-1).cpu()
        keys, src, dst = keys[keep], src[keep], dst[keep]
        score = model.uncertainty(src, dst)["score"].reshape(-1).cpu() if keys.numel() else \
            torch.empty(0, dtype=torch.float32)
        order = torch.sort(score, descending=True, stable=True).indices[:budget]  # keys ascending: ties by key
        uncertain.append(keys[order])
        scores.append(score[order])
    return PairSelection(visited=visited, uncertain=uncertain, scores=scores)


class PairSource:
    """Pairs measured by ``truth`` (any :class:`TransitionModel`), with what this source has measured.

    :meth:`known` marks the pairs this source measured already (not whatever else ``truth``'s cache
    holds: so a run's choice of pairs does not depend on what other runs left in a shared cache; a pair
    the cache holds costs nothing to "measure" again). :meth:`measure` asks ``truth`` for the pairs (a
    :class:`~envs.transitions.measured_model.PostureTransitionModel` measures the ones its store lacks,
    adds them and writes them to its ``cache_dir``) and returns them as :class:`MeasuredPairs`.

    Counts: ``pairs_measured``, the pairs ``truth`` had to measure (for a model with ``is_cached``: not in
    its cache before; else: not measured by this source before), the physics cost; ``pairs_asked``,
    every pair asked for."""

    def __init__(self, truth: TransitionModel):
        self.truth = truth
        self._mine: set[int] = set()
        self.pairs_measured = 0
        self.pairs_asked = 0

    def __len__(self) -> int:
        return len(self._mine)

    def known(self, src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
        """``bool [...]``: whether this source measured each step ``src[i] -> dst[i]`` already."""
        keys = _keys(src.reshape(-1, NUM_LEGS), dst.reshape(-1, NUM_LEGS))
        mine = self._mine
        return torch.tensor([k in mine for k in keys.tolist()], dtype=torch.bool).reshape(src.shape[:-1])

    def measure(self, src: torch.Tensor, dst: torch.Tensor) -> MeasuredPairs:
        """The steps ``src[i] -> dst[i]`` (``[N, 12]``) as ``truth`` measures them."""
        src, dst = src.reshape(-1, NUM_LEGS), dst.reshape(-1, NUM_LEGS)
        if src.shape[0] == 0:
            return pairs_from_model(self.truth, src, dst)
        cached = getattr(self.truth, "is_cached", None)
        missing = ~(cached(src, dst) if cached is not None else self.known(src, dst))
        new = int(torch.unique(_keys(src[missing], dst[missing])).numel())
        pairs = pairs_from_model(self.truth, src, dst)
        self._mine.update(pairs.keys().tolist())
        self.pairs_measured += new
        self.pairs_asked += src.shape[0]
        return pairs

    def keys(self) -> torch.Tensor:
        """The store keys of every pair this source measured, sorted."""
        return torch.tensor(sorted(self._mine), dtype=torch.int64)

    def state_dict(self) -> dict:
        return {"keys": self.keys(), "pairs_measured": self.pairs_measured, "pairs_asked": self.pairs_asked}

    def load_state_dict(self, state: dict) -> None:
        self._mine = set(torch.as_tensor(state["keys"], dtype=torch.int64).tolist())
        self.pairs_measured = int(state["pairs_measured"])
        self.pairs_asked = int(state["pairs_asked"])
