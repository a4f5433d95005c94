"""One declaration per parameter: name, type, default, SI unit, range, description.

Main entries: :class:`ParamSpec`, :class:`ParamGroup` (validation everywhere). Everything else
derives from these declarations (ROS descriptors, config/*.yaml, docs/PARAMETERS.md):
docs/ARCHITECTURE.md, "The path of one parameter". No rclpy.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping

from .numbers import hint_for_text, non_finite_word

__all__ = ["ParamError", "ParamSpec", "ParamGroup", "SAME_AS_DEFAULT", "show_value",
           "show_text"]


class ParamError(ValueError):
    """A parameter name, type or value is not acceptable; the message names it."""


class _SameAsDefault:
    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return "SAME_AS_DEFAULT"


#: Marker for ``ParamSpec.paper``: the paper preset uses the same value as the default preset.
SAME_AS_DEFAULT = _SameAsDefault()

_TYPE_NAMES = {float: "double", int: "integer", str: "string", bool: "bool"}


_SCALARS = (bool, int, float, type(None))
_CONTAINERS = (list, tuple, dict, set, frozenset)


def show_value(value: object, limit: int = 80) -> str:
    """``value`` for a message, at most about ``limit`` characters, without formatting more of
    it than that: a huge integer is described, a text cut before it is quoted, a container of
    more than 8 items (or nested more than twice) named by its size, never expanded."""
    return _cut(_show(value, 0), limit)


def show_text(text: str, limit: int = 80) -> str:
    """``text`` for a message, unquoted, cut to ``limit`` characters (``...`` at the end)."""
    return _cut(str(text), limit)


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _show(value: object, depth: int) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and \
            not -10 ** 30 < value < 10 ** 30:
        digits = value.bit_length() * 30103 // 100000 + 1  # log10(2): no int-to-str limit
        return f"{'-' if value < 0 else ''}<an integer of about {digits} digits>"
    if isinstance(value, _SCALARS):
        return repr(value)
    if isinstance(value, (str, bytes)):
        return _cut(repr(value[:200]), 200) if len(value) <= 200 else repr(value[:100]) + "..."
    if isinstance(value, _CONTAINERS):
        if len(value) > 8 or depth >= 2:
            return f"<a {type(value).__name__} of {len(value)} items>"
        if isinstance(value, dict):
            inner = ", ".join(f"{_show(k, depth + 1)}: {_show(v, depth + 1)}"
                              for k, v in value.items())
            return "{" + inner + "}"
        inner = ", ".join(_show(x, depth + 1) for x in value)
        return {list: "[{}]", tuple: "({})"}.get(type(value), "{{{}}}").format(inner)
    size = f", {len(value)} items" if hasattr(value, "__len__") else ""
    return f"<a value of type {type(value).__name__}{size}>"


def _described(value: object) -> str:
    """``float 1.5``, ``str 'abc'``, ``list <a list of 10 items>``: the type, then the value."""
    return f"{type(value).__name__} {show_value(value)}"


@dataclass(frozen=True)
class ParamSpec:
    """Declaration of one scalar parameter.

    Parameters
    ----------
    name : str
        ROS parameter name (dots allowed, they nest in YAML).
    default : float | int | str | bool
        Value of the ``default`` preset. Its Python type fixes the parameter type.
    unit : str
        SI unit, ``"1"`` for dimensionless, ``""`` for strings/flags.
    description : str
        One line; the unit is appended automatically in ROS descriptors and docs.
    min, max : float, optional
        Inclusive bounds (``FloatingPointRange``/``IntegerRange`` in ROS).
    min_exclusive : bool
        If true, ``value == min`` is rejected too (ROS ranges are inclusive, so the
        descriptor shows ``min`` and the validator refuses the end point with a reason).
    choices : tuple of str, optional
        Allowed values of a string parameter.
    pattern : str, optional
        Regular expression a string parameter must match in full (``pattern_hint`` says in
        words what it allows, for the error message).
    read_only : bool
        Structural parameter: fixed once the node is running.
    paper : value or SAME_AS_DEFAULT
        Value of the ``paper`` preset (the printed value), where it differs from the default.
    note : str
        Why the default differs from the paper, or which gap of the paper the value fills.
    gap : bool
        The paper gives no value; both presets use this project's choice.
    """

    name: str
    default: float | int | str | bool
    unit: str
    description: str
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    choices: tuple[str, ...] | None = None
    pattern: str | None = None
    pattern_hint: str = ""
    read_only: bool = False
    paper: object = SAME_AS_DEFAULT
    note: str = ""
    gap: bool = False

    def __post_init__(self) -> None:
        if type(self.default) not in _TYPE_NAMES:
            raise TypeError(f"{self.name}: unsupported default type {type(self.default).__name__}")
        # The declaration itself must be valid.
        self.validate(self.default)
        if self.paper is not SAME_AS_DEFAULT:
            self.validate(self.paper)

    @property
    def type_name(self) -> str:
        """``double``, ``integer``, ``string`` or ``bool``."""
        return _TYPE_NAMES[type(self.default)]

    @property
    def python_type(self) -> type:
        return type(self.default)

    def value_for(self, preset: str) -> float | int | str | bool:
        """Value of this parameter in preset ``default`` or ``paper``."""
        if preset == "default" or self.paper is SAME_AS_DEFAULT:
            return self.default
        if preset == "paper":
            return self.paper  # type: ignore[return-value]
        raise ParamError(f"unknown preset '{preset}' (choose default or paper)")

    def full_description(self) -> str:
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{self.description}{unit}"

    def validate(self, value: object) -> float | int | str | bool:
        """Return ``value`` coerced to the declared type, or raise :class:`ParamError`.

        An integer is accepted for a double (users type ``500``); a bool is never accepted
        for a number; a non-finite double is refused. The type is checked before any of the
        value is formatted: a message shows at most :func:`show_value` of it.
        """
        kind = self.python_type
        if kind is float:
            value = self._double(value)
        elif kind is int:
            value = self._integer(value)
        elif kind is bool:
            if not isinstance(value, bool):
                raise ParamError(f"parameter '{self.name}' expects a bool, got {_described(value)}")
            return value
        else:
            return self._string(value)
        self._check_range(value)
        return value

    def _double(self, value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = hint_for_text(value, "double") if isinstance(value, str) else ""
            raise ParamError(f"parameter '{self.name}' expects a double [{self.unit}], got "
                             f"{_described(value)}{hint}")
        try:
            value = float(value)
        except OverflowError:
            raise ParamError(f"parameter '{self.name}' = {show_value(value)} is out of range: "
                             f"beyond any double") from None
        word = non_finite_word(value)
        if word:
            raise ParamError(f"parameter '{self.name}': {word} is not a finite number (a double "
                             f"parameter must be finite)")
        return value

    def _integer(self, value: object) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            hint = hint_for_text(value, "integer") if isinstance(value, str) else \
                (f" ({non_finite_word(value)} is not a finite number)"
                 if non_finite_word(value) else "")
            raise ParamError(f"parameter '{self.name}' expects an integer, got "
                             f"{_described(value)}{hint}")
        return value

    def _string(self, value: object) -> str:
        if not isinstance(value, str):
            raise ParamError(f"parameter '{self.name}' expects a string, got {_described(value)}")
        if self.choices is not None and value not in self.choices:
            raise ParamError(f"parameter '{self.name}' must be one of {', '.join(self.choices)}; "
                             f"got {show_value(value)}")
        if self.pattern is not None and re.fullmatch(self.pattern, value) is None:
            raise ParamError(f"parameter '{self.name}' = {show_value(value)} is not valid: "
                             f"{self.pattern_hint or 'must match ' + self.pattern}")
        return value

    def _check_range(self, value: float | int) -> None:
        unit = f" {self.unit}" if self.unit not in ("", "1") else ""
        if self.min is not None and (value < self.min or (self.min_exclusive and value == self.min)):
            op = ">" if self.min_exclusive else ">="
            raise ParamError(f"parameter '{self.name}' = {show_value(value)} is out of range: "
                             f"must be {op} {self.min!r}{unit}")
        if self.max is not None and value > self.max:
            raise ParamError(f"parameter '{self.name}' = {show_value(value)} is out of range: "
                             f"must be <= {self.max!r}{unit}")


#: A consistency rule over a whole set of values; returns an error message or None.
Rule = Callable[[Mapping[str, object]], "str | None"]


@dataclass
class ParamGroup:
    """The parameters of one node (and of the core object it wraps).

    Parameters
    ----------
    node_name : str
        Default ROS node name; also the section name in the YAML files.
    specs : iterable of ParamSpec
    rules : iterable of Rule
        Cross-parameter consistency checks (for example ``phi1_final < phi1_initial``).
    title : str
        Heading used in the generated docs.
    """

    node_name: str
    specs: Iterable[ParamSpec]
    rules: Iterable[Rule] = ()
    title: str = ""
    by_name: dict[str, ParamSpec] = field(init=False)
    _valid_presets: dict[str, dict[str, object]] = field(init=False, default_factory=dict,
                                                         compare=False, repr=False)

    def __post_init__(self) -> None:
        self.specs = tuple(self.specs)
        self.rules = tuple(self.rules)
        self.by_name = {}
        for spec in self.specs:
            if spec.name in self.by_name:
                raise ValueError(f"{self.node_name}: parameter '{spec.name}' declared twice")
            self.by_name[spec.name] = spec
        for preset in ("default", "paper"):
            self.validate(self.preset(preset))

    def __contains__(self, name: str) -> bool:
        return name in self.by_name

    def __getitem__(self, name: str) -> ParamSpec:
        try:
            return self.by_name[name]
        except KeyError:
            raise ParamError(f"unknown parameter '{name}' for {self.node_name}") from None

    def names(self) -> list[str]:
        return [s.name for s in self.specs]

    def select(self, values: Mapping[str, object]) -> dict[str, object]:
        """The entries of ``values`` this group declares (a node's set -> its core's set)."""
        return {name: values[name] for name in self.by_name if name in values}

    def preset(self, preset: str = "default") -> dict[str, object]:
        """All values of a preset (``default`` or ``paper``)."""
        return {s.name: s.value_for(preset) for s in self.specs}

    def valid_preset(self, preset: str = "default") -> dict[str, object]:
        """:meth:`preset` with each value validated (not the rules), once per preset; a new
        copy each call (a study resolves thousands of runs from one preset)."""
        if preset not in self._valid_presets:
            self._valid_presets[preset] = self.validate(self.preset(preset), partial=True)
        return dict(self._valid_presets[preset])

    def validate(self, values: Mapping[str, object], partial: bool = False) -> dict[str, object]:
        """Validate a complete value set (or, with ``partial``, a subset to merge later).

        Returns the coerced values. Raises :class:`ParamError` naming the first problem:
        an unknown name, a wrong type, a value out of range or a violated rule.
        """
        out: dict[str, object] = {}
        for name, value in values.items():
            out[name] = self[name].validate(value)
        if not partial:
            missing = [n for n in self.by_name if n not in out]
            if missing:
                raise ParamError(f"{self.node_name}: missing parameters {', '.join(missing)}")
            for rule in self.rules:
                message = rule(out)
                if message:
                    raise ParamError(message)
        return out

    def merged(self, base: Mapping[str, object], changes: Mapping[str, object]) -> dict[str, object]:
        """Validate ``changes`` on a copy of ``base``, all-or-nothing; return the new set."""
        new = dict(base)
        new.update(self.validate(changes, partial=True))
        return self.validate(new)

    def changed(self, valid: Mapping[str, object], changes: Mapping[str, object]
                ) -> dict[str, object]:
        """:meth:`merged` for a ``valid`` set (one this group's :meth:`validate` returned, as
        a node's live snapshot): only ``changes`` and the rules are checked (a live change on
        another thread costs a few values, not the whole group)."""
        new = dict(valid)
        new.update(self.validate(changes, partial=True))
        for rule in self.rules:
            message = rule(new)
            if message:
                raise ParamError(message)
        return new


def less_than(small: str, large: str) -> Rule:
    """Rule ``values[small] < values[large]``."""

    def rule(values: Mapping[str, object]) -> str | None:
        if not values[small] < values[large]:  # type: ignore[operator]
            return (f"inconsistent parameters: '{small}' = {values[small]!r} must be smaller "
                    f"than '{large}' = {values[large]!r}")
        return None

    return rule
