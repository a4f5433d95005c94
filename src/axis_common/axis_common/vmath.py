"""Branch-free ``exp``, ``tanh``, ``sin`` and ``cos`` for the compiled kernels: one implementation
in every path, so that a lane of the lane-wise kernels equals the scalar kernel bit for bit.

Main entries: :func:`vexp`, :func:`vtanh`, :func:`vsincos` (and :func:`vsin`, :func:`vcos`).
Why not the C library's: a loop over lanes that calls ``math.tanh`` cannot be vectorised (a call
per lane), and a vectorised math library gives other bits than the scalar call. These forms
are arithmetic and selects only, so LLVM turns a loop over lanes into SIMD code and the scalar
call computes exactly the same operations: docs/ARCHITECTURE.md, "Lanes".

The forms are Cephes' (S. L. Moshier, *Methods and Programs for Mathematical Functions*, 1989):

- ``exp``: ``x = n ln 2 + r`` (``ln 2`` in two parts), ``e^r`` by the Pade form
  ``1 + 2 r P(r^2) / (Q(r^2) - r P(r^2))``, times ``2^n`` built from a table; ``x``
  clamped to [-708, 709] (no overflow to inf, no subnormals);
- ``tanh``: ``x + x^3 P(x^2)/Q(x^2)`` below ``|x| = 0.625``, ``1 - 2/(e^{2|x|} + 1)`` above
  (``|x|`` clamped at 20: ``tanh`` rounds to 1 from 19.1 on); NaN stays NaN;
- ``sin``/``cos``: reduction by ``pi/4`` in three parts (exact for ``|x| < 2^30``), the two
  minimax polynomials on [-pi/4, pi/4] and the octant's selection.

Accuracy (test/test_vmath.py, against the 80-bit ``long double`` functions): at most 2 ulp of
the exact value for ``exp`` on [-700, 700], ``tanh`` on [-30, 30] and ``sin``/``cos`` on
``|x| <= 1e6``; the C library's are within 1 ulp. Beyond ``|x| = 2^30`` the reduction of
``sin``/``cos`` loses precision (the kernels' arguments are ``omega t + phase``: an angular
frequency of 100 rad/s over 10^7 s); from ``|x| = 2^30 10^6`` on, and for inf and NaN, they
are NaN. No rclpy.
"""
from __future__ import annotations

import math

import numpy as np

from axis_common.jit import njit

__all__ = ["vexp", "vtanh", "vsincos", "vsin", "vcos", "exp_of", "tanh_of", "sincos_of", "sin_of",
           "SIN_COS_EXACT_BELOW"]

#: |x| below which the reduction of :func:`vsincos` is exact (2^30)
SIN_COS_EXACT_BELOW = 1073741824.0


#: 2^n for n = -1022 .. 1023, exact (numba compiles a global array in as a constant; a gather
#: across lanes, where a bit cast of the exponent would need numba at import)
_POW2 = np.array([2.0 ** k for k in range(-1022, 1024)])
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93145751953125e-1
_LN2_LO = 1.42860682030941723212e-6


@njit(cache=True, error_model="numpy", inline="always")
def _exp_reduced(x):
    """``(e^r, n)`` with ``x = n ln 2 + r``, ``|r| <= ln 2 / 2`` (Cephes' Pade form)."""
    n = math.floor(x * _LOG2E + 0.5)
    r = x - n * _LN2_HI
    r = r - n * _LN2_LO
    rr = r * r
    px = r * ((1.26177193074810590878e-4 * rr + 3.02994407707441961300e-2) * rr
              + 9.99999999999999999910e-1)
    q = (((3.00198505138664455042e-6 * rr + 2.52448340349684104192e-3) * rr
          + 2.27265548208155028766e-1) * rr + 2.00000000000000000009e0)
    return 1.0 + 2.0 * (px / (q - px)), n


@njit(cache=True, error_model="numpy", inline="always")
def vexp(x):
    """``e^x`` (``x`` clamped to [-708, 709]; NaN gives NaN)."""
    x = 709.0 if x > 709.0 else (-708.0 if x < -708.0 else x)
    e, n = _exp_reduced(x)
    # a NaN x: n is NaN, its integer conversion arbitrary, e is NaN and so is the product
    n = 0.0 if n != n else n
    return e * _POW2[np.int64(n) + 1022]


