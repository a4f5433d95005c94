"""The control-law interface (:class:`ControlLaw`) and the one declaration a law is made of.

A law is a ROS-free object: one ``compute`` per sample maps the measured state and the
reference of sample ``k`` to the command held from ``k`` to ``k + 1``; node and simulator make
the same calls, so a lockstep run over ROS equals an in-process run bit for bit. Every law gets
:data:`LAW_INPUTS` (the nominal model under the plant's names: ``ppc_controller/load_mass=31``
gives the controller a mismatched one); its own parameters, its frozen gains value and its
kernel's packed vector come from one :class:`LawTable`. docs/CONTROLLER.md, "The interface".
No control mathematics, no rclpy.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, ClassVar, Iterable, Mapping, Protocol, runtime_checkable

import numpy as np

from axis_common.common_params import PHYSICAL, SAMPLE_TIME
from axis_common.jit import compiled
from axis_common.paramspec import ParamError, ParamGroup, ParamSpec
from . import predictor
from .predictor import (DELAY_COMPENSATION, MEASUREMENT_DELAY, DELAY_COMPENSATION_ADAPTATION,
                        DELAY_COMPENSATION_GAIN, DELAY_COMPENSATION_START)
from .velocity import VELOCITY_SPECS
from .valve_compensation import VALVE_COMPENSATION_SPECS

__all__ = ["ControllerFault", "FAULT_NONE", "FAULT_BOUND", "FAULT_NONFINITE", "ControlLaw",
           "VALVE_COMMAND_LIMIT", "LAW_INPUTS", "LawInputs", "named_diagnostics", "law_group",
           "law_values", "check_law_class", "FAULT_SIZE", "StateView", "fault_from_record",
           "KernelLaw", "Entry", "param", "packed", "derived", "law_input", "LawTable"]

#: The ``fault`` field of the diagnostics: 0 ok, 1 bound violated, 2 non-finite value.
FAULT_NONE, FAULT_BOUND, FAULT_NONFINITE = 0.0, 1.0, 2.0
#: The node whose parameters the laws are (``config/*.yaml`` section).
NODE_NAME = "ppc_controller"


class ControllerFault(Exception):
    """A violated bound |chi_i| >= 1 or a non-finite value; never a NaN command.

    Attributes
    ----------
    time : float
        Sample time [s].
    index : int
        Error index i of chi_i (1..3), or 0 when the cause is not tied to one.
    cause : str
    code : float
        :data:`FAULT_BOUND` (1.0) bound violated, :data:`FAULT_NONFINITE` (2.0) non-finite
        value (the diagnostics ``fault`` field).
    """

    def __init__(self, time: float, index: int, cause: str, code: float):
        self.time, self.index, self.cause, self.code = time, index, cause, code
        where = f" (chi_{index})" if index else ""
        super().__init__(f"controller fault at t={time:.6f} s{where}: {cause}")


#: Length of a law kernel's fault record ``[code, index, a, b, c]`` (see :class:`KernelLaw`).
FAULT_SIZE = 5


def fault_from_record(law_cls: type, t: float, record) -> ControllerFault:
    """The :class:`ControllerFault` of a kernel's fault record at sample time ``t``.

    ``code`` 1: bound ``index`` violated, ``a, b, c`` = chi_i, z_i, Phi_i; code 2 with
    ``index > 0``: non-finite z_i = ``b``; code 2 with index 0: a non-finite value, ``a, b, c``
    the values named by the law's ``NONFINITE_FIELDS``.
    """
    code, index, a, b, c = (float(x) for x in record[:FAULT_SIZE])
    i = int(index)
    if code == FAULT_BOUND:
        return ControllerFault(t, i, f"prescribed bound violated: |chi_{i}| = {abs(a):.4g} >= 1 "
                               f"(z_{i} = {b:.6g}, Phi_{i} = {c:.6g})", FAULT_BOUND)
    if i:
        return ControllerFault(t, i, f"non-finite z_{i} = {b!r}", FAULT_NONFINITE)
    names = law_cls.NONFINITE_FIELDS
    return ControllerFault(t, 0, "non-finite value (" + ", ".join(
        f"{n}={x!r}" for n, x in zip(names, (a, b, c))) + ")", FAULT_NONFINITE)


class StateView:
    """Named attribute access to a law's running-state vector (``law.state.alpha1f``);
    ``groups`` maps a name to a slice read as a list (``theta_hat``)."""

    __slots__ = ("_vector", "_index", "_groups")

    def __init__(self, vector, names, groups=None) -> None:
        object.__setattr__(self, "_vector", vector)
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(names)})
        object.__setattr__(self, "_groups", dict(groups or {}))

    def __getattr__(self, name: str):
        if name in self._groups:
            return self._vector[self._groups[name]].tolist()
        try:
            return float(self._vector[self._index[name]])
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value) -> None:
        if name in self._groups:
            self._vector[self._groups[name]] = value
        elif name in self._index:
            self._vector[self._index[name]] = value
        else:
            raise AttributeError(name)


VALVE_COMMAND_LIMIT = ParamSpec(
    "valve_command_limit", 10.0, "V", "Saturation |u| <= limit of the valve command",
    min=0.0, min_exclusive=True, max=1e3, note="not given in the paper; a +-10 V servo valve",
    gap=True)

#: What every law gets besides its own parameters (declared once, shared by every law).
LAW_INPUTS: tuple[ParamSpec, ...] = (SAMPLE_TIME, VALVE_COMMAND_LIMIT) + PHYSICAL + (
    DELAY_COMPENSATION, MEASUREMENT_DELAY, DELAY_COMPENSATION_GAIN,
    DELAY_COMPENSATION_ADAPTATION, DELAY_COMPENSATION_START)


def _value_type(name: str, fields: Iterable[tuple[str, type]], module: str, doc: str,
                bases: tuple = ()) -> type:
    """A frozen, slotted dataclass ``name`` of ``module`` (importable there, so picklable)."""
    cls = dataclasses.make_dataclass(name, list(fields), bases=bases, frozen=True, slots=True)
    cls.__module__, cls.__qualname__, cls.__doc__ = module, name, doc
    return cls


#: The validated values of :data:`LAW_INPUTS` (attribute = parameter name); every law's gains
#: value type derives from it, so one immutable value holds all a law was configured with.
LawInputs = _value_type("LawInputs", ((s.name, s.python_type) for s in LAW_INPUTS), __name__,
                        "The validated values of LAW_INPUTS (attribute = parameter name).")


# --------------------------------------------------------------------------- the declaration
@dataclasses.dataclass(frozen=True)
class Entry:
    """A row of a :class:`LawTable`: a parameter (``spec``), an entry of the packed vector
    (``key``, packed as ``value(gains, law_cls)``), or both. Made by :func:`param`,
    :func:`packed`, :func:`derived` and :func:`law_input`."""

    spec: ParamSpec | None = None
    key: str | None = None
    value: Callable[[object, type], object] | None = None


def param(spec: ParamSpec) -> Entry:
    """A parameter the kernel does not get as such (the initial state, or an input of a
    :func:`derived` entry)."""
    return Entry(spec)


def packed(spec: ParamSpec, key: str | None = None,
           value: Callable[[object, type], object] | None = None) -> Entry:
    """A parameter in the packed vector: its value under its attribute name, or, with ``key``,
    ``value(gains, law_cls)`` (a scaled value, the flag of a choice) under ``key``."""
    if (key is None) != (value is None):
        raise TypeError(f"packed('{spec.name}'): give both key and value, or neither")
    return Entry(spec, key or "", value)  # "": its attribute name (the table strips the prefix)


def derived(key: str, value: Callable[[object, type], object]) -> Entry:
    """A packed entry computed once per value set from the gains (a product of several
    parameters, a flag of the law class): ``value(gains, law_cls)``."""
    return Entry(None, key, value)


def law_input(name: str) -> Entry:
    """The value of the :data:`LAW_INPUTS` parameter ``name``, packed under its name."""
    if name not in {s.name for s in LAW_INPUTS}:
        raise TypeError(f"law_input('{name}'): not one of LAW_INPUTS")
    return Entry(None, name, None)


def _attribute(name: str, prefix: str) -> str:
    return name[len(prefix):] if prefix and name.startswith(prefix) else name


def _value_of(attribute: str) -> Callable[[object, type], object]:
    def value(gains, law_cls):
        return getattr(gains, attribute)
    return value


class LawTable:
    """A law's one declaration: an ordered table of :class:`Entry` rows. From it:

    * :attr:`params`: the law's ``PARAMS``, the rows' parameters in table order;
    * :attr:`gains`: its frozen gains value type, :class:`LawInputs` plus one attribute per
      parameter (its name without ``prefix``; ``gains_name`` in ``module``);
    * :attr:`keys`: the packed vector's layout, the rows' keys in table order; :meth:`pack`
      fills it, :meth:`index` gives the integer a kernel reads an entry at.

    The layout is the table's order alone: a kernel's module keeps its table, because numba
    checks a cached kernel against its own source file only.
    """

    def __init__(self, gains_name: str, entries: Iterable[Entry], *, module: str, title: str,
                 prefix: str = "", rules: Iterable = ()) -> None:
        self.prefix = prefix
        rows = tuple(entries)
        specs = tuple(e.spec for e in rows if e.spec is not None)
        self.params = ParamGroup(NODE_NAME, specs, rules=tuple(rules), title=title)
        self.gains = _value_type(
            gains_name, ((self.attribute(s.name), s.python_type) for s in specs), module,
            f"Every value {title} is configured with; attribute = parameter name"
            + (f" without '{prefix}'" if prefix else "") + " (immutable).", (LawInputs,))
        attributes = frozenset(f.name for f in dataclasses.fields(self.gains))
        self.entries = tuple(self._resolved(e, attributes) for e in rows)
        self.keys = tuple(e.key for e in self.entries if e.key is not None)
        self._index = {key: i for i, key in enumerate(self.keys)}
        packed = [e for e in self.entries if e.key is not None]
        #: packed positions of the entries that are a gains attribute as it is, by attribute;
        #: the others (derived) are computed again by :meth:`repack`
        self._plain = {e.key: i for i, e in enumerate(packed) if e.key in attributes}
        self._derived = tuple((i, e) for i, e in enumerate(packed) if e.key not in attributes)
        if len(self._index) != len(self.keys):
            raise TypeError(f"{gains_name}: a packed key appears twice in {self.keys}")

    def _resolved(self, entry: Entry, attributes: frozenset) -> Entry:
        """``entry`` with its key and value filled in."""
        if entry.key is None:  # not packed
            return entry
        if entry.value is None:  # packed as its value, under its name
            name = entry.key or self.attribute(entry.spec.name)
            return Entry(entry.spec, name, _value_of(name))
        if entry.key in attributes:  # a key that names a value must be that value
            raise TypeError(f"packed key '{entry.key}' names a parameter: pack it as its value")
        return entry

    def attribute(self, name: str) -> str:
        """The gains attribute of parameter ``name`` (its name without the prefix)."""
        return _attribute(name, self.prefix)

    def index(self, *keys: str):
        """The position of packed entry ``key`` (an int), or of each of several (a tuple);
        a name not in the table is a ``KeyError`` at import."""
        found = tuple(self._index[key] for key in keys)
        return found[0] if len(found) == 1 else found

    def block(self, *keys: str) -> int:
        """The position of ``keys[0]``, checking that ``keys`` are consecutive in the vector
        (a kernel reads them as ``start + j``)."""
        start = self._index[keys[0]]
        if self.index(*keys) != tuple(range(start, start + len(keys))):
            raise TypeError(f"{keys} are not consecutive in the packed vector")
        return start

    def gains_from(self, law_cls: type, values: Mapping[str, object]):
        """The gains value of a complete value set for ``law_cls``, validated as a whole
        (:func:`law_values`; raises :class:`ParamError`)."""
        checked = law_values(law_cls, values)
        return self.gains(**{self.attribute(n): v for n, v in checked.items()})

    def gains_of(self, law_cls: type, checked: Mapping[str, object]):
        """The gains value of a complete value set validated already (:meth:`gains_from`
        without the validation)."""
        names = law_group(law_cls).by_name
        return self.gains(**{self.attribute(n): v for n, v in checked.items() if n in names
                             and n != "controller_type"})

    def repack(self, gains, vector: np.ndarray, changes: Mapping[str, object], law_cls: type
               ) -> tuple:
        """``(gains, vector)`` of ``gains`` with the validated ``changes`` (parameter names),
        from its packed ``vector``: equal to :meth:`pack` of the new gains, computing only the
        changed entries and the derived ones (a live change of one gain)."""
        attrs = {self.attribute(n): v for n, v in changes.items() if n != "controller_type"}
        new = dataclasses.replace(gains, **attrs)
        out = vector.copy()
        plain = self._plain
        for attribute in attrs:
            i = plain.get(attribute)
            if i is not None:
                out[i] = float(getattr(new, attribute))
        for i, entry in self._derived:
            out[i] = float(entry.value(new, law_cls))
        return new, out

    def pack(self, gains, law_cls: type) -> np.ndarray:
        """The packed vector (:attr:`keys` order) of a gains value for ``law_cls``."""
        return np.array([float(e.value(gains, law_cls)) for e in self.entries
                         if e.key is not None], dtype=np.float64)


class KernelLaw:
    """Base of a law whose arithmetic is a compiled kernel; the same kernel runs in the node,
    the in-process simulator and the batch engine.

    Kernel: ``u = KERNEL(vector, state, diag, fault, t, y, v, p1, p2, r, r_dot, r_ddot)`` with
    ``vector`` the gains packed by ``TABLE`` (:meth:`LawTable.pack`), ``state`` the running
    state (``STATE`` names, updated in place), ``diag`` the ``DIAGNOSTICS`` values written,
    ``fault`` the record of :func:`fault_from_record` (``fault[0] = 0`` when all is well).

    A subclass sets ``TABLE`` (and ``PARAMS = TABLE.params``), ``KERNEL``, ``STATE``,
    ``STATE_GROUPS``, ``NONFINITE_FIELDS`` and implements :meth:`initial_state`.
    """

    TABLE: LawTable
    KERNEL = None
    STATE: tuple[str, ...] = ()
    STATE_GROUPS: dict = {}
    NONFINITE_FIELDS: tuple[str, ...] = ("u",)

    def __init__(self, params: Mapping[str, object]):
        self.update_params(params)
        self.reset()

    def update_params(self, values: Mapping[str, object]) -> None:
        """Use a new complete value set (validated, all-or-nothing); the state is kept."""
        self.adopt(self.prepare(values))

    @classmethod
    def prepare(cls, values: Mapping[str, object], checked: bool = False) -> tuple:
        """The costly half of :meth:`update_params` (validation, packing), for another
        thread: its result goes to :meth:`adopt`. ``checked``: ``values`` is a complete set
        the law's group validated already (a node's live snapshot): only packed."""
        table = cls.TABLE
        gains = table.gains_of(cls, values) if checked else table.gains_from(cls, values)
        return gains, table.pack(gains, cls)

    def adopt(self, prepared: tuple) -> None:
        """Swap in what :meth:`prepare` made (between two samples; the state is kept)."""
        self.gains, self.vector = prepared

    def initial_state(self) -> np.ndarray:
        """A fresh running-state vector for the gains in use (``STATE`` order)."""
        raise NotImplementedError

    def reset(self) -> None:
        """Back to the initial state; gains unchanged."""
        self.state_vector = self.initial_state()
        self.state = StateView(self.state_vector, self.STATE, self.STATE_GROUPS)
        self._diag = np.zeros(len(self.DIAGNOSTICS))
        self._fault = np.zeros(FAULT_SIZE)
        self._kernel = compiled(type(self).KERNEL)  # the dispatcher itself, not a lazy wrapper
        self.diagnostics: tuple = ()

    def warm_up(self) -> None:
        """Load (or compile) the kernel now, not at the first sample: one call on a copy of
        the state, its result thrown away (state and diagnostics unchanged)."""
        self._kernel(self.vector, self.state_vector.copy(), np.zeros(len(self.DIAGNOSTICS)),
                     np.zeros(FAULT_SIZE), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def predictor_vector(self) -> np.ndarray:
        """A new packed delay compensation for this law's inputs
        (:func:`ppc_controller.predictor.pack`: off unless ``delay_compensation``)."""
        return predictor.pack({spec.name: getattr(self.gains, spec.name) for spec in LAW_INPUTS})

    def compute(self, t: float, y: float, v: float, p1: float, p2: float,
                r: float, r_dot: float, r_ddot: float) -> float:
        """Valve command [V] for the sample at ``t`` [s] (see :class:`ControlLaw`)."""
        u = self._kernel(self.vector, self.state_vector, self._diag, self._fault, float(t),
                         float(y), float(v), float(p1), float(p2), float(r), float(r_dot),
                         float(r_ddot))
        if self._fault[0] != 0.0:
            raise fault_from_record(type(self), float(t), self._fault)
        self.diagnostics = tuple(self._diag.tolist())
        return u

    def change_refusal(self, values: Mapping[str, object], changed: frozenset) -> str | None:
        """Why the complete value set ``values`` (the names ``changed``) cannot be applied
        in the law's present state, or None (the default: every valid set can)."""
        return None


