"""The C Q-learning backend: ``_kernels/qlearning.c`` through ctypes, one block of trials a call.

The kernel takes ONE argument, a ``struct ql_block``, mirrored here field by field by
:class:`QLBlock` (``tests/test_qlearning_kernel.py`` parses the C struct and compares names and
types; the loader compares ``sizeof``). Every threshold and coefficient of the task comes from
:class:`envs.task.TaskConfig` by field name (:data:`TASK_FIELDS`); the reward kind is
:class:`envs.task.RewardKind`, which the C ``enum ql_reward`` mirrors.
"""

from __future__ import annotations

import ctypes
import threading
from concurrent.futures import ThreadPoolExecutor

import torch

from envs.task import Task, TaskConfig

from .qlearning_inputs import LearnOutputs, draw_block, target_table

ABI_VERSION = 3
TASK_FIELDS = (
    "reach_radius", "stuck_penalty", "ahead_bin_deg", "side_bin_deg",
    "ahead_coef", "side_approach_coef", "side_recede_coef", "progress_coef",
)
"""The :class:`~envs.task.TaskConfig` fields the kernel receives under the same names."""

_P, _I64, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class QLBlock(ctypes.Structure):
    """``struct ql_block`` of ``_kernels/qlearning.c``: same fields, same order, same types."""

    _fields_ = [
        ("B", _I64), ("n", _I64), ("K", _I64), ("steps", _I64), ("num_sectors", _I64),
        ("Q", _P), ("delta", _P), ("stuck", _P), ("fallen", _P), ("start", _P),
        ("u", _P), ("side", _P), ("targets", _P), ("temps", _P),
        ("alpha", _D), ("gamma", _D),
        ("head_offset_m", _D), ("unit_m", _D),
        *((name, _D) for name in TASK_FIELDS),
        ("reward_kind", _I64),
        ("returns", _P), ("lengths", _P), ("gains", _P), ("term", _P), ("out_stride", _I64),
        ("counts", _P), ("bearings", _P),
        ("num_threads", _I64),
    ]


_KERNEL = None
_KERNEL_ERROR: str | None = None
_LOCK = threading.Lock()


def kernel():
    """The loaded kernel function ``qdsega_qlearn_block`` (compiled on first use); raises
    :class:`~qdsega_torch.learning._kernels.KernelUnavailable`."""
    global _KERNEL, _KERNEL_ERROR
    from ._kernels import KernelUnavailable, load_library

    with _LOCK:
        if _KERNEL is not None:
            return _KERNEL
        if _KERNEL_ERROR is not None:
            raise KernelUnavailable(_KERNEL_ERROR)
        try:
            lib = load_library("qlearning")
            if lib.qdsega_qlearn_abi_version() != ABI_VERSION:
                raise KernelUnavailable("qlearning kernel ABI mismatch")
            lib.qdsega_qlearn_block_size.restype = ctypes.c_int64
            size = lib.qdsega_qlearn_block_size()
            if size != ctypes.sizeof(QLBlock):
                raise KernelUnavailable(f"struct ql_block is {size} bytes in C but QLBlock {ctypes.sizeof(QLBlock)}")
        except KernelUnavailable as exc:
            _KERNEL_ERROR = str(exc)
            raise
        fn = lib.qdsega_qlearn_block
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.POINTER(QLBlock)]
        _KERNEL = fn
        return fn


def use_vector_path(enabled: bool = True) -> bool:
    """Let the kernel's draw find actions through its AVX2 approximate weights where the CPU has
    them (``True``, the default), or through the scalar path every CPU runs (``False``). The
    draws, and so the results, are the same either way; this is for tests and for checking that
    on a machine. Returns whether the AVX2 path is in use now."""
    kernel()
    from ._kernels import load_library

    lib = load_library("qlearning")
    lib.qdsega_qlearn_use_vector_path.restype = ctypes.c_int
    lib.qdsega_qlearn_use_vector_path.argtypes = [ctypes.c_int]
    return bool(lib.qdsega_qlearn_use_vector_path(int(bool(enabled))))


