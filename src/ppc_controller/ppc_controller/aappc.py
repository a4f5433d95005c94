"""AAPPC, the adaptive full-state prescribed performance controller (Eqs. 12-33), and AAC.

The law classes (:class:`ppc_controller.law.ControlLaw`, no rclpy); their one declaration and
their compiled step are :mod:`ppc_controller.aappc_kernel`. AAC is the same design without the
PPFs (x_i = z_i, b_i = B_i = 1; its chi_i are reported, never a fault). The interpretations
the paper's text forces, the parameter names of its clashing symbols (theta_hat(0) is
``theta_hat_initial_1..6``) and the additions not in the paper (projection of (33), the load
estimate's start): docs/CONTROLLER.md. Defaults are the tuned ``default`` preset
(:data:`DEFAULT_TUNED`); ``paper`` values are the printed ones.
"""
from __future__ import annotations

import math

import numpy as np

from . import aappc_kernel
from .aappc_kernel import (AAPPC_PARAMS, AAPPC_TABLE, DEFAULT_TUNED, PAPER_GAMMA,
                           PAPER_THETA_HAT0, THETA_MEANING, THETA_UNITS, AAPPCGains)
from .law import KernelLaw, check_law_class

__all__ = ["AAPPC", "AAC", "AAPPCGains", "AAPPC_PARAMS", "AAPPC_TABLE", "DEFAULT_TUNED",
           "PAPER_THETA_HAT0", "PAPER_GAMMA", "THETA_MEANING", "THETA_UNITS"]

_DIAGNOSTICS = (
    ("u", "V"), ("u_unsaturated", "V"), ("z1", "m"), ("z2", "m/s"), ("z3", "m/s^2"),
    ("chi1", "1"), ("chi2", "1"), ("chi3", "1"), ("Phi1", "m"), ("Phi2", "m/s"), ("Phi3", "m/s^2"),
) + tuple((f"theta{i + 1}", THETA_UNITS[i]) for i in range(6)) + (
    ("alpha1", "m/s"), ("alpha2", "m/s^2"), ("alpha1f", "m/s"), ("alpha2f", "m/s^2"),
    ("eps1", "m/s"), ("eps2", "m/s^2"), ("bound_violations", "1"),
)
#: where Eq. (15) reads the packed vector (:meth:`AAPPC.ppf`)
_PPF_AT = AAPPC_TABLE.index("minus_c", "phi_delta_1", "phi_delta_2", "phi_delta_3",
                            "phi1_final", "phi2_final", "phi3_final", "minus_c_phi_delta_1",
                            "minus_c_phi_delta_2", "minus_c_phi_delta_3")


#: the parameters of the prescribed bounds Phi_i(t) (Eq. 15)
BOUND_PARAMS = frozenset({f"phi{i}_{w}" for i in (1, 2, 3) for w in ("initial", "final")}
                         | {"ppf_decay_rate"})
#: the largest |z_i| / Phi_i(t) a live change of the bounds may leave at the moment it is made
#: (the law faults at 1; the margin keeps the next samples' motion inside)
BOUND_CHANGE_MARGIN = 0.8
#: the window [s] over which the errors the loop holds are remembered (two buckets of it)
HELD_ERROR_WINDOW = 1.0
_BOUND_UNITS = ("m", "m/s", "m/s^2")


def _ppf(vector, t: float):
    minus_c, *rest = (float(vector[i]) for i in _PPF_AT)
    delta, final, minus_c_delta = rest[0:3], rest[3:6], rest[6:9]
    e = math.exp(minus_c * t)
    return (tuple(d * e + f for d, f in zip(delta, final)),
            tuple(cd * e for cd in minus_c_delta))


