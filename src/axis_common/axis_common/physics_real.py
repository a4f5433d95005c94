"""The real axis's parameters: servo-valve spool dynamics, end-stop contacts, a supply of
limited flow, cavitation and entrained air, the oil temperature; every part off by default.

Main entries: :data:`REAL_AXIS` (the specs, part of ``axis_common.physics_params.AXIS_MODEL``),
:data:`REAL_RULES`, :func:`real_entries` (the values :func:`axis_common.physics.pack` puts into
the real block of the plant vector), :func:`real_axis_on`, :func:`walther_viscosity`,
:func:`viscosity_factor`, :func:`bulk_modulus_factor`. The compiled step is
:func:`axis_common.physics.axis_step`; equations and sources: docs/MODEL.md, "The real axis".
No rclpy, no numba.
"""
from __future__ import annotations

import math
from typing import Mapping

from .paramspec import ParamSpec

__all__ = ["REAL_AXIS", "REAL_RULES", "REFERENCE_TEMPERATURE", "STEP_BOUND",
           "real_axis_on", "real_entries", "walther_viscosity", "viscosity_factor",
           "bulk_modulus_factor", "valve_pole", "contact_pole", "supply_pole"]

#: the temperature of the viscosity grade [degC] (ISO 3448: the viscosity at 40 C); the
#: Table 1 values hold there
REFERENCE_TEMPERATURE = 40.0
#: the largest |lambda| h of a mode the real axis adds (h the RK4 substep): RK4's discrete
#: pole is within 0.07 % of lambda there (1.5 % at 1.0) and stable up to |lambda| h = 2.6
STEP_BOUND = 0.5

VALVE = (
    ParamSpec("valve.natural_frequency", 0.0, "Hz",
              "Servo valve: natural frequency f_n of the spool, x_v'' = omega_n^2 (u - x_v) - "
              "2 zeta omega_n x_v' with omega_n = 2 pi f_n; the flows of Eqs. (3)-(4) take the "
              "spool position x_v. 0 = the ideal valve, x_v = u (the paper's)",
              min=-1e6, max=1e6, read_only=True),
    ParamSpec("valve.damping_ratio", 0.7, "1",
              "Servo valve: damping ratio zeta of the spool dynamics (> 0)", min=-100.0,
              max=100.0),
    ParamSpec("valve.position_limit", 10.0, "V",
              "Servo valve: spool travel limit |x_v| <= x_max in the command's unit (the command "
              "is limited to it and the spool stops there; with the spool dynamics on)",
              min=0.0, min_exclusive=True, max=1e3),
    ParamSpec("valve.rate_limit", 0.0, "V/s",
              "Servo valve: spool velocity limit |x_v'| <= r_max (with the spool dynamics on); "
              "0 = none", min=0.0, max=1e9),
    ParamSpec("valve.overlap", 0.0, "V",
              "Servo valve: overlap of each metering edge, in spool travel: > 0 a dead band (no "
              "flow while |x_v| <= overlap), < 0 underlap (every edge open by |overlap| at "
              "null: flow around null); 0 = critical centre (the paper's)", min=-10.0, max=10.0),
)

END_STOP = (
    ParamSpec("end_stop.stiffness", 0.0, "N/m",
              "End stops: contact stiffness k_c of the spring-damper at each end of the "
              "stroke (contact where V_1 or V_2 equals end_stop.dead_volume); 0 = off, the "
              "plant faults at minimum_chamber_volume (the paper's ideal)", min=0.0, max=1e12),
    ParamSpec("end_stop.damping", 5e4, "N s/m",
              "End stops: contact damping c_c; the contact force k_c d + c_c d' pushes the "
              "piston out and never pulls (0 when negative)", min=0.0, max=1e12),
    ParamSpec("end_stop.dead_volume", 2e-6, "m^3",
              "End stops: chamber volume left where the piston touches the stop (more than "
              "minimum_chamber_volume; 2e-6 puts the stops at +-41.8 mm with Table 1)",
              min=0.0, min_exclusive=True, max=1.0),
)

