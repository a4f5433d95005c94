"""The number grammar: how every command line and parameter path of the project reads a value.

Stated once, here (:data:`GRAMMAR`; docs/PARAMETERS.md, "How values are read", is generated
from it). The YAML loader (:mod:`axis_common.yaml_io`) and the command lines (``--set``,
``--duration``, ``scripts/param.sh``) apply it; the validators (:mod:`axis_common.paramspec`)
use :func:`hint_for_text` to say what to write instead. Main entries: :data:`GRAMMAR`,
:data:`SHORTHAND`, :func:`yaml11_float_text`, :func:`hint_for_text`,
:func:`non_finite_word`. No rclpy.
"""
from __future__ import annotations

import math
import re

from yaml.nodes import ScalarNode
from yaml.resolver import Resolver

__all__ = ["GRAMMAR", "SHORTHAND", "FIRST_CHARS", "yaml11_tag", "yaml11_float_text",
           "hint_for_text", "non_finite_word", "out_of_double_range"]

GRAMMAR = (
    "Every value the project reads (a parameter file, `--set [NODE/]NAME=VALUE`, "
    "`scripts/param.sh set`, a study spec, and the numbers of the command lines such as "
    "`--duration`) is read as YAML 1.1 reads a plain scalar (PyYAML, `ros2 param set`), with "
    "one addition:",
    "",
    "- an integer: `500`, `-3`. YAML 1.1 also reads `0x1f`, `017` (octal: 15), `1_000` and "
    "`1:30` (base 60: 90) as integers: avoid them;",
    "- a double has a dot: `0.5`, `5.0`, `.5`; in YAML 1.1 an exponent needs the dot and a "
    "sign: `5.0e-4`, `1.0e+31`;",
    "- the addition: a decimal number with an exponent but without the dot or without the "
    "sign (`5e-4`, `1e31`, `1.0e31`, `2E+3`) is that double too (YAML 1.1 reads it as text; "
    "rcl's parameter-file parser reads it as a double);",
    "- `.inf`, `-.inf` and `.nan` are YAML's infinities and NaN, `inf` and `nan` are text: no "
    "parameter and no duration takes either, the refusal says so (`inf is not a finite "
    "number`);",
    "- `true` / `false` (YAML 1.1 also: `yes`, `no`, `on`, `off`) are bools; quote a text that "
    "would read as something else: `--set reference_gen/run_id=\"'0123'\"`.",
    "",
    "The one path without the addition is a live `ros2 param set` (ros2cli reads plain YAML "
    "1.1): there `5e-4` arrives as text and is refused with the form to write instead "
    "(`5.0e-4`). `scripts/param.sh set` reads the grammar above.",
)

#: A decimal number with an exponent that plain YAML 1.1 reads as text (no dot, or no sign in
#: the exponent): the project reads it as a double (YAML 1.1's own doubles match it too).
SHORTHAND = re.compile(r"(?P<sign>[-+]?)(?P<mantissa>[0-9]+(?:\.[0-9]*)?|\.[0-9]+)"
                       r"[eE](?P<esign>[-+]?)(?P<exp>[0-9]+)")

#: The characters a :data:`SHORTHAND` text can start with (a YAML implicit resolver's keys).
FIRST_CHARS = "-+0123456789."

_NON_FINITE = re.compile(r"[-+]?\.?(inf|infinity|nan)", re.IGNORECASE)
_YAML11_FLOAT = "tag:yaml.org,2002:float"
_YAML11_INT = "tag:yaml.org,2002:int"
_RESOLVER = Resolver()
_ARTICLE = {"double": "a double", "integer": "an integer"}
_MAX_TEXT = 40  # longest number text quoted back in a message


def yaml11_tag(text: str) -> str:
    """The tag plain YAML 1.1 (PyYAML's resolver, what ``ros2 param set`` uses) gives the plain
    scalar ``text``: ``tag:yaml.org,2002:float``, ``...:int``, ``...:str``, ..."""
    return _RESOLVER.resolve(ScalarNode, text, (True, False))


def non_finite_word(value: object) -> str | None:
    """``'inf'``, ``'-inf'`` or ``'nan'`` if ``value`` is a non-finite float or a text naming
    one (``inf``, ``.inf``, ``Infinity``, ``nan``, ...), else None."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, str) and len(value) <= 12:
        m = _NON_FINITE.fullmatch(value.strip())
        if m:
            word = "nan" if m.group(1).lower() == "nan" else "inf"
            return "-" + word if value.strip().startswith("-") and word == "inf" else word
    return None


def out_of_double_range(text: str) -> bool:
    """True if ``text`` is a decimal number beyond the largest double (``1e400``)."""
    if not isinstance(text, str) or len(text) > 400 or non_finite_word(text):
        return False
    try:
        return math.isinf(float(text))
    except ValueError:
        return False


def yaml11_float_text(text: str) -> str | None:
    """What to write instead of ``text`` so that plain YAML 1.1 reads the same double:
    ``5e-4`` -> ``5.0e-4``, ``1e31`` and ``1.0e31`` -> ``1.0e+31``; None if ``text`` is not a
    finite decimal number. The answer is checked: YAML 1.1 reads it as a double equal to
    ``float(text)``."""
    text = text.strip()
    m = SHORTHAND.fullmatch(text)
    try:
        number = float(text)
    except ValueError:
        return None
    if not math.isfinite(number) or non_finite_word(text):
        return None
    candidates = []
    if m:
        whole, _, frac = m["mantissa"].partition(".")
        candidates.append(f"{m['sign']}{whole or '0'}.{frac or '0'}e{m['esign'] or '+'}"
                          f"{m['exp']}")
    candidates.append(_yaml11_repr(number))
    for candidate in candidates:
        if yaml11_tag(candidate) == _YAML11_FLOAT and float(candidate) == number:
            return candidate
    return None  # pragma: no cover - _yaml11_repr always reads back


def _yaml11_repr(number: float) -> str:
    text = repr(number)
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    if e and exponent[0] not in "+-":
        exponent = "+" + exponent
    return f"{mantissa}e{exponent}" if e else mantissa


def hint_for_text(text: str, kind: str) -> str:
    """Why the text ``text`` given for a ``kind`` (``double``/``integer``) parameter is not a
    number, and what to write instead, as ``' (...)'``; '' when there is nothing to say. Every
    suggestion is itself a number in plain YAML 1.1, and so in this grammar."""
    if not isinstance(text, str) or len(text) > 400:
        return ""
    stripped = text.strip()
    shown = stripped[:_MAX_TEXT]
    word = non_finite_word(text)
    if word:
        return f" ({word} is not a finite number: {_ARTICLE[kind]} parameter must be finite)"
    if out_of_double_range(stripped):
        return f" ({shown} is beyond the range of a double, about 1.8e+308)"
    if yaml11_tag(stripped) in (_YAML11_FLOAT, _YAML11_INT):
        return f" (a quoted text: write the number {shown} without quotes)"
    suggestion = yaml11_float_text(stripped)
    if suggestion is None:
        return ""
    if kind == "integer":
        number = float(stripped)
        if not number.is_integer() or abs(number) > 2 ** 53:
            return f" ({shown} is not an integer)"
        suggestion = str(int(number))
    return f" (plain YAML 1.1, as in ros2 param set, reads '{shown}' as text: write {suggestion})"
