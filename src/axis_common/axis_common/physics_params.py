"""The axis's physical model description: Table 1, the Section 4 profiles, the initial state
and the integrator, with the rules that keep them consistent (no sensors, no transport); the
real axis's parts (off by default) are declared in :mod:`axis_common.physics_real`.

Main entry: :data:`AXIS_MODEL`. A time-varying quantity is a profile ``offset + amplitude *
sin(angular_frequency * t + phase)`` (four parameters ``<profile>.offset`` ...); values are SI.
The model: docs/MODEL.md; who holds it: docs/ARCHITECTURE.md, "The physics kernel".
"""
from __future__ import annotations

import math

from .common_params import PHYSICAL, SAMPLE_TIME
from .paramspec import ParamGroup, ParamSpec
from .stroke import GUARD_SPECS, stroke_rule
from .physics_real import REAL_AXIS, REAL_RULES

__all__ = ["AXIS_MODEL", "INITIAL", "INTEGRATOR", "PROFILES", "PROFILE_SPECS",
           "equilibrium_pressures", "initial_pressures"]

# Section 4: time-varying parameters and disturbances ------------------------------------------
#: name -> (symbol, unit, offset, amplitude, angular frequency [rad/s], description)
PROFILES = {
    "viscous_friction": ("a_1", "N s/m", 4000.0, 20.0, 1.0, "Viscous friction coefficient a_1(t)"),
    "coulomb_friction": ("a_2", "N", 100.0, 5.0, 1.0,
                         "Coulomb friction amplitude a_2(t) (the paper prints N s/m; it multiplies tanh, so N)"),
    "stribeck_friction": ("a_3", "N", 100.0, 2.0, 1.0,
                          "Stribeck friction amplitude a_3(t) (the paper prints N s/m; it multiplies tanh, so N)"),
    "internal_leakage": ("C_t", "m^5/(N s)", 7e-12, 1e-13, 1.0, "Internal leakage coefficient C_t(t)"),
    "load_force": ("f", "N", 300.0, 10.0, 0.5 * math.pi, "Mismatched load disturbance f(t) = d_1(t)"),
    "flow_disturbance_1": ("Delta_1", "m^3/s", 0.0, -1e-7, math.pi, "Chamber 1 flow uncertainty Delta_1(t)"),
    "flow_disturbance_2": ("Delta_2", "m^3/s", 0.0, 1e-7, math.pi, "Chamber 2 flow uncertainty Delta_2(t)"),
}


def _profile_specs(name: str, symbol: str, unit: str, offset: float, amplitude: float,
                   omega: float, description: str) -> tuple[ParamSpec, ...]:
    big = 1e12
    return (
        ParamSpec(f"{name}.offset", offset, unit, f"{description}: constant part", min=-big, max=big),
        ParamSpec(f"{name}.amplitude", amplitude, unit, f"{description}: sine amplitude", min=-big, max=big),
        ParamSpec(f"{name}.angular_frequency", omega, "rad/s", f"{description}: sine angular frequency",
                  min=0.0, max=1e5),
        ParamSpec(f"{name}.phase", 0.0, "rad", f"{description}: sine phase", min=-100.0, max=100.0),
    )


PROFILE_SPECS = tuple(s for n, p in PROFILES.items() for s in _profile_specs(n, *p))


def equilibrium_pressures(load_force: float = 300.0, area: float = 904.778e-6,
                          supply: float = 10e6, ret: float = 0.1e6) -> tuple[float, float]:
    """Chamber pressures at rest at t = 0: A (P1 - P2) + f(0) = 0 and P1 + P2 = P_s + P_r."""
    dp = -load_force / area
    mid = 0.5 * (supply + ret)
    return mid + 0.5 * dp, mid - 0.5 * dp


_P1_0, _P2_0 = equilibrium_pressures()