@runtime_checkable
class ControlLaw(Protocol):
    """The interface of a control law (implemented by the classes in ``registry.LAWS``).

    Class attributes
    ----------------
    controller_type : str
        Its key in ``registry.LAWS`` and the value of the ``controller_type`` parameter.
    SUMMARY : str
        A few words for the ``controller_type`` description (``"Eqs. 12-33"``).
    PARAMS : ParamGroup
        The law's own parameters (beside :data:`LAW_INPUTS`). Names of a law family not in
        the paper carry a dotted prefix (``pid.kp``) so that they nest in the YAML files.
    DIAGNOSTICS : tuple of (name, SI unit)
        The fields of :attr:`diagnostics`, in row order. Starts with ``("u", "V")`` (applied
        command) and ``("u_unsaturated", "V")``, and holds ``("z1", "m")`` = y - r.
        The diagnostics topic adds ``k, t`` in front and ``fault, compute_time,
        param_revision`` behind (``axis_common.contract.diagnostics_contract``).
    BOUND_RATIOS : tuple of str
        Names of diagnostics that are z_i / Phi_i, in the order i = 1, 2, ... (the first is
        z1's); ``()`` for a law without prescribed bounds. Metrics and figures use them.
    ENFORCES_BOUNDS : bool
        True if |ratio| >= 1 is a :class:`ControllerFault`.

    Attributes
    ----------
    gains
        The immutable, validated value set in use (attribute = parameter name without the
        law's dotted prefix).
    diagnostics : tuple of float
        After :meth:`compute`: the values of :attr:`DIAGNOSTICS`; ``()`` before the first.
    """

    controller_type: ClassVar[str]
    SUMMARY: ClassVar[str]
    PARAMS: ClassVar[ParamGroup]
    DIAGNOSTICS: ClassVar[tuple[tuple[str, str], ...]]
    BOUND_RATIOS: ClassVar[tuple[str, ...]]
    ENFORCES_BOUNDS: ClassVar[bool]
    gains: object
    diagnostics: tuple[float, ...]

    def __init__(self, params: Mapping[str, object]) -> None:
        """Configure from a complete value set of the law's core group
        (``registry.core_group(controller_type)``: :data:`LAW_INPUTS`, ``controller_type``
        and ``PARAMS``); validated here. Raises ``ParamError``."""

    def reset(self) -> None:
        """Back to the initial state (filters, estimates, integrators); gains unchanged."""

    def compute(self, t: float, y: float, v: float, p1: float, p2: float,
                r: float, r_dot: float, r_ddot: float) -> float:
        """Valve command [V] for the sample at time ``t`` [s]; advances the state.

        Inputs: position ``y`` [m], velocity ``v`` [m/s], chamber pressures ``p1``, ``p2``
        [Pa], reference ``r`` [m], ``r_dot`` [m/s], ``r_ddot`` [m/s^2] (positional on purpose:
        about 80,000 calls per 40 s run). The result equals ``diagnostics[0]``, is finite and
        within ``valve_command_limit``.

        Raises
        ------
        ControllerFault
            A bound violated (laws with ``ENFORCES_BOUNDS``) or a non-finite value; the state
            is then undefined (``reset`` before reuse). Never returns NaN.
        """

    def update_params(self, values: Mapping[str, object]) -> None:
        """Use a new complete value set (validated here, all-or-nothing: on ``ParamError``
        nothing changes); filter, adaptation and integrator state are kept."""


