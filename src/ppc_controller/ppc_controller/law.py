"""AAPPC, the adaptive full-state prescribed performance controller (Eqs. 12-33), and AAC.

The core holds only the mathematics and its state; it does not import rclpy. One call of
:meth:`AdaptivePPC.compute` per sample ``k`` maps the measured state and the reference of
sample ``k`` to the valve command applied from ``k`` to ``k + 1``.

Interpretations the paper's text forces (see docs/CONTROLLER.md for the derivations):

* **Two laws, one code path.** Every formula is written in the transformed variables
  ``x_i``, barrier factors ``b_i`` and bounds ``P_i``. AAPPC: ``x_i = chi_i = z_i/Phi_i``
  (16), ``b_i = 1 - chi_i^2``, ``P_i = Phi_i(t)`` (15), ``P_i' = Phi_i'(t)``. AAC ("without
  PPFs"): ``x_i = z_i``, ``b_i = 1``, ``P_i = 1``, ``P_i' = 0``, which is the same design
  with the barrier Lyapunov terms ``ln(1/(1 - chi_i^2))/2`` replaced by ``z_i^2/2``. AAC
  keeps every other term and gain. Its chi_i are still reported against the same Phi_i(t)
  so the two can be compared, but they never fault.
* **Gain scaling.** ``gain_scaling = 'chi'`` is Eqs. (19)/(23)/(29) literally:
  ``-omega_i k_i b_i x_i``. ``'z'`` multiplies that term by ``P_i`` (so it acts on
  ``z_i``): ``dL/dt`` keeps the form of (31) with ``omega_i k_i chi_i^2`` in place of
  ``omega_i k_i chi_i^2 / Phi_i``, so the stability argument is unchanged.
* **Algebraic loop.** alpha_i contains ``-eps_i`` with ``eps_i = alpha_if - alpha_i``
  (13), (19), (23): taken literally alpha_i cancels out. ``filter_error_feedback`` picks
  the sampled resolution: ``previous_sample`` uses ``eps_i`` of sample ``k-1``; ``none``
  drops the term.
* **Valve branch.** G_1 depends on sg(u) (7), (9). The branch is chosen by the sign of
  the numerator of (29), which is the sign of u because G_1 > 0 on both branches.
* **Discretisation.** Command filters (13) and the adaptation law (33) are integrated
  with forward Euler at the sample time; alpha_if' in (23), (29) is the right-hand side
  of (13) at sample ``k`` (not a numerical derivative). alpha_if(0) = alpha_i(0).
* **Signs of theta_4, theta_6.** The code follows (10)/(11): ``-theta^T H_1`` with
  ``H_1[3] = +1``, so theta_4 estimates ``-f/m`` and theta_6 estimates ``-D_2``.
* r'' (Assumption 1) is not used by the law: alpha_1f' comes from filter (13).
"""
from __future__ import annotations

import math
from typing import Mapping

from .parameters import CONTROLLER_CORE

__all__ = ["AdaptivePPC", "ControllerFault", "DIAG_FIELDS"]

#: Field names of :attr:`AdaptivePPC.diagnostics` (the contract's DIAGNOSTICS without the
#: transport-only fields k, t, compute_time, param_revision).
DIAG_FIELDS = ("u", "u_unsaturated", "z1", "z2", "z3", "chi1", "chi2", "chi3",
               "Phi1", "Phi2", "Phi3", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6",
               "alpha1", "alpha2", "alpha1f", "alpha2f", "eps1", "eps2", "fault")

FAULT_NONE, FAULT_BOUND, FAULT_NONFINITE = 0.0, 1.0, 2.0


class ControllerFault(Exception):
    """A violated bound |chi_i| >= 1 or a non-finite value; never a NaN command.

    Attributes
    ----------
    time : float
        Sample time [s].
    index : int
        Error index i of chi_i (1..3), or 0 when the cause is not tied to one.
    cause : str
    code : float
        1.0 bound violated, 2.0 non-finite value (the diagnostics ``fault`` field).
    """

    def __init__(self, time: float, index: int, cause: str, code: float):
        self.time, self.index, self.cause, self.code = time, index, cause, code
        where = f" (chi_{index})" if index else ""
        super().__init__(f"controller fault at t={time:.6f} s{where}: {cause}")