INITIAL = (
    ParamSpec("initial_position", 0.0, "m", "Piston position y(0)", min=-1.0, max=1.0),
    ParamSpec("initial_velocity", 0.0, "m/s", "Piston velocity y'(0)", min=-100.0, max=100.0),
    ParamSpec("initial_pressures", "equilibrium", "",
              "Where P_1(0), P_2(0) come from: equilibrium = at rest against this plant's own load "
              "force f(0) (A (P_1 - P_2) + f(0) = 0, P_1 + P_2 = P_s + P_r, rounded to 1 mPa), "
              "so that a changed load or supply pressure does not start the run with a force "
              "step; parameters = initial_pressure_1 and initial_pressure_2 as set",
              choices=("equilibrium", "parameters")),
    ParamSpec("initial_pressure_1", round(_P1_0, 3), "Pa",
              "Chamber 1 pressure P_1(0) when initial_pressures = parameters (not given in the "
              "paper; default: force balance with the default f(0) at rest)",
              min=0.0, max=1e9, note="gap in the paper; static equilibrium with f(0) = 300 N", gap=True),
    ParamSpec("initial_pressure_2", round(_P2_0, 3), "Pa",
              "Chamber 2 pressure P_2(0) when initial_pressures = parameters (not given in the "
              "paper; default: force balance with the default f(0) at rest)",
              min=0.0, max=1e9, note="gap in the paper; static equilibrium with f(0) = 300 N", gap=True),
)


def initial_pressures(values) -> tuple[float, float]:
    """``(P_1(0), P_2(0))`` of a set of plant parameters (see ``initial_pressures``)."""
    if values["initial_pressures"] == "parameters":
        return float(values["initial_pressure_1"]), float(values["initial_pressure_2"])
    f0 = values["load_force.offset"] + values["load_force.amplitude"] * math.sin(values["load_force.phase"])
    P1, P2 = equilibrium_pressures(f0, values["piston_area"], values["supply_pressure"],
                                   values["return_pressure"])
    return round(P1, 3), round(P2, 3)

INTEGRATOR = (
    SAMPLE_TIME,
    ParamSpec("integrator_substeps", 2, "1",
              "RK4 substeps per sample (zero-order hold on u over the sample)", min=1, max=1000),
    ParamSpec("minimum_chamber_volume", 1e-7, "m^3",
              "End-stop: the plant faults when V_1 or V_2 falls to this volume or below",
              min=0.0, min_exclusive=True, max=1.0),
)


def _volumes_positive(values) -> str | None:
    area, y0 = values["piston_area"], values["initial_position"]
    vmin = values["minimum_chamber_volume"]
    if values["chamber1_volume"] + area * y0 <= vmin or values["chamber2_volume"] - area * y0 <= vmin:
        return (f"inconsistent parameters: initial_position = {y0!r} m puts a chamber volume at or "
                f"below minimum_chamber_volume")
    return None


def _soft_limits_inside_end_stops(values) -> str | None:
    area, vmin = values["piston_area"], values["minimum_chamber_volume"]
    low, high = values["stroke.position_min"], values["stroke.position_max"]
    stop_low = (vmin - values["chamber1_volume"]) / area   # V_1 = minimum_chamber_volume
    stop_high = (values["chamber2_volume"] - vmin) / area  # V_2 = minimum_chamber_volume
    if not stop_low < low:
        return (f"inconsistent parameters: 'stroke.position_min' = {low!r} m is at or beyond the "
                f"end stop at {stop_low:.6g} m (chamber 1 at minimum_chamber_volume)")
    if not high < stop_high:
        return (f"inconsistent parameters: 'stroke.position_max' = {high!r} m is at or beyond the "
                f"end stop at {stop_high:.6g} m (chamber 2 at minimum_chamber_volume)")
    return None


def _pressures_ordered(values) -> str | None:
    if not values["return_pressure"] < values["supply_pressure"]:
        return "inconsistent parameters: 'return_pressure' must be smaller than 'supply_pressure'"
    return None


def _equilibrium_possible(values) -> str | None:
    if values["initial_pressures"] != "equilibrium":
        return None
    P1, P2 = initial_pressures(values)
    if min(P1, P2) < 0.0:
        return ("inconsistent parameters: initial_pressures = equilibrium needs a negative chamber "
                f"pressure to hold f(0) (P_1 = {P1:g} Pa, P_2 = {P2:g} Pa); reduce the load force or "
                "set initial_pressures = parameters")
    return None


#: The model's parameters (the plant adds its sensors, the node its transport on top).
AXIS_MODEL = ParamGroup(
    "hydraulic_plant",
    PHYSICAL + PROFILE_SPECS + INITIAL + INTEGRATOR + GUARD_SPECS + REAL_AXIS,
    rules=(_volumes_positive, _pressures_ordered, _equilibrium_possible, stroke_rule,
           _soft_limits_inside_end_stops) + REAL_RULES,
    title="Hydraulic axis model (Eqs. 1-3, Section 4, Table 1)",
)
