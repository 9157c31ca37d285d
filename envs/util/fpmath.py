"""Elementary functions defined by their IEEE operations: the same bits on every CPU.

``torch.exp``, ``cos``, ``sin``, ``atan2`` and ``sqrt`` on float64 run whichever code the
machine offers (Intel MKL's AVX-512 or AVX2 paths, SLEEF, the C library), and each is within an
ulp of the true value but not the same ulp: on one AVX-512 Xeon, MKL's ``exp`` differs from
glibc's in ~4.6 % of values, ``atan2`` in ~2.6 %, ``cos``/``sin`` in ~0.16 %, and MKL's
``sqrt`` is not correctly rounded in ~0.7 %. The Q-learning draw, the pose, the distance and
the bearing feed such values into decisions (which action a uniform falls on, which float32 a
Q-value rounds to, which bin a bearing is in), so a last-bit difference can change a run. The
functions here are built only from ``+``, ``-``, ``*``, ``/``, comparisons, exact
power-of-two scaling and constant tables: IEEE 754 rounds each of those correctly, so the
result is one function of the input, on any CPU, in torch (each op its own kernel: nothing is
fused into an FMA) and in the C kernel (``qdsega_torch/learning/_kernels/qlearning.c``, built with
``-ffp-contract=off``, the same operations in the same order; ``tests/test_fpmath.py`` checks
the two bit for bit). :func:`sqrt` starts from ``torch.sqrt`` and corrects it exactly.

Accuracy (measured against glibc through ``math``, ``tests/test_fpmath.py``): ``exp`` within
1 ulp on ``[-708, 709]``, ``cos``/``sin`` within 1 ulp on ``|x| <= 2 pi`` (the poses' yaw is
wrapped to ``[-pi, pi)``), ``atan2`` within 1 ulp, ``sqrt`` correctly rounded (as C's).

    exp(x) = 2^e * 2^(j/128) * e^r,   x = (128 e + j) ln2/128 + r,  |r| <= ln2/256 (about)
    cos/sin(x):  x = k pi/2 + r,  |r| <= pi/4,  fdlibm's kernel polynomials, quadrant k mod 4
    atan2(y, x): atan(|y/x|) next to 0, 1/2, 1, 3/2 or inf (fdlibm), then the quadrant
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from fractions import Fraction

import torch

__all__ = ["EXP_MIN", "EXP_MAX", "exp", "exp_scalar", "cos_sin", "atan2", "sqrt", "exp2_table", "c_table"]

EXP_MIN, EXP_MAX = -708.0, 709.0
""":func:`exp`'s domain: 0 below ``EXP_MIN`` (``exp(-708) ~ 3e-308``: a Boltzmann weight that no draw
can land on, since a row's largest weight is 1 and a uniform is 0 or >= 2^-53), inf above ``EXP_MAX``
(where ``128 x / ln 2`` needs more than 17 bits and the reduction would no longer be exact)."""

_SHIFT = float.fromhex("0x1.8p52")  # adding then subtracting it rounds a double of magnitude < 2^51 to an integer
_N = 128
_INV_LN2_N = float.fromhex("0x1.71547652b82fep+7")  # 128 / ln 2
_LN2_N_HI = float.fromhex("0x1.62e42fefa0000p-8")  # ln 2 / 128, 36 significant bits: k * hi exact for |k| < 2^17
_LN2_N_LO = float.fromhex("0x1.cf79abc9e3b3ap-47")


def exp2_table() -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``(hi, lo)``: ``hi[j]`` = 2^(j/128) rounded to the nearest double, ``lo[j]`` the rest
    rounded, from 40-digit decimal arithmetic (the same numbers wherever Python runs)."""
    hi, lo = [], []
    with localcontext() as ctx:  # not the caller's decimal context
        ctx.prec = 40
        for j in range(_N):
            v = Fraction(Decimal(2) ** (Decimal(j) / _N))
            h = float(v)  # Fraction -> float is correctly rounded
            hi.append(h)
            lo.append(float(v - Fraction(h)))
    return tuple(hi), tuple(lo)


_EXP2_HI, _EXP2_LO = exp2_table()
_CONSTANTS: dict[tuple[int, torch.device], torch.Tensor] = {}


def _constant(values: tuple[float, ...], device: torch.device) -> torch.Tensor:
    """A module-level table of floats as a float64 tensor on ``device`` (made once per device)."""
    key = (id(values), device)
    if key not in _CONSTANTS:
        _CONSTANTS[key] = torch.tensor(values, dtype=torch.float64, device=device)
    return _CONSTANTS[key]


def _pow2(e: torch.Tensor) -> torch.Tensor:
    """2^e for int64 ``e`` in the normal range, exactly (built from its bits)."""
    return ((e + 1023) << 52).view(torch.float64)


