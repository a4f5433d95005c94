"""Lab note: why the valve-lag term cannot invert the servo valve exactly.

The spool x'' = w^2 (s - x) - 2 zeta w x' driven by a command s held over each sample T
(zero-order hold), sampled exactly (matrix exponential). An exact inverse sends the s that
puts the spool where the law wants it; it is stable only if the zeros of the sampled map from
s to that output lie inside the unit circle. Printed for the spool's position at the sample
instants and for its mean over the sample (what the flow of a sample follows), T = 0.5 ms,
the real-axis envelope's valves. Not product code; valve_prediction/README.md quotes it.

    python docs/records/valve_prediction/sampling_zeros.py     # after: source scripts/env.sh
"""
import math

import numpy as np
import scipy.linalg

T = 5e-4


def sampled(f_n, zeta):
    """``(Phi, Gamma, c, d)``: x(k+1) = Phi x(k) + Gamma s(k), mean = c x(k) + d s(k)."""
    w = 2.0 * math.pi * f_n
    m = np.zeros((4, 4))  # states x, x', the held s, the integral of x
    m[0, 1], m[1, 0], m[1, 1], m[1, 2], m[3, 0] = 1.0, -w * w, -2.0 * zeta * w, w * w, 1.0
    e = scipy.linalg.expm(m * T)
    return e[:2, :2], e[:2, 2], e[3, :2] / T, e[3, 2] / T


def zeros(phi, gamma, c, d):
    """The transmission zeros of (Phi, Gamma, c, d)."""
    a = np.block([[phi, gamma[:, None]], [-c[None, :], -np.array([[d]])]])
    z = scipy.linalg.eigvals(a, np.diag([1.0, 1.0, 0.0]))
    return sorted(z[np.isfinite(z)].real)


def main():
    for f_n in (60.0, 100.0, 150.0, 200.0, 300.0):
        for zeta in (0.5, 0.7, 0.9):
            phi, gamma, c, d = sampled(f_n, zeta)
            position = zeros(phi, gamma, np.array([1.0, 0.0]), 0.0)
            mean = zeros(phi, gamma, c, d)
            print(f"{f_n:5.0f} Hz, zeta {zeta}: position zero {position[0]:+.3f}; mean zeros "
                  + ", ".join(f"{z:+.3f}" for z in mean))


if __name__ == "__main__":
    main()
