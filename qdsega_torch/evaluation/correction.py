"""The in-context correction [ours]: learned controllers that keep in full physics what they learned.

A controller learned on a transition model follows a path of (source, destination) steps; in full
physics each of those steps starts from what the previous ones left behind, so its motion differs
from the model's, measured from a settle (or computed statically), and the controller loses gain.
The correction closes that gap on the path the controller actually walks::

    round 0:  greedy controllers --selection episodes--> physics gain, the steps' motions in context
                                 --report episodes-----> physics gain (only measured)
    round r:  model += the selection episodes' motions for the pairs taken (envs.transitions.CorrectedModel)
              Q-learning for one more generation on the corrected tables (QDSEGA.step(evolve=False))
              greedy controllers --selection / report episodes--> physics gains, more observed steps
    kept:     per experiment, the round whose controller gained most on the *selection* episodes
    reported: every round's gain on the *report* episodes, the kept round's among them

With ``refit_epochs = E > 0`` [ours] each round also fits the learned model further to each experiment's
observed steps (:func:`envs.transitions.learned_training.refit_model`, ``E`` epochs from the trained
weights, one model per experiment: :meth:`~envs.transitions.CorrectedModel.set_base`), so the correction
reaches the pairs *next to* those the controller took: a final population is full of near-copies
(nearest neighbour 2-3 genes away), and a controller whose path was corrected tends to move to a copy's
path that the model over-credits by as much (``docs/algorithm.md`` section 11)::

    round r > 0:  base_b = refit(trained model, experiment b's observed steps so far, E epochs)
                  model_b = base_b, with the observed pairs replaced as above

Two sets of episodes, so that what is reported is not what was selected on [ours]: the *selection*
episodes are the training task's own (the fixed target, or the moving target to each side, or with
``target_side="per-experiment"`` to the experiment's own side only, from the start posture, facing it); they correct the model and choose the round. The *report* episodes start
the robot turned by a yaw drawn from a stream of its own (:func:`report_episodes`: stream ``-(b + 1)``
of the run's seed, never an evaluation episode's stream ``b``); they are measured only, never
observed by the model and never used to choose. So "kept minus round 0" on the report episodes can
come out negative, and does where the correction does not help: choosing the best of R + 1 noisy
selection gains always looks like a rise on those same episodes, which is why the selection gain is
recorded but is not the estimate.

Choosing the best of R + 1 controllers helps by itself, whatever the model learns; the *choose-only
control* (``observe=False``: the same rounds, episodes and choice on a model that never observes a step)
measures that part, so the correction's own effect is the corrected run's kept gain minus the control's
(``recipes/fixed_target.py --correction-control``), and "round R alone minus round 0" is the effect of a
number of rounds fixed in advance, with no choice at all.

Every round costs, per experiment, one selection episode per correction side and ``report`` report
episodes (about 100 steps each, 2-3 s on one core), and one generation of Q-learning; nothing new is
measured for the model. The refit adds one refit per experiment and round (about 1 s for 300 steps, 20
epochs, on this 2-core machine) and a table per experiment.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from envs.transitions.corrected import CorrectedModel
from envs.transitions.learned import LearnedTransitionModel
from envs.transitions.learned_training import MeasuredPairs, refit_model

from .episode_pool import PhysicsEpisodes, physics_episode
from .measures import EPISODE_YAW_DEG, evaluation_episodes

__all__ = ["REPORT_EPISODES", "CorrectionResult", "report_episodes", "physics_episode", "correct_in_physics",
           "correct_trained", "refit_seed"]


REPORT_EPISODES = 2
"""Report episodes per experiment and round (sides left, right; a start yaw each) [ours]."""


def refit_seed(seed: int, *, experiment: int, round_: int) -> int:
    """The batch-order seed of experiment ``experiment``'s refit before round ``round_`` (one of its own, so
    that experiments stay independent and a round's refit is not the last one's)."""
    return int(seed) * 1_000_000 + 1_000 * int(experiment) + int(round_)


def report_episodes(count: int, *, seed: int, experiment: int, side: int | None = None) -> list:
    """The report episodes of ``experiment``: :func:`~qdsega_torch.evaluation.measures.evaluation_episodes`
    from stream ``-(experiment + 1)`` of ``seed``, which no evaluation (streams ``b >= 0``) draws from;
    ``side``: all of them to the experiment's one side (``target_side="per-experiment"``)."""
    return evaluation_episodes(count, seed=seed, stream=-(int(experiment) + 1), yaw_deg=EPISODE_YAW_DEG, side=side)


