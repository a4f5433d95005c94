"""The axis's stroke limits and the guard that keeps the piston inside them.

Main entries: :data:`STROKE_LIMITS` (``stroke.position_min`` / ``stroke.position_max``, declared
by the plant and the reference generator alike), :data:`GUARD_SPECS` (the plant's velocity
limit, braking deceleration and what a limit does), :func:`pack` and :func:`guard` (compiled:
the command the valve amplifier lets through). The plant (node and simulator) and the batch
engine call the same :func:`guard` before every step. The rule and what it guarantees:
docs/SAFETY.md. No rclpy.
"""
from __future__ import annotations

from typing import Mapping

from .jit import njit
from .paramspec import ParamSpec

__all__ = ["STROKE_LIMITS", "GUARD_SPECS", "GUARD_VECTOR", "LIMIT_NAMES", "NO_LIMIT",
           "POSITION_MIN", "POSITION_MAX", "VELOCITY", "pack", "guard", "guard_step",
           "stroke_rule", "limit_text"]

#: default soft limits [m]: inside the Table 1 end stops at V_0 / A = 44 mm
SOFT_LIMIT = 0.04

STROKE_LIMITS = (
    ParamSpec("stroke.position_min", -SOFT_LIMIT, "m",
              "Soft stroke limit, lower: the plant (valve amplifier) centres the valve before "
              "the piston would pass it, and the reference generator refuses a reference below "
              "it. Inside the end stop", min=-1.0, max=1.0, read_only=True),
    ParamSpec("stroke.position_max", SOFT_LIMIT, "m",
              "Soft stroke limit, upper: the plant (valve amplifier) centres the valve before "
              "the piston would pass it, and the reference generator refuses a reference above "
              "it. Inside the end stop", min=-1.0, max=1.0, read_only=True),
)

GUARD_SPECS = STROKE_LIMITS + (
    ParamSpec("stroke.max_velocity", 0.5, "m/s",
              "Velocity limit of the axis: above it the plant applies the safe command "
              "u = 0 V (valve centred)", min=0.0, min_exclusive=True, max=100.0, read_only=True),
    ParamSpec("stroke.braking_deceleration", 50.0, "m/s^2",
              "Deceleration the axis is assumed to reach with the valve centred: the guard "
              "centres the valve when the piston, moving one more sample and braking at this "
              "rate, would pass a soft limit (lower = earlier, more conservative)",
              min=0.0, min_exclusive=True, max=1e6, read_only=True),
    ParamSpec("stroke.rearm_velocity", 0.02, "m/s",
              "limit_action = hold: once a limit is active the safe command stays until the "
              "piston has been slower than this for stroke.rearm_time (then the guard checks "
              "afresh), so that a command that keeps pushing cannot pump the axis sample by "
              "sample", min=0.0, min_exclusive=True, max=100.0, read_only=True),
    ParamSpec("stroke.rearm_time", 0.1, "s",
              "limit_action = hold: how long the piston must stay slower than "
              "stroke.rearm_velocity before commands pass again (the oil spring of the closed "
              "chambers rings after the valve is centred: its velocity crosses zero long "
              "before it is at rest)", min=0.0, max=3600.0, read_only=True),
    ParamSpec("stroke.limit_action", "stop", "",
              "What a limit does: stop = the run ends at that sample (a fault naming the "
              "limit, valve centred); hold = the safe command is applied for as long as the "
              "limit is active and the run goes on (limit samples counted)",
              choices=("stop", "hold"), read_only=True),
)

#: the packed vector of :func:`guard`
#: (the last two entries are the guard's running state, 0 at start: the limit latched in hold
#: mode and the samples it has been quiet since, slower than rearm_velocity)
GUARD_VECTOR = ("stroke.position_min", "stroke.position_max", "stroke.max_velocity",
                "stroke.braking_deceleration", "stroke.rearm_velocity", "stroke.rearm_time",
                "stroke.limit_action", "sample_time", "latched", "quiet_samples")
(_YMIN, _YMAX, _VMAX, _ABRAKE, _REARM, _REARM_T, _HOLD, _T, _LATCHED,
 _QUIET) = range(len(GUARD_VECTOR))

#: guard outcomes: no limit, the lower or upper soft limit, the velocity limit
NO_LIMIT, POSITION_MIN, POSITION_MAX, VELOCITY = 0, 1, 2, 3
LIMIT_NAMES = {POSITION_MIN: "stroke.position_min", POSITION_MAX: "stroke.position_max",
               VELOCITY: "stroke.max_velocity"}


