"""``envs.util.fpmath``: one function on every CPU, the same bits in torch and in the C kernel, and
within the stated ulp of the C library's (correctly rounded in practice) functions."""

import ctypes
import math

import pytest
import torch

from envs.util import fpmath
from qdsega_torch.learning.qlearning import fast_backend_available

D = ctypes.POINTER(ctypes.c_double)
LN2_128 = math.log(2.0) / 128


def ulps(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance in units in the last place between same-signed float64 values."""
    return (a.view(torch.int64) - b.view(torch.int64)).abs()


def libm(fn, x: torch.Tensor) -> torch.Tensor:
    return torch.tensor([fn(v) for v in x.tolist()], dtype=torch.float64)


def exp_inputs() -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    every_table_entry = -torch.arange(0, 128 * 40, dtype=torch.float64) * LN2_128  # k = 0 .. -5119
    near_edges = torch.tensor([0.0, -0.0, -1e-300, -5e-324, fpmath.EXP_MIN, math.nextafter(fpmath.EXP_MIN, 0.0),
                               math.nextafter(fpmath.EXP_MIN, -1.0), -745.2, -1e308], dtype=torch.float64)
    return torch.cat([every_table_entry, every_table_entry - LN2_128 / 2, near_edges,
                      -torch.rand(50_000, generator=g, dtype=torch.float64) * 20,
                      -torch.rand(50_000, generator=g, dtype=torch.float64) * 708])


def angle_inputs() -> torch.Tensor:
    g = torch.Generator().manual_seed(1)
    quadrant_edges = torch.arange(-8, 9, dtype=torch.float64) * (math.pi / 4)
    around = torch.cat([quadrant_edges, torch.nextafter(quadrant_edges, quadrant_edges + 1),
                        torch.nextafter(quadrant_edges, quadrant_edges - 1)])
    return torch.cat([around, torch.tensor([0.0, -0.0, 1e-300, -1e-8], dtype=torch.float64),
                      (torch.rand(100_000, generator=g, dtype=torch.float64) * 2 - 1) * 2 * math.pi])


# --------------------------------------------------------------------------- accuracy
def test_exp_is_within_one_ulp_of_libm_and_zero_or_inf_outside_its_range():
    g = torch.Generator().manual_seed(3)
    x = torch.cat([exp_inputs(), torch.rand(50_000, generator=g, dtype=torch.float64) * fpmath.EXP_MAX,
                   torch.tensor([fpmath.EXP_MAX], dtype=torch.float64)])
    got = fpmath.exp(x)
    inside = (x >= fpmath.EXP_MIN) & (x <= fpmath.EXP_MAX)
    assert int(ulps(got[inside], libm(math.exp, x[inside])).max()) <= 1
    assert bool((got[x < fpmath.EXP_MIN] == 0).all()) and bool((got[inside] > 0).all())
    assert fpmath.exp(torch.tensor([709.5, math.inf], dtype=torch.float64)).isinf().all()
    assert fpmath.exp_scalar(0.0) == 1.0 and fpmath.exp_scalar(1.0) == math.e


def test_cos_sin_are_within_one_ulp_of_libm():
    x = angle_inputs()
    c, s = fpmath.cos_sin(x)
    mc, ms = libm(math.cos, x), libm(math.sin, x)
    # ulps between same-signed values; near a zero of cos/sin compare absolutely
    for got, want in ((c, mc), (s, ms)):
        big = want.abs() > 1e-3
        assert int(ulps(got[big], want[big]).max()) <= 1
        assert float((got - want).abs().max()) <= 2.3e-16


def test_sqrt_is_the_correctly_rounded_one():
    g = torch.Generator().manual_seed(2)
    x = torch.cat([torch.rand(100_000, generator=g, dtype=torch.float64) * 10.0 ** e for e in (-12, 0, 3)])
    squares = torch.arange(1, 20_000, dtype=torch.float64) ** 2
    x = torch.cat([x, squares, torch.nextafter(squares, squares + 1), torch.nextafter(squares, squares - 1),
                   torch.tensor([0.0, 1e-310, 1e300], dtype=torch.float64)])
    assert torch.equal(fpmath.sqrt(x), libm(math.sqrt, x))


def test_exp2_table_is_the_nearest_doubles():
    hi, lo = fpmath.exp2_table()
    assert hi[0] == 1.0 and lo[0] == 0.0 and hi[64] == math.sqrt(2.0)  # sqrt is correctly rounded
    for j in (1, 37, 100, 127):
        assert abs(hi[j] - 2.0 ** (j / 128)) <= math.ulp(hi[j]) / 2 + math.ulp(hi[j]) / 2  # pow within 1/2 ulp
        assert abs(lo[j]) <= math.ulp(hi[j]) / 2


def test_other_dtypes_are_computed_in_float64():
    x = torch.tensor([-0.5, -3.0])
    assert fpmath.exp(x).dtype == torch.float32
    torch.testing.assert_close(fpmath.exp(x), torch.exp(x))
    c, s = fpmath.cos_sin(torch.tensor([0.5]))
    assert c.dtype == s.dtype == torch.float32


def test_a_value_is_the_same_alone_and_inside_a_batch():
    x = angle_inputs()[:3000]
    c, s = fpmath.cos_sin(x)
    alone = [fpmath.cos_sin(x[i : i + 1]) for i in range(0, 3000, 7)]
    assert torch.equal(torch.cat([a[0] for a in alone]), c[::7]) and torch.equal(torch.cat([a[1] for a in alone]), s[::7])
    e = exp_inputs()[:3000]
    assert torch.equal(torch.cat([fpmath.exp(e[i : i + 1]) for i in range(0, 3000, 7)]),
                       fpmath.exp(e)[::7])
    # torch.atan2 itself differs between an element alone and inside a batch (its vector and
    # scalar code paths); fpmath.atan2 is elementwise arithmetic, the same either way
    y, xx = atan2_inputs()
    y, xx = y[:3000], xx[:3000]
    assert torch.equal(torch.cat([fpmath.atan2(y[i : i + 1], xx[i : i + 1]) for i in range(0, 3000, 7)]),
                       fpmath.atan2(y, xx)[::7])


# --------------------------------------------------------------------------- the kernel's copy
@pytest.fixture(scope="module")
def lib():
    if not fast_backend_available():
        pytest.skip("no working C compiler")
    from qdsega_torch.learning import _kernels

    lib = _kernels.load_library("qlearning")
    lib.qdsega_qlearn_test_exp.argtypes = [D, ctypes.c_int64, D]
    lib.qdsega_qlearn_test_cos_sin.argtypes = [D, ctypes.c_int64, D, D]
    return lib


def ptr(t):
    return ctypes.cast(t.data_ptr(), D)


def test_kernel_exp_is_fpmath_bit_for_bit(lib):
    x = exp_inputs().contiguous()
    out = torch.empty_like(x)
    lib.qdsega_qlearn_test_exp(ptr(x), x.numel(), ptr(out))
    assert torch.equal(out, fpmath.exp(x))


def test_kernel_cos_sin_are_fpmath_bit_for_bit(lib):
    x = angle_inputs().contiguous()
    c, s = torch.empty_like(x), torch.empty_like(x)
    lib.qdsega_qlearn_test_cos_sin(ptr(x), x.numel(), ptr(c), ptr(s))
    want_c, want_s = fpmath.cos_sin(x)
    assert torch.equal(c, want_c) and torch.equal(s, want_s)


def test_kernel_source_holds_fpmath_table():
    from qdsega_torch.learning import _kernels

    assert fpmath.c_table() in _kernels.source_path("qlearning").read_text()


def atan2_inputs() -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(4)
    y = torch.cat([(torch.rand(60_000, generator=g, dtype=torch.float64) - 0.5) * 10.0 ** e for e in (-6, 0, 6)])
    x = torch.cat([(torch.rand(60_000, generator=g, dtype=torch.float64) - 0.5) for _ in range(3)])
    # each zone's edges of |y / x| (7/16, 11/16, 19/16, 39/16), the axes, signed zeros, extremes
    edges = torch.tensor([0.4375, 0.6875, 1.1875, 2.4375], dtype=torch.float64)
    ey = torch.cat([edges, torch.nextafter(edges, edges + 1), torch.nextafter(edges, edges - 1)])
    special_y = torch.tensor([0.0, -0.0, 0.0, -0.0, 1.0, -1.0, 1.0, -1.0, 1e-300, 1e300, -1e-300, 3.0], dtype=torch.float64)
    special_x = torch.tensor([1.0, 1.0, -1.0, -1.0, 0.0, 0.0, -0.0, -0.0, -1.0, 1e-10, -1e300, -1e-300], dtype=torch.float64)
    y = torch.cat([y, ey, -ey, ey, special_y])
    x = torch.cat([x, torch.ones_like(ey), torch.ones_like(ey), -torch.ones_like(ey), special_x])
    return y.contiguous(), x.contiguous()


def test_atan2_is_within_one_ulp_of_libm_with_its_signed_zeros_and_axes():
    y, x = atan2_inputs()
    got, want = fpmath.atan2(y, x), torch.tensor([math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist())],
                                                 dtype=torch.float64)
    assert int(ulps(got, want).max()) <= 1
    assert torch.equal(torch.signbit(got), torch.signbit(want))


def test_kernel_atan2_is_fpmath_bit_for_bit(lib):
    y, x = atan2_inputs()
    out = torch.empty_like(y)
    lib.qdsega_qlearn_test_atan2.argtypes = [D, D, ctypes.c_int64, D]
    lib.qdsega_qlearn_test_atan2(ptr(y), ptr(x), y.numel(), ptr(out))
    assert torch.equal(out, fpmath.atan2(y, x))
