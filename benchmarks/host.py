"""The machine a benchmark ran on, recorded beside its figures (``recipes/benchmark.py`` adds it to every
run): the CPU model and the vector extensions the kernels can use, the cores, and the load when the run
started. Speed figures are only comparable between runs whose ``host`` agrees."""

from __future__ import annotations

import os
import platform

import torch

from qdsega_torch.selfcheck import cpu_info

SIMD_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f")
"""The ``/proc/cpuinfo`` flags that decide which code paths the C kernels and torch take."""


def describe() -> dict:
    """``{"cpu", "simd": {flag: bool}, "cpus", "load_avg_1min", "python", "torch", "platform"}``; ``simd`` is
    None where ``/proc/cpuinfo`` is not readable (not Linux)."""
    model, flags = cpu_info()
    return {"cpu": model or None, "simd": None if flags is None else {f: f in flags for f in SIMD_FLAGS},
            "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
            "python": platform.python_version(), "torch": torch.__version__, "platform": platform.platform()}