@dataclass
class CorrectionResult:
    """What :func:`correct_in_physics` did (``B`` experiments, ``R + 1`` rounds, round 0 uncorrected)."""

    model_gain: torch.Tensor
    """``[R + 1, B]`` float64: each round's greedy gain on the model it was learned on (corrected by the
    rounds before it)."""
    selection_gain: torch.Tensor
    """``[R + 1, B]`` float64: the same controllers' gain in full physics on the selection episodes (the mean
    over the correction sides): what corrects the model and chooses the round, so not an estimate."""
    report_gain: torch.Tensor
    """``[R + 1, B]`` float64: the same controllers' gain in full physics on the report episodes (their mean),
    which neither correct nor choose: the estimate of each round's physics gain."""
    kept_round: torch.Tensor
    """``[B]`` int64: the round kept per experiment (the largest selection gain; ties: the later round, whose
    model has observed more of the path)."""
    observed_pairs: torch.Tensor
    """``[R + 1, B]`` int64: distinct pairs observed in context before each round's controller was learned."""
    physics_steps: int
    """Physics steps taken in all, selection and report episodes (the correction's cost)."""
    report_steps: int
    """Of those, the report episodes' steps."""
    elapsed_s: float
    """Wall time (s)."""
    refit_epochs: int = 0
    """Epochs of each round's refit of the learned model to an experiment's observed steps (0: none)."""
    episodes: list = field(default_factory=list, repr=False)
    """Per round, per experiment, the selection episodes' steps (:func:`envs.transitions.on_policy.steps_from_rollout`)."""

    def _kept(self, gains: torch.Tensor) -> torch.Tensor:
        return gains.gather(0, self.kept_round[None]).squeeze(0)

    @property
    def kept_model_gain(self) -> torch.Tensor:
        """``[B]``: the kept round's model gain."""
        return self._kept(self.model_gain)

    @property
    def kept_selection_gain(self) -> torch.Tensor:
        """``[B]``: the kept round's selection gain (its maximum over rounds, by construction)."""
        return self._kept(self.selection_gain)

    @property
    def kept_report_gain(self) -> torch.Tensor:
        """``[B]``: the kept round's report gain (the corrected controllers' physics gain)."""
        return self._kept(self.report_gain)

    def to_dict(self) -> dict:
        """JSON-able, everything but the episodes and the wall time (a run's results reproduce bit for bit;
        the time belongs in its ``"run"`` entry)."""
        r4 = lambda t: [round(float(v), 4) for v in t]  # noqa: E731
        refit = {"refit_epochs": self.refit_epochs} if self.refit_epochs else {}  # absent: the plain correction
        return {**refit, "model_gain": [r4(row) for row in self.model_gain],
                "selection_gain": [r4(row) for row in self.selection_gain],
                "report_gain": [r4(row) for row in self.report_gain],
                "kept_round": self.kept_round.tolist(), "observed_pairs": self.observed_pairs.tolist(),
                "kept_model_gain": r4(self.kept_model_gain), "kept_selection_gain": r4(self.kept_selection_gain),
                "kept_report_gain": r4(self.kept_report_gain),
                "physics_steps": self.physics_steps, "report_steps": self.report_steps}


EpisodeRunner = Callable[[torch.Tensor, torch.Tensor, int, int, float], "tuple[float, dict]"]
"""``(population [n, 12], q_table [n, n], start, side, start_yaw_deg) -> (gain, steps)``: one greedy episode."""


