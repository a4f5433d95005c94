"""Every YAML text the project reads, through one bounded loader with one-line errors.

Main entries: :func:`read_yaml` (a file: parameter files, study specs, plant files, bag
metadata), :func:`parse_yaml` (a text: QoS profile strings, a run's ``params.yaml`` already
read), :func:`read_value` and :func:`read_number` (a command-line text: ``--set`` values,
``scripts/param.sh set``, ``--duration``). What is read is YAML 1.1 as PyYAML's safe loader reads
it, with the number grammar of :mod:`axis_common.numbers`, and within bounds that keep a small
hostile file from taking the machine:

* at most :data:`MAX_BYTES` of text (1 MiB; config/default.yaml is about 10 KiB);
* at most :data:`MAX_VALUES` values once aliases are expanded: an alias counts the full size
  of what it names each time it is used, so the "billion laughs" file (nested anchors and
  aliases, 10^9 values from 600 bytes) is refused as soon as it passes the bound, in
  milliseconds, instead of growing to gigabytes in whatever formats or walks it later;
* nesting at most :data:`MAX_DEPTH` levels deep (aliases included), no recursive alias;
* a key given twice in one mapping is refused (YAML would keep the last one silently).

Every problem is a :class:`YamlError` (a :class:`~axis_common.paramspec.ParamError`): one line
``ORIGIN: what, where``. No rclpy.
"""
from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, ScalarNode, SequenceNode

from .numbers import FIRST_CHARS, SHORTHAND, hint_for_text, non_finite_word, out_of_double_range
from .paramspec import ParamError

__all__ = ["YamlError", "MAX_BYTES", "MAX_VALUES", "MAX_DEPTH", "parse_yaml", "read_yaml",
           "read_text", "read_value", "read_number"]

MAX_BYTES = 1 << 20  #: longest YAML text read [bytes] (1 MiB)
MAX_VALUES = 100_000  #: most values (scalars, lists, mappings) of a document, aliases expanded
MAX_DEPTH = 50  #: deepest nesting of a document, aliases expanded


class YamlError(ParamError):
    """A YAML text that is malformed (``malformed`` true), too big or outside the bounds; one
    line naming it."""

    def __init__(self, message: str, malformed: bool = False) -> None:
        super().__init__(message)
        self.malformed = malformed


class _Refused(ComposerError):
    """A document outside the bounds (values, depth) or with a recursive alias."""


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, bounded (see the module), refusing duplicate keys, reading the
    number grammar's shorthand (``5e-4``) as a double."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.measured: dict[int, tuple[int, int]] = {}  # id(node) -> (values, depth)
        self.level = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            node = super().compose_node(parent, index)  # refuses an undefined alias
            if id(node) not in self.measured:
                raise _Refused(None, None, "a recursive alias (it names a value that "
                               "contains it)", node.start_mark)
            return node
        self.level += 1
        if self.level > MAX_DEPTH:
            raise _Refused(None, None, f"nested deeper than {MAX_DEPTH} levels",
                           self.peek_event().start_mark)
        node = super().compose_node(parent, index)
        self.level -= 1
        self.measure(node)
        return node

    def measure(self, node) -> None:
        """Values and depth of ``node`` with its aliases expanded; over a bound: refused."""
        if isinstance(node, ScalarNode):
            values, depth = 1, 1
        else:
            children = node.value if isinstance(node, SequenceNode) else \
                [child for pair in node.value for child in pair]
            sizes = [self.measured[id(child)] for child in children]
            values = 1 + sum(v for v, _ in sizes)
            depth = 1 + max((d for _, d in sizes), default=0)
        if values > MAX_VALUES:
            raise _Refused(None, None, f"more than {MAX_VALUES} values once its aliases "
                           "are expanded (an alias counts what it names each time)",
                           node.start_mark)
        if depth > MAX_DEPTH:
            raise _Refused(None, None, f"nested deeper than {MAX_DEPTH} levels once its "
                           "aliases are expanded", node.start_mark)
        self.measured[id(node)] = (values, depth)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, MappingNode):
            seen = set()
            for key, _ in node.value:
                if isinstance(key, ScalarNode) and key.value != "<<":
                    if key.value in seen:
                        raise ConstructorError(None, None, f"duplicate key '{key.value[:80]}'",
                                               key.start_mark)
                    seen.add(key.value)
        return super().construct_mapping(node, deep)


_Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                              re.compile(f"^(?:{SHORTHAND.pattern})$"), list(FIRST_CHARS))


