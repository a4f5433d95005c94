"""Compensation of the one-sample computational delay by prediction with the nominal model.

Main entries: :func:`pack`, :func:`predict` (compiled: the state of k + 1 from the state of k and
the command in flight, with :func:`axis_common.physics.plant_step` on the nominal model, a load
force and a flow gain scale learned on line), :class:`Predictor` (the node's holder).
``delay_compensation = 0`` (the default) is the uncompensated law, bit for bit. Why and how:
docs/CONTROLLER.md, "The controller's front end" and "The realtime timing". No rclpy.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from axis_common.common_params import PHYSICAL
from axis_common.jit import compiled, njit
from axis_common.paramspec import ParamSpec
from axis_common.physics import PLANT_VECTOR, derivatives, pack as pack_plant, plant_step
from axis_common.physics_params import AXIS_MODEL

__all__ = ["DELAY_COMPENSATION", "MEASUREMENT_DELAY", "DELAY_COMPENSATION_GAIN",
           "DELAY_COMPENSATION_ADAPTATION", "DELAY_COMPENSATION_START", "FLOW_SCALE_RANGE",
           "MAX_PREDICTED", "PREDICTOR_VECTOR", "model_values", "within_two_samples", "pack",
           "repack", "predict", "learned", "predicted", "sent", "Predictor"]

DELAY_COMPENSATION = ParamSpec(
    "delay_compensation", 0, "1",
    "Samples of delay between the command and its action the controller compensates (0, 1 "
    "or 2: the plant's command_delay plus the valve-lag term's sample): with d > 0 it "
    "predicts the state of sample k + d with its nominal model and the commands in flight, "
    "and computes the command for t_{k+d} (launch.sh sets it and hydraulic_plant/"
    "command_delay to 1 in realtime; 2 with the valve-lag term)", min=0, max=2,
    read_only=True)
MEASUREMENT_DELAY = ParamSpec(
    "measurement_delay", 0, "1",
    "Samples by which the measured state is late (the sensors' data: hydraulic_plant/"
    "sensor.delay): the controller predicts that many samples more, from the measured state "
    "to the present one, with the commands that acted meanwhile (0 or 1)", min=0, max=1,
    read_only=True)
DELAY_COMPENSATION_GAIN = ParamSpec(
    "delay_compensation_gain", 0.2, "1",
    "Predictor: fraction of the one-sample velocity prediction error turned into the load "
    "force estimate per sample (1 = dead-beat, smaller = smoother with noisy sensors)",
    min=0.0, min_exclusive=True, max=1.0)
DELAY_COMPENSATION_ADAPTATION = ParamSpec(
    "delay_compensation_adaptation", 0.001, "1",
    "Predictor: forgetting rate (1 - lambda) per informative sample of the least-squares "
    "estimate of the valve flow gain scale (the pressure change a command makes in the "
    "plant, beta_e k_q sqrt(dP), over the model's; 0 = predict with the nominal k_q)",
    min=0.0, max=1.0)

DELAY_COMPENSATION_START = ParamSpec(
    "delay_compensation_start", "at_rest", "",
    "Predictor: the load force estimate at the first state of a run: at_rest = the force that "
    "holds the measured state without acceleration (Eq. 1 with v' = 0; a run starts from rest "
    "against whatever load the axis carries), nominal = the model's load force (Table 1's f)",
    choices=("at_rest", "nominal"), read_only=True)

#: the most samples :func:`predict` looks ahead of the measurement
MAX_PREDICTED = 2


def within_two_samples(values: Mapping[str, object]) -> str | None:
    """Rule (ParamGroup form): at most :data:`MAX_PREDICTED` samples predicted in all."""
    span = (int(values["delay_compensation"])  # type: ignore[arg-type]
            + int(values["measurement_delay"]))  # type: ignore[arg-type]
    if span > MAX_PREDICTED:
        return (f"inconsistent parameters: 'delay_compensation' + 'measurement_delay' = {span}"
                f": the prediction covers at most {MAX_PREDICTED} samples (more are not "
                "implemented)")
    return None


#: the range the flow gain scale estimate is kept in (projection) [1]
FLOW_SCALE_RANGE = (0.5, 2.0)

#: the packed predictor (one float64 vector, so the compiled loop carries one array per run):
#: switches and gains, running state, then the plant vector of the model. The running state:
#: the velocity predicted for this sample, whether that prediction exists, the command in
#: flight [V], the load force estimate [N], the flow gain scale estimate [1] with its
#: least-squares sums [Pa^2], the pressures measured at the last sample, predicted for this
#: one, and predicted for this one with no command [Pa] (whether that exists), then the last
#: forced and measured changes the next sample is differenced against [Pa], the command
#: before the last, the samples the law looks ahead, and whether the step into the last
#: measurement applied its command (``command_applied`` of the last state row).
PREDICTOR_VECTOR = ("delay_compensation", "delay_compensation_gain",
                    "delay_compensation_adaptation", "flow_gain_nominal", "v_predicted",
                    "has_prediction", "u_in_flight", "load_force", "flow_scale",
                    "flow_scale_information", "flow_scale_residual", "p1_last", "p2_last",
                    "p1_predicted", "p2_predicted", "p1_unforced", "p2_unforced",
                    "has_unforced", "has_difference", "f1_last", "f2_last", "m1_last",
                    "m2_last", "u_before", "lead", "applied_before", "start_at_rest") \
    + tuple(f"model.{name}" for name in PLANT_VECTOR)
(_ON, _GAIN, _RATE, _KQ0, _VP, _HAS, _U, _F, _S, _SR, _SC, _P1L, _P2L, _P1P, _P2P, _P10,
 _P20, _HAS0, _HASD, _F1L, _F2L, _M1L, _M2L, _U2, _LEAD, _OKP, _REST) = range(27)
_MODEL = 27
_RUNNING = slice(_VP, _U2 + 1)  # what a live change keeps
_S_MIN, _S_MAX = FLOW_SCALE_RANGE
_I_F = _MODEL + PLANT_VECTOR.index("load_force.offset")
_I_M = _MODEL + PLANT_VECTOR.index("load_mass")
_I_T = _MODEL + PLANT_VECTOR.index("sample_time")
_I_KQ = _MODEL + PLANT_VECTOR.index("flow_gain")
_I_PS = _MODEL + PLANT_VECTOR.index("supply_pressure")
#: the pressure change a command makes in one sample [in units of P_s] below which a sample
#: is not informative: it neither teaches the scale nor makes it forget (a hold at zero
#: command); also the weight of the initial scale 1
_QUIET = 0.01


def model_values(law_inputs: Mapping[str, object]) -> dict:
    """The plant values of the controller's model: the plant's defaults (Table 1, Section 4
    offsets, no sine parts) with the law's nominal physical values and sample time."""
    values = AXIS_MODEL.preset("default")
    for name in [n for n in values if n.endswith(".amplitude")]:
        values[name] = 0.0
    for spec in PHYSICAL:
        values[spec.name] = law_inputs[spec.name]
    values["sample_time"] = law_inputs["sample_time"]
    return values


