"""The one validator of a scenario file's tables: each table declared as a spec (key ->
:class:`Key`: its kind, range, unit, default, whether required), walked by :func:`read`.

Every problem is one exception naming the key (``error(key, problem)``, the parser's
:class:`~harness.errors.ScenarioError`), with the messages ``scenarios/README.md`` documents:
an unknown key lists the keys allowed there, a wrong type says what was expected and what was
given, a value out of range the bound. What depends on several keys (``settle_window``
shorter than the force step, a box key without a box...) stays the parsers' code.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

# Makes the exception for a key (its full dotted name) and a problem.
Error = Callable[[str, str], Exception]

KINDS = ("number", "integer", "bool", "string", "choice", "subset", "joint", "vector", "optional")


@dataclass(frozen=True)
class Key:
    """How one key of a table is read.

    Attributes:
        kind: ``number`` (a finite number), ``integer``, ``bool``, ``string``, ``choice`` (one
            of ``choices``), ``subset`` (a non-empty list of ``choices``, none repeated),
            ``joint`` (a number or one per joint), ``vector`` (``length`` numbers) or
            ``optional`` (a number, absent by default).
        default: the value when the key is absent (a joint value as its scalar); the
            dataclass the table fills holds the same.
        minimum: the smallest value allowed (each element's, for a joint or vector), or None.
        strict: the minimum itself is excluded.
        maximum: the largest value allowed (a bound on what can be meant), or None.
        why_maximum: the reason for the maximum, for the message and the documentation.
        unit: the unit, for the messages and the documentation.
        choices: the allowed values of a ``choice``.
        length: a vector's length.
        required: an absent key is refused (``is required``).
        wrong: a vector's one message for any problem (shape, type or range), formatted with
            ``value`` and ``length``; empty: ``must be a list of <length> numbers, got
            <value>`` for a wrong shape, an element's own message for a value out of range.
    """

    kind: str
    default: Any = None
    minimum: float | None = None
    strict: bool = False
    unit: str = ""
    choices: tuple[str, ...] = ()
    maximum: float | None = None
    why_maximum: str = ""
    length: int = 0
    required: bool = False
    wrong: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown kind {self.kind!r}; allowed: {', '.join(KINDS)}")


Spec = Mapping[str, Key]


def is_number(value: Any) -> bool:
    """A finite int or float, not a bool (TOML's true is no number)."""
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def table(data: Mapping[str, Any], key: str, allowed: tuple[str, ...] | Spec, error: Error) -> dict[str, Any]:
    """The table ``key`` (dotted: its last part is looked up in ``data``) of a document, {}
    when absent, with no key outside ``allowed``."""
    value = data.get(key.rsplit(".", 1)[-1], {})
    if not isinstance(value, dict):
        raise error(key, f"must be a table, got {type(value).__name__}")
    only(value, key, tuple(allowed), error)
    return value


def only(data: Mapping[str, Any], prefix: str, allowed: tuple[str, ...], error: Error) -> None:
    """Refuse a key of ``data`` not in ``allowed``, naming it ``<prefix>.<key>``."""
    for key in data:
        if key not in allowed:
            full = f"{prefix}.{key}" if prefix else key
            raise error(full, f"unknown key; allowed here: {', '.join(allowed)}")


def read(
    data: Mapping[str, Any], prefix: str, spec: Spec, error: Error, *, nv: int = 0, robot: str = ""
) -> dict[str, Any]:
    """The keys of a table that ``data`` sets, each checked by its :class:`Key` (a number as
    float, a joint or vector as a tuple); absent keys are left out, for the dataclass's
    defaults, unless required.

    Args:
        data: the table's keys and values.
        prefix: the table's dotted name, for the messages (``""`` for the document itself).
        spec: its keys.
        error: makes the exception for a key and a problem.
        nv: the robot's joints, the length of a joint value's list.
        robot: the robot's name, for the messages.

    Raises:
        Whatever ``error`` makes: an unknown key, a missing required one, a wrong type, a
            value out of range.
    """
    only(data, prefix, tuple(spec), error)
    values: dict[str, Any] = {}
    for name, key in spec.items():
        full = f"{prefix}.{name}" if prefix else name
        if name in data:
            values[name] = value(data[name], full, key, error, nv=nv, robot=robot)
        elif key.required:
            raise error(full, "is required")
    return values


def section(
    data: Mapping[str, Any], key: str, spec: Spec, error: Error, *, nv: int = 0, robot: str = ""
) -> dict[str, Any]:
    """:func:`read` of the table ``key`` of a document (see :func:`table`)."""
    return read(table(data, key, spec, error), key, spec, error, nv=nv, robot=robot)


def get(data: Mapping[str, Any], name: str, full: str, key: Key, error: Error, *, nv: int = 0) -> Any:
    """The value of ``name`` in ``data`` checked by ``key`` (named ``full``), its default when
    absent; ``is required`` when absent and required."""
    if name not in data:
        if key.required:
            raise error(full, "is required")
        return key.default
    return value(data[name], full, key, error, nv=nv)


def value(raw: Any, full: str, key: Key, error: Error, *, nv: int = 0, robot: str = "") -> Any:
    """One value checked by its :class:`Key` (see :func:`read`), named ``full``."""
    if key.kind == "choice":
        if raw not in key.choices:
            raise error(full, f"unknown value {raw!r}; allowed: {', '.join(key.choices)}")
        return raw
    if key.kind == "subset":
        if (
            not isinstance(raw, list)
            or not raw
            or any(v not in key.choices for v in raw)
            or len(set(raw)) != len(raw)
        ):
            raise error(
                full, f"must be a non-empty list among {list(key.choices)} without repeats, got {raw!r}"
            )
        return tuple(raw)
    if key.kind == "bool":
        if not isinstance(raw, bool):
            raise error(full, f"must be true or false, got {raw!r}")
        return raw
    if key.kind == "string":
        if not isinstance(raw, str):
            raise error(full, f"must be a string, got {raw!r}")
        return raw
    if key.kind == "integer":
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise error(full, f"must be an integer, got {raw!r}")
        if key.minimum is not None and raw < key.minimum:
            raise error(full, f"must be >= {key.minimum:g}, got {raw!r}")
        _at_most(raw, full, key, error)
        return raw
    if key.kind == "vector":
        shaped = isinstance(raw, list) and len(raw) == key.length and all(is_number(v) for v in raw)
        if not shaped or (key.wrong and not all(_in_range(v, key) for v in raw)):
            wrong = key.wrong or "must be a list of {length} numbers, got {value!r}"
            raise error(full, wrong.format(value=raw, length=key.length))
        return tuple(_number(v, full, key, error) for v in raw)
    if key.kind == "joint" and isinstance(raw, list):
        if len(raw) != nv:
            raise error(
                full,
                f"must be a number or a list of {nv} numbers (one per joint: {robot} has {nv}), "
                f"got {len(raw)} values",
            )
        return tuple(_number(v, full, key, error) for v in raw)
    return _number(raw, full, key, error)  # number, optional, a joint's scalar


def _number(raw: Any, full: str, key: Key, error: Error) -> float:
    unit = f" [{key.unit}]" if key.unit else ""
    if not is_number(raw):
        raise error(full, f"must be a number{unit}, got {raw!r}")
    if key.minimum is not None and (raw < key.minimum or (key.strict and raw == key.minimum)):
        raise error(full, f"must be {'>' if key.strict else '>='} {key.minimum:g}{unit}, got {raw!r}")
    _at_most(raw, full, key, error)
    return float(raw)


def _in_range(raw: float, key: Key) -> bool:
    above = key.minimum is None or raw > key.minimum or (raw == key.minimum and not key.strict)
    return above and (key.maximum is None or raw <= key.maximum)


def _at_most(raw: float, full: str, key: Key, error: Error) -> None:
    if key.maximum is not None and raw > key.maximum:
        raise error(full, f"must be <= {key.maximum:g} ({key.why_maximum}), got {raw!r}")