#: a one-word plain scalar: read without a parser (a study resolves thousands of --set items)
_PLAIN = re.compile(r"[A-Za-z0-9_.+-][A-Za-z0-9_.+/-]{0,63}")
_PLAIN_LOADER = _Loader("")


def _problem(exc: BaseException) -> str:
    """One line for a YAML error: what, at which line and column."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    problem = " ".join(f"{context + ', ' if context else ''}{problem}".split())[:200]
    if isinstance(exc, _Refused):
        return f"refused{where}: {problem}"
    return f"malformed YAML{where}: {problem}"


def parse_yaml(text: "str | bytes", origin: str, max_bytes: int = MAX_BYTES) -> object:
    """The document of ``text`` (UTF-8 if bytes). Raises :class:`YamlError`: ``origin:
    problem`` (``origin`` names the file or the argument)."""
    if len(text) > max_bytes or (isinstance(text, str) and len(text.encode()) > max_bytes):
        raise YamlError(f"{origin}: over the limit of {max_bytes} bytes")
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise YamlError(f"{origin}: not UTF-8 text ({exc.reason} at byte {exc.start})") \
                from None
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        raise YamlError(f"{origin}: {_problem(exc)}", not isinstance(exc, _Refused)) from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of over 4300 digits
        why = " ".join(str(exc).split(";")[0].split())[:200]
        raise YamlError(f"{origin}: malformed YAML: {why}", True) from None
    finally:
        loader.dispose()


def read_text(path: "str | os.PathLike", what: str, max_bytes: int = MAX_BYTES) -> str:
    """The UTF-8 text of ``path``, checked before it is read: a regular file (not a FIFO or a
    device), at most ``max_bytes``. Errors name ``what`` (``"parameter file '/p.yaml'"``)."""
    path = Path(path)
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO or device"
            raise YamlError(f"{what} is not a regular file ({kind})")
        if st.st_size > max_bytes:
            raise YamlError(f"{what} is {st.st_size} bytes, over the limit of {max_bytes} bytes"
                            f"{' (1 MiB)' if max_bytes == 1 << 20 else ''}")
        with path.open("rb") as f:
            raw = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise YamlError(f"{what} does not exist") from None
    except OSError as exc:
        raise YamlError(f"{what} cannot be read: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:
        raise YamlError(f"{what} grew over the limit of {max_bytes} bytes while read")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise YamlError(f"{what} is not UTF-8 text ({exc.reason} at byte {exc.start})") \
            from None


def read_yaml(path: "str | os.PathLike", what: str, max_bytes: int = MAX_BYTES) -> object:
    """:func:`parse_yaml` of :func:`read_text` ``(path, what, max_bytes)``."""
    return parse_yaml(read_text(path, what, max_bytes), what, max_bytes)


def read_value(text: str, origin: str) -> object:
    """A value given on a command line (``--set NAME=VALUE``, ``param.sh set``), read as
    YAML with the number grammar: ``500`` int, ``5e-4`` float, ``true`` bool, ``'0123'``
    (quoted) text; an empty text is '', a text YAML cannot parse is that text (as ``ros2 param
    set`` takes it). Raises :class:`YamlError` for a text outside the bounds."""
    if not text.strip():
        return ""
    if _PLAIN.fullmatch(text) and not text.startswith(("---", "...")) and text != "-":
        tag = _PLAIN_LOADER.resolve(ScalarNode, text, (True, False))
        constructor = _Loader.yaml_constructors[tag]  # what the loader does, without a stream
        try:
            return constructor(_PLAIN_LOADER, ScalarNode(tag, text))
        except ValueError:  # e.g. an integer of over 4300 digits: the loader's message
            pass
    try:
        return parse_yaml(text, origin)
    except YamlError as exc:
        if exc.malformed:
            return text
        raise


def read_number(text: str, what: str = "the value") -> "int | float":
    """A finite number on a command line, read with the number grammar. Raises ValueError
    with the reason: ``'abc' is not a number``, ``inf is not a finite number``, ..."""
    word = non_finite_word(text)
    if word:
        raise ValueError(f"{word} is not a finite number")
    if out_of_double_range(text.strip()):
        raise ValueError(f"{text.strip()[:40]} is beyond the range of a double")
    try:
        value = read_value(text, what)
    except YamlError:
        value = None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = hint_for_text(text, "double") if isinstance(value, str) else ""
        shown = text if len(text) <= 40 else text[:37] + "..."
        raise ValueError(f"'{shown}' is not a number{hint}")
    word = non_finite_word(value)
    if word:
        raise ValueError(f"{word} is not a finite number")
    return value