def pack(law_inputs: Mapping[str, object]) -> np.ndarray:
    """The :data:`PREDICTOR_VECTOR` before the first sample: no prediction, 0 V in flight,
    the nominal load force (Table 1) and flow gain (scale 1)."""
    model = pack_plant(model_values(law_inputs))
    head = np.zeros(_MODEL)
    head[_LEAD] = float(int(law_inputs["delay_compensation"]))
    head[_ON] = head[_LEAD] + float(int(law_inputs["measurement_delay"]))  # samples predicted
    head[_GAIN] = float(law_inputs["delay_compensation_gain"])
    head[_RATE] = float(law_inputs["delay_compensation_adaptation"])
    head[_REST] = float(law_inputs["delay_compensation_start"] == "at_rest")
    out = np.concatenate((head, model))
    out[_KQ0] = out[_I_KQ]
    out[_F] = out[_I_F]
    out[_S] = 1.0
    out[_OKP] = 1.0
    out[_SR] = (_QUIET * out[_I_PS]) ** 2  # the initial scale 1 weighs one quiet sample
    return out


def repack(vector: np.ndarray, law_inputs: Mapping[str, object]) -> np.ndarray:
    """New nominal values and gains (a live change); the running state is kept."""
    return rerun(pack(law_inputs), vector)


