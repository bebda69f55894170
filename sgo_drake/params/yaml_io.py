"""YAML in and out of the parameter dataclasses: bounded, checked loading and dumping."""

from __future__ import annotations

import dataclasses
import math
import re

from pydrake.systems.analysis import SimulatorConfig

from sgo_drake.params.fields import (ParameterTypeError, field_types, is_dataclass_type,
                                     short_repr)
from sgo_drake.params.simulator import copy_simulator_config, simulator_config_fields


# --------------------------------------------------------------------------------------
# YAML in and out: plain YAML data <-> the frozen dataclasses, checked on the way in.


#: A number spelt as a YAML string for a float field: YAML 1.1 reads ``1e-05``, ``1E+3``,
#: ``.5e2`` or ``+1e300`` (no dot, or no exponent sign) as strings.
_NUMBER_TEXT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _check_yaml_scalar(where: str, value, expected) -> None:
    """Raise ValueError naming ``where`` unless ``value`` reads faithfully as ``expected``
    (float, int, bool or str; :func:`_scalar` converts it).

    A float field also takes a string that looks like a number and parses to a finite
    float (YAML 1.1 reads ``1e-05`` as a string; converted with ``float()``); an int field
    takes an integral float (``3.0`` is stored as 3). Non-finite numbers (``.inf``,
    ``'1e400'``, ``'nan'``) are refused: every float parameter must be finite.
    """
    name = expected.__name__
    if expected is float and isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            number = None
        if number is not None and not math.isfinite(number):
            raise ValueError(f"{where} = {short_repr(value)} in YAML is invalid: expected a "
                             f"finite float (it reads as {number!r})")
        if number is not None and _NUMBER_TEXT.fullmatch(value.strip()):
            return
    elif expected in (float, int) and isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} in YAML is invalid: expected a finite "
                             f"{name}")
        if expected is float or value.is_integer():
            return
        raise ValueError(f"{where} = {value!r} in YAML is invalid: expected an int (an "
                         "integral number)")
    ok = isinstance(value, expected) and not (expected is not bool and isinstance(value, bool))
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok:
        raise ValueError(f"{where} = {short_repr(value)} in YAML has the wrong type: "
                         f"expected {name}")


def _check_keys(cls, data, path: str) -> None:
    """Reject unknown keys and values of the wrong type with their full path, before any
    dataclass is built."""
    if data is None:
        return
    if not isinstance(data, dict):
        raise ValueError(f"{path or cls.__name__} must be a mapping of fields, got "
                         f"{short_repr(data)}")
    hints = field_types(cls)
    for key, value in data.items():
        where = f"{path}.{key}" if path else key
        if key not in hints:
            raise ValueError(f"unknown key '{where}' in YAML: allowed keys of {cls.__name__} "
                             f"are {', '.join(sorted(hints))}")
        expected = hints[key]
        if (is_dataclass_type(expected) or expected is SimulatorConfig) and value is None:
            raise ValueError(f"{where} = null in YAML is invalid: expected a mapping of "
                             f"{expected.__name__} fields (or leave the key out)")
        if is_dataclass_type(expected):
            _check_keys(expected, value, where)
        elif expected in (float, int, bool, str):
            _check_yaml_scalar(where, value, expected)
        elif expected is SimulatorConfig:
            if not isinstance(value, dict):
                raise ValueError(f"{where} must be a mapping of fields, got "
                                 f"{short_repr(value)}")
            types = {f.name: f.type for f in SimulatorConfig.__fields__}
            for sub, sub_value in value.items():
                if sub not in types:
                    raise ValueError(f"unknown key '{where}.{sub}' in YAML: allowed keys of "
                                     f"SimulatorConfig are {', '.join(sorted(types))}")
                if types[sub] in (float, int, bool, str):
                    _check_yaml_scalar(f"{where}.{sub}", sub_value, types[sub])


def _to_plain(obj):
    """``obj`` (a parameter dataclass, a SimulatorConfig or a scalar) as plain YAML data:
    mappings in field order."""
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, SimulatorConfig):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in SimulatorConfig.__fields__}
    return obj


def _scalar(value, expected):
    """A YAML scalar that :func:`_check_yaml_scalar` accepted, as the field stores it: a
    float field takes ints and number strings, an int field integral floats."""
    if expected is float:
        return float(value)
    if expected is int:
        return int(value)
    return value


def _from_plain(cls, data, base):
    """``base`` (a ``cls``) with the fields that the checked YAML ``data`` names replaced;
    every dataclass is built again, so its validation runs."""
    if not data:
        return base
    hints = field_types(cls)
    changes = {}
    for key, value in data.items():
        expected, current = hints[key], getattr(base, key)
        if is_dataclass_type(expected):
            changes[key] = _from_plain(expected, value, current)
        elif expected is SimulatorConfig:
            config = copy_simulator_config(current)
            types = {f.name: f.type for f in SimulatorConfig.__fields__}
            for sub, sub_value in value.items():
                setattr(config, sub, _scalar(sub_value, types[sub]))
            changes[key] = config
        else:
            changes[key] = _scalar(value, expected)
    return dataclasses.replace(base, **changes)


