"""Prototype: branch-free exp/tanh/sin in numba, scalar and across lanes."""
import math, numpy as np, numba
from numba import njit, types
from numba.extending import intrinsic
from llvmlite import ir

@intrinsic
def _i2f(typingctx, i):
    sig = types.float64(types.int64)
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return sig, codegen

LOG2E = 1.4426950408889634
C1 = 6.93145751953125e-1
C2 = 1.42860682030941723212e-6

@njit(inline="always", error_model="numpy")
def vexp(x):
    # Cephes exp: x = n ln2 + r, Pade form on r, times 2^n (n from the bits)
    x = min(max(x, -708.0), 709.0)
    n = math.floor(x * LOG2E + 0.5)
    r = x - n * C1
    r = r - n * C2
    xx = r * r
    px = r * ((1.26177193074810590878e-4 * xx + 3.02994407707441961300e-2) * xx
              + 9.99999999999999999910e-1)
    q = (((3.00198505138664455042e-6 * xx + 2.52448340349684104192e-3) * xx
          + 2.27265548208155028766e-1) * xx + 2.00000000000000000009e0)
    e = 1.0 + 2.0 * (px / (q - px))
    return e * _i2f((np.int64(n) + 1023) << 52)

@njit(inline="always", error_model="numpy")
def vtanh(x):
    a = abs(x)
    z = x * x
    small = x + x * z * (((-9.64399179425052238628e-1 * z - 9.92877231001918586564e1) * z
                          - 1.61468768441708447952e3)
                         / (((z + 1.12811678491632931402e2) * z + 2.23548839060100448583e3) * z
                            + 4.84406305325125486048e3))
    big = 1.0 - 2.0 / (vexp(2.0 * min(a, 22.0)) + 1.0)
    big = big if x >= 0.0 else -big
    return small if a < 0.625 else big

DP1 = 7.85398125648498535156e-1
DP2 = 3.77489470793079817668e-8
DP3 = 2.69515142907905952645e-15
S = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
     -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1)
C = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
     2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2)

@njit(inline="always", error_model="numpy")
def vsin(x):
    sign = 1.0 if x >= 0.0 else -1.0
    a = abs(x)
    j = np.int64(a * 1.27323954473516268615)
    j = j + (j & 1)
    yj = float(j)
    j = j & 7
    sign = -sign if j > 3 else sign
    j = j - 4 if j > 3 else j
    z = ((a - yj * DP1) - yj * DP2) - yj * DP3
    zz = z * z
    ps = z + z * zz * (((((S[0] * zz + S[1]) * zz + S[2]) * zz + S[3]) * zz + S[4]) * zz + S[5])
    pc = 1.0 - 0.5 * zz + zz * zz * (((((C[0] * zz + C[1]) * zz + C[2]) * zz + C[3]) * zz + C[4]) * zz + C[5])
    v = pc if (j == 1 or j == 2) else ps
    return sign * v

@njit(error_model="numpy")
def lanes_tanh(x, out):
    for i in range(x.size):
        out[i] = vtanh(x[i])

@njit(error_model="numpy")
def lanes_sin(x, out):
    for i in range(x.size):
        out[i] = vsin(x[i])

@njit(error_model="numpy")
def lanes_exp(x, out):
    for i in range(x.size):
        out[i] = vexp(x[i])

@njit(error_model="numpy")
def lanes_libm_tanh(x, out):
    for i in range(x.size):
        out[i] = math.tanh(x[i])

@njit(error_model="numpy")
def lanes_libm_sin(x, out):
    for i in range(x.size):
        out[i] = math.sin(x[i])

@njit(error_model="numpy")
def scalar_tanh(x):  # one at a time (not inlined into a loop the vectoriser sees)
    return vtanh(x)
