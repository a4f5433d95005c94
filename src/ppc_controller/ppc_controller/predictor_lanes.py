"""The delay compensation across lanes: :func:`ppc_controller.predictor.predict` for
:data:`axis_common.physics_lanes.LANES` runs at once.

Main entries: :func:`predictor_block` (the blocks of a lane set), :func:`load_model` (one
run's nominal model into its lane), :func:`predict_lanes` (one sample of every compensating
lane). Each lane's estimates are updated by the scalar :func:`~ppc_controller.predictor.learned`
on its own packed vector, the model's step is :func:`axis_common.physics_lanes.plant_lanes`
across the lanes (which equals ``plant_step`` bit for bit), and
:func:`~ppc_controller.predictor.predicted` stores what it gave: the scalar prediction's
operations in its order, so a lane's predicted state and running state are its single run's.
One sample predicted only (``delay_compensation = 1``, ``measurement_delay = 0``); the batch
engine runs the others one at a time. docs/ARCHITECTURE.md, "Lanes". No rclpy.
"""
from __future__ import annotations

import numpy as np

from axis_common.jit import njit
from axis_common.physics import PLANT_VECTOR
from axis_common.physics_lanes import LANES, PARKED, STATE_ROWS, plant_lanes
from .predictor import PREDICTOR_VECTOR, learned, predicted

__all__ = ["predictor_block", "load_model", "predict_lanes", "lane_prediction"]

_NP = len(PLANT_VECTOR)
_ON = PREDICTOR_VECTOR.index("delay_compensation")
_LEAD = PREDICTOR_VECTOR.index("lead")
_RATE = PREDICTOR_VECTOR.index("delay_compensation_adaptation")
_MODEL = PREDICTOR_VECTOR.index("model." + PLANT_VECTOR[0])
# the model's entries learned() rewrites every sample (the rest stays as loaded)
_F = PLANT_VECTOR.index("load_force.offset")
_KQ = PLANT_VECTOR.index("flow_gain")


@njit(cache=True, error_model="numpy", inline="always")
def lane_prediction(pred):
    """Whether a run's packed predictor ``pred`` can go in lanes: off, or one sample
    predicted (the delay compensation of one sample, the measurement as it is)."""
    return pred[_ON] == 0.0 or (pred[_ON] == 1.0 and pred[_LEAD] == 1.0)


@njit(cache=True, error_model="numpy")
def predictor_block():
    """``(PM, XM, XU, UM, ZM, CM, CU, TM)``: the lanes' model parameters, the state blocks of
    the forced and the unforced prediction, the commands (in flight; zero), the lanes'
    codes (forced, unforced) and fault instants of the model's steps."""
    return (np.zeros(_NP * LANES), np.zeros(STATE_ROWS * LANES),
            np.zeros(STATE_ROWS * LANES), np.zeros(LANES), np.zeros(LANES),
            np.full(LANES, PARKED), np.full(LANES, PARKED), np.zeros(LANES))


@njit(cache=True, error_model="numpy")
def load_model(PM, lane, pred):
    """Lane ``lane`` of the model block gets the nominal model of the packed predictor."""
    for i in range(_NP):
        PM[i * LANES + lane] = pred[_MODEL + i]


@njit(cache=True, error_model="numpy")
def predict_lanes(PRED, slots, ON, TK, X, APPLIED, blocks):
    """Every lane with ``ON`` (run ``slots[l]``, its packed predictor ``PRED[slots[l]]``
    advanced in place) at ``TK`` from the state rows of ``X`` (y, v, P1, P2) and
    ``command_applied`` ``APPLIED``. ``blocks``: the :func:`predictor_block` of the lanes;
    its state block ``XM`` (``blocks[1]``) then holds the state the law gets: the predicted
    one in the lanes with ``ON``, the rows of ``X`` in the others."""
    PM, XM, XU, UM, ZM, CM, CU, TM = blocks
    L = LANES
    learning = False
    for l in range(L):
        CM[l], CU[l] = PARKED, PARKED
        for q in range(4):
            XM[q * L + l] = X[q * L + l]
        if ON[l]:
            pv = PRED[slots[l]]
            UM[l] = learned(pv, TK[l], X[l], X[L + l], X[2 * L + l], X[3 * L + l], APPLIED[l])
            PM[_F * L + l], PM[_KQ * L + l] = pv[_MODEL + _F], pv[_MODEL + _KQ]
            CM[l] = 0.0
            if pv[_RATE] != 0.0:
                CU[l] = 0.0
                learning = True
    plant_lanes(PM, XM, UM, TK, CM, TM)
    if learning:  # the unforced step of the lanes that learn the flow scale
        for q in range(4 * L):
            XU[q] = X[q]
        plant_lanes(PM, XU, ZM, TK, CU, TM)
    for l in range(L):
        if ON[l]:
            pv = PRED[slots[l]]
            predicted(pv, X[2 * L + l], X[3 * L + l], XM[L + l], XM[2 * L + l],
                      XM[3 * L + l], pv[_RATE] != 0.0, XU[2 * L + l], XU[3 * L + l])