def exp(x: torch.Tensor) -> torch.Tensor:
    """``exp(x)`` on ``[EXP_MIN, EXP_MAX]`` (0 below, inf above), the same bits everywhere.

    The C kernel's ``ql_exp`` is this function operation for operation (for ``x <= 0``)."""
    if x.dtype != torch.float64:  # computed in float64, returned in x's dtype
        return exp(x.double()).to(x.dtype)
    xc = x.clamp(EXP_MIN, EXP_MAX)
    kd = (xc * _INV_LN2_N + _SHIFT) - _SHIFT
    r = (xc - kd * _LN2_N_HI) - kd * _LN2_N_LO
    k = kd.to(torch.int64)
    hi, lo = _constant(_EXP2_HI, x.device), _constant(_EXP2_LO, x.device)
    j = k & (_N - 1)
    th, tl = hi.take(j), lo.take(j)
    r2 = r * r
    q = r + r2 * (0.5 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120))))  # e^r - 1
    out = (th + (th * q + tl)) * _pow2(k >> 7)  # >> floors: k = 128 (k >> 7) + (k & 127)
    out = torch.where(x > EXP_MAX, torch.full_like(out, math.inf), out)
    return torch.where(x < EXP_MIN, torch.zeros_like(out), out)


def exp_scalar(x: float) -> float:
    """:func:`exp` of one Python float (the temperature schedule's)."""
    return float(exp(torch.tensor(float(x), dtype=torch.float64)))


# fdlibm's __kernel_sin / __kernel_cos coefficients (|r| <= pi/4)
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_HI = 1.57079632673412561417e+00  # first 33 bits of pi/2: k * hi exact for |k| < 2^20
_PIO2_LO = 6.07710050650619224932e-11
COS_SIN_MAX = 1.0e6
"""|x| up to which :func:`cos_sin`'s reduction is exact enough (``k * pi/2``'s high part is exact);
beyond it the result is still one function of ``x``, but less accurate (not checked: a check
would cost a device sync per step, and yaw is always wrapped)."""


def cos_sin(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(cos x, sin x)`` for ``|x| <= COS_SIN_MAX``, the same bits everywhere.

    The C kernel's ``ql_cos_sin`` is this function operation for operation."""
    if x.dtype != torch.float64:  # computed in float64, returned in x's dtype
        c, s = cos_sin(x.double())
        return c.to(x.dtype), s.to(x.dtype)
    kd = (x * _INV_PIO2 + _SHIFT) - _SHIFT
    r = (x - kd * _PIO2_HI) - kd * _PIO2_LO
    z = r * r
    s1, s2, s3, s4, s5, s6 = _S
    ks = r + (z * r) * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
    c1, c2, c3, c4, c5, c6 = _C
    kc = 1.0 - (0.5 * z - z * (z * (c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6)))))))
    quadrant = kd.to(torch.int64) & 3
    sin = torch.where(quadrant == 0, ks, torch.where(quadrant == 1, kc, torch.where(quadrant == 2, -ks, -kc)))
    cos = torch.where(quadrant == 0, kc, torch.where(quadrant == 1, -ks, torch.where(quadrant == 2, -kc, ks)))
    return cos, sin


# fdlibm's s_atan.c / e_atan2.c constants
_ATAN_HI = (0.0, 4.63647609000806093515e-01, 7.85398163397448278999e-01, 9.82793723247329054082e-01,
            1.57079632679489655800e+00)  # atan(0), atan(0.5), atan(1), atan(1.5), atan(inf); hi parts
_ATAN_LO = (0.0, 2.26987774529616870924e-17, 3.06161699786838301793e-17, 1.39033110312309984516e-17,
            6.12323399573676603587e-17)
_AT = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
       -3.65315727442169155270e-02, 1.62858201153657823623e-02)
_PI, _PI_LO, _PI_O_2 = 3.1415926535897931160e+00, 1.2246467991473531772e-16, 1.5707963267948965580e+00


def _atan_nonnegative(r: torch.Tensor) -> torch.Tensor:
    """fdlibm's ``atan`` for ``0 <= r <= 2^60``: ``r`` is moved next to 0, 0.5, 1, 1.5 or inf,
    where ``atan`` is known as hi + lo, and the rest is an odd polynomial::

        [0, 7/16)      atan(r)
        [7/16, 11/16)  atan(1/2) + atan((2r - 1) / (2 + r))
        [11/16, 19/16) atan(1)   + atan((r - 1) / (r + 1))
        [19/16, 39/16) atan(3/2) + atan((r - 1.5) / (1 + 1.5 r))
        [39/16, inf)   pi/2      + atan(-1 / r)
    """
    zone = ((r >= 0.4375).to(torch.int64) + (r >= 0.6875).to(torch.int64) + (r >= 1.1875).to(torch.int64)
            + (r >= 2.4375).to(torch.int64))
    one = torch.ones_like(r)
    num = torch.where(zone == 0, r, torch.where(zone == 1, 2.0 * r - 1.0, torch.where(
        zone == 2, r - 1.0, torch.where(zone == 3, r - 1.5, -one))))
    den = torch.where(zone == 0, one, torch.where(zone == 1, 2.0 + r, torch.where(
        zone == 2, r + 1.0, torch.where(zone == 3, 1.0 + 1.5 * r, r))))
    x = num / den
    z = x * x
    w = z * z
    a = _AT
    s1 = z * (a[0] + w * (a[2] + w * (a[4] + w * (a[6] + w * (a[8] + w * a[10])))))
    s2 = w * (a[1] + w * (a[3] + w * (a[5] + w * (a[7] + w * a[9]))))
    hi, lo = _constant(_ATAN_HI, r.device), _constant(_ATAN_LO, r.device)
    reduced = hi.take(zone) - ((x * (s1 + s2) - lo.take(zone)) - x)
    return torch.where(zone == 0, x - x * (s1 + s2), reduced)