def named_diagnostics(law: ControlLaw) -> dict[str, float]:
    """``{name: value}`` of the law's last :attr:`ControlLaw.diagnostics`."""
    return dict(zip((name for name, _ in law.DIAGNOSTICS), law.diagnostics))


_GROUPS: dict[type, ParamGroup] = {}


def law_group(law_cls: type) -> ParamGroup:
    """:data:`LAW_INPUTS` + ``law_cls.PARAMS``: what a law validates (``controller_type`` is
    the registry's: it picks the class)."""
    group = _GROUPS.get(law_cls)
    if group is None:
        params = law_cls.PARAMS
        group = _GROUPS[law_cls] = ParamGroup(
            params.node_name, LAW_INPUTS + tuple(params.specs), rules=params.rules,
            title=params.title)
    return group


#: the controller's front and back end, not the law's: in a controller value set, not given to
#: the law
_FRONT_END = frozenset(spec.name for spec in VELOCITY_SPECS + VALVE_COMPENSATION_SPECS)


def law_values(law_cls: type, params: Mapping[str, object]) -> dict[str, object]:
    """Validate a complete value set for ``law_cls`` (a ``controller_type`` entry, if given,
    must name this law; the velocity-source and valve-lag entries of a controller value set
    are left out).
    Raises :class:`ParamError`."""
    values = {n: v for n, v in params.items() if n not in _FRONT_END}
    chosen = values.pop("controller_type", law_cls.controller_type)
    if chosen != law_cls.controller_type:
        raise ParamError(f"controller_type '{chosen}' given to the {law_cls.controller_type} law")
    return law_group(law_cls).validate(values)


