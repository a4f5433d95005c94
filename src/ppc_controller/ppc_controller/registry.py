"""The control laws by ``controller_type``, and what derives from that choice.

Adding a law = its module (a class implementing :class:`ppc_controller.law.ControlLaw`; a
compiled one declares its parameters, gains and packed vector in one
:class:`ppc_controller.law.LawTable`), one line in :data:`LAWS` and
``scripts/dev/gen_config.py`` (the YAML files, docs/PARAMETERS.md, the compiled loop's law
dispatch). Everything else follows from here: the ``controller_type`` choices, the node's
parameters (:func:`core_group`), the diagnostics layout (:func:`diagnostics_contract`), the
``--controller`` choices of the scripts. No rclpy.
"""
from __future__ import annotations

import dataclasses
from functools import lru_cache
from typing import Mapping

from axis_common import contract
from axis_common.paramspec import ParamError, ParamGroup, ParamSpec
from .aappc import AAC, AAPPC
from .backstepping import Backstepping
from .law import LAW_INPUTS, ControlLaw, check_law_class
from .predictor import within_two_samples
from .valve_compensation import VALVE_COMPENSATION_SPECS, predicted_with
from .velocity import VELOCITY_SPECS
from .pid import PID

__all__ = ["LAWS", "CONTROLLER_TYPE", "law_class", "make_law", "core_group",
           "diagnostics_contract", "law_param_groups"]

#: controller_type -> law class
LAWS: dict[str, type] = {
    "aappc": AAPPC,
    "aac": AAC,
    "pid": PID,
    "backstepping": Backstepping,
}
for _cls in LAWS.values():  # a law added here that breaks the interface fails at import
    check_law_class(_cls)

CONTROLLER_TYPE = ParamSpec(
    "controller_type", "aappc", "",
    "Control law: " + "; ".join(f"{name} = {cls.SUMMARY}" for name, cls in LAWS.items()),
    choices=tuple(LAWS), read_only=True)


def law_class(controller_type: str) -> type:
    """The class of ``controller_type``; :class:`ParamError` naming the choices otherwise."""
    try:
        return LAWS[controller_type]
    except (KeyError, TypeError):
        raise ParamError(f"unknown controller_type '{controller_type}' (choose "
                         f"{', '.join(LAWS)})") from None


@lru_cache(maxsize=None)
def core_group(controller_type: str) -> ParamGroup:
    """``LAW_INPUTS`` + the velocity source (``ppc_controller.velocity``, the controller's
    front end, not the law's) + the valve-lag term (``ppc_controller.valve_compensation``,
    its back end) + ``controller_type`` + the law's ``PARAMS``: what the
    controller validates and its node declares (besides its transport parameters). Its ``controller_type``
    declaration defaults to this law, so ``core_group(name).preset()`` is that law's preset."""
    cls = law_class(controller_type)
    chosen = dataclasses.replace(CONTROLLER_TYPE, default=controller_type)
    return ParamGroup(cls.PARAMS.node_name,
                      LAW_INPUTS + VELOCITY_SPECS + VALVE_COMPENSATION_SPECS + (chosen,)
                      + tuple(cls.PARAMS.specs),
                      rules=tuple(cls.PARAMS.rules) + (predicted_with, within_two_samples),
                      title=f"Controller `{controller_type}`: {cls.SUMMARY}")


def make_law(values: Mapping[str, object]) -> ControlLaw:
    """The law ``values['controller_type']`` configured with ``values`` (a superset is fine:
    the entries of its :func:`core_group` are taken). Raises :class:`ParamError`."""
    controller_type = values.get("controller_type", CONTROLLER_TYPE.default)
    cls = law_class(controller_type)
    return cls(core_group(controller_type).select(values))


def diagnostics_contract(controller_type: str) -> contract.ArrayContract:
    """Layout of ``controller_diagnostics`` for this law (``k, t``, its ``DIAGNOSTICS``, then
    ``fault, compute_time, param_revision``)."""
    return contract.diagnostics_contract(law_class(controller_type).DIAGNOSTICS)


def law_param_groups() -> dict[str, tuple[ParamGroup, tuple[str, ...]]]:
    """Each distinct ``PARAMS`` group, keyed by its title, with the laws that use it (AAPPC
    and AAC share one)."""
    out: dict[str, tuple[ParamGroup, tuple[str, ...]]] = {}
    for name, cls in LAWS.items():
        group, users = out.get(cls.PARAMS.title, (cls.PARAMS, ()))
        if group is not cls.PARAMS:
            raise TypeError(f"two laws' PARAMS groups are both titled '{group.title}'")
        out[cls.PARAMS.title] = (group, users + (name,))
    return out
