"""Declaration of every reference-generator parameter (docs/PARAMETERS.md).

The paper calls its commands only "step-like" (Case 1) and "sine-like" (Case 2); the formulas
are this project's choice (docs/ARCHITECTURE.md, "The reference formulas").
"""
from __future__ import annotations

from typing import Mapping

from axis_common.paramspec import ParamGroup, ParamSpec
from axis_common.common_params import SAMPLE_TIME, RUN_ID, WAIT_FOR_SUBSCRIBER

STROKE = 0.04  # |r| must stay well inside V0/A = 44 mm

REFERENCE_SPECS = (
    SAMPLE_TIME,
    ParamSpec("scenario", "step", "", "Reference command shape",
              choices=("step", "sine", "constant", "multisine")),
    # step-like (Case 1)
    ParamSpec("step.low", 0.0, "m", "Step-like command: lower level", min=-STROKE, max=STROKE),
    ParamSpec("step.high", 0.02, "m", "Step-like command: upper level", min=-STROKE, max=STROKE),
    ParamSpec("step.period", 8.0, "s", "Step-like command: period of one low-high-low cycle",
              min=0.0, min_exclusive=True, max=1e4),
    ParamSpec("step.ramp_time", 1.0, "s",
              "Step-like command: duration of each smooth (quintic, C2) transition",
              min=0.0, min_exclusive=True, max=1e4),
    # sine-like (Case 2)
    ParamSpec("sine.amplitude", 0.01, "m", "Sine-like command: amplitude", min=0.0, max=STROKE),
    ParamSpec("sine.frequency", 0.5, "Hz", "Sine-like command: frequency", min=0.0, max=100.0),
    ParamSpec("sine.offset", 0.0, "m", "Sine-like command: centre position", min=-STROKE, max=STROKE),
    ParamSpec("sine.start_time", 1.0, "s",
              "Sine-like command: duration of the smooth (C2) amplitude fade-in from rest",
              min=0.0, min_exclusive=True, max=1e4),
    # constant
    ParamSpec("constant.value", 0.0, "m", "Constant command", min=-STROKE, max=STROKE),
    # multi-sine: sum of three sines, same fade-in as the sine-like command
    ParamSpec("multisine.amplitude_1", 0.005, "m", "Multi-sine: amplitude of component 1", min=0.0, max=STROKE),
    ParamSpec("multisine.frequency_1", 0.2, "Hz", "Multi-sine: frequency of component 1", min=0.0, max=100.0),
    ParamSpec("multisine.amplitude_2", 0.003, "m", "Multi-sine: amplitude of component 2", min=0.0, max=STROKE),
    ParamSpec("multisine.frequency_2", 0.7, "Hz", "Multi-sine: frequency of component 2", min=0.0, max=100.0),
    ParamSpec("multisine.amplitude_3", 0.001, "m", "Multi-sine: amplitude of component 3", min=0.0, max=STROKE),
    ParamSpec("multisine.frequency_3", 2.3, "Hz", "Multi-sine: frequency of component 3", min=0.0, max=100.0),
)


def _inside_stroke(values) -> str | None:
    peak = values["multisine.amplitude_1"] + values["multisine.amplitude_2"] + values["multisine.amplitude_3"]
    if peak > STROKE:
        return f"inconsistent parameters: multi-sine amplitudes sum to {peak} m, beyond the {STROKE} m stroke"
    if abs(values["sine.offset"]) + values["sine.amplitude"] > STROKE:
        return "inconsistent parameters: |sine.offset| + sine.amplitude exceeds the stroke"
    return None


def ramp_fits_period(values: Mapping[str, object]) -> str | None:
    """Rule ``step.ramp_time <= step.period / 2`` in :class:`ParamGroup` rule form.

    Returns an error message naming both parameters, or ``None``.
    """
    ramp, period = values["step.ramp_time"], values["step.period"]
    if ramp > 0.5 * period:  # type: ignore[operator]
        return (f"inconsistent parameters: 'step.ramp_time' = {ramp!r} s must be at most half of "
                f"'step.period' = {period!r} s (one rise and one fall per period)")
    return None


REFERENCE = ParamGroup("reference_gen", REFERENCE_SPECS, rules=(_inside_stroke, ramp_fits_period),
                       title="Reference generator")

NODE_SPECS = (
    ParamSpec("lead_samples", 200, "1",
              "Publish the reference this many samples ahead of the plant's progress (keeps the "
              "reference off the critical path; at least the plant's clock_divider). A reference "
              "parameter change shows after this lead (200 = 0.1 s at 2 kHz)",
              min=1, max=100000, read_only=True),
    ParamSpec("reference_batch", 50, "1",
              "Samples (rows) per /axis/reference message", min=1, max=10000, read_only=True),
    ParamSpec("follow", "clock", "",
              "How the node follows the plant's progress: clock = /clock (published every "
              "clock_divider samples; lead_samples must be >= clock_divider), state = "
              "/axis/state (one more reader on the lockstep topic, read every 5 ms)",
              choices=("clock", "state"), read_only=True),
    WAIT_FOR_SUBSCRIBER,
    RUN_ID,
)

REFERENCE_NODE = ParamGroup("reference_gen", REFERENCE.specs + NODE_SPECS, rules=REFERENCE.rules,
                            title="Reference generator node")