class AAPPC(KernelLaw):
    """AAPPC control law (Eqs. 12-33) with its filter and adaptation state.

    Parameters
    ----------
    params : mapping
        A complete value set of ``registry.core_group('aappc')`` (``law.LAW_INPUTS`` and
        :data:`AAPPC_PARAMS`; a ``controller_type`` entry must name this law).

    Attributes
    ----------
    gains : AAPPCGains
        The value set in use (swapped whole by :meth:`update_params`).
    state : StateView
        theta_hat, alpha_1f, alpha_2f, eps_i of the previous sample, ... (the names of
        ``aappc_kernel.STATE``; a view of ``state_vector``, reset by :meth:`reset`).
    diagnostics : tuple of float
        After :meth:`compute`: the values of :attr:`DIAGNOSTICS`.
    """

    controller_type = "aappc"
    SUMMARY = "adaptive full-state prescribed performance control (Eqs. 12-33)"
    TABLE = AAPPC_TABLE
    PARAMS = AAPPC_TABLE.params
    DIAGNOSTICS = _DIAGNOSTICS
    BOUND_RATIOS = ("chi1", "chi2", "chi3")
    #: AAPPC: the errors are transformed by the PPFs (16) and |chi_i| >= 1 is a fault.
    ENFORCES_BOUNDS = True

    KERNEL = aappc_kernel.aappc_step
    STATE = aappc_kernel.STATE
    STATE_GROUPS = {"theta_hat": slice(0, 6)}
    NONFINITE_FIELDS = ("u", "alpha2", "G1")

    def initial_state(self) -> np.ndarray:
        """theta_hat = theta_hat_initial, filters not started, no violation counted."""
        g = self.gains
        state = np.zeros(len(self.STATE))
        state[:6] = (g.theta_hat_initial_1, g.theta_hat_initial_2, g.theta_hat_initial_3,
                     g.theta_hat_initial_4, g.theta_hat_initial_5, g.theta_hat_initial_6)
        state[self.STATE.index("counted_at")] = math.nan
        return state

    def ppf(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Phi_i(t) and Phi_i'(t), Eq. (15), as the kernel evaluates them."""
        return _ppf(self.vector, t)

    def compute(self, t: float, y: float, v: float, p1: float, p2: float,
                r: float, r_dot: float, r_ddot: float) -> float:
        u = KernelLaw.compute(self, t, y, v, p1, p2, r, r_dot, r_ddot)
        bucket = int(t // HELD_ERROR_WINDOW)
        if bucket != self._bucket:
            self._held_before = self._held_now if bucket == self._bucket + 1 else [0.0] * 3
            self._held_now, self._bucket = [0.0] * 3, bucket
        d, held, (a1, a2, a3) = self.diagnostics, self._held_now, self._z_at
        held[0], held[1], held[2] = (max(held[0], abs(d[a1])), max(held[1], abs(d[a2])),
                                     max(held[2], abs(d[a3])))
        return u

    def held_errors(self) -> tuple[float, float, float]:
        """The largest |z_1|, |z_2|, |z_3| of the last one to two :data:`HELD_ERROR_WINDOW`
        (what the loop holds now, as far as :meth:`compute` has seen)."""
        return tuple(max(a, b) for a, b in zip(self._held_now, self._held_before))

    def reset(self) -> None:
        KernelLaw.reset(self)
        names = [name for name, _ in self.DIAGNOSTICS]
        self._z_at = tuple(names.index(f"z{i}") for i in (1, 2, 3))
        self._bucket, self._held_now, self._held_before = -1, [0.0] * 3, [0.0] * 3

    def change_refusal(self, values, changed) -> str | None:
        """Why the complete value set ``values`` (``changed`` names) cannot be applied now, or
        None: a change of the prescribed bounds Phi_i whose final value Phi_iinf is under
        what the loop holds, the largest |z_i| of the last second or two
        (:meth:`held_errors`) over :data:`BOUND_CHANGE_MARGIN` (violated once Phi_i has
        decayed if the error stays as it is; since Phi_i(t) >= Phi_iinf, also at once if the
        present error is outside). AAC reports its ratios and never faults on them: nothing
        to refuse."""
        if not self.ENFORCES_BOUNDS or not (changed & BOUND_PARAMS) or not self.diagnostics:
            return None
        touched = [i for i in range(3) if "ppf_decay_rate" in changed
                   or changed & {f"phi{i + 1}_initial", f"phi{i + 1}_final"}]
        held_errors = self.held_errors()
        for i in touched:
            held = held_errors[i]
            final = float(values[f"phi{i + 1}_final"])
            if not held < BOUND_CHANGE_MARGIN * final:
                unit = _BOUND_UNITS[i]
                return (f"refused: phi{i + 1}_final = {final:.6g} {unit} is below what this "
                        f"loop holds: |z{i + 1}| reached {held:.6g} {unit} within the last "
                        f"{2 * HELD_ERROR_WINDOW:g} s (a final bound must be over "
                        f"{held / BOUND_CHANGE_MARGIN:.6g} {unit}, the error / "
                        f"{BOUND_CHANGE_MARGIN:g})")
        return None


class AAC(AAPPC):
    """AAC: the AAPPC design without prescribed performance functions (``x_i = z_i``,
    ``b_i = 1``, ``B_i = 1``); chi_i are reported against the same Phi_i(t), never a fault.
    Same parameters, except that ``aac_adaptation_rate_4`` replaces ``adaptation_rate_4`` and
    ``aac_gamma_normalization`` applies (both to AAC only)."""

    controller_type = "aac"
    SUMMARY = "the same law without prescribed performance functions"
    ENFORCES_BOUNDS = False


for _law in (AAPPC, AAC):
    check_law_class(_law)
