"""The controller node's parameters: the selected law's group plus the node's own.

:func:`node_group` ``(controller_type)`` is what the node declares (``registry.core_group``,
then :data:`NODE_SPECS`, transport); :data:`CONTROLLER_NODE` is the union over every law of
``registry.LAWS`` plus :data:`NODE_SPECS`, what a parameter file (``config/*.yaml``) and the
docs carry (a law uses its own, the others are accepted and not used); :data:`CONTROLLER_CORE`
is that union without the transport. Each law declares its parameters in its ``LawTable``
(``ppc_controller.law``); :data:`DEFAULT_TUNED` is AAPPC's tuned preset
(docs/records/tuning/adopted.json). docs/CONTROLLER.md, "The interface".
"""
from __future__ import annotations

from functools import lru_cache

from axis_common.common_params import AUTOSTART, RUN_ID, WAIT_FOR_SUBSCRIBER
from axis_common.health import MARGIN_WARN
from axis_common.paramspec import ParamGroup, ParamSpec
from .aappc import DEFAULT_TUNED
from .law import LAW_INPUTS
from .predictor import within_two_samples
from .registry import CONTROLLER_TYPE, LAWS, core_group
from .valve_compensation import VALVE_COMPENSATION_SPECS, predicted_with
from .velocity import VELOCITY_SPECS

__all__ = ["NODE_SPECS", "node_group", "CONTROLLER_CORE", "CONTROLLER_NODE", "DEFAULT_TUNED"]

NODE_NAME = "ppc_controller"

NODE_SPECS = (
    ParamSpec("diagnostics_batch", 50, "1",
              "Samples per /axis/controller_diagnostics message (rows of the array)",
              min=1, max=10000, read_only=True),
    ParamSpec("input_timeout", 30.0, "s",
              "How long the controller waits for a state or reference sample before reporting "
              "a missing peer", min=0.0, min_exclusive=True, max=3600.0, read_only=True),
    MARGIN_WARN,
    WAIT_FOR_SUBSCRIBER,
    RUN_ID,
    AUTOSTART,
    ParamSpec("switch.max_step", 0.05, "V",
              "Bumpless activation: when the controller is activated during a run (a law "
              "switch), its first command is at most this far from the last command on the "
              "axis; the offset between that command and the law's shrinks linearly to 0 by "
              "at most this much per sample (the step between two commands is the law's own "
              "plus at most this)", min=0.0, min_exclusive=True, max=20.0),
    ParamSpec("switch.valve_hold", 0.02, "s",
              "Bumpless activation: the last command on the axis counts as the valve's if it "
              "is at most this old (sample time); older, the plant has centred the valve and "
              "the command starts from 0 V. Set it to the plant's safe_command_timeout",
              min=0.0, max=3600.0),
)


@lru_cache(maxsize=None)
def node_group(controller_type: str) -> ParamGroup:
    """Every parameter the controller node declares when running ``controller_type``."""
    core = core_group(controller_type)
    return ParamGroup(NODE_NAME, core.specs + NODE_SPECS, rules=core.rules, title=core.title)


def _union() -> ParamGroup:
    specs: dict[str, ParamSpec] = {s.name: s for s in LAW_INPUTS + VELOCITY_SPECS
                                   + VALVE_COMPENSATION_SPECS + (CONTROLLER_TYPE,)}
    rules: list = []
    seen: set[int] = set()
    for name, cls in LAWS.items():
        if id(cls.PARAMS) in seen:
            continue
        seen.add(id(cls.PARAMS))
        rules += cls.PARAMS.rules
        for spec in cls.PARAMS.specs:
            if specs.setdefault(spec.name, spec) is not spec:
                raise TypeError(f"law '{name}' declares parameter '{spec.name}' that another "
                                "law declares differently")
    return ParamGroup(NODE_NAME, tuple(specs.values()),
                      rules=tuple(rules) + (predicted_with, within_two_samples),
                      title="Controller (every law: " + ", ".join(LAWS) + ")")


#: Every law's parameters (LAW_INPUTS, controller_type, each law's PARAMS once).
CONTROLLER_CORE = _union()

#: The union of every law's node group: what config/*.yaml and docs/PARAMETERS.md hold.
CONTROLLER_NODE = ParamGroup(NODE_NAME, CONTROLLER_CORE.specs + NODE_SPECS,
                             rules=CONTROLLER_CORE.rules, title=CONTROLLER_CORE.title)
