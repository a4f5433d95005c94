"""Every law of ppc_controller.registry.LAWS satisfies the ControlLaw interface, and what
derives from the registry (parameters, diagnostics layout, YAML files, simulator, CLI) follows."""
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from axis_common.contract import DIAGNOSTICS_TAIL
from axis_common.paramspec import ParamError
from axis_runtime.config import load_params_file, resolve
from axis_offline.simulate_cli import build_parser
from axis_offline.simulation import csv_columns, simulate
from ppc_controller import law as law_module
from ppc_controller.law import (LAW_INPUTS, ControlLaw, check_law_class, law_group,
                                named_diagnostics)
from ppc_controller.parameters import CONTROLLER_NODE, NODE_SPECS, node_group
from ppc_controller.valve_compensation import VALVE_COMPENSATION_SPECS
from ppc_controller.velocity import VELOCITY_SPECS
from ppc_controller.registry import (CONTROLLER_TYPE, LAWS, core_group, diagnostics_contract,
                                     law_class, make_law)

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent
NAMES = tuple(LAWS)
_INPUTS = []


def _inputs():
    """(t, y, v, P1, P2, r, r', r'') of the first 0.1 s of the default AAPPC step run: states
    every law can be fed open loop (AAPPC stays inside its bounds on them)."""
    if not _INPUTS:
        run = simulate(resolve(controller="aappc", scenario="step"), 0.1)
        _INPUTS.extend(zip(*(run[c].tolist() for c in ("t", "y", "v", "P1", "P2", "r", "r_dot", "r_ddot"))))
    return _INPUTS


def _values(name, **changes):
    group = core_group(name)
    values = group.preset("default")
    values.update(changes)
    return group.validate(values)


def _run(law, samples=50, start=0):
    """Replay ``samples`` input rows from ``start``; returns the commands."""
    return [law.compute(*row) for row in _inputs()[start:start + samples]]


def test_controller_type_choices_are_the_registry():
    assert CONTROLLER_TYPE.choices == NAMES and CONTROLLER_TYPE.read_only
    assert CONTROLLER_TYPE.default == "aappc"
    assert set(NAMES) >= {"aappc", "aac", "pid"}
    action = next(a for a in build_parser()._actions if a.dest == "controller")
    assert tuple(action.choices) == NAMES
    with pytest.raises(ParamError, match="lqr"):
        law_class("lqr")


def _prefix(cls) -> str:
    """The dotted parameter prefix of a law family not in the paper (``pid.``), from its module."""
    return getattr(sys.modules[cls.__module__], "PREFIX", "")


@pytest.mark.parametrize("name", NAMES)
def test_law_declares_the_interface(name):
    cls = law_class(name)
    assert cls.controller_type == name
    law = make_law(_values(name))
    assert isinstance(law, ControlLaw)
    check_law_class(cls, type(law.gains), _prefix(cls))
    fields = [f for f, _ in cls.DIAGNOSTICS]
    assert cls.DIAGNOSTICS[:2] == (("u", "V"), ("u_unsaturated", "V")) and ("z1", "m") in cls.DIAGNOSTICS
    assert all(unit for _, unit in cls.DIAGNOSTICS)
    assert set(cls.BOUND_RATIOS) <= set(fields)
    assert isinstance(cls.ENFORCES_BOUNDS, bool)
    assert law.diagnostics == ()


class _Reads:
    """A gains value that records the attributes read through it."""

    def __init__(self, gains):
        self.gains, self.read = gains, set()

    def __getattr__(self, name):
        self.read.add(name)
        return getattr(self.gains, name)


def _another_value(core, values, name):
    """A valid value of parameter ``name`` other than ``values[name]``."""
    spec, now = core[name], values[name]
    if spec.choices:
        candidates = list(spec.choices)
    elif spec.python_type is int:
        candidates = [now + 1, now - 1]
    else:
        candidates = [now * 1.25, now * 0.8, now + 1.0, now - 1.0]
    for value in candidates:
        if value == now:
            continue
        try:
            core.validate({**values, name: value})
        except ParamError:
            continue
        return value
    pytest.fail(f"no other valid value of {name}")


