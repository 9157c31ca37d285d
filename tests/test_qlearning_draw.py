"""The kernel's Boltzmann draw: approximate weights find the action, and the action is always the
reference's (:func:`qdsega_torch.learning.qlearning_reference.boltzmann_draw`: ``envs.util.fpmath``'s exp,
``cumsum``, ``searchsorted``), also where the sampled point sits on a CDF boundary and the kernel
must fall back to the exact weights. The exact weights are the same bits on every CPU, so these
hold everywhere, with or without AVX2 (both paths run where the CPU has AVX2)."""

import ctypes

import pytest
import torch

from envs.util.fpmath import exp as fp_exp
from qdsega_torch.learning import _kernels
from qdsega_torch.learning.qlearning import fast_backend_available
from qdsega_torch.learning.qlearning_reference import boltzmann_draw

pytestmark = pytest.mark.skipif(not fast_backend_available(), reason="no working C compiler")

F, D, I64, INT = ctypes.POINTER(ctypes.c_float), ctypes.POINTER(ctypes.c_double), ctypes.c_int64, ctypes.c_int


@pytest.fixture(scope="module")
def lib():
    lib = _kernels.load_library("qlearning")
    lib.qdsega_qlearn_test_fill.restype = INT
    lib.qdsega_qlearn_test_fill.argtypes = [F, I64, ctypes.c_double, ctypes.c_double, INT, D, D]
    lib.qdsega_qlearn_test_draw.restype = I64
    lib.qdsega_qlearn_test_draw.argtypes = [F, I64, ctypes.c_double, ctypes.c_double, ctypes.c_double, INT,
                                            ctypes.POINTER(INT)]
    for name in ("qdsega_qlearn_test_approx_rel", "qdsega_qlearn_test_approx_abs"):
        getattr(lib, name).restype = ctypes.c_double
    lib.qdsega_qlearn_use_vector_path.restype = INT
    lib.qdsega_qlearn_use_vector_path.argtypes = [INT]
    return lib


@pytest.fixture(params=[0, 1], ids=["scalar-path", "vector-path"])
def path(lib, request):
    """The draw's approximate weights through the scalar path (what every CPU can run) or the
    AVX2 one (skipped where the CPU has none); the CPU's best path again afterwards."""
    active = lib.qdsega_qlearn_use_vector_path(request.param)
    if request.param and not active:
        pytest.skip("no AVX2 path on this CPU")
    yield request.param
    lib.qdsega_qlearn_use_vector_path(1)


def ptr(t, kind):
    return ctypes.cast(t.data_ptr(), kind)


def random_rows(count, n, seed):
    """Q rows like a run's: ranges from ~0 to hundreds, temperatures from the schedule's 1 to 408."""
    g = torch.Generator().manual_seed(seed)
    scale = torch.exp(torch.empty(count, 1).uniform_(-3, 6, generator=g))
    rows = (torch.randn(count, n, generator=g) * scale).float()
    temps = torch.exp(torch.empty(count).uniform_(0, 6.01, generator=g)).double()
    return rows, temps


def reference_draw(row, T, u):
    """The reference backend's draw, and the CDF it uses."""
    a = boltzmann_draw(row, T, torch.tensor(u, dtype=torch.float64))
    cdf = torch.cumsum(fp_exp((row.double() - row.amax().double()) / T), dim=-1)
    return int(a), cdf


@pytest.mark.parametrize("vector", [0, 1])
@pytest.mark.parametrize("n", [50, 13, 8, 1])
def test_approximate_weights_stay_within_the_bound_the_draw_assumes(lib, vector, n):
    rel, abs_ = lib.qdsega_qlearn_test_approx_rel(), lib.qdsega_qlearn_test_approx_abs()
    rows, temps = random_rows(300, n, seed=n)
    worst = 0.0
    for row, T in zip(rows, temps.tolist()):
        md = float(row.max())
        w = torch.empty(n, dtype=torch.float64)
        bsum = torch.empty((n + 7) // 8, dtype=torch.float64)
        rc = lib.qdsega_qlearn_test_fill(ptr(row, F), n, md, T, vector, ptr(w, D), ptr(bsum, D))
        if rc == -1:
            pytest.skip("no AVX2 path on this CPU")
        exact = fp_exp((row.double() - md) / T)
        err = (w - exact).abs()
        assert bool((err <= rel * exact + abs_).all()), float((err / (rel * exact + abs_)).max())
        worst = max(worst, float((err / (rel * exact + abs_)).max()))
        blocks = torch.nn.functional.pad(w, (0, 8 * bsum.numel() - n)).reshape(-1, 8).sum(-1)
        torch.testing.assert_close(bsum, blocks.cumsum(0), rtol=1e-14, atol=0)  # P: sums of blocks 0..j
    assert worst < 0.5  # the bound has room: what it guards against is never near


@pytest.mark.parametrize("n", [50, 13, 1])
def test_draw_is_the_references_for_random_uniforms(lib, path, n):
    rows, temps = random_rows(200, n, seed=100 + n)
    g = torch.Generator().manual_seed(5)
    fell = INT(0)
    for row, T in zip(rows, temps.tolist()):
        md = float(row.max())
        for u in torch.rand(20, generator=g, dtype=torch.float64).tolist():
            want, _ = reference_draw(row, T, u)
            assert lib.qdsega_qlearn_test_draw(ptr(row, F), n, md, T, u, 1, ctypes.byref(fell)) == want
            assert lib.qdsega_qlearn_test_draw(ptr(row, F), n, md, T, u, 0, ctypes.byref(fell)) == want


def test_draw_on_cdf_boundaries_falls_back_and_is_still_the_references(lib, path):
    """u chosen so that u * c[n-1] lands on (and one ulp either side of) a CDF boundary: there the
    approximate weights cannot tell the intervals apart, so the kernel must use the exact cumsum."""
    n = 50
    rows, temps = random_rows(40, n, seed=7)
    fell = INT(0)
    fallbacks = checked = 0
    for row, T in zip(rows, temps.tolist()):
        md = float(row.max())
        _, cdf = reference_draw(row, T, 0.5)
        total = float(cdf[-1])
        for a in range(0, n - 1, 7):
            base = float(cdf[a]) / total
            for u in (base, torch.nextafter(torch.tensor(base), torch.tensor(0.0)).item(),
                      torch.nextafter(torch.tensor(base), torch.tensor(1.0)).item()):
                if not 0.0 <= u < 1.0:
                    continue
                want, _ = reference_draw(row, T, u)
                assert lib.qdsega_qlearn_test_draw(ptr(row, F), n, md, T, u, 0, ctypes.byref(fell)) == want
                fallbacks += fell.value
                checked += 1
    assert checked > 300 and fallbacks > 0.9 * checked  # these are the draws the exact path decides


def test_draws_far_from_boundaries_do_not_fall_back(lib, path):
    n = 50
    rows, temps = random_rows(100, n, seed=9)
    g = torch.Generator().manual_seed(1)
    fell = INT(0)
    count = 0
    for row, T in zip(rows, temps.tolist()):
        for u in torch.rand(50, generator=g, dtype=torch.float64).tolist():
            lib.qdsega_qlearn_test_draw(ptr(row, F), n, float(row.max()), T, u, 0, ctypes.byref(fell))
            count += fell.value
    assert count <= 25  # the bound allows <= 3e-3 of 5,000 draws (15); these rows give ~2e-3
