"""The plant-side measurement model: what the sensors of the axis report of the state.

Main entries: :data:`SENSOR_SPECS` (``sensor.*``), :func:`pack`, :func:`measure` (compiled,
stateless noise and quantisation; off by default, then it returns its inputs bit for bit) and
:func:`sense` (compiled: the sensors' lag, a first-order bandwidth and a delay in whole samples,
around :func:`measure`, on a small state :func:`new_lag_state`). The model: docs/MODEL.md,
"Sensors and the velocity estimate" and "The real axis"; the exact noise generator:
docs/ARCHITECTURE.md, "Sensor noise". No rclpy.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from axis_common.jit import njit
from axis_common.paramspec import ParamError, ParamSpec

__all__ = ["SENSOR_SPECS", "SENSOR_VECTOR", "CHANNELS", "SEED_MAX", "pack", "enabled",
           "measure", "standard_normal", "splitmix64_output", "mix64", "quantise", "lagged",
           "sense", "new_lag_state", "new_lag_states", "filter_coefficients", "LAG_HEAD",
           "noise_on", "lag_on"]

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
    ParamSpec("sensor.delay", 0, "1",
              "Sensors: measurement delay in whole samples d; the state published at sample k "
              "is the one measured at k - d (the first measurement before that); 0 = none",
              min=0, max=100, read_only=True),
    ParamSpec("sensor.bandwidth", 0.0, "Hz",
              "Sensors: first-order bandwidth f_c of every channel, tau x_f' = x - x_f with "
              "tau = 1 / (2 pi f_c), before the noise and the resolution; 0 = none",
              min=0.0, max=1e6),
)

#: The packed vector of :func:`measure` and :func:`sense`: the parameters of
#: :data:`SENSOR_SPECS`, in this order, then the filter's coefficients (derived,
#: :func:`filter_coefficients`).
SENSOR_VECTOR = tuple(spec.name for spec in SENSOR_SPECS) + (
    "sensor.filter_pole", "sensor.filter_current", "sensor.filter_previous")
_QY, _SY, _SV, _SP, _QP, _SEED, _DELAY, _BAND, _FA, _FB0, _FB1 = range(len(SENSOR_VECTOR))
#: the lag state's head (:func:`new_lag_state`): started, the filter's four outputs, the four
#: inputs of the last sample, the FIFO's next slot; then 4 values per slot of the delay
LAG_HEAD = 10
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


def filter_coefficients(bandwidth: float, sample_time: float) -> tuple[float, float, float]:
    """``(a, b0, b1)`` of ``x_f[k] = a x_f[k-1] + b0 x[k] + b1 x[k-1]``: the first-order lag of
    bandwidth [Hz] exact for a signal linear between the samples (ramp-invariant), ``a =
    exp(-T / tau)``; ``(0, 1, 0)`` for 0 Hz (no lag)."""
    if bandwidth == 0.0:
        return 0.0, 1.0, 0.0
    r = 2.0 * math.pi * bandwidth * sample_time  # T / tau
    a = math.exp(-r)
    g = -math.expm1(-r) / r  # (tau / T) (1 - a), without cancellation
    return a, 1.0 - g, g - a


def pack(values: Mapping[str, object]) -> np.ndarray:
    """The :data:`SENSOR_VECTOR` of a value set holding every ``sensor.*`` parameter (each
    validated by its :class:`ParamSpec`; raises ``ParamError``) and, for a bandwidth,
    ``sample_time``."""
    missing = [spec.name for spec in SENSOR_SPECS if spec.name not in values]
    if missing:
        raise ParamError(f"sensor parameters missing: {', '.join(missing)}")
    head = [float(spec.validate(values[spec.name])) for spec in SENSOR_SPECS]
    if head[_BAND] != 0.0 and "sample_time" not in values:
        raise ParamError("sensor parameters: 'sensor.bandwidth' needs the sample_time")
    coefficients = filter_coefficients(head[_BAND], float(values.get("sample_time", 0.0)))  # type: ignore[arg-type]
    return np.array(head + list(coefficients), dtype=np.float64)


def enabled(values: Mapping[str, object]) -> bool:
    """True if any noise or resolution is non-zero (the seed alone changes nothing)."""
    return any(float(values.get(name, 0.0)) != 0.0 for name in SENSOR_VECTOR[:_SEED])


def lagged(values: Mapping[str, object]) -> bool:
    """True if the sensors lag: a delay or a bandwidth (then :func:`sense` is needed)."""
    return bool(values.get("sensor.delay", 0) or values.get("sensor.bandwidth", 0.0))


def new_lag_states(SV: np.ndarray) -> np.ndarray:
    """``(lanes, LAG_HEAD + 4 d_max)`` lag states, before the first sample, for the sensor
    vectors ``SV`` (one row per lane)."""
    SV = np.atleast_2d(SV)
    d = int(SV[:, _DELAY].max(initial=0.0))
    return np.zeros((SV.shape[0], LAG_HEAD + 4 * d))


def new_lag_state(sv: np.ndarray) -> np.ndarray:
    """The lag state of one sensor vector before the first sample (:func:`sense`)."""
    return new_lag_states(sv)[0]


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


@njit(cache=True, error_model="numpy", inline="always")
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


@njit(cache=True, error_model="numpy")
def sense(sv, ss, k, y, v, P1, P2):
    """The measured ``(y_m, v_m, P1_m, P2_m)`` at sample ``k`` with the sensors' lag, the lag
    state ``ss`` (:func:`new_lag_state`) advanced in place; called once per sample, in order.

    Each channel passes the first-order filter (ramp-invariant, :func:`filter_coefficients`;
    it starts at the first sample's value, at rest), then :func:`measure` (noise of sample
    ``k``, resolution), then the FIFO of ``sensor.delay`` samples (filled with the first
    measurement). Without a delay and a bandwidth this is :func:`measure`."""
    a, b0, b1 = sv[_FA], sv[_FB0], sv[_FB1]
    if ss[0] == 0.0:
        ss[1], ss[2], ss[3], ss[4] = y, v, P1, P2
    elif sv[_BAND] != 0.0:
        ss[1] = a * ss[1] + b0 * y + b1 * ss[5]
        ss[2] = a * ss[2] + b0 * v + b1 * ss[6]
        ss[3] = a * ss[3] + b0 * P1 + b1 * ss[7]
        ss[4] = a * ss[4] + b0 * P2 + b1 * ss[8]
    else:
        ss[1], ss[2], ss[3], ss[4] = y, v, P1, P2
    ss[5], ss[6], ss[7], ss[8] = y, v, P1, P2
    my, mv, mp1, mp2 = measure(sv, k, ss[1], ss[2], ss[3], ss[4])
    d = int(sv[_DELAY])
    if d > 0:
        if ss[0] == 0.0:
            for slot in range(d):
                i = LAG_HEAD + 4 * slot
                ss[i], ss[i + 1], ss[i + 2], ss[i + 3] = my, mv, mp1, mp2
        head = int(ss[9])
        i = LAG_HEAD + 4 * head
        out = (ss[i], ss[i + 1], ss[i + 2], ss[i + 3])
        ss[i], ss[i + 1], ss[i + 2], ss[i + 3] = my, mv, mp1, mp2
        ss[9] = (head + 1) % d
        ss[0] = 1.0
        return out
    ss[0] = 1.0
    return my, mv, mp1, mp2


@njit(cache=True, error_model="numpy")
def noise_on(sv):
    """Any noise or resolution in ``sv`` (then :func:`measure` changes the state)."""
    on = False
    for i in range(_SEED):
        on = on or sv[i] != 0.0
    return on


@njit(cache=True, error_model="numpy")
def lag_on(sv):
    """A delay or a bandwidth in ``sv`` (then :func:`sense` is needed)."""
    return sv[_DELAY] != 0.0 or sv[_BAND] != 0.0
