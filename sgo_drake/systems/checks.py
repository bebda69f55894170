"""Argument checks shared by the systems and the diagram builders.

One line per bad input, naming the owner (class or function), the argument, what was
received and what is expected. A wrong params object raises
:class:`~sgo_drake.params.ParameterTypeError` (a TypeError, and a ValueError so that the
CLI's ``except ValueError`` reports it like any other bad value) up front, instead of an
AttributeError deep inside the law.

The checks accept exactly the objects the systems store, so scalar conversion
(``_construct_copy`` passes the original's attributes back) is unaffected.
"""

from __future__ import annotations

from sgo_drake.params import ParameterTypeError, short_repr


#: The hint of a missing or wrong ``operating_point`` argument.
OPERATING_POINT_HINT = "compute it with sgo_drake.params.operating_point(params, a_r)"


def _class_name(cls) -> str:
    return getattr(cls, "__name__", str(cls))


def expect_instance(owner: str, name: str, value, cls, *, optional: bool = False,
                    expected: str | None = None, hint: str = ""):
    """Return ``value`` if it is an instance of ``cls`` (a class or a tuple of classes).

    Else raise ParameterTypeError ``"<owner>: <name> = <value> is invalid: expected a
    <cls>, got <type>"``. ``optional``: None is accepted too (and said so). ``expected``
    overrides the expected class's name in the message; ``hint`` is appended after a ``;``.
    """
    if isinstance(value, cls) or (optional and value is None):
        return value
    if expected is None:
        classes = cls if isinstance(cls, tuple) else (cls,)
        expected = " or ".join(_class_name(c) for c in classes)
    article = "an" if expected[:1] in "AEIOU" else "a"
    none_text = " or None" if optional else ""
    hint_text = f"; {hint}" if hint else ""
    raise ParameterTypeError(f"{owner}: {name} = {short_repr(value)} is invalid: expected "
                             f"{article} {expected}{none_text}, got {type(value).__name__}"
                             f"{hint_text}")


def expect_instances(owner: str, *checks) -> None:
    """:func:`expect_instance` for each ``(name, value, cls)`` in ``checks``, in order."""
    for name, value, cls in checks:
        expect_instance(owner, name, value, cls)
