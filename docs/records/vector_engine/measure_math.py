import sys, time, math, numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from vmath import *

rng = np.random.default_rng(1)
def ulps(got, want):
    return np.abs(got - want) / np.spacing(np.abs(want))
for name, f, ref, gen in [("tanh", lanes_tanh, np.tanh, lambda n: rng.normal(0, 3, n)),
                          ("sin", lanes_sin, np.sin, lambda n: rng.uniform(-5000, 5000, n)),
                          ("exp", lanes_exp, np.exp, lambda n: rng.uniform(-50, 50, n))]:
    x = gen(200000); out = np.empty_like(x); f(x, out)
    xs = x[:2000]
    exact = getattr(np, name)(xs.astype(np.longdouble)).astype(np.float64)
    print(name, "max ulp vs exact", ulps(out[:2000], exact).max(), " libm vs exact", ulps(ref(xs), exact).max())
    # scalar == lanes bit for bit
    sc = np.array([scalar_tanh(v) for v in x[:1000]]) if name == "tanh" else None
    if sc is not None: print("  scalar==lanes", np.array_equal(sc, out[:1000]))
x = rng.normal(0, 3, 4096); out = np.empty_like(x)
for f in (lanes_tanh, lanes_libm_tanh, lanes_sin, lanes_libm_sin, lanes_exp):
    f(x, out); t = time.perf_counter()
    for _ in range(2000): f(x, out)
    print(f.__name__, (time.perf_counter() - t) / (2000 * 4096) * 1e9, "ns per value")