def pack(values: Mapping[str, object]):
    """The :data:`GUARD_VECTOR` of a validated plant value set (``limit_action`` as 1.0 for
    hold, 0.0 for stop), a float64 array. (numpy is imported here, not with the module: the
    parameter declarations load without it, so a CLI can check its arguments first.)"""
    import numpy as np

    out = np.zeros(len(GUARD_VECTOR))
    for i, name in enumerate(GUARD_VECTOR[:_LATCHED]):
        value = values[name]
        out[i] = (1.0 if value == "hold" else 0.0) if name == "stroke.limit_action" else float(value)  # type: ignore[arg-type]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def guard(g, y, v, u):
    """``(u_applied, limit)``: ``u`` [V] if the axis at ``(y [m], v [m/s])`` is clear of every
    limit, else the safe command 0.0 and which limit (:data:`POSITION_MIN` ...).

    A soft limit is active when the piston, moving on for one sample at ``v`` and then braking
    at ``stroke.braking_deceleration``, would pass it (``y + v T + v^2 / (2 a) ``), or when it
    is at or past it and ``u`` pushes further out (``u > 0`` drives ``y`` up). The velocity
    limit is active when ``|v| > stroke.max_velocity``. An active limit stays latched in ``g``
    until the piston has stayed at ``|v| <= stroke.rearm_velocity`` for ``stroke.rearm_time``
    (only hold mode steps on after one). A non-finite
    ``u`` is passed on (the plant refuses it with its own fault). Through :func:`guard_step`.
    """
    u, limit, g[_LATCHED], g[_QUIET] = guard_step(
        g[_YMIN], g[_YMAX], g[_VMAX], g[_ABRAKE], g[_REARM], g[_REARM_T], g[_T], g[_LATCHED],
        g[_QUIET], y, v, u)
    return u, limit


@njit(cache=True, error_model="numpy", inline="always")
def guard_step(ymin, ymax, vmax, abrake, rearm, rearm_t, T, latched, quiet, y, v, u):
    """:func:`guard` from scalars only (its :data:`GUARD_VECTOR` entries but
    ``limit_action``, the state, the command): ``(u_applied, limit, latched, quiet)``, the
    last two the guard's running state after the sample. Selects, no branches: the one
    implementation of the rule, for the scalar guard and across the batch engine's lanes."""
    reach = v * T + v * abs(v) / (2.0 * abrake)
    upper = ((v > 0.0) & (y + reach >= ymax)) | ((y >= ymax) & (u > 0.0))
    lower = ((v < 0.0) & (y + reach <= ymin)) | ((y <= ymin) & (u < 0.0))
    limit = POSITION_MAX if upper else (POSITION_MIN if lower else NO_LIMIT)
    limit = VELOCITY if abs(v) > vmax else limit
    rearming = (limit == NO_LIMIT) & (latched != 0.0)
    counted = quiet + 1.0 if abs(v) <= rearm else 0.0
    quiet = counted if rearming else quiet
    limit = int(latched) if rearming & (quiet * T < rearm_t) else limit
    quiet = 0.0 if (limit != NO_LIMIT) & (latched == 0.0) else quiet
    return (u if limit == NO_LIMIT else 0.0), limit, float(limit), quiet


def limit_text(limit: int, g, y: float, v: float) -> str:
    """One line saying which limit the guard found at ``(y, v)``."""
    if limit == VELOCITY:
        return (f"velocity limit: |v| = {abs(v):.6g} m/s over stroke.max_velocity = "
                f"{g[_VMAX]:.6g} m/s; safe command u = 0 V")
    name = LIMIT_NAMES[limit]
    bound = g[_YMIN] if limit == POSITION_MIN else g[_YMAX]
    return (f"soft limit {name} = {bound:.6g} m: y = {y:.6g} m, v = {v:.6g} m/s would pass it "
            f"within the braking distance; safe command u = 0 V")


def stroke_rule(values) -> str | None:
    """Rule: ``stroke.position_min < stroke.position_max`` (ParamGroup rule form)."""
    low, high = values["stroke.position_min"], values["stroke.position_max"]
    if not low < high:
        return (f"inconsistent parameters: 'stroke.position_min' = {low!r} m must be below "
                f"'stroke.position_max' = {high!r} m")
    return None
