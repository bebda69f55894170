"""Field helpers and validation of the parameter dataclasses.

:func:`p` declares a field with its unit, source and allowed range; :class:`Validated`
(the base of every parameter class) checks each field's type and range in
``__post_init__`` and raises ``ValueError`` naming the field, the value and the range.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import typing
from dataclasses import field

import numpy as np
from pydrake.systems.analysis import SimulatorConfig


# --------------------------------------------------------------------------------------
# Field helpers: one place for unit, source and allowed range.


def p(default, unit="", source="", doc="", lo=None, hi=None, lo_open=False,
      hi_open=False, choices=None):
    """A parameter field with unit, source and allowed range in its metadata."""
    meta = dict(unit=unit, source=source, doc=doc, lo=lo, hi=hi, lo_open=lo_open,
                hi_open=hi_open, choices=choices)
    return field(default=default, metadata=meta)


def _num_text(v) -> str:
    return str(v) if isinstance(v, int) else f"{v:g}"


def range_text(meta) -> str:
    if meta["choices"] is not None:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta["lo"], meta["hi"]
    left = "-inf" if lo is None else _num_text(lo)
    right = "inf" if hi is None else _num_text(hi)
    lb = "(" if (lo is None or meta["lo_open"]) else "["
    rb = ")" if (hi is None or meta["hi_open"]) else "]"
    return f"{lb}{left}, {right}{rb}"


class ParameterTypeError(TypeError, ValueError):
    """A field holds a value of the wrong kind (e.g. ``SgoParams.rig = None``).

    A TypeError, and also a ValueError so that callers reporting bad input by catching
    ValueError (the CLI) give it one line like any other bad value.
    """


def short_repr(value, limit: int = 80) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def fail(cls_name, name, value, allowed, unit=""):
    unit_text = f" {unit}" if unit and unit != "-" else ""
    raise ValueError(f"{cls_name}.{name} = {short_repr(value)} is invalid: allowed range is "
                     f"{allowed}{unit_text}")


def fail_type(cls_name, name, value, expected):
    article = "an" if expected.__name__[:1] in "AEIOU" else "a"
    raise ParameterTypeError(
        f"{cls_name}.{name} = {short_repr(value)} is invalid: expected {article} "
        f"{expected.__name__}, got {type(value).__name__}")


def check_divisor(cls_name, name, formula, compute, inputs, unit="", why=""):
    """Raise ValueError unless the derived quantity ``name`` is finite and > 0.

    For quantities a law divides by (or that must stay finite): ``compute()`` gives the
    value; ``inputs`` lists the fields it is made of, for the message.
    """
    try:
        value = compute()
        value_text = f"{value:g}" + (f" {unit}" if unit else "")
    except (ZeroDivisionError, OverflowError) as err:
        value, value_text = math.nan, ("undefined (overflow)" if isinstance(err, OverflowError)
                                       else "undefined (division by zero)")
    if not (math.isfinite(value) and value > 0):
        unit_text = f" {unit}" if unit else ""
        why_text = f"; {why}" if why else ""
        raise ValueError(f"{cls_name}.{name} = {formula} = {value_text} is invalid: "
                         f"allowed range is a finite number in (0, inf){unit_text} "
                         f"(from {inputs}){why_text}")


def check_choice(name: str, value, allowed) -> None:
    """Raise ValueError naming ``name``, ``value`` and the allowed values if not allowed."""
    allowed = list(allowed)
    if value not in allowed:
        raise ValueError(f"{name} = {value!r} is invalid: allowed values are "
                         f"{', '.join(str(a) for a in allowed)}")


def _is_real(value) -> bool:
    """A real number (int, float, numpy scalars, Fraction), but not a bool / numpy.bool_."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_dataclass_type(tp) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


_FIELD_TYPES: dict = {}


def field_types(cls) -> dict:
    """The resolved type hints of ``cls`` (cached; every construction validates)."""
    if cls not in _FIELD_TYPES:
        _FIELD_TYPES[cls] = typing.get_type_hints(cls)
    return _FIELD_TYPES[cls]


def _coerce_number(cls_name, name, value, kind, meta):
    """``value`` as a Python ``kind`` (float or int), or ValueError naming the field."""
    ranged = meta["lo"] is not None or meta["hi"] is not None
    wanted = ("an integer" if kind is int else "a finite number") + \
        (" in " + range_text(meta) if ranged else "")
    if not _is_real(value):
        fail(cls_name, name, value, wanted, meta["unit"])
    if kind is int and isinstance(value, numbers.Integral):
        return int(value)
    try:
        as_float = float(value)
    except (OverflowError, TypeError, ValueError):
        as_float = math.nan
    if not math.isfinite(as_float):
        fail(cls_name, name, value, wanted, meta["unit"])
    if kind is int:
        if not as_float.is_integer():
            fail(cls_name, name, value, wanted + " (no fractional part)", meta["unit"])
        return int(as_float)
    return as_float


def _validate_fields(obj) -> None:
    """Check every field's type and range; store numbers as the declared Python type.

    A dataclass-typed field (and ``SimulatorConfig``) must hold an instance of its class
    (else :class:`ParameterTypeError`). A float field takes any real number (numpy scalars
    included, bools excluded) and stores a Python float; an int field takes an integral
    real number and stores a Python int; bool and str fields store Python bool / str. The
    classes are frozen, so the converted value is set with ``object.__setattr__``.
    """
    cls_name = type(obj).__name__
    hints = field_types(type(obj))
    for f in dataclasses.fields(obj):
        expected = hints.get(f.name)
        value = getattr(obj, f.name)
        if is_dataclass_type(expected) or expected is SimulatorConfig:
            if not isinstance(value, expected):
                fail_type(cls_name, f.name, value, expected)
            continue
        meta = f.metadata
        if not meta:
            continue
        original = value
        if expected is bool:
            if not isinstance(value, (bool, np.bool_)):
                fail(cls_name, f.name, value, range_text(meta))
            value = bool(value)
        elif expected is str:
            if not isinstance(value, str):
                fail(cls_name, f.name, value, range_text(meta))
            value = str(value)
        elif expected in (float, int):
            value = _coerce_number(cls_name, f.name, value, expected, meta)
        if type(value) is not type(original):
            object.__setattr__(obj, f.name, value)
        if meta.get("choices") is not None:
            if value not in meta["choices"]:
                fail(cls_name, f.name, value, range_text(meta))
            continue
        lo, hi = meta["lo"], meta["hi"]
        bad = (lo is not None and (value < lo or (meta["lo_open"] and value == lo))) or \
              (hi is not None and (value > hi or (meta["hi_open"] and value == hi)))
        if bad:
            fail(cls_name, f.name, value, range_text(meta), meta["unit"])


class Validated:
    def __post_init__(self):
        _validate_fields(self)
        self._check_relations()

    def _check_relations(self) -> None:
        """Cross-field checks; overridden where needed."""