def _gains_fields_match(gains_cls: type, law_cls: type, prefix: str) -> str | None:
    fields = {f.name for f in dataclasses.fields(gains_cls) if f.init}
    names = {_attribute(n, prefix) for n in law_group(law_cls).names()}
    if fields != names:
        return (f"{gains_cls.__name__} fields and the parameters of {law_cls.__name__} differ: "
                f"only fields {sorted(fields - names)}, only parameters {sorted(names - fields)}")
    return None


def _table_problem(law_cls: type) -> str | None:
    table = getattr(law_cls, "TABLE", None)
    if table is not None and law_cls.PARAMS is not table.params:
        return f"{law_cls.__name__}.PARAMS is not {law_cls.__name__}.TABLE.params"
    return None


def check_law_class(law_cls: type, gains_cls: type | None = None,
                    prefix: str | None = None) -> None:
    """Check a law's declaration (at import, by the registry and the tests).

    Raises ``TypeError`` naming what is wrong: a missing interface attribute, a diagnostics
    layout that does not start with u, u_unsaturated or lacks z1 [m], an unknown bound ratio,
    a parameter that clashes with :data:`LAW_INPUTS`, ``PARAMS`` not its ``TABLE``'s, or gains
    fields that are not the parameter names (``gains_cls``, ``prefix``: the ``TABLE``'s if
    not given).
    """
    name = law_cls.__name__
    for attr in ("controller_type", "SUMMARY", "PARAMS", "DIAGNOSTICS", "BOUND_RATIOS",
                 "ENFORCES_BOUNDS", "reset", "compute", "update_params"):
        if not hasattr(law_cls, attr):
            raise TypeError(f"{name} lacks '{attr}' of the ControlLaw interface")
    diag = tuple(law_cls.DIAGNOSTICS)
    fields = [f for f, _ in diag]
    if diag[:2] != (("u", "V"), ("u_unsaturated", "V")) or ("z1", "m") not in diag:
        raise TypeError(f"{name}.DIAGNOSTICS must start with (u, V), (u_unsaturated, V) and "
                        f"hold (z1, m); got {diag[:3]}...")
    if len(set(fields)) != len(fields) or any(f in ("k", "t", "fault", "compute_time",
                                                    "param_revision") for f in fields):
        raise TypeError(f"{name}.DIAGNOSTICS repeats a name or uses a transport field name")
    unknown = [b for b in law_cls.BOUND_RATIOS if b not in fields]
    if unknown:
        raise TypeError(f"{name}.BOUND_RATIOS {unknown} are not diagnostics")
    clash = {s.name for s in LAW_INPUTS} & set(law_cls.PARAMS.names())
    if clash or "controller_type" in law_cls.PARAMS:
        raise TypeError(f"{name}.PARAMS redeclares {sorted(clash) or ['controller_type']}")
    table = getattr(law_cls, "TABLE", None)
    gains_cls = gains_cls or (table.gains if table is not None else None)
    prefix = prefix if prefix is not None else (table.prefix if table is not None else "")
    problem = _table_problem(law_cls) or (
        _gains_fields_match(gains_cls, law_cls, prefix) if gains_cls is not None else None)
    if problem:
        raise TypeError(problem)