@njit(cache=True, error_model="numpy", inline="always")
def _exp_tanh(x):
    """``e^x`` for ``0 <= x <= 40`` (:func:`vtanh`'s range): ``2^n`` as the integer ``1 << n``
    converted (exact), no table (a table lookup is a gather across lanes: a third of the
    plant step's time when every ``tanh`` did one)."""
    e, n = _exp_reduced(x)
    return e * float(np.int64(1) << np.int64(n))


@njit(cache=True, error_model="numpy", inline="always")
def vtanh(x):
    """``tanh(x)``."""
    a = abs(x)
    z = x * x
    small = x + x * z * (((-9.64399179425052238628e-1 * z - 9.92877231001918586564e1) * z
                          - 1.61468768441708447952e3)
                         / (((z + 1.12811678491632931402e2) * z + 2.23548839060100448583e3) * z
                            + 4.84406305325125486048e3))
    big = 1.0 - 2.0 / (_exp_tanh(2.0 * (20.0 if a > 20.0 else a)) + 1.0)
    big = big if x >= 0.0 else -big
    return big if a >= 0.625 else small  # NaN: small (NaN)


_PIO4_1 = 7.85398125648498535156e-1
_PIO4_2 = 3.77489470793079817668e-8
_PIO4_3 = 2.69515142907905952645e-15
_FOUR_OVER_PI = 1.27323954473516268615


@njit(cache=True, error_model="numpy", inline="always")
def vsincos(x):
    """``(sin(x), cos(x))`` with one reduction."""
    a = abs(x)
    a = 0.0 if not a < SIN_COS_EXACT_BELOW * 1e6 else a  # keep the integer conversion defined
    j = np.int64(a * _FOUR_OVER_PI)
    j = j + (j & 1)
    yj = float(j)
    j = j & 7
    z = ((a - yj * _PIO4_1) - yj * _PIO4_2) - yj * _PIO4_3
    zz = z * z
    ps = z + z * zz * (((((1.58962301576546568060e-10 * zz - 2.50507477628578072866e-8) * zz
                          + 2.75573136213857245213e-6) * zz - 1.98412698295895385996e-4) * zz
                        + 8.33333333332211858878e-3) * zz - 1.66666666666666307295e-1)
    pc = 1.0 - 0.5 * zz + zz * zz * (((((-1.13585365213876817300e-11 * zz
                                         + 2.08757008419747316778e-9) * zz
                                        - 2.75573141792967388112e-7) * zz
                                       + 2.48015872888517045348e-5) * zz
                                      - 1.38888888888730564116e-3) * zz
                                     + 4.16666666666665929218e-2)
    # the octant j in {0, 2, 4, 6}: sin = ps, pc, -ps, -pc; cos = pc, -ps, -pc, ps
    s = ps if j == 0 else (pc if j == 2 else (-ps if j == 4 else -pc))
    c = pc if j == 0 else (-ps if j == 2 else (-pc if j == 4 else ps))
    s = s if x >= 0.0 else -s
    bad = not abs(x) < SIN_COS_EXACT_BELOW * 1e6  # inf, NaN, or beyond any use
    return (math.nan if bad else s), (math.nan if bad else c)


@njit(cache=True, error_model="numpy", inline="always")
def vsin(x):
    """``sin(x)`` (:func:`vsincos`)."""
    return vsincos(x)[0]


@njit(cache=True, error_model="numpy", inline="always")
def vcos(x):
    """``cos(x)`` (:func:`vsincos`)."""
    return vsincos(x)[1]


# Not inlined: the scalar kernels call these (the same arithmetic, so the same bits). numba's
# inlining of every call site of the forms above into a kernel with many of them (the plant step:
# 24 tanh) made a cold compile about 4x slower; the lane kernels inline the forms above (their
# loops are vectorised only then).


@njit(cache=True, error_model="numpy")
def exp_of(x):
    """:func:`vexp`, not inlined."""
    return vexp(x)


@njit(cache=True, error_model="numpy")
def tanh_of(x):
    """:func:`vtanh`, not inlined."""
    return vtanh(x)


@njit(cache=True, error_model="numpy")
def sincos_of(x):
    """:func:`vsincos`, not inlined."""
    return vsincos(x)


@njit(cache=True, error_model="numpy")
def sin_of(x):
    """:func:`vsin`, not inlined."""
    return vsincos(x)[0]