@pytest.mark.parametrize("name", NAMES)
def test_parameters_gains_and_packed_vector_come_from_one_table(name):
    """A law's PARAMS, its gains fields and its kernel's vector layout are the rows of its one
    TABLE, in the table's order; a new value of any parameter lands at the vector entry that
    packs it as its value and at the entries derived from it, and nowhere else."""
    cls = law_class(name)
    table = cls.TABLE
    rows = [e.spec for e in table.entries if e.spec is not None]
    assert cls.PARAMS is table.params and list(cls.PARAMS.specs) == rows
    # one sample predicted, so that measurement_delay has another valid value alone (1)
    values = {**_values(name), "delay_compensation": 1}
    law = make_law(values)
    assert type(law.gains) is table.gains
    assert [f.name for f in dataclasses.fields(law.gains)] == (
        [s.name for s in LAW_INPUTS] + [table.attribute(s.name) for s in rows])
    assert table.keys == tuple(e.key for e in table.entries if e.key is not None)
    assert law.vector.shape == (len(table.keys),)
    reads = {}
    for entry in table.entries:
        if entry.key is not None:
            recorder = _Reads(law.gains)
            entry.value(recorder, cls)
            reads[entry.key] = recorder.read
    core = core_group(name)
    for spec in law_group(cls).specs:
        new = _another_value(core, values, spec.name)
        vector = make_law({**values, spec.name: new}).vector
        attribute = table.attribute(spec.name)
        changed = {table.keys[i] for i in np.flatnonzero(vector != law.vector)}
        assert changed == {key for key, read in reads.items() if attribute in read}, spec.name
        if attribute in table.keys:  # packed as its value
            assert vector[table.index(attribute)] == float(new), spec.name


def test_a_law_table_refuses_an_inconsistent_declaration():
    from axis_common.paramspec import ParamSpec
    from ppc_controller.law import LawTable, derived, law_input, packed, param

    gain = ParamSpec("test.k", 1.0, "1/s", "a gain", min=0.0, max=10.0)
    other = ParamSpec("test.c", 2.0, "1", "another", min=0.0, max=10.0)
    table = LawTable("TestGains", (param(other), packed(gain), law_input("sample_time"),
                                   derived("kT", lambda g, _: g.k * g.sample_time)),
                     module=__name__, title="test", prefix="test.")
    assert table.params.names() == ["test.c", "test.k"] and table.keys == ("k", "sample_time", "kT")
    assert table.index("kT") == 2 and table.index("k", "kT") == (0, 2)
    assert table.block("k", "sample_time") == 0
    with pytest.raises(TypeError, match="consecutive"):
        table.block("k", "kT")
    with pytest.raises(TypeError, match="twice"):
        LawTable("T", (packed(gain), derived("k_T", abs), derived("k_T", abs)), module=__name__,
                 title="t", prefix="test.")
    with pytest.raises(TypeError, match="names a parameter"):
        LawTable("T", (param(gain), derived("k", lambda g, _: 2 * g.k)), module=__name__,
                 title="t", prefix="test.")
    with pytest.raises(TypeError, match="LAW_INPUTS"):
        law_input("no_such_input")
    with pytest.raises(TypeError, match="both"):
        packed(gain, "kT")


@pytest.mark.parametrize("name", NAMES)
def test_compute_returns_the_finite_applied_command(name):
    law = make_law(_values(name))
    for row in _inputs()[:50]:
        u = law.compute(*row)
        assert isinstance(u, float) and math.isfinite(u)
        assert u == law.diagnostics[0]
        assert len(law.diagnostics) == len(law.DIAGNOSTICS)
        assert all(isinstance(x, float) for x in law.diagnostics)
        assert abs(u) <= law.gains.valve_command_limit
    d = named_diagnostics(law)
    t, y, v, p1, p2, r, rd, rdd = _inputs()[49]
    assert d["z1"] == y - r
    for ratio in law.BOUND_RATIOS:
        assert math.isfinite(d[ratio])


@pytest.mark.parametrize("name", NAMES)
def test_saturation_and_non_finite(name):
    law = make_law(_values(name, valve_command_limit=1e-6))
    u = _run(law, 1)[0]
    assert abs(u) <= 1e-6 and abs(law.diagnostics[1]) >= abs(u)
    law = make_law(_values(name))
    with pytest.raises(law_module.ControllerFault) as info:
        law.compute(0.0, float("nan"), 0.0, 5e6, 5e6, 0.0, 0.0, 0.0)
    assert info.value.code == law_module.FAULT_NONFINITE


