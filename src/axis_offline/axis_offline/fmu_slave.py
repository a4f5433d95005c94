"""The hydraulic plant as an FMI 2.0 co-simulation slave: the script ``scripts/export_fmu.sh``
puts in the FMU (:mod:`axis_offline.fmu_export`), beside the packages it imports.

Main entry: :class:`HydraulicAxis`. Inside the FMU this file is ``resources/fmu_slave.py``,
and it runs in the importing tool's Python: it imports only what the FMU carries
(``axis_common``, ``hydraulic_plant``, pythonfmu) and numpy, numba and PyYAML, never rclpy or
the rest of this project. Inputs ``u`` [V] and ``F_L`` [N], outputs ``y, v, P1, P2`` (true
and as measured), every
parameter of :data:`hydraulic_plant.parameters.PLANT_CORE` an FMU parameter: docs/FMU.md.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:  # the FMU's own packages before any copy installed elsewhere
    sys.path.insert(0, _HERE)

from pythonfmu import (Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability,  # noqa: E402
                       Integer, Real, String)
from pythonfmu.enums import Fmi2Status  # noqa: E402

import hydraulic_plant  # noqa: E402
from axis_common.paramspec import ParamError  # noqa: E402
from hydraulic_plant.model import HydraulicPlant, PlantFault  # noqa: E402
from hydraulic_plant.parameters import PLANT_CORE  # noqa: E402

#: the parameter values the FMU was exported with (its parameters' start values)
VALUES_FILE = "plant_values.json"
#: ``(name, description)`` of the inputs, held over each communication step
INPUTS = (("u", "valve command [V], held over the step (the plant's safety guard applies)"),
          ("F_L", "external load force [N], added to the load_force profile (Eq. (1)'s f)"))
#: ``(name, description)`` of the outputs at the end of the step: the true state, then the
#: state as the sensors report it (``sensor.*``; equal to the true state while they are off)
OUTPUTS = (("y", "piston position [m]"), ("v", "piston velocity [m/s]"),
           ("P1", "chamber 1 pressure [Pa]"), ("P2", "chamber 2 pressure [Pa]"),
           ("y_measured", "piston position as measured [m]"),
           ("v_measured", "piston velocity as measured [m/s]"),
           ("P1_measured", "chamber 1 pressure as measured [Pa]"),
           ("P2_measured", "chamber 2 pressure as measured [Pa]"))
_KINDS = ((bool, Boolean), (int, Integer), (float, Real), (str, String))


def variable_kind(default: object):
    """The pythonfmu variable class of a parameter with this default (bool before int)."""
    return next(kind for python_type, kind in _KINDS if isinstance(default, python_type))


class HydraulicAxis(Fmi2Slave):
    """The valve-controlled cylinder of :class:`hydraulic_plant.model.HydraulicPlant`, one
    communication step = whole samples of ``sample_time`` with the inputs held."""

    author = "hydraulic axis project"
    description = ("Valve-controlled hydraulic cylinder, Eqs. (1)-(4) with the real axis's "
                   "parts, RK4 at sample_time; inputs u, F_L; outputs y, v, P1, P2")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        folder = Path(self.resources) if self.resources else Path(_HERE)
        self.values = json.loads((folder / VALUES_FILE).read_text())
        self.plant: HydraulicPlant | None = None
        self.inputs = {name: 0.0 for name, _ in INPUTS}
        self.outputs = dict.fromkeys((name for name, _ in OUTPUTS), 0.0)
        for name, text in INPUTS:
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=text, start=0.0, getter=lambda n=name: self.inputs[n],
                setter=lambda value, n=name: self.inputs.__setitem__(n, float(value))),
                nested=False)
        for name, text in OUTPUTS:
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                description=text, getter=lambda n=name: self.outputs[n]), nested=False)
        for spec in PLANT_CORE.specs:
            unit = f" [{spec.unit}]" if spec.unit else ""
            self.register_variable(variable_kind(spec.default)(
                spec.name, causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed, description=spec.description + unit,
                start=self.values[spec.name], getter=lambda n=spec.name: self.values[n],
                setter=lambda value, n=spec.name: self._set_parameter(n, value)), nested=False)

    def _set_parameter(self, name: str, value: object) -> None:
        if self.plant is not None:
            raise ParamError(f"parameter '{name}' is fixed: set it before initialisation")
        self.values[name] = value

    def exit_initialization_mode(self) -> None:
        """Build the plant from the parameters (validated: a refusal names the parameter)."""
        if not hydraulic_plant.__file__.startswith(_HERE):
            self.log(f"hydraulic_plant imported from {hydraulic_plant.__file__}, not the FMU's "
                     f"copy (the importing process had imported it before)", Fmi2Status.warning)
        try:
            self.plant = HydraulicPlant(self.values)
        except ParamError as exc:
            self.log(f"parameters refused: {exc}", Fmi2Status.error)
            raise
        self.plant.warm_up()
        self._publish()

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Whole samples of ``sample_time`` with ``u`` and ``F_L`` held. A step that is not a
        whole number of samples, a time that is not the plant's or a plant fault (end stop,
        non-finite state) is logged with its reason and raised: the importer gets an error
        and the instance ends there, never an output that was not computed."""
        plant = self.plant
        T = plant.sample_time
        samples = round(step_size / T)
        if samples < 1 or abs(samples * T - step_size) > 1e-6 * T:
            return self._refuse(f"communication step {step_size!r} s is not a whole number of "
                                f"samples of sample_time {T!r} s")
        if abs(current_time - plant.t) > 1e-6 * T:
            return self._refuse(f"step from t = {current_time!r} s, but the plant is at "
                                f"t = {plant.t!r} s")
        try:
            plant.set_external_load(self.inputs["F_L"])
            u = self.inputs["u"]
            for _ in range(samples):
                plant.step(u)
        except (PlantFault, ParamError) as exc:
            return self._refuse(f"plant fault: {exc}")
        self._publish()
        return True

    def _refuse(self, reason: str) -> bool:
        self.log(reason, Fmi2Status.error)
        raise RuntimeError(reason)

    def _publish(self) -> None:
        values = (*self.plant.state, *self.plant.measured())
        for (name, _), value in zip(OUTPUTS, values):
            self.outputs[name] = float(value)
