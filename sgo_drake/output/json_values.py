"""The package's one JSON convention.

Every JSON file of the package (``metrics.json``, ``comparison.json``,
``summary.json``, ``margins.json``) follows one rule, applied by :func:`json_value` and
:func:`dumps_json`: finite numbers are JSON numbers; ``+inf`` and ``-inf`` are the strings
``"inf"`` and ``"-inf"`` (e.g. a gain margin without a phase crossover); ``null`` is an
undefined or missing value (nan, None: e.g. a crossover frequency that does not exist);
numpy scalars and arrays become numbers and lists. :func:`from_json_value` reads a number
back (``"inf"`` -> inf, ``null`` -> nan).
"""

from __future__ import annotations

import json
import math
import os


#: The ``encoding`` note that JSON files carry (see the module docstring).
JSON_ENCODING = "numbers; inf/-inf as the strings \"inf\"/\"-inf\"; null = undefined or missing"


# ----------------------------------------------------------------------------------------
# JSON


def json_value(v):
    """``v`` in the package's JSON convention (see the module docstring), recursively.

    Finite floats stay numbers, ``inf``/``-inf`` become ``"inf"``/``"-inf"``, nan becomes
    None (``null``); numpy scalars and arrays become Python numbers and lists; dicts, lists
    and tuples are converted element by element; paths become strings.
    """
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, float):
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return float(v)
    if isinstance(v, int):
        return int(v)
    if isinstance(v, dict):
        return {k: json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_value(x) for x in v]
    if hasattr(v, "dtype") and hasattr(v, "tolist"):  # numpy scalar or array
        return json_value(v.tolist())
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    return v  # anything else: json.dumps decides (and raises for unknown types)


def dumps_json(obj, indent: int | None = 2, **kwargs) -> str:
    """``json.dumps`` of :func:`json_value` of ``obj`` (strict: a stray nan would raise)."""
    return json.dumps(json_value(obj), indent=indent, allow_nan=False, **kwargs)


def from_json_value(v):
    """A number read back from the convention: ``"inf"``/``"-inf"`` -> +-inf, None -> nan."""
    if v is None:
        return math.nan
    if v == "inf":
        return math.inf
    if v == "-inf":
        return -math.inf
    return v