SUPPLY = (
    ParamSpec("supply.pump_flow", 0.0, "m^3/s",
              "Supply: flow Q_p of the fixed-displacement pump; the supply pressure P_s is then "
              "a state, from supply_pressure at t = 0, that sags under the valve's flow and "
              "recovers. 0 = the ideal supply at the constant supply_pressure (the paper's)",
              min=0.0, max=1.0, read_only=True),
    ParamSpec("supply.relief_pressure", 9.5e6, "Pa",
              "Supply: relief valve cracking pressure P_cr (the pump's idle pressure is "
              "P_cr + Q_p / K_r: 10 MPa with Q_p = 5e-4 m^3/s and the default K_r)",
              min=0.0, min_exclusive=True, max=1e9),
    ParamSpec("supply.relief_gain", 1e-9, "m^3/(s Pa)",
              "Supply: relief valve flow per pressure above cracking, Q_r = K_r (P_s - P_cr)",
              min=0.0, min_exclusive=True, max=1.0),
    ParamSpec("supply.line_volume", 1e-3, "m^3",
              "Supply: oil volume between pump, accumulator and valve (its compressibility "
              "V_l / beta_e is the supply's capacity without the accumulator)",
              min=0.0, min_exclusive=True, max=10.0),
    ParamSpec("supply.accumulator_volume", 0.0, "m^3",
              "Supply: accumulator gas volume V_a at the precharge pressure; 0 = none",
              min=0.0, max=10.0),
    ParamSpec("supply.accumulator_precharge", 5e6, "Pa",
              "Supply: accumulator gas precharge pressure p_0 (below it the accumulator is "
              "empty of oil)", min=0.0, min_exclusive=True, max=1e9),
    ParamSpec("supply.polytropic_exponent", 1.0, "1",
              "Supply: polytropic exponent n of the accumulator gas, p V^n = const (1 = "
              "isothermal, slow cycles; 1.4 = adiabatic nitrogen, fast ones)", min=1.0, max=1.7),
)

OIL = (
    ParamSpec("oil.cavitation", False, "",
              "Oil: a chamber pressure cannot fall below oil.vapour_pressure: the oil that "
              "would be stretched below it leaves a cavity, which the inflow refills before "
              "the pressure rises again (the volume balance kept); false = no floor (the "
              "paper's)"),
    ParamSpec("oil.vapour_pressure", 2e3, "Pa",
              "Oil: the cavitation floor, absolute (the pressures of the model are absolute: "
              "return_pressure 0.1 MPa); also the floor of the air-oil mix's pressure",
              min=0.0, min_exclusive=True, max=1e6),
    ParamSpec("oil.air_fraction", 0.0, "1",
              "Oil: entrained free air per volume of oil at atmospheric pressure; the effective "
              "bulk modulus of the isothermal air-oil mix falls at low pressure; 0 = none",
              min=0.0, max=0.5),
    ParamSpec("oil.temperature", REFERENCE_TEMPERATURE, "degC",
              "Oil temperature: away from 40 C the viscous friction a_1 scales with the "
              "viscosity nu(T)/nu_40, the internal leakage C_t with nu_40/nu(T) and beta_e with "
              "1 - k_beta (T - 40 C); at 40 C every factor is 1 (the part is off)",
              min=-30.0, max=150.0),
    ParamSpec("oil.viscosity_40", 46e-6, "m^2/s",
              "Oil: kinematic viscosity at 40 C (ISO VG 46)", min=2e-6, max=1e-2),
    ParamSpec("oil.viscosity_100", 6.8e-6, "m^2/s",
              "Oil: kinematic viscosity at 100 C (ISO VG 46, viscosity index about 100); "
              "Walther's law (ASTM D341) runs through both points", min=2e-6, max=1e-2),
    ParamSpec("oil.bulk_modulus_temperature_coefficient", 0.004, "1/K",
              "Oil: relative decline of beta_e per kelvin above 40 C (mineral oil: about "
              "0.4 %/K)", min=0.0, max=0.05),
)

#: every parameter of the real axis (docs/MODEL.md, "The real axis")
REAL_AXIS = VALVE + END_STOP + SUPPLY + OIL


