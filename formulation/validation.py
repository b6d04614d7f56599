"""Input checks shared by every layer: one message format, one notion of "a number".

This module imports neither CasADi nor anything else of the project, so the
independent numpy modules (``solvers/independent/``) may use it without
sharing any solving code with the formulation.

Every check returns the value converted (a ``float`` or an ``int``) or raises
:class:`ValueError` whose message names the parameter, the allowed range with
its unit, and the value that was given, e.g.::

    pitch must be a finite number in (0, 100] m, got -0.5
"""

from __future__ import annotations

import dataclasses
import math
import numbers

__all__ = [
    "check_fields",
    "check_value",
    "describe_range",
    "field_spec",
    "require_integer",
    "require_number",
    "require_positive",
    "spec",
]


def describe_range(
    low: float, high: float, *, low_open: bool = True, high_open: bool = False
) -> str:
    """The interval ``(low, high]`` (or with other brackets) as text, ``> low`` if unbounded."""
    if high == math.inf:
        return f"> {low:g}" if low_open else f">= {low:g}"
    if low == -math.inf:
        return f"< {high:g}" if high_open else f"<= {high:g}"
    return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def _unit_text(unit: str) -> str:
    return "" if unit in ("", "1") else f" {unit}"


def require_number(
    name: str,
    value: object,
    low: float = -math.inf,
    high: float = math.inf,
    unit: str = "",
    *,
    low_open: bool = True,
    high_open: bool = False,
) -> float:
    """``value`` as a float if it is a finite real number in the interval, else ``ValueError``.

    Parameters
    ----------
    name
        The parameter's name as the user wrote it (``pitch``, ``head_speed``).
    value
        What was given. Booleans and strings are refused even though Python
        can convert them: ``True`` is not a pitch.
    low, high
        The interval's ends; ``low_open``/``high_open`` say whether the ends
        are excluded (default ``(low, high]``).
    unit
        The unit shown in the message (``m``, ``m/s``, ``s``; ``""`` for none).
    """
    allowed = describe_range(low, high, low_open=low_open, high_open=high_open)
    if allowed[0] in "([":
        allowed = f"in {allowed}"
    message = f"{name} must be a finite number {allowed}{_unit_text(unit)}, got {value!r}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(message)
    number = float(value)
    above = number > low if low_open else number >= low
    below = number < high if high_open else number <= high
    if not (math.isfinite(number) and above and below):
        raise ValueError(message)
    return number


def require_positive(name: str, value: object, unit: str = "", high: float = math.inf) -> float:
    """``value`` as a float in ``(0, high]``; the common case of :func:`require_number`."""
    return require_number(name, value, 0.0, high, unit)


def require_integer(name: str, value: object, low: int, high: int | None = None) -> int:
    """``value`` as an int in ``[low, high]`` (no upper end if ``high`` is None).

    Integral floats (``12.0``) are refused as well as booleans: a bench count
    written as ``12.5`` or ``true`` is a mistake worth naming.
    """
    allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
    message = f"{name} must be an integer {allowed}, got {value!r}"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(message)
    number = int(value)
    if number < low or (high is not None and number > high):
        raise ValueError(message)
    return number


def spec(
    help: str,
    unit: str = "",
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = True,
    high_open: bool = False,
    kind: type = float,
) -> dict:
    """The metadata of a validated dataclass field: its meaning, unit and allowed range.

    Use as ``pitch: float = field(default=0.55, metadata=spec("spiral pitch", "m", 0, 100))``.
    The same metadata generates the CLI option and its help, names the key in
    a scenario file, checks the value (:func:`check_fields`) and documents the
    JSON schema, so each default, range and unit is written once.

    Parameters
    ----------
    help
        What the field means, in a few words (the CLI's help text).
    unit
        Its unit (``m``, ``m/s``, ``s``, ``turns``; ``""`` for none).
    low, high, low_open, high_open
        The allowed interval, as for :func:`require_number`.
    kind
        ``float``, ``int`` (checked by :func:`require_integer` on ``[low, high]``)
        or ``bool``.
    """
    if kind not in (float, int, bool):
        raise TypeError(f"kind must be float, int or bool, got {kind!r}")
    return {
        "spec": {
            "help": help,
            "unit": unit,
            "low": low,
            "high": high,
            "low_open": low_open,
            "high_open": high_open,
            "kind": kind,
        }
    }


def field_spec(field: object) -> dict | None:
    """The :func:`spec` metadata of a ``dataclasses.Field``, or None if it has none."""
    return getattr(field, "metadata", {}).get("spec")


def check_value(name: str, value: object, field_metadata: dict) -> object:
    """``value`` checked against a field's :func:`spec` and converted to its kind."""
    kind = field_metadata["kind"]
    if kind is bool:
        if type(value).__name__ not in ("bool", "bool_"):  # Python's or numpy's, not 0 or 1
            raise ValueError(f"{name} must be true or false, got {value!r}")
        return bool(value)
    if kind is int:
        high = field_metadata["high"]
        return require_integer(
            name, value, int(field_metadata["low"]), None if high == math.inf else int(high)
        )
    return require_number(
        name,
        value,
        field_metadata["low"],
        field_metadata["high"],
        field_metadata["unit"],
        low_open=field_metadata["low_open"],
        high_open=field_metadata["high_open"],
    )


def check_fields(instance: object) -> None:
    """Check every :func:`spec` field of a (frozen) dataclass instance, in declaration order.

    Each value is replaced by its converted form (an ``int`` pitch becomes a
    ``float``), so that equal scenarios compare and hash equal whatever
    numeric type they were written with.
    """

    for item in dataclasses.fields(instance):
        metadata = field_spec(item)
        if metadata is None:
            continue
        checked = check_value(item.name, getattr(instance, item.name), metadata)
        object.__setattr__(instance, item.name, checked)
