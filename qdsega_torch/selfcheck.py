"""What is reproducible on this machine: ``python -m qdsega_torch.selfcheck [--physics] [--json FILE]``.

It prints, and exits 1 if a check that must hold everywhere fails:

1. The machine: CPU, its vector extensions, torch's build (MKL or not, CPU capability), the
   C kernel and the path its draw takes.
2. How often this machine's ``torch.exp``/``cos``/``sin``/``sqrt``/``atan2`` differ in the last
   bit from the C library's: the reason :mod:`envs.util.fpmath` exists (information, no check).
3. Must hold: :mod:`envs.util.fpmath` and the C kernel's copy agree bit for bit, ``fpmath.sqrt`` is
   the correctly rounded one, and the kernel's draw is the reference's on CDF boundaries.
4. Must hold: a Q-learning run is the same bits through the kernel's vector path, its scalar path
   and the torch reference.
5. Compared with the machine named in :data:`REFERENCE`: the same run's digest and the
   quasi-static model's table digest (both expected equal on every CPU: they use only correctly
   rounded operations and :mod:`envs.util.fpmath`), and with ``--physics`` a PyBullet table's (25
   pairs, ~10 s; PyBullet's compiled C++ may round differently on another CPU or build).
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import json
import math
import platform
import sys
import tempfile
from pathlib import Path

import torch

from envs.util import fpmath
from envs.task import Task, TaskConfig

REFERENCE = {
    "machine": "the project's CI machine: Intel Xeon, AVX-512, torch 2.13.0+cpu with MKL, pybullet 3.2.7, Linux x86-64",
    "learn": "b9eb794351b71c0a",
    "quasi_static_table": "d1f5e7f384e10e34",
    "physics_table": "2827d4867e4669f5",
}
"""The digests ``main`` reports (``"digests"`` of its ``--json``) on the machine named here
(``--physics``: all three)."""


def _digest(*tensors: torch.Tensor) -> str:
    h = hashlib.sha256()
    for t in tensors:
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def cpu_info() -> tuple[str, set[str] | None]:
    """The CPU's model name and its ``/proc/cpuinfo`` flags (None where that file cannot be read)."""
    model, flags = platform.processor() or platform.machine(), None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and ":" in line:
                model = line.split(":", 1)[1].strip()
            if line.startswith(("flags", "Features")) and ":" in line:
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return model, flags


def machine() -> dict:
    """The CPU, torch's build and the kernel's status."""
    model, flags = cpu_info()
    flags = flags or set()
    info = {
        "cpu": model, "arch": platform.machine(),
        "vector_extensions": sorted(f for f in flags if f in ("sse4_2", "avx", "avx2", "fma", "avx512f", "asimd", "sve")),
        "python": platform.python_version(), "torch": torch.__version__,
        "torch_mkl": bool(torch.backends.mkl.is_available()),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }
    from .learning.qlearning import fast_backend_available

    info["kernel"] = "compiled" if fast_backend_available() else "unavailable (reference backend only)"
    if fast_backend_available():
        from .learning.qlearning_fast import use_vector_path

        info["kernel_draw_path"] = "avx2" if use_vector_path(True) else "scalar"
    return info


