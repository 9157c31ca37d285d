"""TorchRL PPO building blocks for the posture task (the baseline of ``recipes/torchrl_ppo.py``).

The policy picks the next posture as 12 independent 4-way categoricals, one per leg, from a
flat feature vector of the task's observation::

    posture [..., 12] int64 ──one-hot──> [..., 48] ─┐
    target_distance [..., 1] / 40 ──────────────────┤
    sin, cos(target_bearing) [..., 1] each ─────────┼─> "observation" [..., 52] float32
    step_index [..., 1] / max_steps ────────────────┘
                                   │
                     MLP (tanh) ───┴──> "logits" [..., 12, 4] ──> PerLegCategorical ──> "action" [..., 12] int64

- :class:`TaskFeatures`: the TorchRL transform that writes ``"observation"``;
  :func:`with_task_features` wraps an env with it and ``RewardSum``.
- :class:`PerLegCategorical`, :func:`make_actor_critic`: the policy and value networks.
- :func:`ppo_epochs`: the clipped-PPO updates of one collector batch.
- :func:`seed_torch`, :func:`capture_rollout` / :func:`restore_rollout`: what makes a run
  repeatable and a resumed run continue exactly (the RNGs and the collector's carrier).
- :func:`greedy_episodes`, :func:`greedy_batch_episodes`: the greedy (mode) policy's episodes,
  summarised by :mod:`qdsega_torch.evaluation.measures`.
- :func:`mean_of`: the mean over seeds of nested results.
"""

from __future__ import annotations

import math

import torch
import torch.distributions as D
import torchrl
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import Compose, EnvBase, ExplorationType, RewardSum, TransformedEnv, set_exploration_type
from torchrl.envs.transforms import Transform
from torchrl.modules import MLP, ProbabilisticActor, ValueOperator

from envs.posture import NUM_GENE_VALUES, NUM_LEGS

from ..evaluation.measures import EpisodeLog, episode_measures, summarize

DISTANCE_SCALE = 40.0
"""Paper units that map ``target_distance`` to about 1 (targets start 40 paper units away, D0)."""