@pytest.mark.parametrize("name", NAMES)
def test_update_params_keeps_state(name):
    a, b = make_law(_values(name)), make_law(_values(name))
    _run(a, 30), _run(b, 30)
    state = b.state_vector.copy()
    b.update_params(_values(name))  # same values: nothing may change
    np.testing.assert_array_equal(b.state_vector, state)
    assert _run(a, 30, 30) == _run(b, 30, 30)
    # a real change: the state is kept, the next command differs
    gain = next(s.name for s in law_class(name).PARAMS.specs if s.python_type is float and not s.read_only
                and s.default > 0)
    c = make_law(_values(name))
    _run(c, 60)
    state = c.state_vector.copy()
    c.update_params(_values(name, **{gain: law_class(name).PARAMS[gain].default * 1.5}))
    np.testing.assert_array_equal(c.state_vector, state)
    c.reset()
    assert c.diagnostics == ()


@pytest.mark.parametrize("name", NAMES)
def test_parameters_are_validated_and_frozen(name):
    law = make_law(_values(name))
    gains = law.gains
    with pytest.raises(dataclasses.FrozenInstanceError):
        gains.sample_time = 1.0
    prefix = _prefix(law_class(name))
    for spec in law_group(law_class(name)).specs:
        if spec.name != "controller_type":
            assert getattr(gains, spec.name[len(prefix):] if spec.name.startswith(prefix) else spec.name) \
                == spec.default
    bad = _values(name)
    bad["valve_command_limit"] = -1.0
    with pytest.raises(ParamError, match="valve_command_limit"):
        make_law(bad)
    with pytest.raises(ParamError, match="valve_command_limit"):
        law.update_params(bad)
    assert law.gains is gains  # all-or-nothing
    with pytest.raises(ParamError):
        law_class(name)({**_values(name), "no_such_gain": 1.0})
    other = next(n for n in NAMES if n != name)
    with pytest.raises(ParamError, match="controller_type"):
        law_class(name)({**_values(name), "controller_type": other})


@pytest.mark.parametrize("name", NAMES)
def test_groups_and_diagnostics_contract_derive_from_the_law(name):
    cls = law_class(name)
    core = core_group(name)
    assert core.names() == ([s.name for s in LAW_INPUTS] + [s.name for s in VELOCITY_SPECS]
                            + [s.name for s in VALVE_COMPENSATION_SPECS]
                            + ["controller_type"] + cls.PARAMS.names())
    assert node_group(name).names() == core.names() + [s.name for s in NODE_SPECS]
    assert set(node_group(name).names()) <= set(CONTROLLER_NODE.names())
    c = diagnostics_contract(name)
    assert c.fields == ("k", "t") + tuple(f for f, _ in cls.DIAGNOSTICS) + tuple(f for f, _ in DIAGNOSTICS_TAIL)
    assert c.units[2:2 + len(cls.DIAGNOSTICS)] == tuple(u for _, u in cls.DIAGNOSTICS)


def test_the_node_union_holds_every_law_once():
    names = CONTROLLER_NODE.names()
    assert len(names) == len(set(names))
    assert set(names) == set().union(*(node_group(n).names() for n in NAMES))


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_generated_yaml_holds_every_laws_parameters(preset):
    section = load_params_file(ROOT / "config" / f"{preset}.yaml")["ppc_controller"]
    for name in NAMES:
        assert set(node_group(name).names()) <= set(section), name
    assert set(section) == set(CONTROLLER_NODE.names())


def test_parameter_of_a_law_not_selected_is_accepted_and_unused():
    config = resolve(controller="aappc", sets=["pid.kp=123.0"])
    assert config.controller["pid.kp"] == 123.0
    law = make_law(config.controller)
    assert law.controller_type == "aappc" and not hasattr(law.gains, "kp")
    a = simulate(config, 0.05)
    b = simulate(resolve(controller="aappc"), 0.05)
    assert np.array_equal(a["u"], b["u"])


@pytest.mark.parametrize("name", NAMES)
def test_simulate_runs_every_law(name):
    result = simulate(resolve(controller=name, scenario="step"), 0.5)
    assert result.ok, result.status
    assert tuple(result.columns) == csv_columns(name)
    for field, _ in law_class(name).DIAGNOSTICS:
        assert result[field].shape == (1000,)
    m = result.metrics
    assert len(m["max_abs_chi"]) == len(law_class(name).BOUND_RATIOS)
    if law_class(name).BOUND_RATIOS:
        assert isinstance(m["bounds_held"], bool)
    else:
        assert m["bounds_held"] is None and m["z1_left_phi1"] is None