#: Bounds of a YAML parameter input (a ``params.yaml`` is about 4 KiB, 400 YAML events and
#: 5 levels deep): larger or deeper input is refused before it is parsed.
MAX_YAML_BYTES = 1 << 20
MAX_YAML_EVENTS = 20_000
MAX_YAML_DEPTH = 32


class YamlInputError(ValueError):
    """YAML input that is refused before it is loaded: unreadable, too large, not valid
    YAML, or using aliases, anchors or tags. ``reason`` is the message without its source."""

    def __init__(self, source: str, reason: str, message: str | None = None):
        self.source, self.reason = source, reason
        super().__init__(message or f"{source}: {reason}")


def _mark_text(mark) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}"


def read_yaml_text(filename) -> str:
    """The text of the YAML file ``filename``, read without trusting it.

    Raises :class:`YamlInputError` (a ValueError) naming the file for a missing or
    unreadable file, a folder, more than :data:`MAX_YAML_BYTES` bytes or text that is not
    UTF-8. At most that many bytes (+1) are read: a device or pipe cannot make it read on.
    """
    import os

    source = os.fspath(filename)
    if os.path.isdir(source):
        raise YamlInputError(source, "is a folder, not a YAML file")
    try:
        with open(source, "rb") as fh:
            raw = fh.read(MAX_YAML_BYTES + 1)
    except OSError as err:
        raise YamlInputError(source, f"cannot be read: {err.strerror or err}") from None
    if len(raw) > MAX_YAML_BYTES:
        raise YamlInputError(source, f"is larger than {MAX_YAML_BYTES} bytes (1 MiB), the "
                             "limit of a parameter file (a params.yaml is about 4 KiB)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise YamlInputError(source, f"is not UTF-8 text: byte 0x{raw[err.start]:02x} at "
                             f"offset {err.start} (a parameter file is YAML text)") from None


def check_yaml_text(text: str, source: str = "YAML text") -> None:
    """Refuse YAML ``text`` that could be expensive or ambiguous to load, before loading.

    The text is parsed into events only (libyaml's parser where PyYAML has it; nothing is
    constructed): a syntax error, aliases and anchors (``&a``, ``*a``: a few hundred
    bytes of nested aliases expand to gigabytes, the "billion laughs"), tags (``!!python/
    object``, ``!foo``), a key given twice in one mapping (YAML keeps the last silently),
    more than :data:`MAX_YAML_EVENTS` events or more than
    :data:`MAX_YAML_DEPTH` nesting levels raise :class:`YamlInputError` naming ``source``
    and the line and column.
    """
    import yaml

    if not isinstance(text, str):
        raise ParameterTypeError(f"YAML data = {short_repr(text)} is invalid: expected a "
                                 f"str, got {type(text).__name__}")
    if len(text) > MAX_YAML_BYTES:
        raise YamlInputError(source, f"is larger than {MAX_YAML_BYTES} characters (1 MiB), "
                             "the limit of a parameter file")
    loader = getattr(yaml, "CSafeLoader", None) or yaml.SafeLoader
    depth = events = 0
    stack = []  # per open collection: [is_mapping, next node is a key, keys seen]
    try:
        for event in yaml.parse(text, Loader=loader):
            events += 1
            where = _mark_text(event.start_mark)
            if isinstance(event, yaml.NodeEvent) and stack and stack[-1][0]:
                parent = stack[-1]
                if parent[1] and isinstance(event, yaml.ScalarEvent):
                    if event.value in parent[2]:
                        raise YamlInputError(source, f"has the key {event.value!r} twice in "
                                             f"one mapping at {where}")
                    parent[2].add(event.value)
                parent[1] = not parent[1]
            if isinstance(event, yaml.AliasEvent):
                raise YamlInputError(source, f"YAML aliases are not allowed in parameter "
                                     f"files: alias *{event.anchor} at {where}")
            if getattr(event, "anchor", None) is not None:
                raise YamlInputError(source, f"YAML aliases are not allowed in parameter "
                                     f"files: anchor &{event.anchor} at {where}")
            if getattr(event, "tag", None) is not None:
                tag = event.tag.replace("tag:yaml.org,2002:", "!!")
                raise YamlInputError(source, f"YAML tags are not allowed in parameter files: "
                                     f"{short_repr(tag, 60)} at {where}")
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                stack.append([isinstance(event, yaml.MappingStartEvent), True, set()])
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise YamlInputError(source, f"is nested more than {MAX_YAML_DEPTH} "
                                         f"levels deep at {where}")
            elif isinstance(event, yaml.CollectionEndEvent):
                stack.pop()
                depth -= 1
            if events > MAX_YAML_EVENTS:
                raise YamlInputError(source, f"has more than {MAX_YAML_EVENTS} YAML nodes "
                                     f"(at {where}; a params.yaml has about 400)")
    except yaml.YAMLError as err:
        raise YamlInputError(source, f"is not valid YAML: {_yaml_error_text(err)}") from None