# ============================================================================ observation features
class TaskFeatures(Transform):
    """Writes ``"observation"`` ``[*B, 52]`` float32 from the task's keys (on reset and step).

    Reads ``"posture"`` ``[*B, 12]`` int64 (genes 0..3), ``"target_distance"`` ``[*B, 1]``,
    ``"target_bearing"`` ``[*B, 1]`` (degrees) and ``"step_index"`` ``[*B, 1]`` int64, and
    concatenates: the posture one-hot (48), ``target_distance / 40``, ``sin`` and ``cos`` of the
    bearing, ``step_index / max_steps``. Its inputs stay in the tensordict.
    """

    SIZE = NUM_LEGS * NUM_GENE_VALUES + 4

    def __init__(self, max_steps: int):
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        super().__init__(in_keys=["posture", "target_distance", "target_bearing", "step_index"],
                         out_keys=["observation"])
        self.max_steps = max_steps

    def features(self, td: TensorDictBase) -> torch.Tensor:
        """The ``[*B, 52]`` float32 feature vector of ``td`` (see the class docstring)."""
        onehot = nn.functional.one_hot(td["posture"], NUM_GENE_VALUES).flatten(-2).float()
        bearing = torch.deg2rad(td["target_bearing"].float())
        return torch.cat((
            onehot, td["target_distance"].float() / DISTANCE_SCALE, torch.sin(bearing), torch.cos(bearing),
            td["step_index"].float() / self.max_steps,
        ), dim=-1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set("observation", self.features(next_tensordict))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec["observation"] = Unbounded(
            shape=(*observation_spec.shape, self.SIZE), dtype=torch.float32, device=observation_spec.device)
        return observation_spec


def with_task_features(env: EnvBase, *, max_steps: int) -> TransformedEnv:
    """``env`` (either posture env, or a batched env of them) with :class:`TaskFeatures` and
    ``RewardSum`` (``"episode_reward"`` ``[*B, 1]``, the reward summed over the episode so far)."""
    return TransformedEnv(env, Compose(TaskFeatures(max_steps), RewardSum()))


# ============================================================================ policy and value
class PerLegCategorical(D.Independent):
    """12 independent 4-way categoricals from ``logits`` ``[..., 12, 4]`` (float).

    Samples and the mode are int64 genes ``[..., 12]``; ``log_prob`` and ``entropy`` are
    ``[...]``, summed over the legs (the entropy is at most 12 ln 4 = 16.6). The deterministic
    sample (TorchRL's ``ExplorationType.MODE``/``DETERMINISTIC``) is the mode: the most likely
    gene of every leg, ties to the lowest gene.
    """

    def __init__(self, logits: torch.Tensor):
        super().__init__(D.Categorical(logits=logits), 1)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.mode


def _orthogonal_init(mlp: nn.Module, last_gain: float) -> nn.Module:
    # CleanRL's PPO init: sqrt(2) gains for the tanh layers; a small last gain makes the initial
    # policy near-uniform (0.01) and the initial value near 0 (1.0).
    linears = [m for m in mlp.modules() if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        nn.init.orthogonal_(layer.weight, last_gain if i == len(linears) - 1 else math.sqrt(2))
        nn.init.zeros_(layer.bias)
    return mlp


def make_actor_critic(action_spec, *, hidden: int, device="cpu") -> tuple[ProbabilisticActor, ValueOperator]:
    """The policy and the value network, each an MLP with two ``hidden``-wide tanh layers on
    ``"observation"`` ``[*B, 52]``.

    The actor writes ``"logits"`` ``[*B, 12, 4]``, ``"action"`` ``[*B, 12]`` int64 (sampled, or the
    mode under ``set_exploration_type(ExplorationType.MODE)``) and ``"action_log_prob"`` ``[*B]``;
    ``action_spec`` is the env's unbatched action spec (its ``MultiCategorical``). The critic
    writes ``"state_value"`` ``[*B, 1]`` float32. Their weights are drawn from torch's global RNG.
    """
    if isinstance(hidden, bool) or not isinstance(hidden, int) or hidden < 1:
        raise ValueError(f"hidden must be an integer >= 1, got {hidden!r}")
    body = MLP(in_features=TaskFeatures.SIZE, out_features=NUM_LEGS * NUM_GENE_VALUES, num_cells=[hidden] * 2,
               activation_class=nn.Tanh, device=device)
    logits = nn.Sequential(_orthogonal_init(body, 0.01), nn.Unflatten(-1, (NUM_LEGS, NUM_GENE_VALUES)))
    actor = ProbabilisticActor(
        TensorDictModule(logits, in_keys=["observation"], out_keys=["logits"]),
        in_keys=["logits"], distribution_class=PerLegCategorical, spec=action_spec.to(device),
        return_log_prob=True, default_interaction_type=ExplorationType.RANDOM,
    )
    value = MLP(in_features=TaskFeatures.SIZE, out_features=1, num_cells=[hidden] * 2,
                activation_class=nn.Tanh, device=device)
    critic = ValueOperator(_orthogonal_init(value, 1.0), in_keys=["observation"])
    return actor, critic


# ============================================================================ the update
LOGGED_LOSSES = ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx", "clip_fraction")
"""The entries of a ``ClipPPOLoss`` output that :func:`ppo_epochs` averages."""


def ppo_epochs(data: TensorDictBase, loss_module, optim: torch.optim.Optimizer, *, epochs: int,
               minibatch_size: int, max_grad_norm: float) -> dict[str, float]:
    """The PPO updates of one collector batch.

    ``data`` (any batch shape, flattened here) holds the advantages already (``GAE`` run on it);
    each of the ``epochs`` passes visits it in a fresh random order (``torch.randperm`` on torch's
    global RNG) in minibatches of ``minibatch_size`` (the last one may be smaller)::

        epoch 1: [perm[0:m]] [perm[m:2m]] ... -> one optimizer step each
        epoch 2: [perm'[0:m]] ...

    One step minimises ``loss_objective + loss_critic + loss_entropy`` with the gradient's global
    norm clipped to ``max_grad_norm``. Returns the mean over the steps of :data:`LOGGED_LOSSES` and
    of ``"grad_norm"`` (the norm before clipping), as floats.
    """
    flat = data.reshape(-1)
    sums = dict.fromkeys((*LOGGED_LOSSES, "grad_norm"), 0.0)
    steps = 0
    for _ in range(epochs):
        for idx in torch.randperm(flat.shape[0]).split(minibatch_size):
            loss = loss_module(flat[idx.to(flat.device)])
            total = loss["loss_objective"] + loss["loss_critic"] + loss["loss_entropy"]
            optim.zero_grad()
            total.backward()
            grad_norm = nn.utils.clip_grad_norm_(loss_module.parameters(), max_grad_norm)
            optim.step()
            steps += 1
            for key in LOGGED_LOSSES:
                sums[key] += loss[key].item()
            sums["grad_norm"] += float(grad_norm)
    return {k: v / steps for k, v in sums.items()}


# ============================================================================ seeding and exact resume
def seed_torch(seed: int) -> None:
    """Seed torch's global RNG (network init, policy samples, minibatch order) and use one CPU
    thread, so that reductions run in the same order and a rerun gives the same numbers."""
    torch.manual_seed(seed)
    torch.set_num_threads(1)


def _carrier(collector) -> TensorDictBase:
    # TorchRL 0.15 has no public state for the rollout in flight: Collector.state_dict() holds
    # frames, iterations and weights, and load_state_dict() starts a fresh trajectory ("runtime
    # environment state is not generally serializable"). For a stateless env the carrier *is*
    # that state, so this is the one place that reads TorchRL's private ``Collector._carrier``;
    # tests/test_ppo.py fails if a TorchRL release renames or retypes it.
    carrier = getattr(collector, "_carrier", None)
    if not isinstance(carrier, TensorDictBase):
        raise RuntimeError(
            f"torchrl {torchrl.__version__}: {type(collector).__name__} has no '_carrier' tensordict "
            f"(found {type(carrier).__name__}); exact resume needs qdsega_torch.baselines.ppo._carrier updated for it"
        )
    return carrier


def capture_rollout(collector=None, *, env_generator: torch.Generator | None = None) -> dict:
    """What the next collector batch depends on, to save in a checkpoint.

    Returns a dict with

    - ``"torch_rng"``: ``torch.get_rng_state()`` (uint8 ``[N]``; policy samples, minibatches);
    - ``"cuda_rng"``: ``torch.cuda.get_rng_state_all()`` (list of uint8 tensors) if CUDA is
      initialised, else None;
    - ``"env_rng"``: ``env_generator.get_state()`` (uint8 ``[N]``; e.g. ``PostureModelEnv.rng``,
      which draws the target sides at resets), or None without one;
    - ``"carrier"``: a clone of the collector's carrier, the tensordict ``[*B]`` the next step
      starts from (the robots' state, ``"episode_reward"`` so far), or None without a collector.

    Pass a collector only for a stateless env (``PostureModelEnv``): for a stateful one (PyBullet)
    the carrier does not hold the simulation, so resuming from it would not be exact.
    """
    return {
        "torch_rng": torch.get_rng_state(),
        "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else None,
        "env_rng": None if env_generator is None else env_generator.get_state(),
        "carrier": None if collector is None else _carrier(collector).clone(),
    }


def restore_rollout(state: dict, collector=None, *, env_generator: torch.Generator | None = None) -> None:
    """Undo :func:`capture_rollout`: call it after building the collector (whose construction
    resets the env, drawing from its generator) and before its first batch.

    ``collector`` / ``env_generator`` must be given exactly when they were given to
    :func:`capture_rollout` (a ``ValueError`` says which is missing)."""
    for name, value, saved in (("collector", collector, "carrier"), ("env_generator", env_generator, "env_rng")):
        if (value is None) != (state.get(saved) is None):
            raise ValueError(f"restore_rollout: {name} must be given exactly when the saved state has {saved!r}")
    if collector is not None:
        _carrier(collector)  # fail loudly here, not in the next batch, if TorchRL changed
        collector._carrier = state["carrier"]
    if env_generator is not None:
        env_generator.set_state(state["env_rng"])
    torch.set_rng_state(state["torch_rng"])
    if state.get("cuda_rng") is not None:
        torch.cuda.set_rng_state_all(state["cuda_rng"])


# ============================================================================ greedy evaluation
def _episode_measures(rollout: TensorDictBase, hold_steps: int) -> dict:
    return episode_measures(EpisodeLog.from_rollout(rollout.cpu()), hold_steps=hold_steps)


def greedy_episodes(env: EnvBase, actor, *, episodes: int, max_steps: int, hold_steps: int) -> dict:
    """``episodes`` episodes of the greedy (mode) ``actor`` on an unbatched ``env``, one after
    the other (each stops at its end), summarised by :func:`qdsega_torch.evaluation.measures.summarize`."""
    measures = []
    with torch.no_grad(), set_exploration_type(ExplorationType.MODE):
        for _ in range(episodes):
            rollout = env.rollout(max_steps, actor, break_when_any_done=True)
            measures.append(_episode_measures(rollout, hold_steps))
    return summarize(measures)


def greedy_gain(env: EnvBase, actor, *, max_steps: int) -> dict:
    """One greedy (mode) episode of ``actor`` on ``env`` (unbatched, or a batch of one) from its
    reset, on the fixed target: ``{"gain_units"}``, the distance closed toward the target
    ``d(0) - d(end)`` (paper units, 4 decimals; as Fig. 2's physics replay measures QDSEGA's
    controllers), and ``{"steps"}``, the episode's env steps (it may end early by a fall)."""
    with torch.no_grad(), set_exploration_type(ExplorationType.MODE):
        rollout = env.rollout(max_steps, actor, break_when_any_done=True).reshape(-1)
    start = float(rollout[0]["target_distance"].reshape(()))
    end = float(rollout[-1]["next", "target_distance"].reshape(()))
    return {"gain_units": round(start - end, 4), "steps": int(rollout.shape[0])}


def greedy_batch_episodes(env: EnvBase, actor, *, max_steps: int, hold_steps: int) -> dict:
    """One greedy (mode) episode per robot of a batched ``env`` ``[B]``, rolled together; each
    robot's row is cut at its first episode end. Summarised like :func:`greedy_episodes`."""
    with torch.no_grad(), set_exploration_type(ExplorationType.MODE):
        rollout = env.rollout(max_steps, actor, break_when_any_done=False)
    measures = []
    for row in rollout.unbind(0):
        done = row["next", "done"].reshape(-1)
        end = int(done.nonzero()[0, 0]) + 1 if done.any() else done.shape[0]
        measures.append(_episode_measures(row[:end], hold_steps))
    return summarize(measures)


# ============================================================================ seeds
def mean_of(results: list):
    """Mean over seeds of every number in ``results`` (one nested dict per seed, same keys),
    rounded to 5 decimals, in the same nesting; None where any seed has a non-number (or None)."""
    first = results[0]
    if isinstance(first, dict):
        return {k: mean_of([r[k] for r in results]) for k in first}
    if any(r is None or isinstance(r, bool) or not isinstance(r, (int, float)) for r in results):
        return None
    return round(sum(results) / len(results), 5)


__all__ = [
    "DISTANCE_SCALE", "LOGGED_LOSSES", "PerLegCategorical", "TaskFeatures", "capture_rollout",
    "greedy_batch_episodes", "greedy_episodes", "greedy_gain", "make_actor_critic", "mean_of", "ppo_epochs",
    "restore_rollout", "seed_torch", "with_task_features",
]