def platform_functions(count: int = 100_000) -> dict:
    """Share of values where this machine's torch functions differ from the C library's."""
    g = torch.Generator().manual_seed(0)
    angle = (torch.rand(count, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    neg = -torch.rand(count, generator=g, dtype=torch.float64) * 50
    pos = torch.rand(count, generator=g, dtype=torch.float64) * 100
    y, x = torch.rand(count, generator=g, dtype=torch.float64) - 0.5, torch.rand(count, generator=g, dtype=torch.float64) - 0.5

    def share(got, fn, *args):
        want = torch.tensor([fn(*v) for v in zip(*(a.tolist() for a in args))], dtype=torch.float64)
        return float((got != want).double().mean())

    return {"exp": share(torch.exp(neg), math.exp, neg), "cos": share(torch.cos(angle), math.cos, angle),
            "sin": share(torch.sin(angle), math.sin, angle), "sqrt": share(torch.sqrt(pos), math.sqrt, pos),
            "atan2": share(torch.atan2(y, x), math.atan2, y, x)}


def fpmath_checks(count: int = 100_000) -> dict:
    """fpmath vs the kernel's copy, bit for bit; fpmath.sqrt vs the C library's."""
    g = torch.Generator().manual_seed(1)
    angle = ((torch.rand(count, generator=g, dtype=torch.float64) * 2 - 1) * 2 * math.pi).contiguous()
    neg = (-torch.rand(count, generator=g, dtype=torch.float64) * 708).contiguous()
    pos = torch.rand(count, generator=g, dtype=torch.float64) * 100
    out = {"sqrt_is_correctly_rounded": bool(torch.equal(fpmath.sqrt(pos), torch.tensor([math.sqrt(v) for v in pos.tolist()], dtype=torch.float64)))}
    from .learning.qlearning import fast_backend_available

    if fast_backend_available():
        from .learning._kernels import load_library

        lib, D = load_library("qlearning"), ctypes.POINTER(ctypes.c_double)
        ptr = lambda t: ctypes.cast(t.data_ptr(), D)  # noqa: E731
        e, c, s = torch.empty_like(neg), torch.empty_like(angle), torch.empty_like(angle)
        lib.qdsega_qlearn_test_exp.argtypes = [D, ctypes.c_int64, D]
        lib.qdsega_qlearn_test_cos_sin.argtypes = [D, ctypes.c_int64, D, D]
        lib.qdsega_qlearn_test_atan2.argtypes = [D, D, ctypes.c_int64, D]
        lib.qdsega_qlearn_test_exp(ptr(neg), count, ptr(e))
        lib.qdsega_qlearn_test_cos_sin(ptr(angle), count, ptr(c), ptr(s))
        yy, xx = (torch.sin(angle) * pos).contiguous(), (torch.cos(angle) * 3.0).contiguous()
        a = torch.empty_like(yy)
        lib.qdsega_qlearn_test_atan2(ptr(yy), ptr(xx), count, ptr(a))
        fc, fs = fpmath.cos_sin(angle)
        out["kernel_exp_is_fpmath"] = bool(torch.equal(e, fpmath.exp(neg)))
        out["kernel_cos_sin_is_fpmath"] = bool(torch.equal(c, fc) and torch.equal(s, fs))
        out["kernel_atan2_is_fpmath"] = bool(torch.equal(a, fpmath.atan2(yy, xx)))
    return out


def draw_check(rows: int = 30, n: int = 50) -> dict:
    """The kernel's draw (its approximate weights, both paths) against the reference's with the
    uniform put on CDF boundaries and one ulp either side, where only exact weights decide."""
    from .learning.qlearning import fast_backend_available
    from .learning.qlearning_reference import boltzmann_draw

    if not fast_backend_available():
        return {}
    from .learning._kernels import load_library
    from .learning.qlearning_fast import use_vector_path

    lib, F, INT = load_library("qlearning"), ctypes.POINTER(ctypes.c_float), ctypes.c_int
    draw = lib.qdsega_qlearn_test_draw
    draw.restype = ctypes.c_int64
    draw.argtypes = [F, ctypes.c_int64, ctypes.c_double, ctypes.c_double, ctypes.c_double, INT, ctypes.POINTER(INT)]
    g = torch.Generator().manual_seed(2)
    q = ((torch.rand(rows, n, generator=g) - 0.5) * 200).float()
    temps = (1.0 + torch.rand(rows, generator=g, dtype=torch.float64) * 100).tolist()
    agree, fell = True, INT(0)
    for vector in (True, False):
        use_vector_path(vector)
        for row, T in zip(q, temps):
            cdf = torch.cumsum(fpmath.exp((row.double() - row.amax().double()) / T), -1)
            for a in range(0, n - 1, 5):
                base = float(cdf[a] / cdf[-1])
                for u in (base, math.nextafter(base, 0.0), math.nextafter(base, 1.0)):
                    if 0.0 <= u < 1.0:
                        want = int(boltzmann_draw(row, T, torch.tensor(u, dtype=torch.float64)))
                        got = draw(ctypes.cast(row.data_ptr(), F), n, float(row.max()), T, u, 0, ctypes.byref(fell))
                        agree &= got == want
    use_vector_path(True)
    return {"kernel_draw_is_reference_on_cdf_boundaries": bool(agree)}


def _tables(B: int, n: int, seed: int, task: TaskConfig):
    """Transition tables from uniforms only (``torch.rand`` is exact arithmetic on the generator's
    integers; ``randn`` goes through this machine's log/cos), so they are the same everywhere."""
    g = torch.Generator().manual_seed(seed)
    delta = torch.empty(B, n, n, 3)
    delta[..., 0] = (torch.rand(B, n, n, generator=g) - 0.3) * task.unit_m
    delta[..., 1] = (torch.rand(B, n, n, generator=g) - 0.5) * 0.4 * task.unit_m
    delta[..., 2] = (torch.rand(B, n, n, generator=g) - 0.5) * 0.2
    stuck = torch.rand(B, n, n, generator=g) < 0.05
    fallen = torch.rand(B, n, n, generator=g) < 0.01
    start = torch.randint(0, n, (B,), generator=g)
    return delta, stuck, fallen, start


def learn_check() -> dict:
    """One moving-target run (adjusted reward, 3 sectors) through every backend and path."""
    from .learning.qlearning import QLearningConfig, fast_backend_available, learn

    task, B, n = TaskConfig.for_calibration("canonical-80"), 3, 10  # the unit the digests were made in
    tables = _tables(B, n, 7, task)
    cfg = QLearningConfig(trials=60, steps=40, temperature0=20.0, temperature_decay=0.05, block_trials=16)
    q0 = (torch.rand(B, 3 * n, n, generator=torch.Generator().manual_seed(8)) - 0.5) * 40

    def run(backend):
        res = learn(q0.clone(), *tables, config=cfg,
                    task=Task(target="moving", reward="adjusted", config=task, head_offset_m=0.15), backend=backend,
                    generators=[torch.Generator().manual_seed(100 + b) for b in range(B)])
        return _digest(res.q_table, res.action_counts, res.trial_return, res.trial_gain, res.bearing_counts)

    out = {"reference": run("reference")}
    if fast_backend_available():
        from .learning.qlearning_fast import use_vector_path

        had = use_vector_path(True)
        out["fast_vector_path" if had else "fast_best_path"] = run("fast")
        use_vector_path(False)
        try:
            out["fast_scalar_path"] = run("fast")
        finally:
            use_vector_path(True)
    out["backends_agree"] = len({v for k, v in out.items()}) == 1
    return out


def model_digests(physics: bool) -> dict:
    """Digests of both robot models' transition tables for a fixed population of 6 postures."""
    from envs import QuasiStaticModel
    from envs.posture import NUM_LEGS

    population = torch.randint(0, 4, (6, NUM_LEGS), generator=torch.Generator().manual_seed(11))
    qs = QuasiStaticModel().table(population)
    out = {"quasi_static_table": _digest(qs["delta"], qs["stuck"])}
    if physics:
        from envs import PostureTransitionModel

        with tempfile.TemporaryDirectory() as d:
            with PostureTransitionModel(cache_dir=d, private_cache=True) as model:
                t = model.table(population[:5])  # 25 pairs, the 5 self-pairs included
                out["physics_table"] = _digest(t["delta"], t["stuck"], t["fallen"])
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--physics", action="store_true", help="also measure 25 PyBullet pairs (~10 s)")
    parser.add_argument("--json", type=Path, default=None, help="also write the report to this file")
    args = parser.parse_args(argv)

    report = {"machine": machine(), "platform_functions_differ_from_libm": platform_functions()}
    report["must_hold"] = {**fpmath_checks(), **draw_check()}
    learned = learn_check()
    report["must_hold"]["backends_agree"] = learned.pop("backends_agree")
    report["learn_digests"] = learned
    mine = {"learn": learned["reference"], **model_digests(args.physics)}
    report["same_as_reference_machine"] = {k: (v == REFERENCE[k]) for k, v in mine.items()}
    report["digests"] = mine

    m = report["machine"]
    print(f"machine: {m['cpu']} ({m['arch']}; {', '.join(m['vector_extensions']) or 'no vector extensions listed'})")
    print(f"torch {m['torch']}: MKL {'yes' if m['torch_mkl'] else 'no'}, CPU capability {m['torch_cpu_capability']}; "
          f"C kernel {m['kernel']}" + (f", draw path {m['kernel_draw_path']}" if "kernel_draw_path" in m else ""))
    print("this machine's torch differs from the C library in the last bit for "
          + ", ".join(f"{k} {100 * v:.2f} %" for k, v in report["platform_functions_differ_from_libm"].items())
          + " of values (why envs.util.fpmath exists; nothing to fix)")
    for name, ok in report["must_hold"].items():
        print(f"  [{'ok' if ok else 'FAILED'}] {name.replace('_', ' ')}")
    print(f"compared with {REFERENCE['machine']}:")
    for name, same in report["same_as_reference_machine"].items():
        print(f"  {name.replace('_', ' ')}: {'same' if same else 'DIFFERENT'} ({mine[name]})")
    if not all(report["same_as_reference_machine"].values()):
        print("  a different physics digest means this machine's physics runs can differ from the reference "
              "machine's (README, Reproducibility); a different learn or quasi-static digest is a bug to report")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0 if all(report["must_hold"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
