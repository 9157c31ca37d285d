"""What every posture-transition model provides: :class:`TransitionModel`.

:class:`~envs.transitions.measured_model.PostureTransitionModel` (measured in PyBullet, cached),
:class:`~envs.transitions.quasi_static.QuasiStaticModel` (computed from the robot's geometry) and
:class:`~envs.transitions.learned.LearnedTransitionModel` (fitted to measured pairs) satisfy it; the
two computed ones share :class:`ComputedModel`'s answers for the measuring half, so :class:`envs.PostureModelEnv`, QDSEGA and the fidelity tools take either
(``tests/test_transition_protocol.py`` checks both).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import torch
    from tensordict import TensorDict

    from ..robot import RobotConfig


@runtime_checkable
class TransitionModel(Protocol):
    """A model of one posture step ``src -> dst``: the body-frame motion and the stuck, fallen and
    belly-contact flags, pair by pair or for all pairs of a population."""

    kind: str
    """The model's name in :data:`envs.transitions.models.TRANSITION_MODELS` (``"physics"``,
    ``"quasi-static"``), recorded with every result."""
    config: RobotConfig
    """The robot the transitions are of (its ``head_offset`` places the task's head)."""
    digest: str
    """A hash of the robot and the model's parameters: names the model in results and caches."""
    hits: int
    """Transitions answered without measuring (from the cache, or computed)."""
    misses: int
    """Transitions measured in physics (always 0 for a computed model)."""
    measure_seconds: float
    """Wall time spent measuring in physics (s)."""

    @property
    def hit_rate(self) -> float:
        """``hits / (hits + misses)`` (0.0 before any query)."""
        ...

    def __call__(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        """Transitions for pairs ``src[i] -> dst[i]`` (int gene tensors ``[..., 12]`` of one shape):
        a TensorDict of batch size ``src.shape[:-1]`` on ``src``'s device with ``delta`` float32
        ``[..., 3]`` (dx, dy [m], dyaw [rad], body frame) and ``stuck``, ``fallen``,
        ``belly_contact`` bool."""
        ...

    def table(self, population: torch.Tensor) -> TensorDict:
        """All pairs of a population ``[..., n, 12]``: the same entries, batch size ``[..., n, n]``,
        entry ``[..., i, j]`` the step from individual ``i`` to individual ``j``."""
        ...

    def prefetch(self, src: torch.Tensor, dst: torch.Tensor) -> int:
        """Make the pairs ``src[i] -> dst[i]`` ready (measure what is missing); the number measured."""
        ...

    def flush(self) -> int:
        """Write what is not on disk yet (where the model caches there); the number written."""
        ...

    def reload(self) -> int:
        """Read what other processes wrote to the disk cache since the last read; the number read."""
        ...

    def start(self) -> None:
        """Start what measuring needs (a robot, worker processes) now rather than on first use."""
        ...

    def stats(self) -> dict:
        """JSON-able counters and settings of the model (what a result's ``"transitions"`` records)."""
        ...

    def close(self) -> None:
        """Release the model's resources; later queries raise. Idempotent."""
        ...

    def __enter__(self) -> "TransitionModel":
        ...

    def __exit__(self, *exc) -> None:
        ...


class ComputedModel:
    """What a model that computes its transitions (and never measures) answers for the measuring half
    of :class:`TransitionModel`: nothing to prefetch to disk, flush, reload or start, no measuring
    time, and every query a hit. The quasi-static and the learned models share it; a subclass keeps
    ``hits`` / ``misses`` and defines ``_check_open``."""

    hits: int
    misses: int

    def flush(self) -> int:
        """Nothing is cached on disk: returns 0 (the pairs written)."""
        return 0

    def reload(self) -> int:
        """Nothing is cached on disk: returns 0 (the pairs read)."""
        return 0

    def start(self) -> None:
        """Nothing to start (no robot, no worker pool)."""
        self._check_open()

    @property
    def hit_rate(self) -> float:
        """``hits / (hits + misses)``: 1.0 once anything was computed (nothing is ever measured)."""
        total = self.hits + self.misses
        return self.hits / total if total else 0.0

    @property
    def measure_seconds(self) -> float:
        """Wall time spent measuring in physics: always 0.0 (see ``compute_seconds``)."""
        return 0.0

    def _check_open(self) -> None:  # pragma: no cover - every subclass defines it
        raise NotImplementedError


def best_table_seconds(model, populations, *, repeats: int) -> float:
    """The best wall time (s) of ``repeats`` timed ``model.table(populations)`` calls, after one untimed
    warm-up call on the first population (first-call allocations, lazy imports): the table speed that
    ``recipes/benchmark.py --only models`` reports and a learned run's cost estimate uses."""
    import time

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    model.table(populations[:1])
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.table(populations)
        best = min(best, time.perf_counter() - t0)
    return best


__all__ = ["TransitionModel", "ComputedModel", "best_table_seconds"]
