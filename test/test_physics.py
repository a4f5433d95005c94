"""Physics checks of the plant model that do not re-derive its equations in code.

Two checks from outside the model, both through the public API only
(``HydraulicPlant(params).derivatives`` and ``.step``):

* **Linearisation.** The 4x4 Jacobian of ``derivatives`` at mid-stroke (and off-centre), taken
  by central differences, must have the eigenvalues of the textbook linear model of a
  valve-controlled cylinder at the valve null (Merritt, *Hydraulic Control Systems*, 1967,
  ch. 6; Jelali & Kroll, *Hydraulic Servo-systems*, 2003, sec. 5.3): with the load pressure
  ``pL = P1 - P2``, ``Sigma = 1/V1 + 1/V2`` and the linear damping ``b``::

      m v' = A pL - b v,       pL' = -beta_e Sigma (A v + Ct pL)

  i.e. ``s^2 + (b/m + beta_e Ct Sigma) s + beta_e Sigma (A^2 + b Ct) / m = 0``, whose pair has
  ``|lambda| = omega_h sqrt(1 + b Ct / A^2)`` with the hydraulic natural frequency
  ``omega_h = sqrt(beta_e A^2 Sigma / m)`` (979.7 rad/s with Table 1), plus two zero
  eigenvalues: the position ``y`` (no spring acts on the piston) and the common-mode pressure
  ``P1 = P2 + const`` (with the valve closed, leakage only moves oil between the chambers).
  The model's code is never consulted for these expressions: a sign slip or a wrong volume in
  Eq. (1)/(2) moves the eigenvalues.

* **Oil volume balance** per chamber, from first principles (no Eq. (2) code): for a fluid of
  constant bulk modulus, the net inflow ``Q`` into a chamber of volume ``V`` fills the volume
  change and compresses the oil, ``integral Q dt = Delta V + (1/beta_e) integral V dP``. The
  inflow is computed from the sampled states with this file's own Eq. (3)/(4) valve function
  and the leakage ``Ct (P1 - P2)``; the integrals use Simpson's rule over the plant's RK4 steps.
  Plus the kinematic identity ``integral v dt = Delta y``.

Central-difference steps (``_STEPS``): at the valve null the right-hand side is exactly linear
in ``v``, ``P1``, ``P2`` (the valve terms carry the factor ``u = 0``) once the friction shapes
are 0, and depends on ``y`` only through ``1/V(y)`` times a bracket that is 0 at an
equilibrium. With ``h_y = 1e-7 m``, ``h_v = 1e-7 m/s``, ``h_P = 1 Pa`` the truncation error is
at most ``(A h_y / V)^2 ~ 5e-12`` (volumes) and ``(c h_v)^2 / 3 ~ 3e-9`` (tanh friction with
``c = 1000 s/m``) relative, and rounding ``eps |x| / h`` stays below ``1e-9`` relative (the
perturbed pressures ``5.05e6 +- 1`` are exact in binary). Eigenvalues are compared to
``1e-7`` relative (two orders above those errors); a step-halving test checks the claim.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hydraulic_plant.model import HydraulicPlant
from hydraulic_plant.parameters import PLANT_CORE

pytestmark = pytest.mark.unit

DEFAULT = PLANT_CORE.preset("default")
_PROFILE_KEYS = ("offset", "amplitude", "angular_frequency", "phase")

#: central-difference steps for (y [m], v [m/s], P1 [Pa], P2 [Pa]); see the module docstring.
_STEPS = (1e-7, 1e-7, 1.0, 1.0)
#: relative tolerance of the eigenvalue comparisons (numerical differentiation error <= 3e-9).
_EIG_RTOL = 1e-7


def plant_params(**changes) -> dict:
    """Default preset with ``changes`` (``name__offset`` stands for ``name.offset``)."""
    params = dict(DEFAULT)
    for key, value in changes.items():
        name = key.replace("__", ".")
        assert name in params, name
        params[name] = value
    return params


def constant_profile(params: dict, name: str, value: float) -> None:
    """Make profile ``name`` the constant ``value`` (offset ``value``, amplitude 0)."""
    params[f"{name}.offset"] = float(value)
    params[f"{name}.amplitude"] = 0.0


def profile_value(params: dict, name: str, t: float) -> float:
    """Section 4 profile ``offset + amplitude sin(omega t + phase)`` from the parameters."""
    o, a, w, ph = (params[f"{name}.{k}"] for k in _PROFILE_KEYS)
    return o + a * math.sin(w * t + ph)


# ============================================================================ linearisation

def linear_config(*, viscous=4000.0, leakage=7e-12, load=0.0, friction_shapes=(0.0, 0.0, 0.0),
                  **changes) -> dict:
    """A plant configuration for the linearisation, with constant coefficients.

    ``Delta1 = Delta2 = 0`` and, by default, ``f = 0`` and friction shapes 0: the tanh
    terms of Eq. (1) then vanish identically, so the Jacobian at ``v = 0`` is not dominated by
    the regularisation slope of the Coulomb/Stribeck terms (``a2 c1 + a3 (c2 - c3) = 1.9e5
    N s/m`` with the default shapes, 48 times ``a1``: in ``|v| < 1/c1 = 1 mm/s`` the smoothed
    Coulomb friction acts like a huge viscous damper, which over-damps the pair; see
    :func:`test_default_friction_slopes_overdamp_the_pair`).
    """
    p = plant_params(**changes)
    constant_profile(p, "viscous_friction", viscous)
    constant_profile(p, "internal_leakage", leakage)
    constant_profile(p, "load_force", load)
    for name in ("coulomb_friction", "stribeck_friction"):
        constant_profile(p, name, DEFAULT[f"{name}.offset"])
    for name in ("flow_disturbance_1", "flow_disturbance_2"):
        constant_profile(p, name, 0.0)
    for c, value in zip(("c1", "c2", "c3"), friction_shapes):
        p[f"friction_shape_{c}"] = float(value)
    # the soft stroke limits halfway to the end stops of these volumes (a rule of the model)
    A, vmin = p["piston_area"], p["minimum_chamber_volume"]
    p["stroke.position_min"] = max(-1.0, 0.5 * (vmin - p["chamber1_volume"]) / A)
    p["stroke.position_max"] = min(1.0, 0.5 * (p["chamber2_volume"] - vmin) / A)
    return p


def static_equilibrium(p: dict, y: float) -> tuple[float, float, float, float]:
    """``(y, 0, P1, P2)`` at rest with the valve closed: ``A (P1 - P2) + f = 0`` (friction is
    0 at ``v = 0``) and ``P1 + P2 = Ps + Pr`` (the common-mode level is free at ``u = 0``).

    Only an equilibrium of the model if the leakage flow ``Ct (P1 - P2)`` is 0, i.e. ``f = 0``
    or ``Ct = 0``: the tests use one of the two.
    """
    A = p["piston_area"]
    dp = -profile_value(p, "load_force", 0.0) / A
    mid = 0.5 * (p["supply_pressure"] + p["return_pressure"])
    return (y, 0.0, mid + 0.5 * dp, mid - 0.5 * dp)


def jacobian(plant: HydraulicPlant, x0, t: float = 0.0, u: float = 0.0, steps=_STEPS):
    """Central-difference Jacobian of ``plant.derivatives`` with respect to ``(y, v, P1, P2)``."""
    J = np.empty((4, 4))
    for j, h in enumerate(steps):
        xp, xm = list(x0), list(x0)
        xp[j] += h
        xm[j] -= h
        fp = np.array(plant.derivatives(t, *xp, u))
        fm = np.array(plant.derivatives(t, *xm, u))
        J[:, j] = (fp - fm) / (2.0 * h)
    return J


def hydraulic_frequency(p: dict, y: float) -> float:
    """``omega_h = sqrt(beta_e A^2 (1/V1 + 1/V2) / m)`` [rad/s]."""
    A, m, beta = p["piston_area"], p["load_mass"], p["bulk_modulus"]
    V1, V2 = p["chamber1_volume"] + A * y, p["chamber2_volume"] - A * y
    return math.sqrt(beta * A * A * (1.0 / V1 + 1.0 / V2) / m)


def expected_eigenvalues(p: dict, y: float) -> np.ndarray:
    """The four eigenvalues of the textbook linear model (module docstring), sorted."""
    A, m, beta = p["piston_area"], p["load_mass"], p["bulk_modulus"]
    V1, V2 = p["chamber1_volume"] + A * y, p["chamber2_volume"] - A * y
    sigma = 1.0 / V1 + 1.0 / V2
    b = (profile_value(p, "viscous_friction", 0.0)
         + profile_value(p, "coulomb_friction", 0.0) * p["friction_shape_c1"]
         + profile_value(p, "stribeck_friction", 0.0)
         * (p["friction_shape_c2"] - p["friction_shape_c3"]))
    ct = profile_value(p, "internal_leakage", 0.0)
    pair = np.roots([1.0, b / m + beta * ct * sigma, beta * sigma * (A * A + b * ct) / m])
    return sort_eigenvalues(np.concatenate([pair.astype(complex), [0.0, 0.0]]))


def sort_eigenvalues(lam) -> np.ndarray:
    lam = np.asarray(lam, dtype=complex)
    return lam[np.lexsort((lam.imag, lam.real))]


def plant_eigenvalues(p: dict, y: float):
    plant = HydraulicPlant(p)
    x0 = static_equilibrium(p, y)
    J = jacobian(plant, x0)
    return sort_eigenvalues(np.linalg.eigvals(J)), J, x0, plant


def assert_eigenvalues_match(lam, expected, scale) -> None:
    err = np.max(np.abs(lam - expected))
    assert err <= _EIG_RTOL * scale, (
        f"eigenvalues {lam} differ from the linear model {expected} by {err:.3g} "
        f"(tolerance {_EIG_RTOL * scale:.3g})")


def test_table1_hydraulic_frequency_is_about_980_rad_s():
    """The number quoted for Table 1: omega_h = 979.7 rad/s (156 Hz) at mid-stroke."""
    assert hydraulic_frequency(DEFAULT, 0.0) == pytest.approx(979.72, abs=0.01)


def test_jacobian_steps_are_converged():
    """Halving and quartering the central-difference steps changes no entry by more than
    ``1e-8`` of its column's scale: the steps are in the exact-linear / no-rounding regime the
    module docstring claims (also with the tanh friction terms of the default shapes)."""
    for shapes in ((0.0, 0.0, 0.0), (1000.0, 1000.0, 100.0)):
        p = linear_config(friction_shapes=shapes)
        plant = HydraulicPlant(p)
        for y in (0.0, 0.01):
            x0 = static_equilibrium(p, y)
            J = jacobian(plant, x0)
            for div in (2.0, 4.0):
                Jd = jacobian(plant, x0, steps=[h / div for h in _STEPS])
                scale = np.max(np.abs(J), axis=0) + 1e-300
                assert np.all(np.abs(J - Jd) <= 1e-8 * scale), (shapes, y, div, J - Jd)


@pytest.mark.parametrize("y", [0.0, 0.01, -0.01], ids=["mid-stroke", "y=+10mm", "y=-10mm"])
def test_table1_pair_is_the_hydraulic_resonance(y):
    """Table 1, ``a1 = 4000 N s/m``, ``Ct = 7e-12``, friction shapes 0, ``f = 0``.

    * the complex pair's modulus is ``omega_h`` shifted up by the leakage-damping coupling,
      ``|lambda| = omega_h sqrt(1 + a1 Ct / A^2)``: between ``omega_h`` and 1.8 % above it (the
      bound, ``a1 Ct / (2 A^2) = 1.7 %``), and equal to the closed form to 1e-7;
    * its real part is ``-(a1/m + beta_e Ct Sigma)/2`` (-190 rad/s at mid-stroke: viscous
      friction 67 plus leakage 123), negative;
    * off-centre (``V1 != V2``) omega_h rises (1006 rad/s at +-10 mm, the same for both signs
      since ``V01 = V02``) and the pair follows it;
    * the other two eigenvalues are 0 (position, common-mode pressure).
    """
    p = linear_config()
    lam, J, x0, _ = plant_eigenvalues(p, y)
    wh = hydraulic_frequency(p, y)
    expected = expected_eigenvalues(p, y)
    assert_eigenvalues_match(lam, expected, wh)

    pair = lam[np.abs(lam.imag) > 1e-3 * wh]
    assert len(pair) == 2 and pair[0] == pytest.approx(np.conj(pair[1]), rel=1e-12)
    A, ct, a1, m = p["piston_area"], 7e-12, 4000.0, p["load_mass"]
    shift = math.sqrt(1.0 + a1 * ct / A ** 2)
    assert wh * (1.0 - _EIG_RTOL) <= abs(pair[0]) <= wh * shift * (1.0 + _EIG_RTOL)
    assert abs(pair[0]) / wh - 1.0 < 0.018
    V1, V2 = p["chamber1_volume"] + A * y, p["chamber2_volume"] - A * y
    sigma = 1.0 / V1 + 1.0 / V2
    assert pair[0].real == pytest.approx(-(a1 / m + p["bulk_modulus"] * ct * sigma) / 2, rel=1e-6)
    assert pair[0].real < 0.0

    # the two real eigenvalues: exactly the position and the common-mode pressure directions
    zeros = lam[np.abs(lam) <= 1e-6 * wh]
    assert len(zeros) == 2
    col_scale = np.max(np.abs(J))
    assert np.all(np.abs(J[:, 0]) <= 1e-12 * col_scale), J[:, 0]           # y is free
    assert np.all(np.abs(J @ [0.0, 0.0, 1.0, 1.0]) <= 1e-12 * col_scale)    # so is P1 + P2


def test_off_centre_frequency_tracks_the_smaller_chamber():
    """``omega_h`` is smallest at the centre of a symmetric cylinder and rises towards either
    end (the stiffness ``beta A^2 (1/V1 + 1/V2)`` grows as one chamber shrinks); the plant's
    pair follows: ``|lambda(+-10 mm)| > |lambda(0)|``."""
    p = linear_config()
    mods = {}
    for y in (-0.01, 0.0, 0.01):
        lam = plant_eigenvalues(p, y)[0]
        mods[y] = np.max(np.abs(lam))
    assert mods[0.01] > mods[0.0] * 1.02 and mods[-0.01] > mods[0.0] * 1.02
    assert mods[0.01] == pytest.approx(mods[-0.01], rel=1e-9)


def test_lossless_undamped_pair_is_exactly_omega_h():
    """``a1 = 0``, ``Ct = 0``: the pair is ``+- j omega_h`` (no damping at all)."""
    p = linear_config(viscous=0.0, leakage=0.0)
    for y in (0.0, 0.01, -0.01):
        lam = plant_eigenvalues(p, y)[0]
        wh = hydraulic_frequency(p, y)
        pair = lam[np.abs(lam.imag) > 1e-3 * wh]
        assert len(pair) == 2
        assert np.abs(pair.imag) == pytest.approx([wh, wh], rel=_EIG_RTOL)
        assert np.all(np.abs(pair.real) <= _EIG_RTOL * wh)


def test_loaded_equilibrium_without_leakage():
    """With the paper's load ``f = 300 N`` and pressures at static equilibrium
    (``P1 - P2 = -f/A = -0.33 MPa``), ``Ct = 0`` makes that state an exact equilibrium; the
    load pressure does not change the linear dynamics: ``|lambda| = omega_h`` exactly (``b Ct =
    0``), real part ``-a1 / (2 m)``."""
    p = linear_config(load=300.0, leakage=0.0)
    for y in (0.0, 0.01, -0.01):
        lam, _, x0, plant = plant_eigenvalues(p, y)
        assert x0[2] - x0[3] == pytest.approx(-300.0 / p["piston_area"])
        assert np.max(np.abs(plant.derivatives(0.0, *x0, 0.0)[1:])) < 1e-6  # at rest
        wh = hydraulic_frequency(p, y)
        pair = lam[np.abs(lam.imag) > 1e-3 * wh]
        assert np.abs(pair) == pytest.approx([wh, wh], rel=_EIG_RTOL)
        assert pair.real == pytest.approx([-4000.0 / 60.0] * 2, rel=1e-6)


# masses, volumes (asymmetric too), bulk moduli, areas, damping, leakage
_PARAMETER_SETS = {
    "light-stiff": dict(load_mass=5.0, chamber1_volume=1e-5, chamber2_volume=3e-5,
                        bulk_modulus=1.4e9),
    "heavy-soft": dict(load_mass=500.0, chamber1_volume=1e-4, chamber2_volume=1e-4,
                       bulk_modulus=3e8, piston_area=2e-3),
    "small-area": dict(load_mass=30.0, piston_area=2e-4, chamber1_volume=2e-5,
                       chamber2_volume=3e-5),
    "leaky": dict(load_mass=80.0, _leakage=2e-11, _viscous=500.0),
    "air-in-oil": dict(load_mass=30.0, bulk_modulus=1e8),
}


@pytest.mark.parametrize("name", list(_PARAMETER_SETS))
def test_other_parameter_sets(name):
    """Several masses, volumes (``V01 != V02`` too), bulk moduli, areas, damping and leakage,
    at mid-stroke and +-25 % of the smaller chamber's stroke: all four eigenvalues match the
    linear model to 1e-7 of omega_h, and the pair's modulus lies in ``[omega_h, omega_h
    sqrt(1 + b Ct / A^2)]``."""
    changes = dict(_PARAMETER_SETS[name])
    kw = {"leakage": changes.pop("_leakage", 7e-12), "viscous": changes.pop("_viscous", 4000.0)}
    p = linear_config(**kw, **changes)
    A = p["piston_area"]
    reach = 0.25 * min(p["chamber1_volume"], p["chamber2_volume"]) / A
    for y in (0.0, reach, -reach):
        lam = plant_eigenvalues(p, y)[0]
        wh = hydraulic_frequency(p, y)
        assert_eigenvalues_match(lam, expected_eigenvalues(p, y), wh)
        pair = lam[np.abs(lam.imag) > 1e-3 * wh]
        assert len(pair) == 2, (name, y, lam)  # all of these are under-damped
        shift = math.sqrt(1.0 + kw["viscous"] * kw["leakage"] / A ** 2)
        assert wh * (1 - _EIG_RTOL) <= abs(pair[0]) <= wh * shift * (1 + _EIG_RTOL)
        assert pair[0].real < 0.0


@settings(derandomize=True, deadline=None, max_examples=60, database=None)
@given(mass=st.floats(1.0, 2000.0), v01=st.floats(5e-6, 5e-4), v02=st.floats(5e-6, 5e-4),
       beta=st.floats(1e8, 2e9), area=st.floats(1e-4, 5e-3), viscous=st.floats(0.0, 2e4),
       leakage=st.floats(0.0, 1e-10), where=st.floats(-0.8, 0.8))
def test_linearisation_property(mass, v01, v02, beta, area, viscous, leakage, where):
    """Any physical set (mass 1-2000 kg, chambers 5-500 cm^3, bulk modulus 0.1-2 GPa, area
    1-50 cm^2, a1 0-2e4 N s/m, Ct 0-1e-10) at any position within 80 % of the stroke towards
    either end: the Jacobian's eigenvalues are those of the linear model, under- or
    over-damped alike, the real parts are <= 0, and an under-damped pair has
    ``omega_h <= |lambda| <= omega_h sqrt(1 + a1 Ct / A^2)``."""
    p = linear_config(viscous=viscous, leakage=leakage, load_mass=mass, chamber1_volume=v01,
                      chamber2_volume=v02, bulk_modulus=beta, piston_area=area)
    y = where * (v01 if where < 0 else v02) / area
    lam = plant_eigenvalues(p, y)[0]
    wh = hydraulic_frequency(p, y)
    expected = expected_eigenvalues(p, y)
    assert_eigenvalues_match(lam, expected, max(wh, np.max(np.abs(expected))))
    assert np.all(lam.real <= _EIG_RTOL * wh)
    pair = lam[np.abs(lam.imag) > 1e-6 * wh]
    # under- or over-damped: decided by the linear model's damping ratio, not the Jacobian
    # (within 1 % of critical damping the pair's split is below the differencing error)
    zeta = damping_ratio(p, y)
    if abs(zeta - 1.0) > 1e-2:
        assert len(pair) == (2 if zeta < 1.0 else 0), (zeta, lam)
    if zeta < 1.0 - 1e-2:
        shift = math.sqrt(1.0 + viscous * leakage / area ** 2)
        assert wh * (1 - _EIG_RTOL) <= abs(pair[0]) <= wh * shift * (1 + _EIG_RTOL)


def damping_ratio(p: dict, y: float) -> float:
    """The linear model's damping ratio ``(b/m + beta_e Ct Sigma) / (2 sqrt(beta_e Sigma (A^2 +
    b Ct) / m))`` (module docstring; friction shapes 0, so ``b`` is the viscous term)."""
    A, m, beta = p["piston_area"], p["load_mass"], p["bulk_modulus"]
    V1, V2 = p["chamber1_volume"] + A * y, p["chamber2_volume"] - A * y
    k, b = beta * (1.0 / V1 + 1.0 / V2), profile_value(p, "viscous_friction", 0.0)
    ct = profile_value(p, "internal_leakage", 0.0)
    return (b / m + k * ct) / (2.0 * math.sqrt(k * (A * A + b * ct) / m))


@settings(derandomize=True, deadline=None, max_examples=40, database=None)
@given(mass=st.floats(1.0, 2000.0), v01=st.floats(5e-6, 5e-4), v02=st.floats(5e-6, 5e-4),
       beta=st.floats(1e8, 2e9), area=st.floats(1e-4, 5e-3), zeta=st.floats(0.0, 0.9),
       leak_share=st.floats(0.0, 0.99), where=st.floats(-0.8, 0.8))
def test_linearisation_property_under_damped(mass, v01, v02, beta, area, zeta, leak_share,
                                             where):
    """The under-damped case of :func:`test_linearisation_property` for every draw: the
    damping ``a1`` and leakage ``Ct`` are solved from a damping ratio ``zeta`` in [0, 0.9]
    (``leak_share`` of it from the leakage alone), so the pair always exists: two complex
    conjugate eigenvalues with ``omega_h <= |lambda| <= omega_h sqrt(1 + a1 Ct / A^2)`` and
    ``-Re(lambda) / |lambda| = zeta``."""
    y = where * (v01 if where < 0 else v02) / area
    k = beta * (1.0 / (v01 + area * y) + 1.0 / (v02 - area * y))
    # zeta = (x + k Ct) / (2 sqrt(k (A^2/m + x Ct))) with x = a1 / m: with b = 0 the leakage
    # alone gives Ct sqrt(k m) / (2 A), so a Ct below 2 zeta A / sqrt(k m) leaves x > 0, the
    # positive root of x^2 + 2 k Ct (1 - 2 zeta^2) x + k^2 Ct^2 - 4 zeta^2 k A^2 / m = 0
    leakage = leak_share * 2.0 * zeta * area / math.sqrt(k * mass)
    lin, const = 2.0 * k * leakage * (1.0 - 2.0 * zeta ** 2), \
        (k * leakage) ** 2 - 4.0 * zeta ** 2 * k * area ** 2 / mass
    viscous = mass * 0.5 * (-lin + math.sqrt(max(0.0, lin * lin - 4.0 * const)))
    p = linear_config(viscous=viscous, leakage=leakage, load_mass=mass, chamber1_volume=v01,
                      chamber2_volume=v02, bulk_modulus=beta, piston_area=area)
    assert damping_ratio(p, y) == pytest.approx(zeta, rel=1e-9, abs=1e-12)  # the set-up
    lam = plant_eigenvalues(p, y)[0]
    wh = hydraulic_frequency(p, y)
    assert_eigenvalues_match(lam, expected_eigenvalues(p, y), wh)
    pair = lam[np.abs(lam.imag) > 1e-6 * wh]
    assert len(pair) == 2 and pair[0] == pytest.approx(np.conj(pair[1]), rel=1e-9), lam
    shift = math.sqrt(1.0 + viscous * leakage / area ** 2)
    assert wh * (1 - _EIG_RTOL) <= abs(pair[0]) <= wh * shift * (1 + _EIG_RTOL)
    assert -pair[0].real / abs(pair[0]) == pytest.approx(zeta, abs=1e-6), (zeta, pair)


def test_default_friction_slopes_overdamp_the_pair():
    """With the default friction shapes, the tanh terms have slope ``a2 c1 + a3 (c2 - c3) =
    1.9e5 N s/m`` at ``v = 0``: linearised there, the cylinder is a heavily damped system
    (``b = 1.94e5 N s/m``, damping ratio 2.1) and the pair splits into two negative real
    eigenvalues, a fast friction mode near ``-b/m`` (-6308 rad/s; ``-b/m = -6467``) and a slow
    pressure-relaxation mode (-405 rad/s at mid-stroke), both roots of the same characteristic
    polynomial with the friction slopes added to ``b``. This is why the resonance tests use friction shapes 0: at ``v = 0`` the
    regularised Coulomb/Stribeck friction is not representative of the oscillation seen in
    motion (``|v| >> 1/c1 = 1 mm/s``, where the tanh slopes are ~0)."""
    p = linear_config(friction_shapes=(1000.0, 1000.0, 100.0))
    for y in (0.0, 0.01):
        lam = plant_eigenvalues(p, y)[0]
        expected = expected_eigenvalues(p, y)
        assert_eigenvalues_match(lam, expected, np.max(np.abs(expected)))
        assert np.all(np.abs(lam.imag) <= _EIG_RTOL * np.max(np.abs(lam)))  # all real
        modes = np.sort(lam.real)
        assert modes[0] < modes[1] < 0.0  # fast friction mode, slow mode, both stable
        b = 4000.0 + 100.0 * 1000.0 + 100.0 * 900.0
        assert modes[0] == pytest.approx(-b / p["load_mass"], rel=0.1)
        assert abs(modes[2]) <= 1e-6 * abs(modes[0]) and abs(modes[3]) <= 1e-6 * abs(modes[0])


def test_leakage_damps_the_pair():
    """The leakage adds damping of the expected sign: the pair's real part moves left by
    ``beta_e Ct Sigma / 2`` when ``Ct`` is switched on (viscous friction kept)."""
    p0 = linear_config(leakage=0.0)
    p1 = linear_config(leakage=7e-12)
    for y in (0.0, 0.01):
        re0 = np.min(plant_eigenvalues(p0, y)[0].real)
        re1 = np.min(plant_eigenvalues(p1, y)[0].real)
        A = p0["piston_area"]
        sigma = 1.0 / (p0["chamber1_volume"] + A * y) + 1.0 / (p0["chamber2_volume"] - A * y)
        assert re1 < re0 < 0.0
        assert re1 - re0 == pytest.approx(-p0["bulk_modulus"] * 7e-12 * sigma / 2, rel=1e-6)


# ============================================================================ mass balance

def valve_flows(u: float, P1, P2, kq: float, Ps: float, Pr: float):
    """Eqs. (3)-(4) as printed: supply flow ``q1`` into chamber 1, return flow ``q2`` out of
    chamber 2 [m^3/s]."""
    sg_pos = 1.0 if u >= 0 else 0.0
    sg_neg = 1.0 if -u >= 0 else 0.0
    q1 = kq * u * (sg_pos * np.sqrt(np.abs(Ps - P1)) + sg_neg * np.sqrt(np.abs(P1 - Pr)))
    q2 = kq * u * (sg_pos * np.sqrt(np.abs(P2 - Pr)) + sg_neg * np.sqrt(np.abs(Ps - P2)))
    return q1, q2


def simpson_weights(n_intervals: int, h: float) -> np.ndarray:
    assert n_intervals % 2 == 0
    w = np.ones(n_intervals + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    return w * (h / 3.0)


HOLD = 5e-4  # the controller's sample time: u is held this long
HOLDS = 400  # 0.2 s


def command(k: int) -> float:
    """A valve command with both signs, steps and a smooth part [V]."""
    t = k * HOLD
    return 0.12 * math.sin(2 * math.pi * 10 * t) + 0.06 * (1 if math.sin(2 * math.pi * 25 * t) >= 0
                                                            else -1)


def run_balance(per_hold: int) -> dict:
    """Run the default plant (``Delta1 = Delta2 = 0``, leakage and load as Section 4) with the
    ``u`` of :func:`command` held over ``HOLD``, integrated by RK4 in ``per_hold`` plant samples
    of ``HOLD / per_hold`` (one RK4 step each, ``integrator_substeps = 1``); integrate the
    balance terms over those states with Simpson's rule per hold (``u`` and the valve branch are
    constant there, so the integrands are smooth)."""
    p = plant_params(sample_time=HOLD / per_hold, integrator_substeps=1)
    for name in ("flow_disturbance_1", "flow_disturbance_2"):
        constant_profile(p, name, 0.0)
    plant = HydraulicPlant(p)
    A, beta, kq = p["piston_area"], p["bulk_modulus"], p["flow_gain"]
    Ps, Pr = p["supply_pressure"], p["return_pressure"]
    V01, V02 = p["chamber1_volume"], p["chamber2_volume"]
    w = simpson_weights(per_hold, HOLD / per_hold)
    acc = dict.fromkeys(("Q1", "Q2", "absQ1", "absQ2", "leak", "v", "absv", "P1v", "P2v"), 0.0)
    pmin, pmax = math.inf, -math.inf
    start = plant.state
    for k in range(HOLDS):
        u = command(k)
        ts, xs = [plant.t], [plant.state]
        for _ in range(per_hold):
            xs.append(plant.step(u))
            ts.append(plant.t)
        y, v, P1, P2 = np.array(xs).T
        ct = np.array([profile_value(p, "internal_leakage", t) for t in ts])
        q1, q2 = valve_flows(u, P1, P2, kq, Ps, Pr)
        leak = ct * (P1 - P2)  # chamber 1 -> chamber 2
        Q1, Q2 = q1 - leak, -q2 + leak  # net inflows (Delta = 0)
        for key, f in (("Q1", Q1), ("Q2", Q2), ("absQ1", np.abs(Q1)), ("absQ2", np.abs(Q2)),
                       ("leak", np.abs(leak)), ("v", v), ("absv", np.abs(v)),
                       ("P1v", P1 * v), ("P2v", P2 * v)):
            acc[key] += float(w @ f)
        pmin, pmax = min(pmin, P1.min(), P2.min()), max(pmax, P1.max(), P2.max())
    end = plant.state
    y0, y1 = start[0], end[0]
    V1 = lambda y: V01 + A * y  # noqa: E731
    V2 = lambda y: V02 - A * y  # noqa: E731
    # (1/beta) integral V dP by parts: [V P] - integral P dV, dV1 = A v dt, dV2 = -A v dt
    comp1 = (V1(y1) * end[2] - V1(y0) * start[2] - A * acc["P1v"]) / beta
    comp2 = (V2(y1) * end[3] - V2(y0) * start[3] + A * acc["P2v"]) / beta
    return dict(acc, dy=y1 - y0, dV1=V1(y1) - V1(y0), dV2=V2(y1) - V2(y0), comp1=comp1,
                comp2=comp2, res1=acc["Q1"] - (V1(y1) - V1(y0)) - comp1,
                res2=acc["Q2"] - (V2(y1) - V2(y0)) - comp2, resv=acc["v"] - (y1 - y0),
                pmin=pmin, pmax=pmax, Ps=Ps, Pr=Pr)


@pytest.fixture(scope="module")
def balances():
    return {n: run_balance(n) for n in (4, 8)}


def test_chamber_oil_volume_balance(balances):
    """Per chamber: ``integral Q dt = Delta V + (1/beta_e) integral V dP`` over 0.2 s of
    valve steps and sines of both signs (pressures between 4.5 and 5.6 MPa, 3 mm of travel).

    Tolerance ``1e-8`` of the chamber's throughput ``integral |Q| dt``, with RK4 and Simpson
    both 4th order at ``h = 62.5 us`` (``omega_h h = 0.06``): the measured residual is 2-3e-10,
    and halving ``h`` must shrink it by more than 8 (it shrinks by ~16, i.e. it is
    discretisation error, not a modelling error, which would not converge away). The
    compressed-oil and the leakage volumes are each >= 1e3 times the tolerance, so a balance
    missing either, or with a wrong sign, fails.
    """
    b4, b8 = balances[4], balances[8]
    assert b8["Pr"] < b8["pmin"] and b8["pmax"] < b8["Ps"]  # sqrt terms stay smooth
    for c in ("1", "2"):
        thr = b8[f"absQ{c}"]
        tol = 1e-8 * thr
        res8, res4 = b8[f"res{c}"], b4[f"res{c}"]
        assert abs(res8) <= tol, (c, res8, thr)
        assert abs(res4) > 8.0 * abs(res8), (c, res4, res8)
        assert abs(b8[f"comp{c}"]) > 1e3 * tol  # the compressibility term matters
        assert abs(b8[f"dV{c}"]) > 1e3 * tol
    assert b8["leak"] > 1e3 * 1e-8 * b8["absQ1"]  # and so does the leakage
    # leakage cancels in the sum; the two chambers' volume changes cancel too
    assert b8["dV1"] == pytest.approx(-b8["dV2"], rel=1e-12)


def test_stroke_is_the_integral_of_velocity(balances):
    """Kinematics: ``integral v dt = Delta y`` to ``1e-7`` of ``integral |v| dt`` (measured
    1.5e-8 with Simpson over RK4 steps of 62.5 us, where ``v`` rings at omega_h after each valve
    step; it shrinks by > 8 when ``h`` is halved)."""
    b4, b8 = balances[4], balances[8]
    assert abs(b8["dy"]) > 1e-4
    assert abs(b8["resv"]) <= 1e-7 * b8["absv"], (b8["resv"], b8["absv"])
    assert abs(b4["resv"]) > 8.0 * abs(b8["resv"])
