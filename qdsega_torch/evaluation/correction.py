"""The in-context correction [ours]: learned controllers that keep in full physics what they learned.

A controller learned on a transition model follows a path of (source, destination) steps; in full
physics each of those steps starts from what the previous ones left behind, so its motion differs
from the model's, measured from a settle (or computed statically), and the controller loses gain.
The correction closes that gap on the path the controller actually walks::

    round 0:  greedy controllers --physics episodes--> physics gain, the steps' motions in context
    round r:  model += those motions for the pairs taken (envs.transitions.CorrectedModel, per experiment)
              Q-learning for one more generation on the corrected tables (QDSEGA.step(evolve=False))
              greedy controllers --physics episodes--> physics gain, more observed steps
    result:   per experiment, the round whose controller gained most in physics

Every round costs one physics episode per experiment and correction side (about 100 steps, 2-3 s on
one core) and one generation of Q-learning; nothing new is measured for the model. The episodes are
the training task's own (the fixed target, or the moving target to each side from the start
posture), never the evaluation episodes (those draw a start yaw: ``measures.evaluation_episodes``),
so the controllers are not fitted to what they are judged on.

When the relearned controller walks the same path as the one observed, the model *is* physics along
that path (up to pairs taken twice in an episode, which get the mean of their two histories) and the
two gains agree; a controller that leaves the path meets uncorrected pairs, which
the next round observes. Choosing the best round by its physics gain never returns a controller worse
in physics than the uncorrected one (round 0).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from envs import LeggedRobotEnv
from envs.transitions.corrected import CorrectedModel
from envs.transitions.on_policy import steps_from_rollout

from .measures import rollout_physics
from .policy import qtable_policy

__all__ = ["CorrectionResult", "physics_episode", "correct_in_physics", "correct_trained"]


@dataclass
class CorrectionResult:
    """What :func:`correct_in_physics` did (``B`` experiments, ``R + 1`` rounds, round 0 uncorrected)."""

    model_gain: torch.Tensor
    """``[R + 1, B]`` float64: each round's greedy gain on the model it was learned on (corrected by the
    rounds before it)."""
    physics_gain: torch.Tensor
    """``[R + 1, B]`` float64: the same controllers' gain in full physics (mean over the correction sides)."""
    best_round: torch.Tensor
    """``[B]`` int64: the round kept per experiment (the largest physics gain; ties: the later round, whose
    model has observed more of the path)."""
    observed_pairs: torch.Tensor
    """``[R + 1, B]`` int64: distinct pairs observed in context before each round's controller was learned."""
    physics_steps: int
    """Physics steps taken in all (the correction's cost)."""
    elapsed_s: float
    """Wall time (s)."""
    episodes: list = field(default_factory=list, repr=False)
    """Per round, per experiment, the physics episodes' steps (:func:`envs.transitions.on_policy.steps_from_rollout`)."""

    @property
    def kept_model_gain(self) -> torch.Tensor:
        """``[B]``: the kept round's model gain."""
        return self.model_gain.gather(0, self.best_round[None]).squeeze(0)

    @property
    def kept_physics_gain(self) -> torch.Tensor:
        """``[B]``: the kept round's physics gain."""
        return self.physics_gain.gather(0, self.best_round[None]).squeeze(0)

    def to_dict(self) -> dict:
        """JSON-able, everything but the episodes and the wall time (a run's results reproduce bit for bit;
        the time belongs in its ``"run"`` entry)."""
        r4 = lambda t: [[round(float(v), 4) for v in row] for row in t]  # noqa: E731
        return {"model_gain": r4(self.model_gain), "physics_gain": r4(self.physics_gain),
                "best_round": self.best_round.tolist(), "observed_pairs": self.observed_pairs.tolist(),
                "kept_model_gain": [round(float(v), 4) for v in self.kept_model_gain],
                "kept_physics_gain": [round(float(v), 4) for v in self.kept_physics_gain],
                "physics_steps": self.physics_steps}  # no wall time: results must reproduce


def physics_episode(env: LeggedRobotEnv, population: torch.Tensor, q_table: torch.Tensor, start: int,
                    side: int) -> tuple[float, dict]:
    """One greedy episode of a controller in ``env`` (its task) from individual ``start``: (gain
    ``d(0) - d(end)`` in paper units, its steps)."""
    config = env.task.config
    td = rollout_physics(env, qtable_policy(population, q_table, task=config), population[start], side)
    gain = float(td[0]["target_distance"]) - float(td[-1]["next", "target_distance"])
    return gain, steps_from_rollout(td, reach_radius=config.reach_radius)


