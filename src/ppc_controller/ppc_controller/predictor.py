"""Compensation of the one-sample computational delay by prediction with the nominal model.

A digital servo applies the command computed from the state of sample ``k`` from ``k + 1`` on
(``hydraulic_plant/command_delay = 1``; what the realtime mode does). A law tuned for the ideal
hold (``command_delay = 0``) then acts on a state that is one sample old when its command takes
effect; the high-gain laws here (poles near 1000 1/s against a 0.5 ms sample) do not survive
that. With ``delay_compensation = 1`` the controller first predicts the state of sample
``k + 1`` from the measured state of ``k`` and the command already on its way to the valve
(``u_{k-1}``, applied over ``[t_k, t_{k+1}]``), then asks the law for the command of
``t_{k+1}`` with the reference of ``t_{k+1}``: the law sees the state its command will act on,
as if the hold were ideal (a Smith predictor for one sample).

The model is the plant's own step (:func:`hydraulic_plant.kernel.plant_step`: Eqs. 1-3, RK4)
with the controller's nominal copy of the physical description (``LAW_INPUTS``: Table 1 under
the plant's names), the constant parts of the Section 4 friction and leakage profiles, and a
lumped load force that is estimated on line: the velocity the prediction gave for sample ``k``
is compared with the measured one, and the force that explains the difference is added in
(``f_hat += gain m (v_k - v_hat_k) / T``; ``gain = delay_compensation_gain``). So a load
offset of the plant (0-1500 N in the robustness envelope) does not bias the prediction; it
starts from the nominal load force of Table 1 (300 N).

``delay_compensation = 0`` (the default) is the uncompensated law, bit for bit. The kernel is
shared by the controller node and the compiled closed loop of ``axis_tools`` (same numbers on
every path). No rclpy.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from axis_common.common_params import PHYSICAL
from axis_common.jit import compiled, njit
from axis_common.paramspec import ParamSpec
from hydraulic_plant.kernel import PLANT_VECTOR, pack as pack_plant, plant_step
from hydraulic_plant.parameters import PLANT_CORE

__all__ = ["DELAY_COMPENSATION", "DELAY_COMPENSATION_GAIN", "PREDICTOR_VECTOR", "model_values",
           "pack", "repack", "predict", "sent", "Predictor"]

DELAY_COMPENSATION = ParamSpec(
    "delay_compensation", 0, "1",
    "Samples of computational delay the controller compensates (0 or 1): with 1 it predicts "
    "the state of sample k + 1 with its nominal model and the command in flight, and "
    "computes the command for t_{k+1} (set it to hydraulic_plant/command_delay; launch.sh "
    "sets both to 1 in realtime)", min=0, max=1, read_only=True)
DELAY_COMPENSATION_GAIN = ParamSpec(
    "delay_compensation_gain", 0.2, "1",
    "Predictor: fraction of the one-sample velocity prediction error turned into the load "
    "force estimate per sample (1 = dead-beat, smaller = smoother with noisy sensors)",
    min=0.0, min_exclusive=True, max=1.0)

#: the packed predictor (one float64 vector, so the compiled loop carries one array per run):
#: switch, gain, running state, then the plant vector of the model. The running state: the
#: velocity predicted for this sample, whether that prediction exists, the command in flight
#: [V], the load force estimate [N].
PREDICTOR_VECTOR = ("delay_compensation", "delay_compensation_gain", "v_predicted",
                    "has_prediction", "u_in_flight", "load_force") + tuple(
    f"model.{name}" for name in PLANT_VECTOR)
_ON, _GAIN, _VP, _HAS, _U, _F = range(6)
_MODEL = 6
_I_F = _MODEL + PLANT_VECTOR.index("load_force.offset")
_I_M = _MODEL + PLANT_VECTOR.index("load_mass")
_I_T = _MODEL + PLANT_VECTOR.index("sample_time")


def model_values(law_inputs: Mapping[str, object]) -> dict:
    """The plant values of the controller's model: the plant's defaults (Table 1, Section 4
    offsets, no sine parts) with the law's nominal physical values and sample time."""
    values = PLANT_CORE.preset("default")
    for name in [n for n in values if n.endswith(".amplitude")]:
        values[name] = 0.0
    for spec in PHYSICAL:
        values[spec.name] = law_inputs[spec.name]
    values["sample_time"] = law_inputs["sample_time"]
    return values


def pack(law_inputs: Mapping[str, object]) -> np.ndarray:
    """The :data:`PREDICTOR_VECTOR` before the first sample: no prediction, 0 V in flight,
    the nominal load force (Table 1)."""
    model = pack_plant(model_values(law_inputs))
    head = np.zeros(_MODEL)
    head[_ON] = float(int(law_inputs["delay_compensation"]))
    head[_GAIN] = float(law_inputs["delay_compensation_gain"])
    out = np.concatenate((head, model))
    out[_F] = out[_I_F]
    return out


def repack(vector: np.ndarray, law_inputs: Mapping[str, object]) -> np.ndarray:
    """New nominal values and gain (a live change); the running state is kept."""
    out = pack(law_inputs)
    out[_VP:_F + 1] = vector[_VP:_F + 1]
    out[_I_F] = out[_F]
    return out


@njit(cache=True, error_model="numpy")
def predict(pv, t, y, v, p1, p2):
    """``(y, v, P1, P2)`` predicted for ``t + T`` from the measured state at ``t`` and the
    command in flight; first the load estimate takes the last prediction's velocity error.
    The running state in ``pv`` is advanced in place."""
    if pv[_HAS] != 0.0:
        pv[_F] += pv[_GAIN] * pv[_I_M] * (v - pv[_VP]) / pv[_I_T]
    pv[_I_F] = pv[_F]
    code, _tf, y1, v1, q1, q2 = plant_step(pv[_MODEL:], y, v, p1, p2, pv[_U], t)
    pv[_VP], pv[_HAS] = v1, 1.0
    return y1, v1, q1, q2


@njit(cache=True, error_model="numpy", inline="always")
def sent(pv, u):
    """The command just computed: in flight over the next sample."""
    pv[_U] = u


class Predictor:
    """The node-side holder of the packed predictor (one :func:`predict` call per sample)."""

    def __init__(self, law_inputs: Mapping[str, object]) -> None:
        self.vector = pack(law_inputs)
        self.enabled = bool(self.vector[_ON])
        self._predict = compiled(predict)

    def update(self, law_inputs: Mapping[str, object]) -> None:
        """A live change (gain, nominal model); ``delay_compensation`` itself is read-only."""
        self.vector = repack(self.vector, law_inputs)

    def predict(self, t: float, y: float, v: float, p1: float, p2: float):
        return self._predict(self.vector, t, y, v, p1, p2)

    def sent(self, u: float) -> None:
        self.vector[_U] = u
