"""A transition model that answers the pairs measured in physics with their measurements: :class:`MeasuredOverlay`.

A learned model is a fit; on the few pairs a controller walks, the fit can be wrong where physics has
been asked already. The overlay puts those answers first::

    overlay(src, dst) = measured(src, dst)   for the pairs of ``pairs`` (a lookup by store key)
                      = base(src, dst)       for every other pair

so a run whose active measurement measures the pairs its controllers visit (``--active-exact``,
:mod:`qdsega_torch.active_measurement`) learns, on those pairs, what a settled physics step does
(the physics-measured model's answer), whatever the fit says. Flags of a measured pair are its
measured ones (``stuck`` from belly and fallen, :func:`envs.task.is_stuck`, as every model defines it).

It satisfies what the users of a transition model need (``__call__``, ``table``, ``config``, ``hits`` /
``misses``, ``stats``; anything else is the base model's); ``kind`` stays the base's (the fast model it
is), and ``digest`` names the base and the measured pairs.
"""

from __future__ import annotations

import hashlib

import numpy as np
import torch
from tensordict import TensorDict

from ..posture import NUM_LEGS, NUM_POSTURES, posture_index, validate_genes
from ..task import is_stuck
from .learned_training import MeasuredPairs

__all__ = ["MeasuredOverlay"]


class MeasuredOverlay:
    """``base`` with the pairs of ``pairs`` (:class:`~envs.transitions.learned_training.MeasuredPairs`, each
    pair once) answered by their measurements."""

    def __init__(self, base, pairs: MeasuredPairs):
        keys = pairs.keys().numpy()
        order = np.argsort(keys, kind="stable")
        self._keys = keys[order]
        if len(self._keys) and bool((np.diff(self._keys) == 0).any()):
            raise ValueError("MeasuredOverlay: every pair once (the measured pairs repeat a pair)")
        idx = torch.as_tensor(order)
        self._delta = pairs.delta[idx].to(torch.float32)
        self._belly = pairs.belly[idx].to(torch.bool)
        self._fallen = pairs.fallen[idx].to(torch.bool)
        self.base = base
        self.pairs = len(self._keys)
        self.digest = hashlib.sha256(f"{base.digest}:{pairs.fingerprint()}".encode()).hexdigest()[:16]
        self.overlay_hits = 0
        """Pairs answered from the measurements (of all queries so far)."""

    def __getattr__(self, name):  # config, kind, hits, misses, flush, ...: the base model's
        if name in ("base", "_keys"):
            raise AttributeError(name)
        return getattr(self.base, name)

    def _patched(self, answers: TensorDict, keys: torch.Tensor, lead: int) -> TensorDict:
        """``answers`` (the base's, batch ``keys.shape``; ``lead`` batch dims) with the measured pairs among
        ``keys`` replaced by their measurements."""
        flat_keys = keys.reshape(-1).cpu().numpy()
        pos = np.searchsorted(self._keys, flat_keys).clip(0, max(len(self._keys) - 1, 0))
        found = self._keys[pos] == flat_keys if len(self._keys) else np.zeros(len(flat_keys), dtype=bool)
        if not found.any():
            return answers
        rows, at = torch.as_tensor(np.nonzero(found)[0]), torch.as_tensor(pos[found])
        self.overlay_hits += int(found.sum())
        out = {k: answers[k].reshape(-1, *answers[k].shape[lead:]).clone()
               for k in ("delta", "stuck", "fallen", "belly_contact")}
        device = out["delta"].device
        out["delta"][rows] = self._delta[at].to(device, out["delta"].dtype)
        out["belly_contact"][rows] = self._belly[at].to(device)
        out["fallen"][rows] = self._fallen[at].to(device)
        out["stuck"][rows] = is_stuck(self._belly[at], self._fallen[at]).to(device)
        batch = answers.batch_size
        return TensorDict({k: v.reshape(*batch, *v.shape[1:]) for k, v in out.items()}, batch_size=batch,
                          device=answers.device)

    def __call__(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        src = validate_genes(src, what="src")
        dst = validate_genes(dst, what="dst")
        keys = posture_index(src) * NUM_POSTURES + posture_index(dst)
        return self._patched(self.base(src, dst), keys, src.ndim - 1)

    def table(self, population: torch.Tensor) -> TensorDict:
        population = validate_genes(population, what="population")
        if population.ndim < 2 or population.shape[-1] != NUM_LEGS:
            raise ValueError(f"population must be [..., n, {NUM_LEGS}], got shape {tuple(population.shape)}")
        ids = posture_index(population)  # [..., n]
        keys = ids.unsqueeze(-1) * NUM_POSTURES + ids.unsqueeze(-2)  # [..., n, n]: entry i, j = step i -> j
        return self._patched(self.base.table(population), keys, keys.ndim)

    def stats(self) -> dict:
        return {**self.base.stats(), "overlay": {"measured_pairs": self.pairs, "overlay_hits": self.overlay_hits,
                                                 "digest": self.digest}}
