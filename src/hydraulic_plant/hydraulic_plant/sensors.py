"""The plant-side measurement model: what the sensors of the axis report of the state.

Main entries: :data:`SENSOR_SPECS` (``sensor.*``), :func:`pack`, :func:`measure` (compiled; off by
default, then it returns its inputs bit for bit). The model: docs/MODEL.md, "Sensors and the
velocity estimate"; the exact noise generator: docs/ARCHITECTURE.md, "Sensor noise". No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit
from axis_common.paramspec import ParamError, ParamSpec

__all__ = ["SENSOR_SPECS", "SENSOR_VECTOR", "CHANNELS", "SEED_MAX", "pack", "enabled",
           "measure", "standard_normal", "splitmix64_output", "mix64", "quantise"]

#: Largest seed: every seed is exact in the float64 parameter vector (and in a ROS integer).
SEED_MAX = 2 ** 53

SENSOR_SPECS = (
    ParamSpec("sensor.position_resolution", 0.0, "m",
              "Sensors: position encoder resolution q_y; y_m is rounded to the nearest "
              "multiple, after the noise (0 = exact)", min=0.0, max=1e-2),
    ParamSpec("sensor.position_noise_std", 0.0, "m",
              "Sensors: standard deviation sigma_y of the white Gaussian noise on the "
              "position y (0 = none)", min=0.0, max=1e-2),
    ParamSpec("sensor.velocity_noise_std", 0.0, "m/s",
              "Sensors: standard deviation sigma_v of the white Gaussian noise on the "
              "velocity v (0 = none)", min=0.0, max=10.0),
    ParamSpec("sensor.pressure_noise_std", 0.0, "Pa",
              "Sensors: standard deviation sigma_P of the white Gaussian noise on each "
              "chamber pressure P1, P2 (independent; 0 = none)", min=0.0, max=1e7),
    ParamSpec("sensor.pressure_resolution", 0.0, "Pa",
              "Sensors: pressure transducer resolution q_P; P1_m, P2_m are rounded to the "
              "nearest multiple, after the noise (0 = exact)", min=0.0, max=1e7),
    ParamSpec("sensor.seed", 0, "1",
              "Sensors: seed of the counter-based noise; the noise of sample k and channel c "
              "is a pure function of (seed, k, c), so a run is reproducible from it",
              min=0, max=SEED_MAX, read_only=True),
)

#: The packed vector of :func:`measure`: the parameters of :data:`SENSOR_SPECS`, in this order.
SENSOR_VECTOR = tuple(spec.name for spec in SENSOR_SPECS)
_QY, _SY, _SV, _SP, _QP, _SEED = range(len(SENSOR_VECTOR))
#: The noise channels c of (seed, k, c).
CHANNELS = ("y", "v", "P1", "P2")

#: SplitMix64's increment (the golden ratio's 64-bit fraction) and Mix13's multipliers.
_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_ONE, _TWO, _FOUR = np.uint64(1), np.uint64(2), np.uint64(4)
_TWO_PI = 2.0 * math.pi
_EPS53 = 2.0 ** -53


def pack(values: Mapping[str, object]) -> np.ndarray:
    """The :data:`SENSOR_VECTOR` of a value set holding every ``sensor.*`` parameter (each
    validated by its :class:`ParamSpec`; raises ``ParamError``)."""
    missing = [name for name in SENSOR_VECTOR if name not in values]
    if missing:
        raise ParamError(f"sensor parameters missing: {', '.join(missing)}")
    return np.array([float(spec.validate(values[spec.name])) for spec in SENSOR_SPECS],
                    dtype=np.float64)


def enabled(values: Mapping[str, object]) -> bool:
    """True if any noise or resolution is non-zero (the seed alone changes nothing)."""
    return any(float(values.get(name, 0.0)) != 0.0 for name in SENSOR_VECTOR[:_SEED])


@njit(cache=True, error_model="numpy", inline="always")
def mix64(z):
    """Stafford's Mix13, the output function of SplitMix64 (``z`` a uint64)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, error_model="numpy")
def splitmix64_output(seed, j):
    """Output number ``j`` (1, 2, ...) of SplitMix64 started from the state ``mix64(seed)``:
    ``mix64(mix64(seed) + j * gamma)`` (all uint64, modulo 2^64)."""
    return mix64(mix64(np.uint64(seed)) + _GAMMA * np.uint64(j))


@njit(cache=True, error_model="numpy")
def standard_normal(seed, k, channel):
    """The standard normal of sample ``k`` (>= 0) and ``channel`` (0..3) under ``seed``:
    SplitMix64 outputs 2i+1, 2i+2 with i = 4k + c, Box-Muller (docs/ARCHITECTURE.md, "Sensor
    noise")."""
    base = mix64(np.uint64(seed))
    i = np.uint64(k) * _FOUR + np.uint64(channel)
    b1 = mix64(base + _GAMMA * (_TWO * i + _ONE))
    b2 = mix64(base + _GAMMA * (_TWO * i + _TWO))
    u1 = (np.float64(b1 >> _S11) + 1.0) * _EPS53  # (0, 1]: the logarithm is finite
    u2 = np.float64(b2 >> _S11) * _EPS53           # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


@njit(cache=True, error_model="numpy", inline="always")
def quantise(x, q):
    """``x`` rounded to the nearest multiple of ``q`` > 0 (ties to even)."""
    return q * np.rint(x / q)


@njit(cache=True, error_model="numpy")
def measure(sv, k, y, v, P1, P2):
    """The measured ``(y_m, v_m, P1_m, P2_m)`` of the true state at sample ``k`` (>= 0, the
    plant's sample index). Every zero entry of ``sv`` leaves its channel untouched."""
    seed = sv[_SEED]
    sigma_y, sigma_v, sigma_p = sv[_SY], sv[_SV], sv[_SP]
    q_y, q_p = sv[_QY], sv[_QP]
    if sigma_y != 0.0:
        y = y + sigma_y * standard_normal(seed, k, 0)
    if q_y != 0.0:
        y = quantise(y, q_y)
    if sigma_v != 0.0:
        v = v + sigma_v * standard_normal(seed, k, 1)
    if sigma_p != 0.0:
        P1 = P1 + sigma_p * standard_normal(seed, k, 2)
        P2 = P2 + sigma_p * standard_normal(seed, k, 3)
    if q_p != 0.0:
        P1 = quantise(P1, q_p)
        P2 = quantise(P2, q_p)
    return y, v, P1, P2
