"""Reference controllers for the moving-target evaluation: what the Tables 1-2 measures read for
a robot that stands still, walks straight, moves at random, or follows the target by its bearing.

A learned controller's Left / Ahead / Right shares and max gain mean little on their own: a
robot that never moves can score "Ahead" on a slow target. These four controllers bracket them:

===============  ============================================================================
``stationary``   the current posture every step (from the start posture: it never moves)
``straight``     the fastest straight gait found (``envs.gaits.fastest_cycle``), whatever the target does
``random``       uniformly random postures (12 genes in 0..3), from a seeded generator
``oracle``       the fastest gaits found (:data:`ORACLE_GAITS`) chosen by the target's bearing ``L_z``
                 every 4-step cycle::

                     L_z >  turn_deg        -> spin_left   (target on the left: turn in place)
                     |L_z| <= turn_deg      -> fastest     (walk)
                     L_z < -turn_deg        -> spin_right  (target on the right)

                 at the gait phase ``step_index % 4``, chosen when the phase is 0 and kept
                 for the cycle (:class:`OracleActor`).
===============  ============================================================================

``turn_deg`` defaults to 7.5 deg, half the paper's 15 deg "Ahead" bin [ours]: at 15 deg the
oracle would only start turning once the target has already left "Ahead"; at half the bin it
corrects while the target is still counted ahead.

Every controller is a ``TensorDictModule`` writing ``"action"`` that runs on
:class:`envs.LeggedRobotEnv` (physics) and :class:`envs.PostureModelEnv` (model) alike, and
starts from the env's start posture (all 0)::

    policy = reference_policy("oracle")
    LeggedRobotEnv(target="moving").rollout(100, policy)
    evaluate_references(physics_env=env, model_env_factory=make, episodes=4, hold_steps=5)
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from envs.gaits import GAITS
from envs.posture import NUM_GENE_VALUES, NUM_LEGS

from .measures import evaluate_policy, summarize

REFERENCES = ("stationary", "straight", "random", "oracle")
STRAIGHT_GAIT = "fastest"
"""The ``straight`` controller's gait (a name of ``envs.gaits.GAITS``): the fastest straight gait found."""
ORACLE_GAITS = ("spin_left", "fastest", "spin_right")
"""The ``oracle``'s gaits (turn left, walk, turn right; names of ``envs.gaits.GAITS``, cycles of one
length): the fastest turns in place and the fastest straight gait found."""
"""The reference controllers, in the order tables list them."""
ORACLE_TURN_DEG = 7.5
"""Default bearing (deg) past which the oracle turns: half the paper's 15 deg Ahead bin [ours]."""


def _phase(step_index: torch.Tensor, length: int) -> torch.Tensor:
    """``step_index [..., 1]`` -> gait phase ``[...]`` (0..length-1)."""
    return step_index.squeeze(-1).to(torch.int64) % length


class StationaryActor(nn.Module):
    """``posture [..., 12] -> action [..., 12]``: the posture the robot is in (it never moves)."""

    def forward(self, posture: torch.Tensor) -> torch.Tensor:
        return posture.clone()


class StraightActor(nn.Module):
    """``step_index [..., 1] -> action [..., 12]``: the posture of gait ``gait`` (default
    :data:`STRAIGHT_GAIT`) for that step."""

    def __init__(self, gait: str = STRAIGHT_GAIT):
        super().__init__()
        if gait not in GAITS:
            raise ValueError(f"unknown gait {gait!r}; choose one of {sorted(GAITS)}")
        self.register_buffer("cycle", GAITS[gait]())

    def forward(self, step_index: torch.Tensor) -> torch.Tensor:
        return self.cycle.to(step_index.device)[_phase(step_index, self.cycle.shape[0])]


