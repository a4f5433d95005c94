import sys, time, math, numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from vplant import lanes_run, one_run, lanes_step_w as lanes_step
from axis_runtime.config import resolve
from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE
from axis_common import jit as _j; _j.compile_all(); from axis_common.physics import plant_step
from numba import njit
c = resolve("default", scenario="step", controller="aappc")
pl = HydraulicPlant(PLANT_CORE.select(c.plant))
p = pl.vector
L = 256
P = np.repeat(p[:, None], L, axis=1).copy()
P[list(pl.vector).index(p[9]) if False else 9, :] = np.linspace(24, 45, L)  # load mass
P[8, :] = 1.0 / P[9, :]
X0 = np.zeros((5, L)); X0[0] = pl.axis_state[0]; X0[1] = pl.axis_state[1]; X0[2] = pl.axis_state[2]; X0[3] = pl.axis_state[3]
n, T, ss = 8000, p[0], int(p[1])
X = X0.copy(); code = np.zeros(L, np.int64); lanes_run(P, X, 10, T, ss, code)
X = X0.copy(); code = np.zeros(L, np.int64)
t = time.perf_counter(); lanes_run(P, X, n, T, ss, code); tl = time.perf_counter() - t
X2 = X0.copy(); code2 = np.zeros(L, np.int64); one_run(P, X2, 10, T, ss, code2)
X2 = X0.copy(); code2 = np.zeros(L, np.int64)
t = time.perf_counter(); one_run(P, X2, n, T, ss, code2); to = time.perf_counter() - t
print("lanes == one lane at a time, bit for bit:", np.array_equal(X, X2), X[4].max(), code.max(), code2.max())
@njit
def scalar(p, n, y, v, P1, P2, l):
    for k in range(n):
        c, t, y, v, P1, P2 = plant_step(p, y, v, P1, P2, 0.001 * math.sin(k * 1e-3 + l), k * p[0])
    return y, v, P1, P2
scalar(p, 10, 0.0, 0.0, X0[2,0], X0[3,0], 0)
t = time.perf_counter()
ref = np.array([scalar(P[:, l].copy(), n, X0[0,l], X0[1,l], X0[2,l], X0[3,l], l) for l in range(L)]).T
ts = time.perf_counter() - t
print("ns per lane-sample: SoA lanes %.0f, same code one lane at a time %.0f, scalar libm plant_step %.0f" % (tl/(n*L)*1e9, to/(n*L)*1e9, ts/(n*L)*1e9))
print("max rel diff SoA vs libm plant", np.max(np.abs(X[:4] - ref) / np.maximum(np.abs(ref), 1e-30), axis=1))
asm = lanes_step.inspect_asm(lanes_step.signatures[0])
print("ymm ops in lanes_step:", asm.count("ymm"), " vdivpd:", asm.count("vdivpd"), " vsqrtpd:", asm.count("vsqrtpd"))