def real_axis_on(values: Mapping[str, object]) -> bool:
    """True if any part of the real axis is on (the plant then steps the real kernel)."""
    return bool(values["valve.natural_frequency"] != 0.0 or values["valve.overlap"] != 0.0
                or values["end_stop.stiffness"] != 0.0 or values["supply.pump_flow"] != 0.0
                or values["oil.cavitation"] or values["oil.air_fraction"] != 0.0
                or values["oil.temperature"] != REFERENCE_TEMPERATURE)


def walther_viscosity(temperature: float, nu_40: float, nu_100: float) -> float:
    """Kinematic viscosity [m^2/s] at ``temperature`` [degC] by Walther's law (ASTM D341),
    ``log10 log10(nu + 0.7) = a - b log10(T)`` (nu in mm^2/s, T in K), through
    ``(40 C, nu_40)`` and ``(100 C, nu_100)``."""
    def w(nu: float) -> float:
        return math.log10(math.log10(nu * 1e6 + 0.7))

    t40, t100 = math.log10(313.15), math.log10(373.15)
    b = (w(nu_40) - w(nu_100)) / (t100 - t40)
    a = w(nu_40) + b * t40
    return (10.0 ** 10.0 ** (a - b * math.log10(temperature + 273.15)) - 0.7) * 1e-6


def _num(values: Mapping[str, object], name: str) -> float:
    return float(values[name])  # type: ignore[arg-type]


def viscosity_factor(values: Mapping[str, object]) -> float:
    """``nu(T) / nu_40``: exactly 1 at 40 C."""
    T = _num(values, "oil.temperature")
    if T == REFERENCE_TEMPERATURE:
        return 1.0
    nu_40 = _num(values, "oil.viscosity_40")
    return walther_viscosity(T, nu_40, _num(values, "oil.viscosity_100")) / nu_40


def bulk_modulus_factor(values: Mapping[str, object]) -> float:
    """``beta_e(T) / beta_e = 1 - k_beta (T - 40 C)``: exactly 1 at 40 C."""
    T = _num(values, "oil.temperature")
    if T == REFERENCE_TEMPERATURE:
        return 1.0
    k_beta = _num(values, "oil.bulk_modulus_temperature_coefficient")
    return 1.0 - k_beta * (T - REFERENCE_TEMPERATURE)


def real_entries(values: Mapping[str, object]) -> dict[str, float]:
    """The real block of the plant vector (``axis_common.physics.REAL_VECTOR``) by name."""
    v = {spec.name: _num(values, spec.name) for spec in REAL_AXIS}
    area, dead = _num(values, "piston_area"), v["end_stop.dead_volume"]
    v.update({
        "real_axis": 1.0 if real_axis_on(values) else 0.0,
        "valve.angular_frequency": 2.0 * math.pi * v["valve.natural_frequency"],
        "end_stop.position_low": (dead - _num(values, "chamber1_volume")) / area,
        "end_stop.position_high": (_num(values, "chamber2_volume") - dead) / area,
        "supply.inverse_exponent": 1.0 / v["supply.polytropic_exponent"],
        "oil.viscosity_factor": viscosity_factor(values),
        "oil.bulk_modulus_factor": bulk_modulus_factor(values)})
    return v


# -- the modes the real axis adds, against the integrator ------------------------------------

def valve_pole(values: Mapping[str, object]) -> float:
    """Largest |pole| [rad/s] of the spool, ``s^2 + 2 zeta omega_n s + omega_n^2``."""
    wn = 2.0 * math.pi * _num(values, "valve.natural_frequency")
    zeta = _num(values, "valve.damping_ratio")
    return wn * (zeta + math.sqrt(zeta * zeta - 1.0)) if zeta > 1.0 else wn


def contact_pole(values: Mapping[str, object]) -> float:
    """Largest |pole| [rad/s] of the load mass on the contact, ``m s^2 + c_c s + k_c``."""
    m, k = _num(values, "load_mass"), _num(values, "end_stop.stiffness")
    c = _num(values, "end_stop.damping")
    disc = c * c - 4.0 * m * k
    return math.sqrt(k / m) if disc <= 0.0 else (c + math.sqrt(disc)) / (2.0 * m)


