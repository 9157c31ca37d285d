"""The baseline Q-learning kernel (``qlearning_baseline.c``), timed beside the library's kernel
by :mod:`benchmarks.qlearning` so that the speed-up is a ratio of one run.

``qlearning_baseline.c`` runs the same trial as ``qdsega_torch/learning/_kernels/qlearning.c``
the plain way (libm's functions, the whole row of Boltzmann weights at every step, a linear CDF
search) with the default task's reward bins and coefficients written into the code, so it runs
only the default :class:`~envs.task.TaskConfig` and the posture-only ``[B, n, n]`` Q-table. It
takes its arguments one by one. :func:`qdsega_torch.learning._kernels.load_library` builds it
from this folder (``source=``); the block loop around each call is the library kernel's
(:func:`qdsega_torch.learning.qlearning_fast._run_blocks`), so both read the same random numbers.
"""

from __future__ import annotations

import ctypes
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from envs.task import Task, TaskConfig
from qdsega_torch.learning._kernels import load_library
from qdsega_torch.learning.qlearning_fast import TASK_FIELDS, _run_blocks

SOURCE = Path(__file__).with_name("qlearning_baseline.c")

_KERNEL = None
_LOCK = threading.Lock()


def kernel():
    """The loaded baseline function ``qdsega_qlearn_block`` (compiled on first use); raises
    :class:`~qdsega_torch.learning._kernels.KernelUnavailable`."""
    global _KERNEL
    with _LOCK:
        if _KERNEL is None:
            fn = load_library("qlearning_baseline", source=SOURCE).qdsega_qlearn_block
            P, I64, D, INT = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double, ctypes.c_int
            fn.restype = INT
            fn.argtypes = [I64, I64, I64, I64] + [P] * 9 + [D] * 6 + [INT] + [P] * 4 + [I64] + [P] * 2 + [INT]
            _KERNEL = fn
        return _KERNEL


@dataclass
class BaselineResult:
    """What :func:`learn_baseline` returns: enough for
    :func:`qdsega_torch.learning.qlearning.measure_rate`."""

    agent_steps: int
    elapsed_s: float

    @property
    def steps_per_s(self) -> float:
        return self.agent_steps / max(self.elapsed_s, 1e-12)


def learn_baseline(q_table, delta, stuck, fallen, start, *, config, task: Task, generators, backend=None,
                   num_threads: int | None = None) -> BaselineResult:
    """Run ``config.trials`` trials in the baseline kernel, called as
    :func:`qdsega_torch.learning.qlearning.learn` is (``backend`` is ignored) on CPU tensors;
    ``q_table`` is updated in place. Timed like ``learn``: from the output buffers to the end."""
    config.validate()
    if not isinstance(task, Task):
        raise TypeError(f"task must be an envs.task.Task, got {type(task).__name__}")
    default, cfg = TaskConfig(), task.config
    if any(getattr(cfg, f) != getattr(default, f) for f in TASK_FIELDS if f not in ("reach_radius", "stuck_penalty")):
        raise ValueError("the baseline kernel knows only the paper's reward bins and coefficients")
    if q_table.ndim != 3 or q_table.shape[1] != q_table.shape[2]:
        raise ValueError("the baseline kernel knows only the posture-only [B, n, n] Q-table")
    fn = kernel()
    B, n = q_table.shape[0], q_table.shape[1]
    generators = list(generators)
    threads = max(1, min(B, torch.get_num_threads())) if num_threads is None else max(1, int(num_threads))
    head = task.head_offset_m
    delta = delta.to(torch.float32)
    t0 = time.perf_counter()
    N = config.trials
    ret, length, gain, term = (torch.zeros(B, N, dtype=dt) for dt in (torch.float64, torch.int64, torch.float64,
                                                                        torch.bool))
    counts, bearings = torch.zeros(B, n, n, dtype=torch.int64), torch.zeros(B, 3, dtype=torch.int64)

    def call(qc, tables, u, side, targets, temps, k0, kb):
        delta_c, stuck_c, fallen_c, start_c = tables
        return fn(
            B, n, kb, config.steps,
            qc.data_ptr(), delta_c.data_ptr(), stuck_c.data_ptr(), fallen_c.data_ptr(), start_c.data_ptr(),
            u.data_ptr(), side.data_ptr(), targets.data_ptr(), temps.data_ptr(),
            float(config.alpha), float(config.gamma), head, float(cfg.unit_m),
            float(cfg.reach_radius), float(cfg.stuck_penalty), int(task.reward_kind),
            ret[:, k0:].data_ptr(), length[:, k0:].data_ptr(), gain[:, k0:].data_ptr(), term[:, k0:].data_ptr(),
            N, counts.data_ptr(), bearings.data_ptr(), threads,
        )

    with torch.no_grad():
        _run_blocks(q_table, delta, stuck, fallen, start, config, task, generators, call)
    elapsed = time.perf_counter() - t0
    return BaselineResult(agent_steps=int(length.sum()), elapsed_s=elapsed)
