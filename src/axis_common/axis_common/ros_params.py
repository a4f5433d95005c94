"""ROS side of the parameter declarations: descriptors, checked start-up values, live updates.

Main entries: :func:`node_options` with :func:`declare_group` (declares a group, start-up values
validated first) and :class:`LiveParameters` (validated live changes, applied between two
samples). Everything is derived from :mod:`axis_common.paramspec`, on rclpy's public API only.
What rclpy does and what this module adds: docs/ARCHITECTURE.md, "The path of one parameter".
"""
from __future__ import annotations

import difflib
import math
import sys
import threading
import weakref
from typing import Callable, Iterable, Mapping

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.parameter import Parameter

from .side_work import SLACK
from .paramspec import ParamError, ParamGroup, ParamSpec

__all__ = ["EXIT_BAD_PARAMETERS", "descriptor_for", "node_options", "declare_group",
           "LiveParameters", "unused_overrides", "drop_overrides", "startup_error", "ParamError",
           "RCLPY_PARAMETERS"]

#: Exit status of a node whose start-up parameters are invalid.
EXIT_BAD_PARAMETERS = 2

_DBL_MAX = sys.float_info.max
_INT64_MIN, _INT64_MAX = -(2 ** 63), 2 ** 63 - 1
_ROS_TYPE = {"double": Parameter.Type.DOUBLE, "integer": Parameter.Type.INTEGER,
             "string": Parameter.Type.STRING, "bool": Parameter.Type.BOOL}