def _run_blocks(q, delta, stuck, fallen, start, cfg, task: Task, generators, call, sides=None):
    """The block loop around a kernel call: draw a block's inputs, then ``call(block args)``.

    The next block's uniforms are drawn (``torch.rand`` per experiment: ~15 ns per agent-step,
    a tenth of a 2-thread kernel step) while the kernel runs the current block in a helper thread
    (ctypes releases the GIL), into the other of two buffers. Each generator is still read in the
    same order, so the numbers are those of a draw-then-run loop."""
    B = q.shape[0]
    steps, K = cfg.steps, cfg.block_trials
    # the kernel works on contiguous CPU buffers; q is copied back at the end if it is not one
    qc = q if (q.device.type == "cpu" and q.is_contiguous()) else q.detach().to("cpu").contiguous()
    cpu = lambda t, dt: t.detach().to(device="cpu", dtype=dt).contiguous()  # noqa: E731
    tables = (cpu(delta, torch.float32), cpu(stuck, torch.bool), cpu(fallen, torch.bool), cpu(start, torch.int64))
    targets = target_table(steps, task)
    moving = task.moving
    blocks = [(k0, min(K, cfg.trials - k0)) for k0 in range(0, cfg.trials, K)]
    buffers = [(torch.empty(B, K, steps, dtype=torch.float64), torch.empty(B, K, dtype=torch.int64)) for _ in range(2)]

    def drawn(i):
        k0, kb = blocks[i]
        u, side = buffers[i % 2]
        if kb != K:
            u, side = torch.empty(B, kb, steps, dtype=torch.float64), torch.empty(B, kb, dtype=torch.int64)
        draw_block(generators, kb, steps, moving, u, side, sides)
        temps = cfg.temperatures(k0, kb)  # cfg.temperature(k0 + j), the same bits, in one call
        return u, side, temps

    def check(rc):
        if rc != 0:
            raise MemoryError("qlearning kernel could not allocate its scratch memory" if rc == -1
                              else f"qlearning kernel refused its arguments (code {rc})")

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="qlearn") as pool:
        inputs = drawn(0)
        for i, (k0, kb) in enumerate(blocks):
            u, side, temps = inputs
            running = pool.submit(call, qc, tables, u, side, targets, temps, k0, kb)
            try:
                inputs = drawn(i + 1) if i + 1 < len(blocks) else None
            finally:
                rc = running.result()  # the block's buffers are not reused before it is done
            check(rc)
    if qc is not q:
        q.copy_(qc)


def learn_fast(q, delta, stuck, fallen, start, cfg, task: Task, generators, out: LearnOutputs,
               num_threads: int, sides: torch.Tensor | None = None) -> None:
    """Run ``cfg.trials`` trials in the C kernel (arguments as in the reference backend;
    ``q [B, S*n, n]`` with ``S`` target sectors, passed as ``num_sectors``). The sides of the
    trials (``sides``: one per experiment, or None: drawn per trial) are drawn here in Python, as
    the reference draws them, and reach the kernel as its ``side`` array."""
    fn = kernel()
    ret, length, gain, term = out.trial_return, out.trial_steps, out.trial_gain, out.trial_terminated
    B, n = q.shape[0], q.shape[2]
    num_sectors = q.shape[1] // n
    config = task.config

    def call(qc, tables, u, side, targets, temps, k0, kb):
        delta_c, stuck_c, fallen_c, start_c = tables
        args = QLBlock(
            B=B, n=n, K=kb, steps=cfg.steps, num_sectors=num_sectors,
            Q=qc.data_ptr(), delta=delta_c.data_ptr(), stuck=stuck_c.data_ptr(), fallen=fallen_c.data_ptr(),
            start=start_c.data_ptr(), u=u.data_ptr(), side=side.data_ptr(), targets=targets.data_ptr(),
            temps=temps.data_ptr(), alpha=float(cfg.alpha), gamma=float(cfg.gamma),
            head_offset_m=task.head_offset_m, unit_m=float(config.unit_m),
            **{name: float(getattr(config, name)) for name in TASK_FIELDS},
            reward_kind=int(task.reward_kind),
            returns=ret[:, k0:].data_ptr(), lengths=length[:, k0:].data_ptr(), gains=gain[:, k0:].data_ptr(),
            term=term[:, k0:].data_ptr(), out_stride=cfg.trials, counts=out.action_counts.data_ptr(),
            bearings=out.bearing_counts.data_ptr(), num_threads=num_threads,
        )
        return fn(ctypes.byref(args))

    _run_blocks(q, delta, stuck, fallen, start, cfg, task, generators, call, sides)