def correct_in_physics(runner, *, rounds: int, weight: float = 1.0,
                       log: Callable[[str], None] | None = None) -> CorrectionResult:
    """Run the correction of the module docstring on a trained ``runner`` (a ``QDSEGA`` after its last
    generation) for ``rounds`` rounds; on return ``runner.q_table`` holds each experiment's kept
    controller and ``runner.model`` is the corrected model (a :class:`~envs.transitions.CorrectedModel`,
    its ``base`` the model trained on). ``rounds = 0`` only measures the controllers in physics."""
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"rounds must be an int >= 0, got {rounds!r}")
    log = log or (lambda _msg: None)
    t0 = time.perf_counter()
    B = runner.experiments
    base = runner.model.base if isinstance(runner.model, CorrectedModel) else runner.model
    model = CorrectedModel(base, experiments=B, weight=weight)
    runner.model = model
    sides = (1,) if runner.config.target == "fixed" else (1, -1)
    env = LeggedRobotEnv(task=runner.task, robot_config=base.config, max_steps=runner.config.qlearning.steps)
    population = runner.population.cpu()
    model_gain, physics_gain, observed, kept_q, episodes = [], [], [], [], []
    steps_taken = 0
    try:
        for r in range(rounds + 1):
            if r > 0:
                runner.step(evolve=False)  # one more generation of Q-learning on the corrected tables
            gain_m, _ = runner.evaluate_greedy(runner.transition_tables())
            starts = runner.start_index().cpu()
            q = runner.q_table.cpu()
            gains_p, round_eps = [], []
            for b in range(B):
                g_b, eps_b = [], []
                for side in sides:
                    g, steps = physics_episode(env, population[b], q[b], int(starts[b]), side)
                    g_b.append(g)
                    eps_b.append(steps)
                    steps_taken += int(steps["src"].shape[0])
                gains_p.append(sum(g_b) / len(g_b))
                round_eps.append(eps_b)
            observed.append([len(o) for o in model.observations])
            for b, eps_b in enumerate(round_eps):  # what this round's controllers met, for the next round
                for steps in eps_b:
                    model.observations[b].add(steps["src"], steps["dst"], steps["delta"], steps["stuck"],
                                              steps["fallen"])
            model_gain.append(gain_m.cpu().to(torch.float64))
            physics_gain.append(torch.tensor(gains_p, dtype=torch.float64))
            kept_q.append(q.clone())
            episodes.append(round_eps)
            log(f"correction round {r}/{rounds}: model gain {float(gain_m.mean()):.2f}, "
                f"physics gain {sum(gains_p) / B:.2f}")
    finally:
        env.close()
    physics = torch.stack(physics_gain)
    best = physics.shape[0] - 1 - physics.flip(0).argmax(0)  # the last maximum: its model has seen the most
    runner.q_table = torch.stack([kept_q[int(best[b])][b] for b in range(B)]).to(runner.q_table)
    return CorrectionResult(
        model_gain=torch.stack(model_gain), physics_gain=physics, best_round=best,
        observed_pairs=torch.tensor(observed, dtype=torch.int64), physics_steps=steps_taken,
        elapsed_s=time.perf_counter() - t0, episodes=episodes,
    )


def correct_trained(config: dict, state: dict, model, *, experiments: int, seed: int, rounds: int,
                    task_config=None, backend: str = "auto", device: str = "cpu",
                    log: Callable[[str], None] | None = None):
    """:func:`correct_in_physics` on a trained configuration: ``config`` (a ``QDSEGAConfig`` as a dict) and
    ``state`` (its runner's ``state_dict()`` after the last generation) on ``model``, the run's
    ``experiments`` and ``seed``. Returns ``(runner, CorrectionResult)``; ``runner.q_table`` holds the
    kept controllers and ``runner.model`` the corrected model."""
    from ..qdsega import QDSEGA, QDSEGAConfig

    runner = QDSEGA(QDSEGAConfig.from_dict(config), model, experiments=experiments, seed=seed,
                    task_config=task_config, backend=backend, device=device)
    runner.load_state_dict(state)
    return runner, correct_in_physics(runner, rounds=rounds, log=log)
