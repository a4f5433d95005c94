import sys, time, math, numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from vloop import loop_w, loop_1, W
from axis_runtime.config import resolve
from axis_offline.simulation import simulate
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from ppc_controller.registry import make_law
c = resolve("default", scenario="step", controller="pid")
pl = HydraulicPlant(PLANT_CORE.select(c.plant))
p = pl.vector
law = make_law(c.controller)
from ppc_controller.pid import PID_TABLE
order = PID_TABLE.index("ff_gain", "m_over_A", "half_drop", "min_drop", "T_ki", "tracking", "kp",
                        "kd", "valve_command_limit", "integral_limit")
g = np.asarray(law.vector, float)[list(order)]
L, n = 256, 80000
P = np.repeat(p[:, None], L, axis=1).copy()
P[9, :] = np.linspace(24, 45, L); P[8, :] = 1.0 / P[9, :]
G = np.repeat(g[:, None], L, axis=1).copy()
X0 = np.zeros((5, L)); X0[:4] = np.asarray(pl.axis_state[:4])[:, None]
t_ = np.arange(n) * p[0]
R = 1e-3 * (1 - np.exp(-t_ / 0.05)); RD = 1e-3 / 0.05 * np.exp(-t_ / 0.05); RDD = -RD / 0.05
def lanes(loop, Wn):
    X = X0.copy(); S = np.zeros(L); acc = np.zeros(L)
    t = time.perf_counter()
    for b in range(0, L, Wn):
        Pb = np.ascontiguousarray(P[:, b:b + Wn]).ravel()
        Xb = np.ascontiguousarray(X[:, b:b + Wn]).ravel()
        Gb = np.ascontiguousarray(G[:, b:b + Wn]).ravel()
        Sb, ab = S[b:b + Wn].copy(), acc[b:b + Wn].copy()
        loop(Pb, Xb, Gb, Sb, R, RD, RDD, n, p[0], int(p[1]), ab)
        X[:, b:b + Wn] = Xb.reshape(5, Wn); acc[b:b + Wn] = ab
    return time.perf_counter() - t, X, acc
for loop, Wn in ((loop_w, W), (loop_1, 1)):  # compile
    Pb = np.ascontiguousarray(P[:, :Wn]).ravel()
    Xb = np.ascontiguousarray(X0[:, :Wn]).ravel()
    Gb = np.ascontiguousarray(G[:, :Wn]).ravel()
    loop(Pb, Xb, Gb, np.zeros(Wn), R, RD, RDD, 10, p[0], int(p[1]), np.zeros(Wn))
tw, Xw, aw = lanes(loop_w, W)
t1, X1, a1 = lanes(loop_1, 1)
print("lanes == one lane at a time, bit for bit:", np.array_equal(Xw, X1),
      np.array_equal(aw, a1), "faulted", Xw[4].max())
print("max|z1| [um] lane 0 / last: %.3f %.3f" % (aw[0] * 1e6, aw[-1] * 1e6))
simulate(c, 0.01)
t = time.perf_counter(); simulate(c, n * p[0], keep=False); ts = time.perf_counter() - t
print("ns per lane-sample: closed loop in lanes (W=%d) %.0f; the same code one lane at a time "
      "%.0f; the product's single run (simulate, PID step, %d samples) %.0f"
      % (W, tw / (n * L) * 1e9, t1 / (n * L) * 1e9, n, ts / n * 1e9))