class RandomActor(nn.Module):
    """``posture [..., 12] -> action [..., 12]``: uniform random genes from ``generator`` (CPU)."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.generator = generator

    def forward(self, posture: torch.Tensor) -> torch.Tensor:
        genes = torch.randint(0, NUM_GENE_VALUES, posture.shape, generator=self.generator, dtype=torch.int64)
        return genes.to(posture.device)


class OracleActor(nn.Module):
    """``(target_bearing [..., 1], step_index [..., 1], posture [..., 12]) -> action [..., 12]``:
    turn toward the target while it is more than ``turn_deg`` off the heading, walk otherwise.

    ``gaits``: (turn left, walk, turn right), names of ``envs.gaits.GAITS`` with cycles of one
    length ``k`` (default :data:`ORACLE_GAITS`; ``("turn_left", "forward", "turn_right")``: the
    canonical gaits). The gait is chosen at the start of each ``k``-step cycle (``step_index % k == 0``)
    and kept for the cycle: the current posture tells which gait's previous phase it is. Choosing every step
    chatters between turn and walk steps near the threshold, and in physics a walk step right
    after a turn step barely moves the robot (one left episode, default target: max gain 18.5
    choosing per step, 20.6 per cycle; about 33 either way on the model).
    """

    def __init__(self, turn_deg: float = ORACLE_TURN_DEG, gaits: tuple[str, str, str] = ORACLE_GAITS):
        super().__init__()
        if not 0.0 <= turn_deg < 180.0:
            raise ValueError(f"turn_deg must be in [0, 180), got {turn_deg}")
        unknown = [g for g in gaits if g not in GAITS]
        if len(gaits) != 3 or unknown:
            raise ValueError(f"gaits must be 3 names of envs.gaits.GAITS (turn left, walk, turn right), got {gaits!r}; "
                             f"choose from {sorted(GAITS)}")
        cycles = [GAITS[g]() for g in gaits]
        if len({c.shape[0] for c in cycles}) != 1:
            raise ValueError(f"the oracle's gaits must have cycles of one length, got {[c.shape[0] for c in cycles]}")
        self.turn_deg = float(turn_deg)
        self.gaits = tuple(gaits)
        # gait g's posture at phase p: cycles[g, p]; g = 0 turn left, 1 walk, 2 turn right
        self.register_buffer("cycles", torch.stack(cycles))

    def gait_of(self, bearing_deg: torch.Tensor) -> torch.Tensor:
        """``[...]`` gait index for a bearing: 0 turn left (``L_z > turn_deg``), 1 forward, 2 turn right."""
        left = bearing_deg > self.turn_deg
        right = bearing_deg < -self.turn_deg
        return torch.where(left, 0, torch.where(right, 2, 1))

    def forward(self, target_bearing: torch.Tensor, step_index: torch.Tensor, posture: torch.Tensor) -> torch.Tensor:
        cycles = self.cycles.to(posture.device)
        phase = _phase(step_index, cycles.shape[1])
        chosen = self.gait_of(target_bearing.squeeze(-1))
        # the gait whose previous phase is the current posture (-1: none, e.g. at the start)
        previous = cycles[:, (phase - 1) % cycles.shape[1]]                    # [3, ..., 12]
        in_gait = (previous == posture.unsqueeze(0)).all(-1)                  # [3, ...]
        current = torch.where(in_gait.any(0), in_gait.to(torch.int64).argmax(0), -1)
        keep = (phase != 0) & (current >= 0)
        gait = torch.where(keep, current, chosen)
        return cycles[gait, phase]


def reference_policy(name: str, *, seed: int = 0, turn_deg: float = ORACLE_TURN_DEG,
                     oracle_gaits: tuple[str, str, str] = ORACLE_GAITS, straight_gait: str = STRAIGHT_GAIT,
                     ) -> TensorDictModule:
    """The reference controller ``name`` (one of :data:`REFERENCES`) as a ``TensorDictModule``.

    ``seed`` seeds the ``random`` controller's generator (the others draw nothing); ``turn_deg``
    is the ``oracle``'s turning threshold.
    """
    if name == "stationary":
        return TensorDictModule(StationaryActor(), in_keys=["posture"], out_keys=["action"])
    if name == "straight":
        return TensorDictModule(StraightActor(straight_gait), in_keys=["step_index"], out_keys=["action"])
    if name == "random":
        actor = RandomActor(torch.Generator().manual_seed(int(seed)))
        return TensorDictModule(actor, in_keys=["posture"], out_keys=["action"])
    if name == "oracle":
        return TensorDictModule(
            OracleActor(turn_deg, oracle_gaits), in_keys=["target_bearing", "step_index", "posture"], out_keys=["action"]
        )
    raise ValueError(f"unknown reference controller {name!r}; valid choices: {', '.join(REFERENCES)}")


def evaluate_references(
    *, physics_env, model_env_factory, episodes: int, hold_steps: int, names=REFERENCES, seed: int = 0,
    turn_deg: float = ORACLE_TURN_DEG,
) -> dict[str, dict]:
    """Evaluate the reference controllers ``names`` on the moving target, like a learned controller.

    Each runs ``episodes`` episodes with the sides of :func:`~qdsega_torch.evaluation.measures.alternating_sides`
    from the all-0 start posture, in physics (``physics_env``, a ``LeggedRobotEnv``; ``None`` to
    skip physics) and on the model (``model_env_factory(batch, start_genes)`` -> ``PostureModelEnv``).

    Returns ``{name: summary}``, each summary the structure a learned configuration's result has:
    :func:`~qdsega_torch.evaluation.measures.summarize` of the physics episodes (``left``, ``ahead``,
    ``right`` in percent, ``max_gain`` mean / std / min / max, ``episodes``) with the model's
    summary under ``"model"``; without physics only ``{"model": ...}``. The ``random``
    controller's generator is seeded with ``seed`` for physics and again for the model.
    """
    start = torch.zeros(NUM_LEGS, dtype=torch.int64)
    out = {}
    for name in names:
        phys_policy = reference_policy(name, seed=seed, turn_deg=turn_deg)
        model_policy = reference_policy(name, seed=seed, turn_deg=turn_deg)
        phys, model, _, _ = evaluate_policy(
            phys_policy, start, physics_env=physics_env, model_env_factory=model_env_factory, episodes=episodes,
            hold_steps=hold_steps, model_policy=model_policy,
        )
        summary = summarize(phys) if phys else {}
        summary["model"] = summarize(model)
        out[name] = summary
    return out