def atan2(y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``atan2(y, x)`` in ``[-pi, pi]`` for finite ``y``, ``x``, the same bits everywhere (fdlibm's
    algorithm; ``atan2(+-0, x)`` is +-0 for ``x >= +0`` and +-pi for ``x <= -0``, 0/0 is +-0 or
    +-pi likewise). The C kernel's ``ql_atan2`` is this function operation for operation."""
    if y.dtype != torch.float64 or x.dtype != torch.float64:  # computed in float64
        out_dtype = torch.promote_types(y.dtype, x.dtype)
        return atan2(y.double(), x.double()).to(out_dtype)
    y, x = torch.broadcast_tensors(y, x)
    ay, ax = y.abs(), x.abs()
    ratio = ay / torch.where(ax == 0, torch.ones_like(ax), ax)
    steep = (ax == 0) | (ratio > 2.0**60)
    x_negative = torch.signbit(x)
    flat_behind = x_negative & (ratio < 2.0**-60)
    z = _atan_nonnegative(torch.where(steep | flat_behind, torch.zeros_like(ratio), ratio))
    z = torch.where(steep, torch.full_like(z, _PI_O_2 + 0.5 * _PI_LO), torch.where(flat_behind, torch.zeros_like(z), z))
    behind = torch.where(x_negative & ~steep, _PI - (z - _PI_LO), z)  # x < 0: pi - atan(|y / x|)
    out = torch.where(torch.signbit(y), -behind, behind)
    return torch.where(ay == 0, torch.where(x_negative, torch.where(torch.signbit(y), -_PI * torch.ones_like(z),
                                                                    _PI * torch.ones_like(z)), y), out)


_SPLIT = 134217729.0  # 2^27 + 1: Veltkamp's split of a double into two 26-bit halves


def _product_error(a: torch.Tensor, b: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """``a * b - p`` exactly, for ``p = a * b`` rounded (Dekker's two-product, no FMA)."""
    ca, cb = _SPLIT * a, _SPLIT * b
    ah, bh = ca - (ca - a), cb - (cb - b)
    al, bl = a - ah, b - bh
    return ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _sign_of_rest(x: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The sign of ``x - a * b``, exactly (for ``a * b`` within a factor 2 of ``x``, where
    ``x - p`` is exact; rounding ``(x - p) - e`` keeps its sign, and it is 0 only when exact)."""
    p = a * b
    return torch.sign((x - p) - _product_error(a, b, p))


SQRT_RANGE = (2.0**-900, 2.0**900)
"""Where :func:`sqrt` corrects ``torch.sqrt`` (the exact products need no subnormals or overflow);
outside, it is ``torch.sqrt``."""


def sqrt(x: torch.Tensor) -> torch.Tensor:
    """The correctly rounded square root of ``x >= 0`` (IEEE 754's, what C's ``sqrt`` returns).

    ``torch.sqrt`` on float64 goes through Intel MKL where torch is built with it, which is within
    1 ulp but not correctly rounded (about 0.7 % of values differ on one Xeon). This takes it and
    moves it to the neighbour that Tuckerman's test picks, the products compared exactly::

        y = RN(sqrt(x))  <=>  y * pred(y) < x <= y * succ(y)
    """
    if x.dtype != torch.float64:  # computed in float64, returned in x's dtype
        return sqrt(x.double()).to(x.dtype)
    y0 = torch.sqrt(x)
    up = torch.nextafter(y0, torch.full_like(y0, math.inf))
    down = torch.nextafter(y0, torch.zeros_like(y0))
    y = torch.where(_sign_of_rest(x, y0, down) <= 0, down, y0)  # x <= y0 pred(y0): y0 too large
    y = torch.where(_sign_of_rest(x, y0, up) > 0, up, y)  # x > y0 succ(y0): y0 too small
    inside = (x >= SQRT_RANGE[0]) & (x <= SQRT_RANGE[1])
    return torch.where(inside, y, y0)


def c_table() -> str:
    """The exp2 table as C initialisers (what ``qlearning.c``'s ``ql_exp2`` holds)."""
    rows = [f"    {{{h.hex()}, {l.hex()}}}," for h, l in zip(_EXP2_HI, _EXP2_LO)]
    return "static const double ql_exp2[QL_EXP_N][2] = { /* envs.util.fpmath.exp2_table() */\n" + "\n".join(rows) + "\n};"


if __name__ == "__main__":  # python -m envs.util.fpmath: print the C table
    print(c_table())
    assert math.isclose(_EXP2_HI[64], math.sqrt(2.0))