# ----------------------------------------------------------------------------- descriptors
def descriptor_for(spec: ParamSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one declaration (description with unit, type, range)."""
    descriptor = ParameterDescriptor(
        name=spec.name, type=_ROS_TYPE[spec.type_name].value,
        description=spec.full_description(), read_only=spec.read_only)
    constraints = []
    if spec.type_name in ("double", "integer") and (spec.min is not None or spec.max is not None):
        if spec.type_name == "double":
            lo = -_DBL_MAX if spec.min is None else float(spec.min)
            hi = _DBL_MAX if spec.max is None else float(spec.max)
            descriptor.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi,
                                                                  step=0.0)]
        else:
            lo = _INT64_MIN if spec.min is None else max(_INT64_MIN, math.ceil(spec.min))
            hi = _INT64_MAX if spec.max is None else min(_INT64_MAX, math.floor(spec.max))
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        if spec.min_exclusive:
            constraints.append(f"must be > {spec.min!r} (the lower end of the range is excluded)")
    if spec.choices:
        constraints.append("one of: " + ", ".join(spec.choices))
    descriptor.additional_constraints = "; ".join(constraints)
    return descriptor


# ----------------------------------------------------------------------------- declaration
#: Parameters rclpy declares on every node by itself.
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def node_options() -> dict:
    """Keyword arguments for ``Node(...)`` that :func:`declare_group` relies on.

    ``automatically_declare_parameters_from_overrides=True`` makes rclpy declare every value of
    ``--params-file`` / ``-p`` for this node (dynamically typed, no descriptor) before anything
    else runs: the public way to see the overrides (rclpy keeps them in a private attribute).
    :func:`declare_group` then validates each one and re-declares it with its descriptor.
    """
    return {"automatically_declare_parameters_from_overrides": True}


def declare_group(node, group: ParamGroup, overrides: Mapping[str, object] | None = None
                  ) -> dict[str, object]:
    """Declare every parameter of ``group`` on ``node`` and return the validated values.

    ``node`` must have been created with :func:`node_options`. Value of each parameter, first
    found wins: a ROS override of the node (``--params-file``, ``-p name:=value``),
    ``overrides[name]``, the spec default. All values are validated (types coerced, ranges,
    rules) before any is declared.

    Raises
    ------
    ParamError
        An override is unknown to ``group`` (only for ``overrides``), has a wrong type, is out of
        range, or the set violates a rule. The message names every offending parameter.
    """
    overrides = dict(overrides or {})
    unknown = [n for n in overrides if n not in group]
    if unknown:
        raise ParamError(f"{group.node_name}: unknown parameter(s) {', '.join(unknown)}")
    coercer = _Coercer.of(node)
    values: dict[str, object] = {}
    from_ros: list[str] = []
    errors: list[str] = []
    for spec in group.specs:
        if spec.name in coercer.specs:  # declared by another group of this node
            raw, origin = node.get_parameter(spec.name).value, "already declared"
        elif node.has_parameter(spec.name):  # declared by rclpy from an override
            raw, origin = node.get_parameter(spec.name).value, "parameter file / --ros-args"
            from_ros.append(spec.name)
        elif spec.name in overrides:
            raw, origin = overrides[spec.name], "overrides"
        else:
            raw, origin = spec.default, "default"
        try:
            values[spec.name] = spec.validate(raw)
        except ParamError as exc:
            errors.append(f"{exc} (from {origin})")
    if errors:
        raise ParamError(f"invalid parameter value(s) for {node.get_fully_qualified_name()}: "
                         + "; ".join(errors))
    try:
        values = group.validate(values)
    except ParamError as exc:
        raise ParamError(f"invalid parameters for {node.get_fully_qualified_name()}: {exc}"
                         ) from None
    for name in from_ros:  # re-declared below with its type, range and description
        node.undeclare_parameter(name)
    to_declare = [(spec.name, values[spec.name], descriptor_for(spec))
                  for spec in group.specs if spec.name not in coercer.specs]
    node.declare_parameters("", to_declare, ignore_override=True)
    coercer.add(group)
    return values


def unused_overrides(node) -> list[str]:
    """Names given in ``--params-file``/``-p`` for this node that no group declared (typos)."""
    declared = _Coercer.of(node).specs
    return sorted(n for n in node.list_parameters([], 0).names
                  if n not in declared and n not in RCLPY_PARAMETERS)


def drop_overrides(node, names) -> None:
    """Undeclare override parameters the node deliberately does not use (e.g. the parameters
    of a control law other than the selected one, from a file that carries every law's)."""
    declared = _Coercer.of(node).specs
    for name in names:
        if name not in declared and name not in RCLPY_PARAMETERS and node.has_parameter(name):
            node.undeclare_parameter(name)


def startup_error(exc: BaseException, node_name: str) -> int:
    """Report an invalid start-up parameter on stderr and return :data:`EXIT_BAD_PARAMETERS`.

    Usage in a node's ``main``::

        try:
            node = ControllerNode()
        except ParamError as exc:
            rclpy.try_shutdown()
            return startup_error(exc, "ppc_controller")
    """
    print(f"[FATAL] [{node_name}]: {exc}", file=sys.stderr, flush=True)
    return EXIT_BAD_PARAMETERS


# ----------------------------------------------------------------------------- set callbacks
class _Refused(Parameter):
    """Placeholder for a refused value: the current value plus the reason for the on-set step."""

    def __init__(self, name: str, type_: Parameter.Type, value: object, reason: str) -> None:
        super().__init__(name, type_, value)
        self.reason = reason


def _first_refusal(parameters: Iterable[Parameter]) -> SetParametersResult | None:
    for p in parameters:
        if isinstance(p, _Refused):
            return SetParametersResult(successful=False, reason=p.reason)
    return None


class _Coercer:
    """The node's single pre-set callback (coercion) and the on-set refusal of placeholders."""

    _by_node: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()

    @classmethod
    def of(cls, node) -> "_Coercer":
        coercer = cls._by_node.get(node)
        if coercer is None:
            coercer = cls._by_node[node] = cls(node)
        return coercer

    def __init__(self, node) -> None:
        self._node_ref = weakref.ref(node)
        self.specs: dict[str, ParamSpec] = {}
        node.add_pre_set_parameters_callback(self.pre_set)
        node.add_on_set_parameters_callback(self.on_set)

    def add(self, group: ParamGroup) -> None:
        for spec in group.specs:
            self.specs.setdefault(spec.name, spec)

    def pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        SLACK.wait()  # the node's side thread: in the loop's slack (axis_common.side_work)
        return [self._coerce(p) for p in parameters]

    def _coerce(self, p: Parameter) -> Parameter:
        spec = self.specs.get(p.name)
        if spec is None:
            return self._unknown(p)
        if spec.read_only:
            return p  # rclpy's read-only refusal names the parameter
        if p.type_ == Parameter.Type.NOT_SET:
            return self._refuse(p, spec, f"parameter '{p.name}' cannot be undeclared")
        try:
            value = spec.validate(p.value)
        except ParamError as exc:
            return self._refuse(p, spec, str(exc))  # with the hint of numbers.hint_for_text
        if type(value) is type(p.value):
            return p
        return Parameter(p.name, _ROS_TYPE[spec.type_name], value)

    def _unknown(self, p: Parameter) -> Parameter:
        # rclpy 7.1.6 would answer "Invalid access to undeclared parameter(s): []" (it exhausts
        # a generator before listing the names). Refuse with the name and a suggestion instead.
        node = self._node_ref()
        if node is None or node.has_parameter(p.name):
            return p
        carrier = next((s for s in self.specs.values() if not s.read_only), None)
        if carrier is None:
            return p
        close = difflib.get_close_matches(p.name, self.specs, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        return self._refuse(Parameter(carrier.name), carrier,
                            f"parameter '{p.name}' is not declared by "
                            f"{node.get_fully_qualified_name()}{hint}")

    def _refuse(self, p: Parameter, spec: ParamSpec, reason: str) -> Parameter:
        node = self._node_ref()
        current = node.get_parameter(p.name).value if node is not None else spec.default
        return _Refused(p.name, _ROS_TYPE[spec.type_name], current, reason)

    @staticmethod
    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        return _first_refusal(parameters) or SetParametersResult(successful=True)


# ----------------------------------------------------------------------------- live snapshot
class LiveParameters:
    """The validated parameter snapshot of one group, updated between control steps.

    Parameters
    ----------
    node : rclpy.node.Node
    group : ParamGroup
    on_change : callable(values: dict, changed: frozenset[str]), optional
        Called by :meth:`take_pending` (on the loop's thread, between two samples).
    overrides : mapping, optional
        Passed to :func:`declare_group` when the group is not declared yet.
    check : callable(values: dict, changed: frozenset[str]) -> str | None, optional
        Called with a valid new snapshot when a change is requested; a returned reason refuses
        the change (what depends on the running state, e.g. the controller's present error).
    prepare : callable(values: dict) -> object, optional
        Called with each accepted snapshot where the change was requested (the node's side
        thread, :mod:`axis_common.side_work`): the costly part of applying it (designs,
        packed vectors), so that ``on_change(values, changed, prepared)`` on the loop only
        swaps them in. ``prepared`` is None if ``prepare`` raised (``on_change`` then does
        the whole work, and meets the error, itself).

    Attributes
    ----------
    values : dict
        Latest accepted snapshot (replaced, never mutated: a reference stays consistent).
    revision : int
        Number of accepted changes so far.
    applied_revision : int
        Revision of the snapshot last handed out by :meth:`take_pending` (0 = start-up values);
        the one to stamp diagnostics with.
    """

    def __init__(self, node, group: ParamGroup,
                 on_change: Callable[[dict, frozenset], None] | None = None,
                 overrides: Mapping[str, object] | None = None,
                 check: Callable[[dict, frozenset], str | None] | None = None,
                 prepare: Callable[[dict], object] | None = None) -> None:
        self.node = node
        self.group = group
        self.on_change = on_change
        self.check = check
        self.prepare = prepare
        ours = _Coercer.of(node).specs
        declared = [n for n in group.names() if n in ours]
        if not declared or overrides is not None:
            self.values = declare_group(node, group, overrides)
        elif len(declared) == len(group.names()):
            self.values = group.validate({n: node.get_parameter(n).value for n in declared})
        else:
            missing = sorted(set(group.names()) - set(declared))
            raise ParamError(f"{group.node_name}: parameters partly declared, missing "
                             f"{', '.join(missing)}")
        self.revision = 0
        self.applied_revision = 0
        self._names = frozenset(group.names())
        self._lock = threading.Lock()
        self._pending: tuple[dict, frozenset, int, object] | None = None
        self._checked: tuple | None = None  # (base, changes, merged) of the last _on_set
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def __getitem__(self, name: str) -> object:
        return self.values[name]

    def _changes(self, parameters: Iterable[Parameter]) -> dict[str, object]:
        return {p.name: p.value for p in parameters if p.name in self._names}

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        SLACK.wait()
        refusal = _first_refusal(parameters)
        if refusal is not None:
            return refusal
        changes = self._changes(parameters)
        if changes:
            try:
                new = self.group.changed(self.values, changes)
            except ParamError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self._checked = (self.values, changes, new)  # _post_set's, if it is this change
            if self.check is not None:
                reason = self.check(new, frozenset(n for n in changes if new[n] != self.values[n]))
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        changes = self._changes(parameters)
        if not changes:
            return
        old = self.values
        checked, self._checked = self._checked, None
        if checked is not None and checked[0] is old and checked[1] == changes:
            new = checked[2]
        else:
            new = self.group.changed(old, changes)  # validated by _on_set already
        changed = frozenset(n for n in changes if new[n] != old[n])
        if not changed:
            return
        prepared = None
        SLACK.wait()
        if self.prepare is not None:
            try:
                prepared = self.prepare(new)
            except Exception:  # noqa: BLE001 - on_change meets the error on the loop
                prepared = None
        with self._lock:
            self.values = new
            self.revision += 1
            every = changed if self._pending is None else changed | self._pending[1]
            self._pending = (new, every, self.revision, prepared)
        log = getattr(self.node, "log", None)  # NodeBase: coalesced, on the side thread
        for name in sorted(changed):
            unit = self.group[name].unit
            unit = f" {unit}" if unit not in ("", "1") else ""
            text = f"parameter {name}: {old[name]!r} -> {new[name]!r}{unit}"
            if callable(log):
                log("info", text, f"parameter {name}")
            else:
                self.node.get_logger().info(text)

    def has_pending(self) -> bool:
        return self._pending is not None

    def take_pending(self) -> tuple[dict, frozenset] | None:
        """Hand the newest accepted snapshot to the loop (call between two samples).

        Returns ``None`` if nothing changed since the last call, else ``(values, changed)``
        after calling ``on_change(values, changed)``; ``changed`` accumulates every name changed
        since the last call.
        """
        if self._pending is None:
            return None
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return None
        values, changed, revision, prepared = pending
        self.applied_revision = revision
        if self.on_change is not None:
            if self.prepare is not None:
                self.on_change(values, changed, prepared)
            else:
                self.on_change(values, changed)
        return values, changed
