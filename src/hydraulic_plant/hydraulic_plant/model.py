"""Valve-controlled hydraulic cylinder: Eqs. (1)-(4) of the paper, integrated with RK4.

Main entry: :class:`HydraulicPlant` (parameters, state ``(y, v, P1, P2)`` and the real axis's
:data:`~axis_common.physics.AXIS_STATE`, faults); the arithmetic is
:func:`axis_common.physics.axis_step` (the compiled loop calls the same). The equations as
integrated: docs/ARCHITECTURE.md, "The physics kernel"; their signs and gaps, and the real
axis's parts: docs/MODEL.md. No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from axis_common import physics, stroke
from . import sensors
from axis_common.physics import PROFILE_ORDER
from axis_common.physics_params import PROFILES, initial_pressures
from .parameters import PLANT_CORE
from axis_common.jit import compiled
from axis_common.paramspec import ParamError

__all__ = ["Profile", "PlantFault", "HydraulicPlant", "PROFILE_ORDER"]

assert set(PROFILE_ORDER) == set(PROFILES)
#: where the load force's offset sits in the plant vector (an external load adds to it)
_LOAD_OFFSET = physics.PLANT_VECTOR.index("load_force.offset")


class Profile:
    """Time profile ``offset + amplitude * sin(angular_frequency * t + phase)`` (Section 4).

    Parameters
    ----------
    offset, amplitude : float
        Constant part and sine amplitude, in the unit of the quantity.
    angular_frequency : float
        [rad/s].
    phase : float
        [rad].
    """

    __slots__ = ("offset", "amplitude", "angular_frequency", "phase")

    def __init__(self, offset: float, amplitude: float, angular_frequency: float,
                 phase: float = 0.0) -> None:
        self.offset = float(offset)
        self.amplitude = float(amplitude)
        self.angular_frequency = float(angular_frequency)
        self.phase = float(phase)

    @classmethod
    def from_params(cls, params: Mapping[str, object], name: str) -> "Profile":
        """Build profile ``name`` from ``<name>.offset/.amplitude/.angular_frequency/.phase``."""
        return cls(params[f"{name}.offset"], params[f"{name}.amplitude"],  # type: ignore[arg-type]
                   params[f"{name}.angular_frequency"], params[f"{name}.phase"])  # type: ignore[arg-type]

    def __call__(self, t: float) -> float:
        return self.offset + self.amplitude * math.sin(self.angular_frequency * t + self.phase)

    def __repr__(self) -> str:
        return (f"Profile({self.offset!r} + {self.amplitude!r} sin({self.angular_frequency!r} t"
                f" + {self.phase!r}))")


class PlantFault(Exception):
    """The plant cannot continue: end-stop reached, non-finite state or non-finite input.

    Attributes
    ----------
    time : float
        Instant of the fault [s] (the RK4 substep end at which it was detected, or ``t_k`` for a
        refused input).
    limit : int
        The safety guard's limit that stopped the run (``axis_common.stroke.POSITION_MIN``
        ...), 0 for a physical fault.
    cause : str
        What happened, e.g. ``"end-stop: chamber 2 volume 9.8e-08 m^3 <= minimum_chamber_volume
        1e-07 m^3"``.
    """

    def __init__(self, time: float, cause: str, position: float | None = None,
                 limit: int = 0) -> None:
        self.time = float(time)
        self.cause = cause
        self.position = position
        self.limit = limit
        where = f" at t={self.time:.9g} s"
        if position is not None:
            where += f", y={position:.9g} m"
        super().__init__(cause + where)


class HydraulicPlant:
    """Valve-controlled cylinder, Eqs. (1)-(4), RK4 with a zero-order hold on ``u``.

    Parameters
    ----------
    params : Mapping
        A complete set of :data:`hydraulic_plant.parameters.PLANT_CORE` values, typically
        ``{**PLANT_CORE.preset('default'), **overrides}``; validated here.

    Raises
    ------
    ParamError
        If a value is missing, of the wrong type, out of range or inconsistent.

    Notes
    -----
    After a :class:`PlantFault` the state stays at the last good sample and every further
    :meth:`step` raises the same fault until :meth:`reset`.
    """

    def __init__(self, params: Mapping[str, object]) -> None:
        #: an external load force [N] on top of the load_force profile (:meth:`set_external_load`)
        self.external_load = 0.0
        self._configure(PLANT_CORE.validate(params))
        self.reset()

    # -- configuration ------------------------------------------------------------------------
    def _configure(self, params: dict[str, object]) -> None:
        self.params = params
        self.profiles = tuple(Profile.from_params(params, n) for n in PROFILE_ORDER)
        self.vector = physics.pack(params)  # axis_common.physics.PLANT_VECTOR
        if self.external_load != 0.0:
            self.vector[_LOAD_OFFSET] += self.external_load
        self.guard_vector = self.vector[physics.GUARD:].copy()  # axis_common.stroke.GUARD_VECTOR
        self.hold_at_limits = params["stroke.limit_action"] == "hold"
        self._guard = compiled(stroke.guard)
        self.sensor_vector = sensors.pack(params)  # hydraulic_plant.sensors.SENSOR_VECTOR
        self.sensed = sensors.enabled(params)
        self._measure = compiled(sensors.measure)
        was_lagged, self.lagged = getattr(self, "lagged", False), sensors.lagged(params)
        self._sense = compiled(sensors.sense)
        self._axis_step = compiled(physics.axis_step)
        if self.lagged and not was_lagged and hasattr(self, "_x"):  # switched on live
            self._start_lag()
        self._T = float(params["sample_time"])  # type: ignore[arg-type]
        self._A = float(params["piston_area"])  # type: ignore[arg-type]
        self._V01 = float(params["chamber1_volume"])  # type: ignore[arg-type]
        self._V02 = float(params["chamber2_volume"])  # type: ignore[arg-type]
        self._vmin = float(params["minimum_chamber_volume"])  # type: ignore[arg-type]

    def update_params(self, changes: Mapping[str, object]) -> dict[str, object]:
        """Apply new parameter values between steps, all-or-nothing; keep state and ``k``.

        Initial-state parameters take effect at the next :meth:`reset`. Read-only parameters
        (``sample_time``) cannot change.

        Returns
        -------
        dict
            The new complete parameter set.

        Raises
        ------
        ParamError
            If a value is invalid or a read-only parameter would change.
        """
        new = PLANT_CORE.merged(self.params, changes)
        for name, value in new.items():
            if PLANT_CORE[name].read_only and value != self.params[name]:
                raise ParamError(f"parameter '{name}' is read-only")
        y = self._y
        vmin = float(new["minimum_chamber_volume"])  # type: ignore[arg-type]
        area = float(new["piston_area"])  # type: ignore[arg-type]
        if (float(new["chamber1_volume"]) + area * y <= vmin  # type: ignore[arg-type]
                or float(new["chamber2_volume"]) - area * y <= vmin):  # type: ignore[arg-type]
            raise ParamError(f"inconsistent parameters: the current position y = {y!r} m would "
                             "put a chamber volume at or below minimum_chamber_volume")
        self._configure(new)
        return new

    def set_external_load(self, force: float) -> None:
        """Hold the external load force ``force`` [N] from the next sample on, added to the
        load_force profile (Eq. (1)'s f, the same sign): the plant vector's load offset is
        ``load_force.offset + force``, so a plant with ``load_force.offset`` set to that sum
        steps the same bits. Kept across :meth:`update_params` and :meth:`reset` (the FMU's
        load input, docs/FMU.md). Raises :class:`ParamError` for a force that is not finite."""
        force = float(force)
        if not math.isfinite(force):
            raise ParamError(f"external load force {force!r} N is not finite")
        self.external_load = force
        offset = float(self.params["load_force.offset"])  # type: ignore[arg-type]
        self.vector[_LOAD_OFFSET] = offset + force

    def reset(self) -> None:
        """Return to the initial state of the parameters, ``k = 0``, and clear any fault."""
        p = self.params
        self._y = float(p["initial_position"])  # type: ignore[arg-type]
        self._v = float(p["initial_velocity"])  # type: ignore[arg-type]
        self._P1, self._P2 = initial_pressures(p)
        #: the axis state (axis_common.physics.AXIS_STATE) and the step's scratch copy
        self._x = physics.initial_state(p, self.vector)
        self._work = np.empty_like(self._x)
        self.k = 0
        self._start_lag()
        self.fault: PlantFault | None = None
        #: the limit the guard found at the last step (axis_common.stroke.NO_LIMIT ...) and
        #: how many steps were taken with the safe command because of one (limit_action hold)
        self.limit = stroke.NO_LIMIT
        self.limit_samples = 0

    def warm_up(self) -> None:
        """Load (or compile) the compiled step now, not at the first sample: one step from
        the current state computed and thrown away (the state is not changed), and the safety
        guard on it. A kernel first called inside a realtime loop stalls it while it loads
        (a cold cache: compiles) and the valve goes without commands (test_warm_up)."""
        self._axis_step(self.vector, self._x.copy(), 0.0, self.t)
        physics.true_theta(self.vector, 0.0, self._y)
        self._guard(self.guard_vector, self._y, self._v, 0.0)
        if self.lagged:
            self._sense(self.sensor_vector, self._lag.copy(), self.k, *self.state)
        elif self.sensed:
            self._measure(self.sensor_vector, self.k, *self.state)

    def _start_lag(self) -> None:
        """A new sensor lag state (hydraulic_plant.sensors.sense), started at sample k."""
        self._lag = sensors.new_lag_state(self.sensor_vector)
        if self.lagged:
            self._measured = self._sense(self.sensor_vector, self._lag, self.k, *self.state)

    # -- read access --------------------------------------------------------------------------
    @property
    def sample_time(self) -> float:
        """``T`` [s]."""
        return self._T

    @property
    def t(self) -> float:
        """Current sample instant ``t_k = k * T`` [s]."""
        return self.k * self._T

    @property
    def state(self) -> tuple[float, float, float, float]:
        """``(y [m], v [m/s], P1 [Pa], P2 [Pa])`` at sample ``k``."""
        return (self._y, self._v, self._P1, self._P2)

    @property
    def axis_state(self) -> np.ndarray:
        """A copy of the whole axis state at sample ``k``, laid out as
        :data:`axis_common.physics.AXIS_STATE` (``y, v, P1, P2``, spool, supply pressure,
        cavities, the supply's volumes, the end-stop contact force)."""
        return self._x.copy()

    def measured(self) -> tuple[float, float, float, float]:
        """:attr:`state` as the sensors report it at sample ``k`` (``sensor.*``; the state
        itself when they are off). With a sensor lag (``sensor.delay``,
        ``sensor.bandwidth``) the value :func:`~hydraulic_plant.sensors.sense` gave when the
        plant reached sample ``k``."""
        if self.lagged:
            return self._measured
        if not self.sensed:
            return self.state
        return self._measure(self.sensor_vector, self.k, self._y, self._v, self._P1, self._P2)

    def chamber_volumes(self, y: float) -> tuple[float, float]:
        """``(V1, V2) = (V01 + A y, V02 - A y)`` [m^3] (Eq. 2)."""
        return self._V01 + self._A * y, self._V02 - self._A * y

    def profile_values(self, t: float) -> dict[str, float]:
        """Values of every time-varying quantity at ``t``, keyed by profile name."""
        return dict(zip(PROFILE_ORDER, physics.profile_values(self.vector, float(t))))

    def derivatives(self, t: float, y: float, v: float, P1: float, P2: float,
                    u: float) -> tuple[float, float, float, float]:
        """Right-hand side of Eqs. (1)-(3): ``(y', v', P1', P2')`` at time ``t`` and input ``u``.

        The same function the integrator uses.
        """
        return physics.derivatives(self.vector, float(t), float(y), float(v), float(P1), float(P2),
                                  float(u))

    def true_theta(self, t: float, y: float) -> tuple[float, ...]:
        """The true parameter vector of Eq. (10)/(11) at time ``t`` and position ``y``.

        Returns ``(a1, a2, a3, -f/m, Ct, -D2)``, the values in the controller's convention,
        with which the plant satisfies exactly (Eq. 10)::

            zeta2' = zeta3 - theta^T H1,   zeta3' = G1 u - G2 - theta^T H2

        with ``zeta3 = A (P1 - P2) / m`` and ``H1[3] = H2[5] = 1``. Two signs differ from the
        printed Eq. (8)/(9):

        * ``theta4 = -D1 = -f/m``: Eq. (8) has ``+D1`` but Eq. (10) ``-theta^T H1``.
        * ``theta6 = -D2`` with ``D2 = (A beta_e / m) (Delta1/V1 - Delta2/V2)``, the disturbance
          that Eq. (2) (what the plant simulates) actually produces in ``zeta3'``. The printed
          Eq. (9) ``Delta1/V1 + Delta2/V2`` carries the Eq. (5) sign slip (docs/MODEL.md); with the
          paper's ``Delta2 = -Delta1`` it would be ~0 at ``y = 0`` instead of the true value.

        Parameters
        ----------
        t : float
            Time [s].
        y : float
            Piston position [m] (sets ``V1``, ``V2``).
        """
        return physics.true_theta(self.vector, float(t), float(y))

    # -- integration --------------------------------------------------------------------------
    def guarded(self, u: float) -> float:
        """The command the valve amplifier applies for ``u`` [V] at sample ``k``: ``u``, or the
        safe command 0 V when the safety guard (:func:`axis_common.stroke.guard`) finds a
        stroke or velocity limit active (:attr:`limit`). With ``stroke.limit_action = stop``
        an active limit is a :class:`PlantFault` naming it; with ``hold`` it is counted in
        :attr:`limit_samples`."""
        if self.fault is not None:
            raise self.fault
        u, self.limit = self._guard(self.guard_vector, self._y, self._v, float(u))
        if self.limit != stroke.NO_LIMIT:
            if not self.hold_at_limits:
                self._raise(self.fault_of(physics.LIMIT_BASE + self.limit, self.k * self._T,
                                          self.state, 0.0))
            self.limit_samples += 1
        return u

    def step(self, u: float) -> tuple[float, float, float, float]:
        """:meth:`advance` with :meth:`guarded` ``(u)``: one guarded sample."""
        return self.advance(self.guarded(u))

    def advance(self, u: float) -> tuple[float, float, float, float]:
        """Advance one sample ``k -> k + 1`` with ``u`` [V] held (ZOH); return the new state.

        ``u`` is applied as given: :meth:`step` (or the caller, with :meth:`guarded`) puts the
        safety guard first. Classic RK4 with ``integrator_substeps`` substeps
        (:func:`axis_common.physics.axis_step` on :attr:`axis_state`: the paper's
        ``plant_step`` while every part of the real axis is off). After every substep the
        chamber volumes and the finiteness of the state are checked. With a sensor lag the
        sensors take the new state (:meth:`measured`).

        Raises
        ------
        PlantFault
            ``u`` not finite, a chamber volume at or below ``minimum_chamber_volume``
            (end-stop), or a non-finite state. The state is left at sample ``k``.
        """
        if self.fault is not None:
            raise self.fault
        tk = self.k * self._T
        u = float(u)
        work = self._work
        work[:] = self._x
        code, t = self._axis_step(self.vector, work, u, tk)
        y, v, P1, P2 = work[:4].tolist()
        if code != physics.OK:
            self._raise(self.fault_of(code, t, tuple(work.tolist()), u))
        self._x, self._work = work, self._x
        self._y, self._v, self._P1, self._P2 = y, v, P1, P2
        self.k += 1
        if self.lagged:
            self._measured = self._sense(self.sensor_vector, self._lag, self.k, y, v, P1, P2)
        return (y, v, P1, P2)

    def fault_of(self, code: int, t: float, state, u: float) -> PlantFault:
        """The :class:`PlantFault` of a plant-kernel status ``code`` at ``t`` [s] with the
        state ``(y, v, P1, P2)`` (or the whole axis state) the kernel returned and the
        command ``u`` [V]."""
        if code == physics.BAD_INPUT:
            return PlantFault(t, f"non-finite valve command u={u!r}")
        y, v, P1, P2 = state[:4]
        if code - physics.LIMIT_BASE in stroke.LIMIT_NAMES:
            limit = code - physics.LIMIT_BASE
            return PlantFault(t, stroke.limit_text(limit, self.guard_vector, y, v), y, limit)
        V1, V2 = self.chamber_volumes(y)
        vmin = self._vmin
        for name, value in zip(physics.AXIS_STATE, state):  # y, v, P1, P2 (, the real axis)
            if not math.isfinite(value):
                return PlantFault(t, f"non-finite state {name}={value!r}")
        if not V1 > vmin:
            return PlantFault(t, f"end-stop: chamber 1 volume {V1:.6g} m^3 at or below "
                                 f"minimum_chamber_volume {vmin:.6g} m^3", y)
        if not V2 > vmin:
            return PlantFault(t, f"end-stop: chamber 2 volume {V2:.6g} m^3 at or below "
                                 f"minimum_chamber_volume {vmin:.6g} m^3", y)
        return PlantFault(t, "non-finite state (sum overflow)", y)  # pragma: no cover

    def _raise(self, fault: PlantFault) -> None:
        self.fault = fault
        raise fault
