import math, numpy as np
from numba import njit
from vmath import vsin, vtanh
W = 64  # lanes per block: a compile-time constant (LLVM groups the rows' run-time checks)
from axis_common.physics import PLANT_VECTOR
I = {n: i for i, n in enumerate(PLANT_VECTOR)}
_H, _KQ, _A, _V01, _V02, _VMIN, _INV_M, _BETA, _PS, _PR, _C1, _C2, _C3 = (I[n] for n in (
    "substep", "flow_gain", "piston_area", "chamber1_volume", "chamber2_volume",
    "minimum_chamber_volume", "inverse_mass", "bulk_modulus", "supply_pressure",
    "return_pressure", "friction_shape_c1", "friction_shape_c2", "friction_shape_c3"))
_P0 = I["viscous_friction.offset"]

@njit(inline="always", error_model="numpy")
def prof(o, a, w, ph, t):
    # offset + amplitude sin(w t + phase); a zero amplitude: the offset (a select)
    s = vsin(w * t + ph)
    return o + a * s if a != 0.0 else o

@njit(inline="always", error_model="numpy")
def rhs(A, beta, Ps, Pr, c1_, c2_, c3_, im, V01, V02, y, v, P1, P2, kq_u, pos, a1, a2, a3, f, Ct, D1, D2):
    dP = P1 - P2
    dv = (A * dP - a1 * v - a2 * vtanh(c1_ * v)
          - a3 * (vtanh(c2_ * v) - vtanh(c3_ * v)) + f) * im
    q1 = kq_u * math.sqrt(abs(Ps - P1) if pos else abs(P1 - Pr))
    q2 = kq_u * math.sqrt(abs(P2 - Pr) if pos else abs(Ps - P2))
    Av = A * v
    leak = Ct * dP
    dP1 = beta * (-Av - leak + D1 + q1) / (V01 + A * y)
    dP2 = beta * (Av + leak + D2 - q2) / (V02 - A * y)
    return v, dv, dP1, dP2

