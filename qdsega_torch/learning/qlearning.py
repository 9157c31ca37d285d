"""QDSEGA's tabular Q-learning on measured posture-transition tables, batched over experiments.

In QDSEGA the ``n`` individuals (postures) are both the states and the actions of the Q-table
``Q [n, n]``: taking action ``a`` moves the robot into posture ``a``, which is then the state.
The robot's motion is not simulated here; it is read from measured transition tables (one per
experiment)::

    delta  [B, n, n, 3] float32   body-frame (dx, dy [m], dyaw [rad]) of going s -> a
    stuck  [B, n, n]    bool      the step s -> a gets stuck (reward: the stuck penalty)
    fallen [B, n, n]    bool      the robot falls (the trial terminates)

One trial (paper: 3000 trials of 100 steps, alpha = gamma = 0.7)::

    s = start, pose = (0, 0, 0), d, L_z = observe target_position(0)
    for t in 0 .. steps-1:
        x       = (sector(L_z), s)                         # the state: row sector * n + s
        a       ~ Boltzmann(Q[x, :] / T),  T = T0 * exp(1 - decay * trial)
        pose, d', L_z', r, done = task_step(pose, target_position(t + 1), d, stuck[s, a],
                                            fallen[s, a], delta=delta[s, a])   # envs.task
        x'      = (sector(L_z'), a)
        Q[x, a] += alpha * (r + gamma * (0 if done else max Q[x', :]) - Q[x, a])
        s, d, L_z = a, d', L_z'
        if done: break

The target-aware state [ours, beyond the paper]: ``Q`` is ``[B, S*n, n]`` with ``S`` target
sectors (:func:`envs.task.target_sector`: 1, 3 or 5, read off the table's shape), row
``sector * n + posture``, the sector of the bearing observed *before* the action (at ``t = 0``
from the start observation). ``S = 1`` is the paper's posture-only state, ``sector = 0``. The
transitions stay ``[B, n, n]``: the motion depends on the postures only.

Two backends run exactly this:

* ``"reference"`` (:mod:`qdsega_torch.learning.qlearning_reference`): plain batched torch (one step of
  all ``B`` experiments at a time, a Python loop over steps), calling the one task step
  :func:`envs.task.task_step`; works on any device. The target positions ``target_position(t,
  side)`` are computed once per call for ``t = 0..steps`` and both sides, and shared with the
  fast backend. Slow on the CPU (about 1 ms per step of the batch; torch's intra-op threads make
  it much slower on a busy machine): meant for checks and for GPUs.
* ``"fast"`` (:mod:`qdsega_torch.learning.qlearning_fast`): a C kernel (``_kernels/qlearning.c``,
  compiled at first use, see :mod:`qdsega_torch.learning._kernels`) that runs a whole block of trials,
  parallel over experiments. It mirrors the reference operation by operation (poses, distances,
  rewards and Boltzmann weights in float64; Q in float32, each update computed in float64 and
  rounded once), with every threshold and coefficient taken from :class:`envs.task.TaskConfig`.

Randomness: experiment ``b`` draws only from ``generators[b]``, in fixed-size chunks per block of
``config.block_trials`` trials: first ``torch.rand(trials_in_block, steps, dtype=float64)`` (one
uniform per step, used by inverse CDF; drawn even for steps a trial does not reach), then, for the
moving target, ``sample_target_side((trials_in_block,))``. So an experiment gives the same result
alone or inside any batch, and both backends consume the same numbers and give the same bits.
With ``sides`` (one side per experiment, ``QDSEGAConfig.target_side="per-experiment"``) every trial
of experiment ``b`` takes ``sides[b]``; the per-trial sides are still drawn (and discarded), so the
uniforms are the same numbers with and without ``sides``.

How the fast kernel stays the reference (``_kernels/qlearning.c`` has the details):

* The arithmetic: both use only IEEE 754's correctly rounded operations, in the same order, with
  ``exp``, ``cos``, ``sin``, ``atan2`` and ``sqrt`` from :mod:`envs.util.fpmath` (one function on every CPU; the C
  kernel holds the same operations, ``tests/test_fpmath.py`` compares the bits). So the backends
  agree bit for bit, on any CPU (README, Reproducibility).
* The draw: the kernel finds the action from *approximate* weights, kept per row within a trial
  (the entry a step changes is recomputed, the whole row when its max changes), with sums of
  blocks of 8 weights: a float32 AVX2 ``exp`` (a double polynomial on CPUs without AVX2, or when
  :func:`qdsega_torch.learning.qlearning_fast.use_vector_path` asks for it) within a proven bound of the
  exact weight (relative 2^-19 plus absolute 2^-23). It accepts the action only if ``u * total``
  lies further inside that action's CDF interval than the bound allows the exact CDF to differ;
  otherwise (at most ~3e-3 of the draws, one exact row each) it computes the exact weights,
  ``cumsum`` and ``searchsorted`` for the row, as
  :func:`qdsega_torch.learning.qlearning_reference.boltzmann_draw` does. So the action is always the one
  the exact weights give, whatever the approximation does (``tests/test_qlearning_draw.py``
  puts uniforms on CDF boundaries).
* Bearing bins: classified by cross products in the body frame; within 1e-9 rad of a bin edge
  (or of the seam behind the robot) the kernel falls back to the reference's formula, with
  :func:`envs.util.fpmath.atan2`, so the classes are the reference's everywhere.

Action sampling by inverse CDF: ``w_a = exp((Q[s, a] - max_a Q[s, a]) / T)``, ``c = cumsum(w)``,
``a = #{a : c_a <= u * c_{n-1}}`` clamped to ``n - 1`` (``torch.searchsorted(c, u c_{n-1},
right=True)``).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Callable, Sequence

import torch

from envs.util.fpmath import exp as fpmath_exp, exp_scalar
from envs.task import (
    BEARING_LABELS,
    SECTOR_COUNTS,
    Task,
    TaskConfig,
    bearing_classes,
    check_choice,
    target_sector,
    task_step,
)

from .qlearning_fast import kernel as _kernel, learn_fast
from .qlearning_inputs import LearnOutputs
from .qlearning_reference import learn_reference

__all__ = [
    "BACKENDS",
    "BEARING_LABELS",
    "GreedyResult",
    "LearnOutputs",
    "LearnResult",
    "QLearningConfig",
    "fast_backend_available",
    "greedy_trial",
    "learn",
    "measure_rate",
    "random_tables",
    "table_sectors",
]

BACKENDS = ("auto", "fast", "reference")
_WARNED = False


# ------------------------------------------------------------------------------------ config
@dataclass
class QLearningConfig:
    """Q-learning parameters (defaults: the paper's values)."""

    trials: int = 3000
    """Trials per call of :func:`learn` (the paper: 3000 per Q-table), ``>= 1``."""
    steps: int = 100
    """Maximum steps per trial (the paper: 100), ``>= 1``."""
    alpha: float = 0.7
    """Learning rate, in ``(0, 1]``."""
    gamma: float = 0.7
    """Discount rate, in ``[0, 1]``."""
    temperature0: float = 150.0
    """Boltzmann temperature scale ``T0`` in ``T = T0 * exp(1 - decay * trial)``, ``> 0``."""
    temperature_decay: float = 0.002
    """``decay`` in ``T = T0 * exp(1 - decay * trial)``, ``>= 0`` (the paper: 0.002, so ``T``
    falls from ``150 e ~ 408`` to ``~1.0`` at trial 3000)."""
    block_trials: int = 50
    """Trials per block of random draws (see the module docstring), ``>= 1``. Part of the random
    stream's definition: changing it changes the results (not their distribution)."""

    def validate(self) -> "QLearningConfig":
        """Raise a ValueError naming the bad option, its value and what is allowed."""
        for name, low in (("trials", 1), ("steps", 1), ("block_trials", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"QLearningConfig.{name} must be an integer >= {low}, got {value!r}")
        checks = (
            ("alpha", lambda v: 0.0 < v <= 1.0, "in (0, 1]"),
            ("gamma", lambda v: 0.0 <= v <= 1.0, "in [0, 1]"),
            ("temperature0", lambda v: 0.0 < v < math.inf, "> 0 and finite"),
            ("temperature_decay", lambda v: 0.0 <= v < math.inf, ">= 0 and finite"),
        )
        for name, ok, allowed in checks:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or not ok(value):
                raise ValueError(f"QLearningConfig.{name} must be a real number {allowed}, got {value!r}")
        return self

    def temperature(self, trial: int) -> float:
        """Boltzmann temperature of ``trial`` (0-based): ``T0 * exp(1 - decay * trial)``."""
        return self.temperature0 * exp_scalar(1.0 - self.temperature_decay * trial)  # envs.util.fpmath: same bits everywhere

    def temperatures(self, first: int, count: int) -> torch.Tensor:
        """``[count]`` float64: :meth:`temperature` of trials ``first .. first + count - 1``, the same
        bits (the same IEEE operations, element by element, in one :func:`envs.util.fpmath.exp` call:
        a per-trial ``exp_scalar`` cost ~0.1 ms, a tenth of a 64-experiment trial in the kernel)."""
        x = torch.tensor([1.0 - self.temperature_decay * (first + j) for j in range(count)], dtype=torch.float64)
        return float(self.temperature0) * fpmath_exp(x)


# ------------------------------------------------------------------------------------ results
@dataclass
class LearnResult:
    """What :func:`learn` returns. ``B`` experiments, ``n`` individuals, ``N`` trials. The fields
    from :attr:`trial_return` to :attr:`bearing_counts` are those of the :class:`LearnOutputs` the
    backend filled."""

    q_table: torch.Tensor
    """``[B, S*n, n]`` float32: the learned Q-table (the same tensor as the input, updated in place);
    ``S`` target sectors, row ``sector * n + posture`` (``S = 1``: the paper's ``[B, n, n]``)."""
    trial_return: torch.Tensor
    """``[B, N]`` float64: undiscounted sum of rewards of each trial."""
    trial_steps: torch.Tensor
    """``[B, N]`` int64: steps taken in each trial (``< steps`` if it terminated early)."""
    trial_gain: torch.Tensor
    """``[B, N]`` float64: ``d(0) - d(end)`` of each trial (paper units)."""
    trial_terminated: torch.Tensor
    """``[B, N]`` bool: the trial ended by termination (target reached or fallen)."""
    action_counts: torch.Tensor
    """``[B, S*n, n]`` int64: how often action ``a`` was taken in state (row) ``x``, over all trials."""
    bearing_counts: torch.Tensor
    """``[B, 3]`` int64: steps whose bearing after the step was left / ahead / right
    (:data:`BEARING_LABELS`, :func:`envs.task.bearing_classes`)."""
    backend: str
    """``"fast"`` or ``"reference"``: the backend that ran."""
    elapsed_s: float
    """Wall time of the call (s)."""

    @property
    def state_visits(self) -> torch.Tensor:
        """``[B, S*n]`` int64: steps taken from each state (row of the Q-table)."""
        return self.action_counts.sum(-1)

    @property
    def action_usage(self) -> torch.Tensor:
        """``[B, n]`` int64: times each individual was chosen as the action."""
        return self.action_counts.sum(-2)

    @property
    def bearing_shares(self) -> torch.Tensor:
        """``[B, 3]`` float64: shares of steps with the target left / ahead / right."""
        counts = self.bearing_counts.to(torch.float64)
        return counts / counts.sum(-1, keepdim=True).clamp_min(1.0)

    @property
    def mean_return(self) -> torch.Tensor:
        """``[B]`` float64: mean trial return."""
        return self.trial_return.mean(-1)

    @property
    def agent_steps(self) -> int:
        """Total steps taken by all experiments."""
        return int(self.trial_steps.sum())

    @property
    def steps_per_s(self) -> float:
        """Agent-steps per second of wall time."""
        return self.agent_steps / max(self.elapsed_s, 1e-12)

    def block_mean(self, values: torch.Tensor | None = None, block: int = 100) -> torch.Tensor:
        """``[B, ceil(N / block)]``: mean of ``values`` (default :attr:`trial_return`) over
        consecutive blocks of ``block`` trials (the last block may be shorter)."""
        values = self.trial_return if values is None else values
        values = values.to(torch.float64)
        out = [chunk.mean(-1) for chunk in values.split(block, dim=-1)]
        return torch.stack(out, dim=-1)


@dataclass
class GreedyResult:
    """What :func:`greedy_trial` returns. Per-time arrays are padded after the trial's end with
    their last value (actions with -1, rewards with 0)."""

    gain: torch.Tensor
    """``[B]`` float64: ``d(0) - d(end)``, paper units (40 = the fixed target's distance)."""
    usage: torch.Tensor
    """``[B, n]`` float64: fraction of the trial's steps that chose each action (sums to 1)."""
    poses: torch.Tensor
    """``[B, steps+1, 3]`` float64: world poses (x, y [m], yaw [rad]), ``poses[:, 0] = 0``."""
    states: torch.Tensor
    """``[B, steps+1]`` int64: posture (individual) before step ``t`` (``states[:, 0] = start``)."""
    sectors: torch.Tensor
    """``[B, steps+1]`` int64: target sector before step ``t`` (:func:`envs.task.target_sector`;
    all 0 for the posture-only table); the Q-table row used is ``sectors * n + states``."""
    actions: torch.Tensor
    """``[B, steps]`` int64: action of step ``t`` (``-1`` after the end)."""
    targets: torch.Tensor
    """``[B, steps+1, 2]``: target position used at time ``t``."""
    distances: torch.Tensor
    """``[B, steps+1]`` float64: head-target distance at time ``t`` (paper units)."""
    bearings: torch.Tensor
    """``[B, steps+1]`` float64: bearing ``L_z`` at time ``t`` (degrees)."""
    rewards: torch.Tensor
    """``[B, steps]`` float64: reward of step ``t`` (0 after the end)."""
    episode_return: torch.Tensor
    """``[B]`` float64: sum of the rewards."""
    steps_taken: torch.Tensor
    """``[B]`` int64: number of steps before the trial ended."""
    terminated: torch.Tensor
    """``[B]`` bool: ended by termination (reached or fallen) rather than by the step limit."""
    side: torch.Tensor
    """``[B]`` int64: the target side used (+1 left, -1 right; irrelevant for ``fixed``)."""
    task: Task
    """The task of the trial (its config's ``ahead_bin_deg`` splits :attr:`bearing_shares`)."""

    @property
    def bearing_shares(self) -> torch.Tensor:
        """``[B, 3]`` float64: shares of the steps taken with the target left / ahead / right
        (bearing after each step)."""
        t = torch.arange(1, self.bearings.shape[-1], device=self.bearings.device)
        taken = t <= self.steps_taken[:, None]
        cls = bearing_classes(self.bearings[:, 1:], self.task.config)
        counts = (cls & taken[..., None]).sum(1).to(torch.float64)
        return counts / counts.sum(-1, keepdim=True).clamp_min(1.0)


# ------------------------------------------------------------------------------------ checks
def table_sectors(q_table: torch.Tensor) -> int:
    """The number ``S`` of target sectors of a ``[..., S*n, n]`` Q-table (1, 3 or 5)."""
    if not isinstance(q_table, torch.Tensor) or q_table.ndim < 2 or q_table.shape[-1] < 1:
        raise ValueError(f"q_table must be a [..., S*n, n] tensor, got {getattr(q_table, 'shape', type(q_table))}")
    rows, n = q_table.shape[-2], q_table.shape[-1]
    if rows % n or rows // n not in SECTOR_COUNTS:
        raise ValueError(
            f"q_table must have S*n rows for n = {n} actions and S in {', '.join(map(str, SECTOR_COUNTS))} "
            f"target sectors, got shape {tuple(q_table.shape)}"
        )
    return rows // n


def _check_tables(q_table, delta, stuck, fallen, start) -> tuple[int, int, int]:
    if not isinstance(q_table, torch.Tensor) or q_table.ndim != 3:
        raise ValueError(f"q_table must be a [B, S*n, n] tensor, got {getattr(q_table, 'shape', type(q_table))}")
    if q_table.dtype != torch.float32:
        raise ValueError(f"q_table must be float32, got {q_table.dtype}")
    B, n = q_table.shape[0], q_table.shape[2]
    if B < 1 or n < 1:
        raise ValueError(f"q_table must have B >= 1 and n >= 1, got shape {tuple(q_table.shape)}")
    sectors = table_sectors(q_table)
    if tuple(delta.shape) != (B, n, n, 3) or not delta.dtype.is_floating_point:
        raise ValueError(
            f"delta must be a floating [B, n, n, 3] = {[B, n, n, 3]} tensor, got {delta.dtype} {tuple(delta.shape)}"
        )
    for name, t in (("stuck", stuck), ("fallen", fallen)):
        if tuple(t.shape) != (B, n, n) or t.dtype != torch.bool:
            raise ValueError(f"{name} must be a bool [B, n, n] = {[B, n, n]} tensor, got {t.dtype} {tuple(t.shape)}")
    if tuple(start.shape) != (B,) or start.dtype not in (torch.int64, torch.int32):
        raise ValueError(f"start must be an int64 [B] = [{B}] tensor, got {start.dtype} {tuple(start.shape)}")
    for name, t in (("delta", delta), ("stuck", stuck), ("fallen", fallen), ("start", start)):
        if t.device != q_table.device:
            raise ValueError(f"{name} is on {t.device} but q_table on {q_table.device}")
    if B and (int(start.min()) < 0 or int(start.max()) >= n):
        raise ValueError(f"start must be in 0..{n - 1}, got values in {int(start.min())}..{int(start.max())}")
    return B, n, sectors


def _check_sides(sides, B: int) -> torch.Tensor | None:
    """``sides`` of :func:`learn` as an int64 CPU ``[B]`` tensor of +1 / -1 (or None), or a ValueError."""
    if sides is None:
        return None
    t = torch.as_tensor(sides)
    if t.dtype.is_floating_point or t.dtype == torch.bool or tuple(t.shape) != (B,):
        raise ValueError(f"sides must be None or {B} integer target sides (+1 left, -1 right), one per experiment, "
                         f"got {sides!r}")
    t = t.to(device="cpu", dtype=torch.int64)
    if not bool(((t == 1) | (t == -1)).all()):
        raise ValueError(f"sides must be +1 (left) or -1 (right), got {t.tolist()}")
    return t


def _check_task(task) -> None:
    if not isinstance(task, Task):
        raise ValueError(f"task must be an envs.task.Task (target, reward, config, head offset), "
                         f"got {type(task).__name__}")


# ------------------------------------------------------------------------------------ backends
def fast_backend_available() -> bool:
    """Whether the C kernel compiles and loads on this machine (compiles it if needed)."""
    from ._kernels import KernelUnavailable

    try:
        _kernel()
        return True
    except KernelUnavailable:
        return False


def _default_threads(B: int) -> int:
    return max(1, min(B, torch.get_num_threads()))


def random_tables(experiments: int, n: int, *, seed: int = 0, task: TaskConfig = TaskConfig()):
    """Random transition tables for speed measurements: ``(delta, stuck, fallen, start)`` with a
    forward bias of 0.2 paper units per step, 2 % stuck and no falls (most trials run all
    their steps), drawn from ``torch.Generator().manual_seed(seed)``."""
    g = torch.Generator().manual_seed(seed)
    B = experiments
    delta = torch.empty(B, n, n, 3)
    delta[..., 0] = (torch.randn(B, n, n, generator=g) * 0.4 + 0.2) * task.unit_m
    delta[..., 1] = torch.randn(B, n, n, generator=g) * 0.2 * task.unit_m
    delta[..., 2] = torch.randn(B, n, n, generator=g) * 0.05
    stuck = torch.rand(B, n, n, generator=g) < 0.02
    fallen = torch.zeros(B, n, n, dtype=torch.bool)
    start = torch.randint(0, n, (B,), generator=g)
    return delta, stuck, fallen, start


KERNELS = ("fast", "reference")


def measure_rate(
    n: int = 50,
    experiments: int = 64,
    seconds: float = 0.5,
    *,
    target: str = "moving",
    reward: str = "adjusted",
    kernel: str = "fast",
    schedule: str = "paper",
    steps: int = 100,
    num_threads: int | None = None,
    seed: int = 0,
    learn_fn: Callable | None = None,
) -> float:
    """Measured Q-learning speed on this machine, in agent-steps per second.

    Runs :func:`learn` for about ``seconds`` on :func:`random_tables` (``experiments`` x ``n``),
    with the paper's ``alpha``, ``gamma`` and ``steps``; a recipe divides its agent-steps by
    this to estimate its run time. ``kernel``: ``"fast"`` (the C kernel) or ``"reference"``
    (torch). ``learn_fn``: the function timed, called as :func:`learn` is and returning an object
    with ``steps_per_s`` and ``elapsed_s`` (default :func:`learn`; ``benchmarks/`` times its
    own kernel through it).
    ``schedule``: ``"paper"`` compresses the paper's whole temperature schedule (T from 408 to
    1) into the measured trials, so low- and high-temperature trials (which cost differently)
    weigh as in a paper run; ``"start"`` uses the schedule's first trials (T ~ 408, the
    setting of the committed benchmark figures). Short runs (from one trial up) size the measured one, which
    takes between ``seconds / 2`` and about ``seconds`` (or all 3,000 trials); an untimed
    one-trial call before them loads (on a fresh machine: compiles) the kernel.
    """
    check_choice("kernel", kernel, KERNELS)
    check_choice("schedule", schedule, ("paper", "start"))
    if not (isinstance(seconds, (int, float)) and seconds > 0):
        raise ValueError(f"seconds must be > 0, got {seconds!r}")
    task = TaskConfig()
    tables = random_tables(experiments, n, seed=seed, task=task)
    backend = kernel

    def run(trials: int) -> tuple[float, float]:
        paper = QLearningConfig()
        decay = paper.temperature_decay * paper.trials / trials if schedule == "paper" else paper.temperature_decay
        cfg = QLearningConfig(trials=trials, steps=steps, temperature_decay=decay, block_trials=min(trials, 50))
        q = torch.zeros(experiments, n, n)
        gens = [torch.Generator().manual_seed(seed * 100_003 + b) for b in range(experiments)]
        res = (learn_fn or learn)(q, *tables, config=cfg,
                                  task=Task(target=target, reward=reward, config=task, head_offset_m=0.15),
                                  generators=gens, backend=backend, num_threads=num_threads)
        return res.steps_per_s, res.elapsed_s

    # untimed first call: it compiles and loads the kernel on a fresh machine (seconds), which
    # the timed calls would otherwise count as Q-learning and print a cost 1,000x too high
    run(1)
    trials, most = 1, QLearningConfig().trials
    while True:
        rate, elapsed = run(trials)
        if elapsed >= 0.5 * seconds or trials >= most:
            return rate
        trials = min(most, max(trials + 1, math.ceil(trials * seconds / max(elapsed, 1e-3))))


# ------------------------------------------------------------------------------------ learn
def learn(
    q_table: torch.Tensor,
    delta: torch.Tensor,
    stuck: torch.Tensor,
    fallen: torch.Tensor,
    start: torch.Tensor,
    *,
    config: QLearningConfig,
    task: Task,
    generators: Sequence[torch.Generator],
    backend: str = "auto",
    num_threads: int | None = None,
    sides: torch.Tensor | Sequence[int] | None = None,
) -> LearnResult:
    """Run ``config.trials`` Q-learning trials in each of ``B`` experiments (module docstring).

    Args:
        q_table: ``[B, S*n, n]`` float32, **updated in place** (also returned as ``result.q_table``);
            ``S`` (1, 3 or 5) target sectors in the state, row ``sector * n + posture`` (module
            docstring); ``S = 1`` is the paper's ``[B, n, n]``.
        delta, stuck, fallen: the measured transition tables (module docstring), same device;
            ``delta`` is used as float32 (converted if needed) by both backends.
        start: ``[B]`` int64 start state of every trial.
        config: :class:`QLearningConfig` (validated here).
        task: the :class:`envs.task.Task`: target, reward, task config and head offset.
        generators: one ``torch.Generator`` per experiment; experiment ``b`` draws only from
            ``generators[b]`` (on that generator's device), so the results of ``b`` do not
            depend on the batch it is in.
        backend: ``"fast"`` (C kernel, CPU; tensors elsewhere are copied to the CPU and back),
            ``"reference"`` (torch, any device) or ``"auto"`` (fast for CPU tensors when the
            kernel compiles, else reference; a failed compile warns once).
        num_threads: fast backend threads (default ``torch.get_num_threads()``, at most ``B``);
            results do not depend on it.
        sides: the moving target's side of each experiment in every trial (``[B]``, +1 left /
            -1 right; ``QDSEGAConfig.target_side="per-experiment"``), or ``None`` (default): a
            side drawn per trial from the experiment's generator (module docstring).

    Returns:
        :class:`LearnResult`; statistics are on ``q_table``'s device.
    """
    global _WARNED
    config.validate()
    _check_task(task)
    check_choice("backend", backend, BACKENDS)
    B, n, sectors = _check_tables(q_table, delta, stuck, fallen, start)
    generators = list(generators)
    if len(generators) != B:
        raise ValueError(f"generators must hold one torch.Generator per experiment ({B}), got {len(generators)}")
    if not all(isinstance(g, torch.Generator) for g in generators):
        raise ValueError("generators must be torch.Generator objects")
    sides = _check_sides(sides, B)

    if backend == "auto":
        if q_table.device.type == "cpu":
            from ._kernels import KernelUnavailable

            try:
                _kernel()
                backend = "fast"
            except KernelUnavailable as exc:
                if not _WARNED:
                    _WARNED = True
                    warnings.warn(
                        f"qdsega_torch.learning.qlearning: fast backend unavailable, using the reference ({exc})",
                        RuntimeWarning, stacklevel=2,
                    )
                backend = "reference"
        else:
            backend = "reference"

    delta = delta.to(torch.float32)  # both backends use the float32 table (the kernel's layout)
    t0 = time.perf_counter()
    N = config.trials
    if backend == "fast":
        odev = torch.device("cpu")
    else:
        odev = q_table.device
    out = LearnOutputs.zeros(B, N, sectors * n, n, odev)
    with torch.no_grad():
        if backend == "fast":
            threads = _default_threads(B) if num_threads is None else max(1, int(num_threads))
            learn_fast(q_table, delta, stuck, fallen, start, config, task, generators, out, threads, sides)
        else:
            learn_reference(q_table, delta, stuck, fallen, start, config, task, generators, out, sides)
    stats = dict(out.to(q_table.device).items())
    return LearnResult(q_table=q_table, **stats, backend=backend, elapsed_s=time.perf_counter() - t0)


# ------------------------------------------------------------------------------------ greedy
def greedy_trial(
    q_table: torch.Tensor,
    delta: torch.Tensor,
    stuck: torch.Tensor,
    fallen: torch.Tensor,
    start: torch.Tensor,
    *,
    steps: int,
    task: Task,
    side: int | torch.Tensor | None = None,
) -> GreedyResult:
    """One greedy trial per experiment: ``a = argmax Q[x, :]`` (ties: the lowest index), with
    ``x`` the state's row ``sector * n + s`` of a ``[B, S*n, n]`` table (:func:`learn`): the
    sector of the bearing observed before the step.

    Same dynamics, observation, reward and termination as :func:`learn` (``task``: the
    :class:`envs.task.Task`), no learning. ``side``:
    the moving target's side (+1 left, -1 right), an int or a ``[B]`` tensor; ``None`` means +1.
    Batched torch on ``q_table``'s device; the terminated experiments keep their last values.
    """
    _check_task(task)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    B, n, sectors = _check_tables(q_table, delta, stuck, fallen, start)
    delta = delta.to(torch.float32)  # as in learn()
    dev = q_table.device
    if side is None:
        side = 1
    side_t = torch.as_tensor(side, dtype=torch.int64, device=dev).expand(B).clone()
    if not bool(((side_t == 1) | (side_t == -1)).all()):
        raise ValueError(f"side must be +1 or -1, got {side!r}")
    config = task.config
    bidx = torch.arange(B, device=dev)
    f64 = torch.float64
    step0 = torch.zeros(B, dtype=torch.int64, device=dev)

    with torch.no_grad():
        pose = torch.zeros(B, 3, dtype=f64, device=dev)
        s = start.to(torch.int64)
        tgt = task.target_at(step0, side_t)
        d, bearing = task.observe(pose, tgt)
        d0 = d
        sec = target_sector(bearing, config, sectors=sectors)
        poses, states, sectors_, targets_, dists, bears = [pose], [s], [sec], [tgt], [d], [bearing]
        actions, rewards = [], []
        active = torch.ones(B, dtype=torch.bool, device=dev)
        counts = torch.zeros(B, n, dtype=f64, device=dev)
        taken = torch.zeros(B, dtype=torch.int64, device=dev)
        ret = torch.zeros(B, dtype=f64, device=dev)
        for t in range(steps):
            a = q_table[bidx, sec * n + s].argmax(-1)
            new_tgt = task.target_at(step0 + (t + 1), side_t)
            step = task_step(
                pose, new_tgt, d, stuck[bidx, s, a], fallen[bidx, s, a], delta=delta[bidx, s, a].double(), task=task,
            )
            new_pose, new_d, new_bearing, r, done = step
            counts[bidx, a] += active.to(f64)
            taken = taken + active.to(torch.int64)
            r = torch.where(active, r, torch.zeros_like(r))
            ret = ret + r
            actions.append(torch.where(active, a, torch.full_like(a, -1)))
            rewards.append(r)
            pose = torch.where(active[:, None], new_pose, pose)
            s = torch.where(active, a, s)
            tgt = torch.where(active[:, None], new_tgt, tgt)
            d = torch.where(active, new_d, d)
            bearing = torch.where(active, new_bearing, bearing)
            sec = target_sector(bearing, config, sectors=sectors)
            active = active & ~done
            poses.append(pose)
            states.append(s)
            sectors_.append(sec)
            targets_.append(tgt)
            dists.append(d)
            bears.append(bearing)
    return GreedyResult(
        gain=(d0 - d).to(f64),
        usage=counts / taken.clamp_min(1).to(f64)[:, None],
        poses=torch.stack(poses, 1),
        states=torch.stack(states, 1),
        sectors=torch.stack(sectors_, 1),
        actions=torch.stack(actions, 1),
        targets=torch.stack(targets_, 1),
        distances=torch.stack(dists, 1).to(f64),
        bearings=torch.stack(bears, 1).to(f64),
        rewards=torch.stack(rewards, 1),
        episode_return=ret,
        steps_taken=taken,
        terminated=~active,
        side=side_t,
        task=task,
    )