def _yaml_error_text(err) -> str:
    """PyYAML's error on one line: the problem, where, and the context it was in."""
    import yaml

    if not isinstance(err, yaml.MarkedYAMLError):
        return " ".join(str(err).split())
    text = err.problem or "syntax error"
    if err.problem_mark is not None:
        text += f" at {_mark_text(err.problem_mark)}"
    if err.context:
        text += f" ({err.context}"
        if err.context_mark is not None:
            text += f" at {_mark_text(err.context_mark)}"
        text += ")"
    return text


def parse_yaml(text: str, source: str = "YAML text"):
    """The raw data (dicts, lists, scalars) of YAML ``text`` after :func:`check_yaml_text`.

    Root-level keys starting with ``_`` are kept (pydrake's ``yaml_load`` would drop them
    silently), so that :func:`load_yaml` reports them as unknown keys.
    """
    import yaml
    from pydrake.common.yaml import yaml_load

    check_yaml_text(text, source)
    if not text.strip():
        return None  # no data
    try:
        return yaml_load(data=text, private=True)
    except (ArithmeticError, LookupError, RecursionError, TypeError, ValueError,
            yaml.YAMLError) as err:
        raise YamlInputError(source, f"cannot be loaded as YAML: {_yaml_error_text(err)}"
                             ) from None


def load_yaml(cls, *, data: str | None = None, filename=None, defaults=None,
              source: str | None = None):
    """Load an instance of the frozen dataclass ``cls`` from YAML text or a file.

    Fields missing from the YAML keep ``defaults`` (or the class defaults). Unknown keys and
    values of the wrong type or range raise ``ValueError`` naming the field.

    The input is bounded and checked before it is loaded (:func:`read_yaml_text`,
    :func:`check_yaml_text`): at most 1 MiB, valid YAML, no aliases, anchors or tags, not
    empty; these raise :class:`YamlInputError` (a ValueError). Every error about a file
    starts with its name (or ``source``, which names ``data`` for messages).
    """
    if (data is None) == (filename is None):
        raise ValueError("load_yaml needs exactly one of data= or filename=")
    if source is None and filename is not None:
        source = str(filename)
    text = read_yaml_text(filename) if filename is not None else data
    where = source or "YAML text"
    raw = parse_yaml(text, where)
    if raw is None:
        raise YamlInputError(where, f"is empty: expected a mapping of {cls.__name__} fields")
    try:
        _check_keys(cls, raw, "")
        return _from_plain(cls, raw, defaults if defaults is not None else cls())
    except ValueError as err:
        if source is None:
            raise
        kind = ParameterTypeError if isinstance(err, ParameterTypeError) else ValueError
        raise kind(f"{source}: {err}") from err


def dump_yaml(obj) -> str:
    """YAML text of a parameter dataclass (every field, reloadable by :func:`load_yaml`)."""
    import yaml

    return yaml.safe_dump(_to_plain(obj), sort_keys=False, default_flow_style=False)


def save_yaml(obj, filename) -> None:
    """Write :func:`dump_yaml` of ``obj`` to ``filename``."""
    from pathlib import Path

    Path(filename).write_text(dump_yaml(obj))


def replace_path(obj, dotted_key: str, value):
    """Copy of ``obj`` with the field at ``dotted_key`` (e.g. ``"rig.m_l"``) set to ``value``.

    Raises ValueError for an unknown key (listing the valid ones) or a value out of range.
    """
    head, _, rest = dotted_key.partition(".")
    names = [f.name for f in dataclasses.fields(obj)]
    if head not in names:
        raise ValueError(f"unknown key '{dotted_key}': valid keys of {type(obj).__name__} are "
                         f"{', '.join(names)}")
    current = getattr(obj, head)
    if rest:
        if dataclasses.is_dataclass(current):
            return dataclasses.replace(obj, **{head: replace_path(current, rest, value)})
        if isinstance(current, SimulatorConfig):
            cfg = copy_simulator_config(current)
            if rest not in simulator_config_fields():
                raise ValueError(f"unknown key '{dotted_key}' in SimulatorConfig: allowed keys "
                                 f"are {', '.join(simulator_config_fields())}")
            try:
                setattr(cfg, rest, value)
            except TypeError as err:
                raise ValueError(f"{dotted_key} = {value!r} has the wrong type: {err}") from err
            return dataclasses.replace(obj, **{head: cfg})
        raise ValueError(f"unknown key '{dotted_key}': '{head}' has no sub-fields")
    return dataclasses.replace(obj, **{head: value})


def parameter_table(obj, prefix: str = "") -> list[dict]:
    """Rows (key, value, unit, source, doc) of every field, for documentation."""
    rows = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            rows.extend(parameter_table(value, key + "."))
        elif f.metadata:
            rows.append(dict(key=key, value=value, unit=f.metadata["unit"],
                             source=f.metadata["source"], doc=f.metadata["doc"]))
    return rows
