"""The canonical gaits: an alternating two-group walk and its turning variants.

Group A = legs whose ``(k + side)`` is even (side 0 left, 1 right), group B the others.
The forward cycle (4 postures, repeated)::

    (A down-front, B up-back) -> (A down-back, B up-front)
      -> (A up-back, B down-front) -> (A up-front, B down-back) -> ...

Inverting the swing bit on the left legs makes the left side step backwards while the
right side steps forwards: the robot turns left (counter-clockwise). Inverting it on the
right legs turns it right. These gaits are also the physics and fidelity test fixtures.

Wave gaits (:func:`wave_cycle`) are the family the fastest gait was searched in
(:mod:`envs.searches.gait_search`, ``recipes/gait_search.py``): ``k`` postures, each leg running the same
``k``-step cycle of genes with its own phase. :func:`fastest_cycle` is the fastest one found.
"""

from __future__ import annotations

import torch

from collections.abc import Callable, Sequence

from .posture import DOWN_BACK, DOWN_FRONT, NUM_GENE_VALUES, NUM_LEGS, UP_BACK, UP_FRONT, leg_row, leg_side

_GROUP_A = torch.tensor([(leg // 2 + leg % 2) % 2 == 0 for leg in range(NUM_LEGS)])
_LEFT = torch.tensor([leg % 2 == 0 for leg in range(NUM_LEGS)])

# (gene of group A, gene of group B) for the 4 phases of the forward cycle
_PHASES = ((DOWN_FRONT, UP_BACK), (DOWN_BACK, UP_FRONT), (UP_BACK, DOWN_FRONT), (UP_FRONT, DOWN_BACK))


def group_a_mask() -> torch.Tensor:
    """Bool ``[12]``: True for the legs of group A."""
    return _GROUP_A.clone()


def forward_cycle() -> torch.Tensor:
    """The 4 postures of the forward gait, ``[4, 12]`` int64."""
    return torch.stack([torch.where(_GROUP_A, a, b) for a, b in _PHASES]).to(torch.int64)


def _invert_swing(cycle: torch.Tensor, legs: torch.Tensor) -> torch.Tensor:
    return torch.where(legs, cycle ^ 1, cycle)


def turn_left_cycle() -> torch.Tensor:
    """Forward cycle with the swing bit inverted on the left legs: turns counter-clockwise."""
    return _invert_swing(forward_cycle(), _LEFT)


def turn_right_cycle() -> torch.Tensor:
    """Forward cycle with the swing bit inverted on the right legs: turns clockwise."""
    return _invert_swing(forward_cycle(), ~_LEFT)


PhaseMap = tuple[int, int, int] | Callable[[int, int], int]
"""A leg-to-phase map: ``(a, b, c)`` for ``phase = (a * row + b * side + c) mod k``, or a function
``(row, side) -> int`` (taken mod ``k``)."""


def wave_cycle(*, phases: int, phase_map: PhaseMap, leg_cycle: Sequence[int]) -> torch.Tensor:
    """A wave gait: ``[k, 12]`` int64 postures, ``k = phases``.

    Every leg runs the same ``k``-step cycle of genes, ``leg_cycle``, shifted by its phase::

        gene of leg l in posture t = leg_cycle[(t + phase(row(l), side(l))) mod k]

    e.g. the 3-phase wave (``phases=3, phase_map=(1, 1, 0), leg_cycle=(0, 1, 2)``): every leg goes
    down-front -> down-back -> up-front, and the legs of a phase push together, a third at a time::

        posture t:                     0       1       2
        phase 0 (legs 0, 5, 6, 11):    0 DF    1 DB    2 UF
        phase 1 (legs 1, 2, 7, 8):     1 DB    2 UF    0 DF
        phase 2 (legs 3, 4, 9, 10):    2 UF    0 DF    1 DB

    The canonical forward gait is ``phases=4, phase_map=(2, 2, 0), leg_cycle=(0, 1, 3, 2)``.
    ``c`` in ``(a, b, c)`` only rotates the cycle (starts it elsewhere).
    """
    if isinstance(phases, bool) or not isinstance(phases, int) or phases < 1:
        raise ValueError(f"phases must be an int >= 1, got {phases!r}")
    genes = torch.as_tensor(list(leg_cycle), dtype=torch.int64)
    if genes.shape != (phases,):
        raise ValueError(f"leg_cycle must have phases = {phases} genes, got {len(genes)}")
    if bool(((genes < 0) | (genes >= NUM_GENE_VALUES)).any()):
        raise ValueError(f"leg_cycle genes must be in 0..3 (0 down-front, 1 down-back, 2 up-front, 3 up-back), "
                         f"got {genes.tolist()}")
    if callable(phase_map):
        phase = [int(phase_map(leg_row(leg), leg_side(leg))) for leg in range(NUM_LEGS)]
    else:
        if len(phase_map) != 3:
            raise ValueError(f"phase_map must be (a, b, c) or a function (row, side) -> phase, got {phase_map!r}")
        a, b, c = (int(v) for v in phase_map)
        phase = [a * leg_row(leg) + b * leg_side(leg) + c for leg in range(NUM_LEGS)]
    phase = torch.tensor(phase, dtype=torch.int64)
    t = torch.arange(phases).unsqueeze(1)
    return genes[(t + phase) % phases]


_FASTEST = (  # wave_cycle(phases=4, phase_map=(3, 2, 0), leg_cycle=(1, 3, 3, 2)), rotated (canonical_cycle)
    (2, 3, 3, 1, 3, 2, 1, 3, 2, 3, 3, 1),
    (1, 3, 2, 3, 3, 1, 3, 2, 1, 3, 2, 3),
    (3, 2, 1, 3, 2, 3, 3, 1, 3, 2, 1, 3),
    (3, 1, 3, 2, 1, 3, 2, 3, 3, 1, 3, 2),
)


def fastest_cycle() -> torch.Tensor:
    """The fastest straight gait found, ``[4, 12]`` int64 postures: 1.485 m forward in 100 steps of full
    physics from all-down-front (yaw +0.8 deg, never stuck), 2.7x the canonical gait's 0.544 m and
    faster than the 3-phase wave (0.963 m) and QDSEGA's learned gaits (docs/robot.md, "The fastest gaits").

    Found by ``python recipes/gait_search.py`` (a 4-phase wave gait, rank 1 of 1,164): every leg runs
    ``down-back -> up-back -> up-back -> up-front`` with phase ``(3 row + 2 side) mod 4``::

        leg cycle:  1 DB  ->  3 UB  ->  3 UB  ->  2 UF  -> (lands swinging back) 1 DB ...

    so only 3 legs are down in any posture and every step's push is a *landing* stroke (up-front ->
    down-back in one step). The quasi-static model moves the body by its stance legs only and
    calls this gait still (0.011 m); the physics-measured transition model gives 1.432 m.
    """
    return torch.tensor(_FASTEST, dtype=torch.int64)


def wave3_cycle() -> torch.Tensor:
    """The 3-phase wave, ``[3, 12]`` int64: ``wave_cycle(phases=3, phase_map=(1, 0, 0), leg_cycle=(0, 1, 2))``,
    phase = row mod 3, so every leg goes down-front -> down-back -> up-front and a third of the legs push on
    each step. 0.963 m in 100 steps of full physics (yaw 0.0 deg): the fastest gait of the search that pushes
    with *stance* legs, so the fastest one the quasi-static model can walk (docs/robot.md, "The fastest
    gaits"); with :func:`forward_cycle` it is what the quasi-static slip is fitted on."""
    return wave_cycle(phases=3, phase_map=(1, 0, 0), leg_cycle=(0, 1, 2))


# The turning gaits found by ``envs.searches.turning_search`` (``python recipes/gait_search.py --turning``): each the
# best of its kind and direction in 100 steps of full physics from all-down-front (docs/robot.md).
_SPIN_LEFT = (
    (0, 3, 3, 2, 2, 1, 3, 2, 0, 3, 3, 2),
    (3, 2, 0, 3, 3, 2, 2, 1, 3, 2, 0, 3),
    (2, 1, 3, 2, 0, 3, 3, 2, 2, 1, 3, 2),
    (3, 2, 2, 1, 3, 2, 0, 3, 3, 2, 2, 1),
)
_SPIN_RIGHT = (
    (1, 3, 2, 3, 2, 0, 2, 3, 1, 3, 2, 3),
    (2, 3, 1, 3, 2, 3, 2, 0, 2, 3, 1, 3),
    (2, 0, 2, 3, 1, 3, 2, 3, 2, 0, 2, 3),
    (2, 3, 2, 0, 2, 3, 1, 3, 2, 3, 2, 0),
)
_ARC_LEFT = (
    (1, 3, 2, 3, 3, 1, 3, 2, 1, 3, 2, 3),
    (3, 2, 1, 3, 2, 3, 3, 1, 3, 2, 1, 3),
    (3, 1, 3, 2, 1, 3, 2, 3, 3, 1, 3, 2),
    (2, 3, 3, 1, 3, 2, 1, 3, 2, 3, 3, 1),
    (0, 3, 3, 3, 2, 1, 2, 2, 0, 3, 3, 3),
    (2, 2, 0, 3, 3, 3, 2, 1, 2, 2, 0, 3),
    (2, 1, 2, 2, 0, 3, 3, 3, 2, 1, 2, 2),
    (3, 3, 2, 1, 2, 2, 0, 3, 3, 3, 2, 1),
    (0, 3, 3, 3, 2, 1, 2, 2, 0, 3, 3, 3),
    (2, 2, 0, 3, 3, 3, 2, 1, 2, 2, 0, 3),
    (2, 1, 2, 2, 0, 3, 3, 3, 2, 1, 2, 2),
    (3, 3, 2, 1, 2, 2, 0, 3, 3, 3, 2, 1),
)
_ARC_RIGHT = (
    (1, 3, 2, 3, 3, 1, 3, 2, 1, 3, 2, 3),
    (3, 2, 1, 3, 2, 3, 3, 1, 3, 2, 1, 3),
    (3, 1, 3, 2, 1, 3, 2, 3, 3, 1, 3, 2),
    (2, 3, 3, 1, 3, 2, 1, 3, 2, 3, 3, 1),
    (1, 2, 2, 2, 3, 0, 3, 3, 1, 2, 2, 2),
    (3, 3, 1, 2, 2, 2, 3, 0, 3, 3, 1, 2),
    (3, 0, 3, 3, 1, 2, 2, 2, 3, 0, 3, 3),
    (2, 2, 3, 0, 3, 3, 1, 2, 2, 2, 3, 0),
    (1, 2, 2, 2, 3, 0, 3, 3, 1, 2, 2, 2),
    (3, 3, 1, 2, 2, 2, 3, 0, 3, 3, 1, 2),
    (3, 0, 3, 3, 1, 2, 2, 2, 3, 0, 3, 3),
    (2, 2, 3, 0, 3, 3, 1, 2, 2, 2, 3, 0),
)


def spin_left_cycle() -> torch.Tensor:
    """The fastest turn in place to the left found, ``[4, 12]`` int64: +209.8 deg in 100 steps of full
    physics, the body centre 12 mm from its start. The 4-phase wave ``phase_map=(3, 2, 0),
    leg_cycle=(1, 2, 3, 2)`` (1.475 m straight in 100 steps, :func:`fastest_cycle` 1.485 m) with the swing bit inverted
    on the left legs, so they step backwards while the right legs step forwards."""
    return torch.tensor(_SPIN_LEFT, dtype=torch.int64)


def spin_right_cycle() -> torch.Tensor:
    """The fastest turn in place to the right found, ``[4, 12]`` int64: -209.2 deg in 100 steps of full
    physics, 16 mm from its start. The wave ``phase_map=(3, 2, 0), leg_cycle=(1, 2, 2, 2)`` (1.476 m straight) with
    the swing bit inverted on the right legs."""
    return torch.tensor(_SPIN_RIGHT, dtype=torch.int64)


def arc_left_cycle() -> torch.Tensor:
    """The fastest forward arc to the left found, ``[12, 12]`` int64: one cycle of the fastest straight
    gait, then two of it with the left legs inverted (a spin); +99.5 deg and 0.361 m in 100 steps of full
    physics. Inverting fewer legs of one side (a third to all but one) turned at most 15 deg in 100 steps,
    and one straight cycle per spin cycle 9 deg: after a straight cycle the first spin steps barely turn."""
    return torch.tensor(_ARC_LEFT, dtype=torch.int64)


def arc_right_cycle() -> torch.Tensor:
    """The fastest forward arc to the right found, ``[12, 12]`` int64: as :func:`arc_left_cycle`, mirrored;
    -58.8 deg and 0.392 m in 100 steps of full physics (the robot's left-right asymmetry shows here)."""
    return torch.tensor(_ARC_RIGHT, dtype=torch.int64)


GAITS = {"forward": forward_cycle, "turn_left": turn_left_cycle, "turn_right": turn_right_cycle,
         "fastest": fastest_cycle, "wave3": wave3_cycle, "spin_left": spin_left_cycle, "spin_right": spin_right_cycle,
         "arc_left": arc_left_cycle, "arc_right": arc_right_cycle}


def gait_sequence(name: str, steps: int) -> torch.Tensor:
    """``[steps, 12]`` postures of the named gait (a key of :data:`GAITS`), cycled."""
    if name not in GAITS:
        raise ValueError(f"unknown gait {name!r}; choose one of {sorted(GAITS)}")
    cycle = GAITS[name]()
    return cycle[torch.arange(steps) % cycle.shape[0]]