def rerun(out: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``out`` (a new :func:`pack`) with the running state of ``vector``."""
    out[_RUNNING] = vector[_RUNNING]
    out[_OKP] = vector[_OKP]
    out[_I_F] = out[_F]
    out[_I_KQ] = out[_KQ0] * out[_S]
    return out


@njit(cache=True, error_model="numpy")
def predict(pv, t, y, v, p1, p2, applied):
    """``(y, v, P1, P2)`` predicted ``measurement_delay + delay_compensation`` samples on from
    the measured state at ``t`` and the commands in flight (with 2, the one before the last,
    then the last: a late sensor and one sample of delay, or two samples of delay);
    first the load estimate takes the last prediction's velocity error and the flow gain
    scale the last sample's pressure change (both of the first sample predicted: the next
    measurement), but only if the step into the measurement applied the command the
    prediction assumed: ``applied`` is the state row's ``command_applied`` (0: the valve held
    another command, a late one or the safe one; 1 or nan: as sent), taken a sample later with
    ``measurement_delay = 1``. The running state in ``pv`` is advanced in place. In three
    parts the lanes of the batch engine call too (:mod:`ppc_controller.predictor_lanes`):
    :func:`learned`, the model's step, :func:`predicted`."""
    first = learned(pv, t, y, v, p1, p2, applied)
    code, _tf, y1, v1, q1, q2 = plant_step(pv[_MODEL:], y, v, p1, p2, first, t)
    learning = pv[_RATE] != 0.0
    q10 = q20 = 0.0
    if learning:  # the unforced prediction the next sample's learning needs
        code, _tf, _y, _v, q10, q20 = plant_step(pv[_MODEL:], y, v, p1, p2, 0.0, t)
    predicted(pv, p1, p2, v1, q1, q2, learning, q10, q20)
    if pv[_ON] == 2.0:
        code, _tf, y1, v1, q1, q2 = plant_step(pv[_MODEL:], y1, v1, q1, q2, pv[_U],
                                               t + pv[_I_T])
    return y1, v1, q1, q2


@njit(cache=True, error_model="numpy")
def learned(pv, t, y, v, p1, p2, applied):
    """:func:`predict` before the model's first step: the estimates updated from the
    measurement (the arguments of :func:`predict`) and written into the model; returns the
    command that step holds."""
    if pv[_ON] != pv[_LEAD]:  # a late sensor: its measurement is of the step before
        applied, pv[_OKP] = pv[_OKP], applied
    if pv[_HAS] == 0.0 and pv[_REST] != 0.0:  # the run's first state: held at rest
        _start_at_rest(pv, t, y, v, p1, p2)
    if pv[_HAS] != 0.0 and applied == 0.0:  # the model's step was not the plant's
        pv[_HASD] = 0.0  # no learning from it; the differences start afresh
    elif pv[_HAS] != 0.0:
        pv[_F] += pv[_GAIN] * pv[_I_M] * (v - pv[_VP]) / pv[_I_T]
        if pv[_RATE] != 0.0 and pv[_HAS0] != 0.0:
            _learn_scale(pv, p1, p2)
        else:  # learning off (or just switched on live): start the differences afresh
            pv[_HASD] = 0.0
    pv[_I_F] = pv[_F]
    pv[_I_KQ] = pv[_KQ0] * pv[_S]
    return pv[_U2] if pv[_ON] == 2.0 else pv[_U]


@njit(cache=True, error_model="numpy")
def predicted(pv, p1, p2, v1, q1, q2, learning, q10, q20):
    """:func:`predict` after the model's first step from the measured pressures ``p1``, ``p2``
    to ``v1``, ``q1``, ``q2``; with ``learning`` (``delay_compensation_adaptation`` not 0)
    ``q10``, ``q20`` are the pressures of the same step with no command."""
    pv[_VP], pv[_HAS] = v1, 1.0
    pv[_P1L], pv[_P2L], pv[_P1P], pv[_P2P] = p1, p2, q1, q2
    if learning:
        pv[_P10], pv[_P20] = q10, q20
        pv[_HAS0] = 1.0
    else:
        pv[_HAS0] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _start_at_rest(pv, t, y, v, p1, p2):
    """The load force estimate that gives the measured state no acceleration (Eq. 1 is
    linear in the load: one correction of the nominal estimate, by ``m`` times the
    acceleration the model gives the state)."""
    pv[_I_F] = pv[_F]
    _dy, dv, _dp1, _dp2 = derivatives(pv[_MODEL:], t, y, v, p1, p2, 0.0)
    pv[_F] -= pv[_I_M] * dv