def correct_in_physics(runner, *, rounds: int, weight: float = 1.0, report: int = REPORT_EPISODES, seed: int = 0,
                       observe: bool = True, episode: EpisodeRunner | None = None, workers: int = 1,
                       refit_epochs: int = 0, log: Callable[[str], None] | None = None) -> CorrectionResult:
    """Run the correction of the module docstring on a trained ``runner`` (a ``QDSEGA`` after its last
    generation) for ``rounds`` rounds, with ``report`` report episodes per experiment and round drawn
    from ``seed`` (:func:`report_episodes`). On return ``runner.q_table`` holds each experiment's kept
    controller and ``runner.model`` is the corrected model (a :class:`~envs.transitions.CorrectedModel`,
    its ``base`` the model trained on). ``rounds = 0`` only measures the controllers in physics.
    ``observe = False`` is the *choose-only control*: the same rounds of Q-learning, episodes and choice,
    but the model never observes a step (it stays the model trained on), so what the control's kept
    round gains is what choosing among ``rounds + 1`` relearned controllers in physics gives by itself.
    ``episode`` runs one greedy episode (default: full physics, :func:`physics_episode`, in ``workers``
    processes with :class:`~.episode_pool.PhysicsEpisodes`, the same bits for any ``workers``; tests pass a
    known truth, run in this process). ``refit_epochs > 0``: the refit of the module docstring (a learned
    model's runner only; seeds :func:`refit_seed`)."""
    for name, value, low in (("rounds", rounds, 0), ("report", report, 1), ("refit_epochs", refit_epochs, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    log = log or (lambda _msg: None)
    t0 = time.perf_counter()
    B = runner.experiments
    base = runner.model.base if isinstance(runner.model, CorrectedModel) else runner.model
    if refit_epochs and not isinstance(base, LearnedTransitionModel):
        raise ValueError(f"refit_epochs > 0 refits a learned model; this runner's model is "
                         f"{getattr(base, 'kind', type(base).__name__)!r} (use refit_epochs=0)")
    model = CorrectedModel(base, experiments=B, weight=weight)
    runner.model = model
    # the selection episodes' sides per experiment: the fixed target's one, the moving target to each side, or
    # (target_side="per-experiment") to the experiment's own side only
    fixed_sides = getattr(runner, "sides", None)
    sides = [(1,) if runner.config.target == "fixed" else (1, -1) if fixed_sides is None else (int(fixed_sides[b]),)
             for b in range(B)]
    if episode is None:
        pool = PhysicsEpisodes(runner.task, base.config, max_steps=runner.config.qlearning.steps, workers=workers)
        run_episodes = pool.run
    else:
        pool = None
        run_episodes = lambda jobs: [episode(*job) for job in jobs]  # noqa: E731
    reports = [report_episodes(report, seed=seed, experiment=b, side=None if fixed_sides is None else int(fixed_sides[b]))
               for b in range(B)]
    population = runner.population.cpu()
    model_gain, selection_gain, report_gain, observed, kept_q, episodes = [], [], [], [], [], []
    steps_taken = report_steps = 0
    try:
        for r in range(rounds + 1):
            if r > 0:
                if refit_epochs:
                    _refit(model, base, epochs=refit_epochs, seed=seed, round_=r)
                runner.step(evolve=False)  # one more generation of Q-learning on the corrected tables
            gain_m, _ = runner.evaluate_greedy(runner.transition_tables())
            starts = runner.start_index().cpu()
            q = runner.q_table.cpu()
            gains_s, gains_r, round_eps = [], [], []
            # every experiment's selection episodes (one per side), then its report episodes, all in one batch
            jobs = []
            for b in range(B):
                controller = (population[b], q[b], int(starts[b]))
                jobs += [controller + (side, 0.0) for side in sides[b]]
                jobs += [controller + (ep.side, ep.start_yaw_deg) for ep in reports[b]]
            results = iter(run_episodes(jobs))
            for b in range(B):
                g_b, eps_b = [], []
                for _side in sides[b]:
                    g, steps = next(results)
                    g_b.append(g)
                    eps_b.append(steps)
                    steps_taken += int(steps["src"].shape[0])
                gains_s.append(sum(g_b) / len(g_b))
                round_eps.append(eps_b)
                g_r = []
                for _ep in reports[b]:  # measured, never observed: they neither correct nor choose
                    g, steps = next(results)
                    g_r.append(g)
                    report_steps += int(steps["src"].shape[0])
                gains_r.append(sum(g_r) / len(g_r))
            observed.append([len(o) for o in model.observations])
            for b, eps_b in enumerate(round_eps):  # what this round's controllers met, for the next round
                for steps in eps_b:
                    if observe and steps["src"].shape[0]:
                        model.observations[b].add(steps["src"], steps["dst"], steps["delta"], steps["stuck"],
                                                  steps["fallen"])
            model_gain.append(gain_m.cpu().to(torch.float64))
            selection_gain.append(torch.tensor(gains_s, dtype=torch.float64))
            report_gain.append(torch.tensor(gains_r, dtype=torch.float64))
            kept_q.append(q.clone())
            episodes.append(round_eps)
            log(f"correction round {r}/{rounds}: model gain {float(gain_m.mean()):.2f}, physics gain "
                f"{sum(gains_s) / B:.2f} (selection) / {sum(gains_r) / B:.2f} (report)")
    finally:
        if pool is not None:
            pool.close()
    selection = torch.stack(selection_gain)
    kept = selection.shape[0] - 1 - selection.flip(0).argmax(0)  # the last maximum: its model has seen the most
    runner.q_table = torch.stack([kept_q[int(kept[b])][b] for b in range(B)]).to(runner.q_table)
    return CorrectionResult(
        model_gain=torch.stack(model_gain), selection_gain=selection, report_gain=torch.stack(report_gain),
        kept_round=kept, observed_pairs=torch.tensor(observed, dtype=torch.int64),
        physics_steps=steps_taken + report_steps, report_steps=report_steps,
        elapsed_s=time.perf_counter() - t0, refit_epochs=refit_epochs, episodes=episodes,
    )


def _refit(model: CorrectedModel, base: LearnedTransitionModel, *, epochs: int, seed: int, round_: int) -> None:
    """Every experiment with observed steps gets ``base`` refit to them as its own base (from ``base`` each
    time, so a round's model is the trained one fitted to all that experiment's steps so far)."""
    for b, obs in enumerate(model.observations):
        steps = obs.steps()
        if not steps["src"].shape[0]:
            continue
        pairs = MeasuredPairs(steps["src"], steps["dst"], steps["delta"], steps["stuck"] & ~steps["fallen"],
                              steps["fallen"])
        model.set_base(b, refit_model(base, pairs, epochs=epochs,
                                      seed=refit_seed(seed, experiment=b, round_=round_)))


def correct_trained(config, state: dict, model, *, experiments: int, seed: int, rounds: int,
                    task_config=None, backend: str = "auto", device: str = "cpu", observe: bool = True,
                    workers: int = 1, refit_epochs: int = 0, log: Callable[[str], None] | None = None):
    """:func:`correct_in_physics` on a trained configuration: ``config`` (its ``QDSEGAConfig``) and
    ``state`` (its runner's ``state_dict()`` after the last generation) on ``model``, the run's
    ``experiments`` and ``seed`` (``observe = False``: the choose-only control). Returns ``(runner,
    CorrectionResult)``; ``runner.q_table`` holds the kept controllers and ``runner.model`` the corrected model.
    ``workers``: processes for the physics episodes (the same results for any number); ``refit_epochs``: the
    refit of :func:`correct_in_physics`."""
    from ..qdsega import QDSEGA

    runner = QDSEGA(config, model, experiments=experiments, seed=seed,
                    task_config=task_config, backend=backend, device=device)
    runner.load_state_dict(state)
    return runner, correct_in_physics(runner, rounds=rounds, seed=seed, observe=observe, workers=workers,
                                      refit_epochs=refit_epochs, log=log)