def supply_pole(values: Mapping[str, object]) -> float:
    """|pole| [rad/s] of the relief valve on the line's oil, ``K_r beta_e(T) / V_l`` (the
    accumulator only adds capacity, so this is the fastest)."""
    beta = _num(values, "bulk_modulus") * bulk_modulus_factor(values)
    return _num(values, "supply.relief_gain") * beta / _num(values, "supply.line_volume")


def _too_fast(what: str, pole: float, values: Mapping[str, object], remedy: str) -> str | None:
    """The message for a mode too fast for the RK4 substep, or None."""
    T, n = _num(values, "sample_time"), int(_num(values, "integrator_substeps"))
    if pole * T / n <= STEP_BOUND:
        return None
    need = math.ceil(pole * T / STEP_BOUND)
    return (f"inconsistent parameters: {what} is too fast for the integrator: |lambda| h = "
            f"{pole:.6g} rad/s * {T / n:.6g} s = {pole * T / n:.3g} > {STEP_BOUND} (RK4 "
            f"substep h = sample_time / integrator_substeps); set integrator_substeps >= "
            f"{need}{remedy}")


def _valve_rule(values) -> str | None:
    fn, zeta = values["valve.natural_frequency"], values["valve.damping_ratio"]
    if fn < 0.0:
        return (f"inconsistent parameters: 'valve.natural_frequency' = {fn!r} Hz must be > 0 "
                "(or 0: the ideal valve)")
    if fn == 0.0:
        return None
    if not zeta > 0.0:
        return (f"inconsistent parameters: 'valve.damping_ratio' = {zeta!r} must be > 0 with "
                f"the spool dynamics on (valve.natural_frequency = {fn!r} Hz)")
    return _too_fast(f"the spool (valve.natural_frequency = {fn!r} Hz, damping "
                     f"{zeta!r})", valve_pole(values), values, "")


def _end_stop_rule(values) -> str | None:
    if values["end_stop.stiffness"] == 0.0:
        return None
    dead, vmin = values["end_stop.dead_volume"], values["minimum_chamber_volume"]
    if not dead > vmin:
        return (f"inconsistent parameters: 'end_stop.dead_volume' = {dead!r} m^3 must exceed "
                f"minimum_chamber_volume = {vmin!r} m^3")
    if not dead < min(values["chamber1_volume"], values["chamber2_volume"]):
        return (f"inconsistent parameters: 'end_stop.dead_volume' = {dead!r} m^3 must be "
                "smaller than chamber1_volume and chamber2_volume (the stops inside the stroke)")
    return _too_fast(f"the end-stop contact (end_stop.stiffness = {values['end_stop.stiffness']!r}"
                     f" N/m on load_mass = {values['load_mass']!r} kg)", contact_pole(values),
                     values, " or lower end_stop.stiffness")


def _supply_rule(values) -> str | None:
    if values["supply.pump_flow"] == 0.0:
        return None
    return _too_fast(f"the relief valve on the supply line (supply.relief_gain = "
                     f"{values['supply.relief_gain']!r} m^3/(s Pa), supply.line_volume = "
                     f"{values['supply.line_volume']!r} m^3)", supply_pole(values), values,
                     " or raise supply.line_volume")


def _oil_rule(values) -> str | None:
    if not values["oil.viscosity_100"] < values["oil.viscosity_40"]:
        return ("inconsistent parameters: 'oil.viscosity_100' must be smaller than "
                "'oil.viscosity_40' (oil thins as it warms)")
    if not bulk_modulus_factor(values) >= 0.1:
        return (f"inconsistent parameters: oil.temperature = {values['oil.temperature']!r} C with "
                f"oil.bulk_modulus_temperature_coefficient = "
                f"{values['oil.bulk_modulus_temperature_coefficient']!r} 1/K leaves less than "
                "10 % of bulk_modulus")
    return None


#: the consistency rules of the real axis (ParamGroup rule form)
REAL_RULES = (_valve_rule, _end_stop_rule, _supply_rule, _oil_rule)