@njit(cache=True, error_model="numpy", inline="always")
def _learn_scale(pv, p1, p2):
    """The flow gain scale by least squares on sample-to-sample differences: ``f``, the part
    of the last sample's pressure change the command made in the model (prediction minus
    the unforced prediction, at scale 1), against ``m``, the measured change beyond the
    model's unforced one; differenced, so what the model gets wrong slowly (the leakage a
    hold works against, the piston flow) drops out. The sums forget in proportion to each
    sample's information (``df^2`` against the quiet level), so a hold keeps the estimate."""
    f1, f2 = (pv[_P1P] - pv[_P10]) / pv[_S], (pv[_P2P] - pv[_P20]) / pv[_S]
    m1, m2 = p1 - pv[_P10], p2 - pv[_P20]
    df1, df2, dm1, dm2 = f1 - pv[_F1L], f2 - pv[_F2L], m1 - pv[_M1L], m2 - pv[_M2L]
    pv[_F1L], pv[_F2L], pv[_M1L], pv[_M2L] = f1, f2, m1, m2
    if pv[_HASD] == 0.0:  # the first pair: nothing to difference against yet
        pv[_HASD] = 1.0
        return
    ff = df1 * df1 + df2 * df2
    quiet = (_QUIET * pv[_I_PS]) ** 2
    forget = 1.0 - pv[_RATE] * ff / (ff + quiet)
    pv[_SR] = forget * pv[_SR] + ff
    # the sum of the residuals (dm - df) df: zero to the bit for an exact model
    pv[_SC] = forget * pv[_SC] + (dm1 - df1) * df1 + (dm2 - df2) * df2
    pv[_S] = min(max(1.0 + pv[_SC] / pv[_SR], _S_MIN), _S_MAX)


@njit(cache=True, error_model="numpy", inline="always")
def sent(pv, u):
    """The command just computed: in flight over the next sample (the one before it, over
    the sample after the next, is kept for ``delay_compensation = 2``)."""
    pv[_U2] = pv[_U]
    pv[_U] = u


class Predictor:
    """The node-side holder of the packed predictor (one :func:`predict` call per sample)."""

    def __init__(self, law_inputs: Mapping[str, object]) -> None:
        self.vector = pack(law_inputs)
        self.enabled = bool(self.vector[_ON])
        #: samples the law looks ahead of the measurement's sample (0, 1 or 2)
        self.lead = int(self.vector[_LEAD]) if self.enabled else 0
        self._predict = compiled(predict)

    def update(self, law_inputs: Mapping[str, object]) -> None:
        """A live change (gain, nominal model); ``delay_compensation`` itself is read-only."""
        self.adopt(pack(law_inputs))

    def adopt(self, packed: np.ndarray) -> None:
        """:meth:`update` with the new values packed already (:func:`pack`, e.g. on another
        thread): the running state is carried over into ``packed``."""
        self.vector = rerun(packed, self.vector)

    def warm_up(self) -> None:
        """Load (or compile) the prediction now, not at the first sample: one call on a copy
        of the vector, its result thrown away."""
        self._predict(self.vector.copy(), 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)

    def predict(self, t: float, y: float, v: float, p1: float, p2: float,
                applied: float = 1.0):
        return self._predict(self.vector, t, y, v, p1, p2, applied)

    def sent(self, u: float) -> None:
        self.vector[_U2] = self.vector[_U]
        self.vector[_U] = u

    def held(self) -> None:
        """No command sent this sample: the valve holds the one in flight a sample more."""
        self.vector[_U2] = self.vector[_U]

    def estimates(self) -> dict:
        """What the prediction has learned: the lumped load force [N] and the valve's flow
        scale [1]."""
        return {"load_force": float(self.vector[_F]), "flow_scale": float(self.vector[_S])}