class AdaptivePPC:
    """AAPPC / AAC control law with its filter and adaptation state.

    Parameters
    ----------
    params : mapping
        A complete value set of :data:`ppc_controller.parameters.CONTROLLER_CORE`.
    """

    def __init__(self, params: Mapping[str, object]):
        self.params = CONTROLLER_CORE.validate(params)
        self._configure(self.params)
        self.reset()

    # -- configuration -------------------------------------------------------------------
    def _configure(self, p: Mapping[str, object]) -> None:
        self.sample_time = p["sample_time"]
        self.ppc = p["controller_type"] == "aappc"
        self.scale_z = p["gain_scaling"] == "z"
        self.use_eps = p["filter_error_feedback"] == "previous_sample"
        self.limit = p["valve_command_limit"]
        m, area, beta = p["load_mass"], p["piston_area"], p["bulk_modulus"]
        self.m, self.area, self.beta = m, area, beta
        self.v01, self.v02 = p["chamber1_volume"], p["chamber2_volume"]
        self.ps, self.pr = p["supply_pressure"], p["return_pressure"]
        self.c1, self.c2, self.c3 = p["friction_shape_c1"], p["friction_shape_c2"], p["friction_shape_c3"]
        self.g1_const = p["flow_gain"] * area * beta / m  # k_q A beta_e / m, Eq. (9)
        self.wk = tuple(p[f"control_weight_{i}"] * p[f"k{i}"] for i in (1, 2, 3))
        self.wf = (p["filter_gain_1"], p["filter_gain_2"])
        self.gf = (p["filter_robust_gain_1"], p["filter_robust_gain_2"])
        self.delta2, self.delta3 = p["robust_gain_2"], p["robust_gain_3"]
        gamma = [p[f"adaptation_rate_{i}"] for i in range(1, 7)]
        if not self.ppc and p["aac_gamma_normalization"] == "final_bounds":
            # AAC is driven by z_i where AAPPC's (33) is driven by chi_i/Phi_i = z_i/Phi_i^2.
            gamma = [g / p["phi2_final"] ** 2 for g in gamma[:4]] + [g / p["phi3_final"] ** 2 for g in gamma[4:]]
        self.gamma = tuple(gamma)
        self.kappa = p["adaptation_leakage"]
        self.phi0 = tuple(p[f"phi{i}_initial"] for i in (1, 2, 3))
        self.phiinf = tuple(p[f"phi{i}_final"] for i in (1, 2, 3))
        self.decay = p["ppf_decay_rate"]
        self.h_num, self.h_off = p["h_numerator"], p["h_offset"]

    def update_params(self, params: Mapping[str, object]) -> None:
        """Apply a new validated value set; filter and adaptation state are kept."""
        new = CONTROLLER_CORE.validate(params)
        self.params = new
        self._configure(new)

    def reset(self) -> None:
        p = self.params
        self.theta = [p[f"theta_hat_initial_{i}"] for i in range(1, 7)]
        self.alpha1f = self.alpha2f = 0.0
        self.eps1_prev = self.eps2_prev = 0.0
        self.started = False
        self.diagnostics: tuple = ()

    # -- the law ---------------------------------------------------------------------------
    def ppf(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Phi_i(t) and Phi_i'(t), Eq. (15)."""
        e = math.exp(-self.decay * t)
        d = tuple(a - b for a, b in zip(self.phi0, self.phiinf))
        return (tuple(di * e + b for di, b in zip(d, self.phiinf)),
                tuple(-self.decay * di * e for di in d))

    def compute(self, t: float, y: float, v: float, p1: float, p2: float,
                r: float, r_dot: float) -> float:
        """Valve command for the sample at time ``t`` [s]; advances the internal state.

        Raises
        ------
        ControllerFault
            |chi_i| >= 1 (AAPPC), or a non-finite value anywhere.
        """
        tanh = math.tanh
        m = self.m
        # Eq. (15) prescribed performance functions and h(t)
        e = math.exp(-self.decay * t)
        phi1 = (self.phi0[0] - self.phiinf[0]) * e + self.phiinf[0]
        phi2 = (self.phi0[1] - self.phiinf[1]) * e + self.phiinf[1]
        phi3 = (self.phi0[2] - self.phiinf[2]) * e + self.phiinf[2]
        h = self.h_num / (t * t + self.h_off)
        zeta3 = self.area * (p1 - p2) / m
        # Eq. (12), (16)
        z1 = y - r
        chi1 = z1 / phi1
        if self.ppc:
            if not -1.0 < chi1 < 1.0:
                self._fault(t, 1, chi1, z1, phi1)
            x1, b1, q1, dq1 = chi1, 1.0 - chi1 * chi1, phi1, -self.decay * (self.phi0[0] - self.phiinf[0]) * e
        else:
            x1, b1, q1, dq1 = z1, 1.0, 1.0, 0.0
        wk1, wk2, wk3 = self.wk
        # Eq. (19): alpha_1
        s1 = q1 if self.scale_z else 1.0
        alpha1 = r_dot + x1 * dq1 - wk1 * b1 * x1 * s1
        if self.use_eps:
            alpha1 -= self.eps1_prev
        if not self.started:
            self.alpha1f = alpha1  # alpha_1f(0) = alpha_1(0), Eq. (13)
        eps1 = self.alpha1f - alpha1
        g = self.gf[0]
        da1f = -self.wf[0] * eps1 - eps1 * g * g / (eps1 * g * tanh(eps1 / h) + h)  # Eq. (13)
        # Eq. (12), (16): z_2
        z2 = v - self.alpha1f
        chi2 = z2 / phi2
        if self.ppc:
            if not -1.0 < chi2 < 1.0:
                self._fault(t, 2, chi2, z2, phi2)
            x2, b2, q2, dq2 = chi2, 1.0 - chi2 * chi2, phi2, -self.decay * (self.phi0[1] - self.phiinf[1]) * e
        else:
            x2, b2, q2, dq2 = z2, 1.0, 1.0, 0.0
        # Eq. (11): H_1 (regressor of theta_1..theta_4)
        h11 = v / m
        h12 = tanh(self.c1 * v) / m
        h13 = (tanh(self.c2 * v) - tanh(self.c3 * v)) / m
        th = self.theta
        th_h1 = th[0] * h11 + th[1] * h12 + th[2] * h13 + th[3]
        d2 = self.delta2
        alpha2s = -x2 * d2 * d2 / (x2 * d2 * tanh(x2 / h) + q2 * b2 * h)  # Eq. (24)
        s2 = q2 if self.scale_z else 1.0
        # Eq. (23): alpha_2
        alpha2 = (th_h1 + da1f + x2 * dq2 - wk2 * b2 * x2 * s2
                  - q2 * q2 * x1 * b2 / (q1 * b1) + alpha2s)
        if self.use_eps:
            alpha2 -= self.eps2_prev
        if not self.started:
            self.alpha2f = alpha2
        eps2 = self.alpha2f - alpha2
        g = self.gf[1]
        da2f = -self.wf[1] * eps2 - eps2 * g * g / (eps2 * g * tanh(eps2 / h) + h)  # Eq. (13)
        # z_3
        z3 = zeta3 - self.alpha2f
        chi3 = z3 / phi3
        if self.ppc:
            if not -1.0 < chi3 < 1.0:
                self._fault(t, 3, chi3, z3, phi3)
            x3, b3, q3, dq3 = chi3, 1.0 - chi3 * chi3, phi3, -self.decay * (self.phi0[2] - self.phiinf[2]) * e
        else:
            x3, b3, q3, dq3 = z3, 1.0, 1.0, 0.0
        # Eq. (9): G_2, G_3 with the controller's model volumes
        area = self.area
        vol1 = self.v01 + area * y
        vol2 = self.v02 - area * y
        inv_v = 1.0 / vol1 + 1.0 / vol2
        g2 = self.beta * area * area * inv_v * v / m
        g3 = self.beta * inv_v * zeta3
        th_h2 = th[4] * g3 + th[5]  # H_2 = [0,0,0,0,G_3,1], Eq. (11)
        d3 = self.delta3
        u_s = -x3 * d3 * d3 / (x3 * d3 * tanh(x3 / h) + q3 * b3 * h)  # Eq. (30)
        s3 = q3 if self.scale_z else 1.0
        # Eq. (29): numerator; u = numerator / G_1
        num = (g2 + th_h2 + da2f + x3 * dq3 - wk3 * b3 * x3 * s3 + u_s
               - q3 * q3 * x2 * b3 / (q2 * b2))
        if num >= 0.0:  # sg(u) = 1, Eq. (7)
            s_1 = math.sqrt(abs(self.ps - p1))
            s_2 = math.sqrt(abs(p2 - self.pr))
        else:
            s_1 = math.sqrt(abs(p1 - self.pr))
            s_2 = math.sqrt(abs(self.ps - p2))
        g1 = self.g1_const * (s_1 / vol1 + s_2 / vol2)
        u = num / g1
        lim = self.limit
        u_applied = lim if u > lim else (-lim if u < -lim else u)
        if not (math.isfinite(u) and math.isfinite(alpha2) and math.isfinite(da2f)):
            raise ControllerFault(t, 0, f"non-finite value (u={u!r}, alpha2={alpha2!r}, G1={g1!r})",
                                  FAULT_NONFINITE)
        self.diagnostics = (u_applied, u, z1, z2, z3, chi1, chi2, chi3, phi1, phi2, phi3,
                            th[0], th[1], th[2], th[3], th[4], th[5],
                            alpha1, alpha2, self.alpha1f, self.alpha2f, eps1, eps2, FAULT_NONE)
        # Eq. (33): adaptation, forward Euler over one sample
        ts = self.sample_time
        w2 = x2 / (q2 * b2)
        w3 = x3 / (q3 * b3)
        leak = self.kappa * h
        gam = self.gamma
        reg = (h11 * w2, h12 * w2, h13 * w2, w2, g3 * w3, w3)
        self.theta = [th[i] - ts * gam[i] * (reg[i] + leak * th[i]) for i in range(6)]
        # Eq. (13): filters, forward Euler
        self.alpha1f += ts * da1f
        self.alpha2f += ts * da2f
        self.eps1_prev, self.eps2_prev = eps1, eps2
        self.started = True
        return u_applied

    def _fault(self, t: float, index: int, chi: float, z: float, phi: float) -> None:
        if not math.isfinite(chi):
            raise ControllerFault(t, index, f"non-finite z_{index} = {z!r}", FAULT_NONFINITE)
        raise ControllerFault(
            t, index, f"prescribed bound violated: |chi_{index}| = {abs(chi):.4g} >= 1 "
            f"(z_{index} = {z:.6g}, Phi_{index} = {phi:.6g})", FAULT_BOUND)
