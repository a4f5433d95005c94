"""Prototype: the closed loop (plant + PID + a shared reference) in lanes, W a constant."""
import math, numpy as np
from numba import njit
from vplant import make_step, W

_plant = make_step(W)
_plant1 = make_step(1)


def make_loop(Wn, plant):
    @njit(error_model="numpy")
    def loop(Pf, Xf, G, S, R, RD, RDD, n, T, substeps, acc):
        L = Wn
        U = np.empty(Wn)
        for k in range(n):
            r, rd, rdd = R[k], RD[k], RDD[k]
            for l in range(Wn):  # the PID of pid.py, lane-wise, every branch a select
                y, v = Xf[l], Xf[L + l]
                z1 = y - r
                z2 = v - rd
                ff, m_a, half, mind = G[0 * L + l], G[1 * L + l], G[2 * L + l], G[3 * L + l]
                tki, track, kp, kd = G[4 * L + l], G[5 * L + l], G[6 * L + l], G[7 * L + l]
                lim, ilim = G[8 * L + l], G[9 * L + l]
                pl = m_a * rdd
                drop = half - 0.5 * pl if rd > 0.0 else half + 0.5 * pl
                uff = ff * rd / math.sqrt(drop if drop > mind else mind)
                uff = uff if rd != 0.0 else 0.0
                ui = S[l]
                un = uff - kp * z1 + ui - kd * z2
                u = lim if un > lim else (-lim if un < -lim else un)
                integ = ui - tki * z1 + track * (u - un)
                S[l] = ilim if integ > ilim else (-ilim if integ < -ilim else integ)
                U[l] = u
                a = abs(z1)
                acc[l] = a if a > acc[l] else acc[l]
            plant(Pf, Xf, U, k * T, substeps)
    return loop


loop_w = make_loop(W, _plant)
loop_1 = make_loop(1, _plant1)