def make_step(W):
    """The plant step over W lanes (W a compile-time constant: 1 for the single run)."""
    @njit(error_model="numpy")
    def step(Pf, Xf, U, tk, substeps):
        L = W
        for j in range(substeps):
            for l in range(W):
                h = Pf[(_H) * L + l]
                half, sixth = 0.5 * h, h / 6.0
                y, v, P1, P2 = Xf[0 * L + l], Xf[1 * L + l], Xf[2 * L + l], Xf[3 * L + l]
                u = U[l]
                kq_u, pos = Pf[(_KQ) * L + l] * u, u >= 0.0
                A, beta, Ps, Pr = Pf[(_A) * L + l], Pf[(_BETA) * L + l], Pf[(_PS) * L + l], Pf[(_PR) * L + l]
                c1_, c2_, c3_, im, V01, V02 = Pf[(_C1) * L + l], Pf[(_C2) * L + l], Pf[(_C3) * L + l], Pf[(_INV_M) * L + l], Pf[(_V01) * L + l], Pf[(_V02) * L + l]
                ta, tm, tb = tk + j * h, tk + (j + 0.5) * h, tk + (j + 1) * h
                b = _P0
                o1, m1, w1, f1 = Pf[(b) * L + l], Pf[(b+1) * L + l], Pf[(b+2) * L + l], Pf[(b+3) * L + l]
                o2, m2, w2, f2 = Pf[(b+4) * L + l], Pf[(b+5) * L + l], Pf[(b+6) * L + l], Pf[(b+7) * L + l]
                o3, m3, w3, f3 = Pf[(b+8) * L + l], Pf[(b+9) * L + l], Pf[(b+10) * L + l], Pf[(b+11) * L + l]
                o4, m4, w4, f4 = Pf[(b+12) * L + l], Pf[(b+13) * L + l], Pf[(b+14) * L + l], Pf[(b+15) * L + l]
                o5, m5, w5, f5 = Pf[(b+16) * L + l], Pf[(b+17) * L + l], Pf[(b+18) * L + l], Pf[(b+19) * L + l]
                o6, m6, w6, f6 = Pf[(b+20) * L + l], Pf[(b+21) * L + l], Pf[(b+22) * L + l], Pf[(b+23) * L + l]
                o7, m7, w7, f7 = Pf[(b+24) * L + l], Pf[(b+25) * L + l], Pf[(b+26) * L + l], Pf[(b+27) * L + l]
                a1, a2, a3, f, Ct, D1, D2 = (prof(o1, m1, w1, f1, ta), prof(o2, m2, w2, f2, ta), prof(o3, m3, w3, f3, ta), prof(o4, m4, w4, f4, ta), prof(o5, m5, w5, f5, ta), prof(o6, m6, w6, f6, ta), prof(o7, m7, w7, f7, ta))
                b1, b2, b3, g, Ct2, E1, E2 = (prof(o1, m1, w1, f1, tm), prof(o2, m2, w2, f2, tm), prof(o3, m3, w3, f3, tm), prof(o4, m4, w4, f4, tm), prof(o5, m5, w5, f5, tm), prof(o6, m6, w6, f6, tm), prof(o7, m7, w7, f7, tm))
                c1, c2, c3, gg, Ct3, F1, F2 = (prof(o1, m1, w1, f1, tb), prof(o2, m2, w2, f2, tb), prof(o3, m3, w3, f3, tb), prof(o4, m4, w4, f4, tb), prof(o5, m5, w5, f5, tb), prof(o6, m6, w6, f6, tb), prof(o7, m7, w7, f7, tb))
                k1y, k1v, k1a, k1b = rhs(A, beta, Ps, Pr, c1_, c2_, c3_, im, V01, V02, y, v, P1, P2, kq_u, pos, a1, a2, a3, f, Ct, D1, D2)
                k2y, k2v, k2a, k2b = rhs(A, beta, Ps, Pr, c1_, c2_, c3_, im, V01, V02, y + half * k1y, v + half * k1v, P1 + half * k1a, P2 + half * k1b, kq_u, pos, b1, b2, b3, g, Ct2, E1, E2)
                k3y, k3v, k3a, k3b = rhs(A, beta, Ps, Pr, c1_, c2_, c3_, im, V01, V02, y + half * k2y, v + half * k2v, P1 + half * k2a, P2 + half * k2b, kq_u, pos, b1, b2, b3, g, Ct2, E1, E2)
                k4y, k4v, k4a, k4b = rhs(A, beta, Ps, Pr, c1_, c2_, c3_, im, V01, V02, y + h * k3y, v + h * k3v, P1 + h * k3a, P2 + h * k3b, kq_u, pos, c1, c2, c3, gg, Ct3, F1, F2)
                ny = y + sixth * (k1y + 2.0 * (k2y + k3y) + k4y)
                nv = v + sixth * (k1v + 2.0 * (k2v + k3v) + k4v)
                n1 = P1 + sixth * (k1a + 2.0 * (k2a + k3a) + k4a)
                n2 = P2 + sixth * (k1b + 2.0 * (k2b + k3b) + k4b)
                bad = not (math.isfinite(ny) and math.isfinite(nv) and math.isfinite(n1) and math.isfinite(n2) and V01 + A * ny > Pf[(_VMIN) * L + l] and V02 - A * ny > Pf[(_VMIN) * L + l])
                live = Xf[4 * L + l] == 0.0
                Xf[0 * L + l] = ny if live else y
                Xf[1 * L + l] = nv if live else v
                Xf[2 * L + l] = n1 if live else P1
                Xf[3 * L + l] = n2 if live else P2
                Xf[4 * L + l] = Xf[4 * L + l] if not live else (1.0 if bad else 0.0)

    return step


lanes_step_w = make_step(64)
lane_step = make_step(1)


@njit(error_model="numpy")
def lanes_run(P, X, n, T, substeps, code):
    L = X.shape[1]
    U = np.empty(W)
    for b in range(0, L, W):
        Pb = np.ascontiguousarray(P[:, b:b + W])
        Xb = np.ascontiguousarray(X[:, b:b + W])
        for k in range(n):
            for l in range(W):
                U[l] = 0.001 * math.sin(k * 1e-3 + (b + l))
            lanes_step_w(Pb.ravel(), Xb.ravel(), U, k * T, substeps)
        X[:, b:b + W] = Xb

@njit(error_model="numpy")
def one_run(P, X, n, T, substeps, code):
    # the same code with one lane at a time (L = 1 views)
    L = X.shape[1]
    U = np.empty(1)
    for l in range(L):
        p = np.ascontiguousarray(P[:, l])
        x = np.ascontiguousarray(X[:, l])
        for k in range(n):
            U[0] = 0.001 * math.sin(k * 1e-3 + l)
            lane_step(p, x, U, k * T, substeps)
        X[:, l] = x
