"""The contest's handle names and its 7-handle result table.

The contest asks, besides the full xlsx files, for a short table of a few
handles at a few moments. This module names the handles the way the contest
templates do (the xlsx writer checks the templates against the same names),
formats times and values the way the result files do, and renders the table as
records (for JSON), Markdown and CSV.

The table layout follows the contest's paper tables: one row per quantity
(``龙头x (m)``, ``龙头y (m)``, ... for every handle, then ``龙头 (m/s)``, ...),
one column per moment (``0 s``, ``60 s``, ...), values with 6 decimals.
"""

from __future__ import annotations

import csv
import io
import math
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from experiments.atomic import atomic_write_json, atomic_write_text

__all__ = [
    "CONTEST_N_HANDLES",
    "CONTEST_TABLE_HANDLES",
    "DECIMALS",
    "format_value",
    "handle_label",
    "handle_table",
    "position_label",
    "require_finite",
    "speed_label",
    "table_csv",
    "table_handles",
    "table_grid",
    "table_markdown",
    "time_label",
    "write_table",
]

CONTEST_N_HANDLES = 224
"""Handles of the contest dragon: 223 benches, one more handle than benches."""

CONTEST_TABLE_HANDLES: tuple[int, ...] = (0, 1, 51, 101, 151, 201, 223)
"""Handles of the contest table: head, body benches 1, 51, 101, 151, 201, tail rear."""


def table_handles(n_handles: int) -> tuple[int, ...]:
    """The contest table's handles that a dragon with ``n_handles`` handles has.

    The head, the front handles of body benches 1, 51, 101, 151, 201 that
    exist (a body bench k has a front handle if k <= n_handles - 3), and the
    tail's rear handle, the last one: for the contest's 224 handles exactly
    :data:`CONTEST_TABLE_HANDLES`.
    """
    body = [k for k in CONTEST_TABLE_HANDLES[:-1] if k <= n_handles - 3]
    return (*body, n_handles - 1)


DECIMALS = 6
"""Decimals of every value in the result files and tables (the contest asks for 6)."""


def handle_label(k: int, n_handles: int = CONTEST_N_HANDLES) -> str:
    """Name handle ``k`` of a dragon with ``n_handles`` handles as the contest does.

    Parameters
    ----------
    k
        Handle index, 0 (the head's front handle) .. ``n_handles - 1`` (the
        tail's rear handle).
    n_handles
        Number of handles, at least 3 (head, tail front, tail rear).

    Returns
    -------
    str
        ``龙头`` for k = 0, ``第k节龙身`` (front handle of body bench k) for
        k = 1 .. n_handles - 3, ``龙尾`` (tail front handle) for
        k = n_handles - 2 and ``龙尾（后）`` (tail rear handle) for
        k = n_handles - 1.
    """
    if isinstance(n_handles, bool) or not isinstance(n_handles, (int, np.integer)):
        raise TypeError(f"n_handles must be an integer, got {n_handles!r}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise TypeError(f"handle index must be an integer, got {k!r}")
    if n_handles < 3:
        raise ValueError(f"n_handles must be >= 3, got {n_handles}")
    if not 0 <= k < n_handles:
        raise ValueError(f"handle index must be in [0, {n_handles - 1}], got {k}")
    if k == 0:
        return "龙头"
    if k == n_handles - 2:
        return "龙尾"
    if k == n_handles - 1:
        return "龙尾（后）"
    return f"第{k}节龙身"


def position_label(k: int, axis: str, n_handles: int = CONTEST_N_HANDLES) -> str:
    """Row label of a coordinate of handle ``k``, e.g. ``第1节龙身x (m)``.

    Parameters
    ----------
    k, n_handles
        As for :func:`handle_label`.
    axis
        ``"x"`` or ``"y"``.
    """
    if axis not in ("x", "y"):
        raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
    return f"{handle_label(k, n_handles)}{axis} (m)"


def speed_label(k: int, n_handles: int = CONTEST_N_HANDLES) -> str:
    """Row label of the speed of handle ``k``, e.g. ``第1节龙身 (m/s)``.

    The contest's xlsx templates write two spaces before ``(m/s)`` for most
    handles; the templates are filled, never relabelled, so the tables use the
    single space of the contest's paper tables.
    """
    return f"{handle_label(k, n_handles)} (m/s)"


def time_label(t: float) -> str:
    """Column label of the moment ``t`` in seconds, as in the templates.

    Whole seconds are written without decimals (``0 s``, ``-100 s``); any other
    moment with 6 decimals (``412.473838 s``), so that the label tells which
    moment the column holds to the precision of the values.
    """
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"time must be finite, got {t!r}")
    if t.is_integer():
        return f"{int(t)} s"
    return f"{t:.{DECIMALS}f} s"


def format_value(v: float) -> str:
    """Text of a value in a table: fixed 6 decimals, never ``-0.000000``.

    ``f"{v:.6f}"`` is correctly rounded, so it shows the same number as
    ``round(v, 6)``, the value stored in the xlsx files.
    """
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"value must be finite, got {v!r}")
    text = f"{v:.{DECIMALS}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def require_finite(name: str, values: Any) -> np.ndarray:
    """Return ``values`` as a float array, or raise if any entry is not finite.

    A NaN or an infinity in a result file would hide a failed computation;
    the writers refuse them and say where the first one is.

    Parameters
    ----------
    name
        What the values are, for the message.
    values
        Array-like of numbers.

    Raises
    ------
    ValueError
        Naming ``name``, the index and the value of the first non-finite entry.
    """
    array = np.asarray(values, dtype=float)
    bad = ~np.isfinite(array)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} contains {int(bad.sum())} non-finite value(s); the first is "
            f"{array[index]!r} at index {index}"
        )
    return array


@dataclass(frozen=True)
class _TableData:
    """Validated table input: the selected handles at the table's moments."""

    times: np.ndarray  # (n_times,)
    handles: tuple[int, ...]
    labels: tuple[str, ...]
    x: np.ndarray  # (n_selected, n_times), rows in ``handles`` order
    y: np.ndarray
    speed: np.ndarray
    n_handles: int


def _table_data(
    times: Any, x: Any, y: Any, speed: Any, handles: Sequence[int] | None
) -> _TableData:
    """Check the table input once for every output format.

    ``x``, ``y``, ``speed`` have shape ``(n_handles, n_times)`` with
    ``n_times = len(times)``; for a single moment (Task 2) ``times`` may be a
    scalar and the arrays may have shape ``(n_handles,)``.
    """
    times_array = require_finite("times", np.atleast_1d(times))
    if times_array.ndim != 1 or times_array.size == 0:
        raise ValueError(
            f"times must be a scalar or a non-empty 1-D array, got shape {times_array.shape}"
        )
    n_times = times_array.size
    arrays = {
        name: _table_array(name, values, n_times)
        for name, values in (("x", x), ("y", y), ("speed", speed))
    }
    shapes = {array.shape for array in arrays.values()}
    if len(shapes) != 1:
        raise ValueError(
            "x, y and speed must have the same shape, got "
            + ", ".join(f"{n} {a.shape}" for n, a in arrays.items())
        )
    n_handles = arrays["x"].shape[0]
    if handles is None:
        handles = table_handles(n_handles)
    selected = tuple(operator.index(k) for k in handles)
    if not selected:
        raise ValueError("handles must name at least one handle")
    labels = tuple(handle_label(k, n_handles) for k in selected)
    rows = list(selected)
    picked = {
        name: require_finite(f"{name} of the table handles", array[rows])
        for name, array in arrays.items()
    }
    return _TableData(
        times_array, selected, labels, picked["x"], picked["y"], picked["speed"], n_handles
    )


def _table_array(name: str, values: Any, n_times: int) -> np.ndarray:
    """``values`` as an ``(n_handles, n_times)`` float array, or a clear error."""
    array = np.asarray(values, dtype=float)
    if array.ndim == 1 and n_times == 1:
        array = array[:, np.newaxis]
    if array.ndim != 2 or array.shape[1] != n_times:
        raise ValueError(
            f"{name} must have shape (n_handles, {n_times}) to match times, got {np.shape(values)}"
        )
    return array


def handle_table(
    times: Any,
    x: Any,
    y: Any,
    speed: Any,
    handles: Sequence[int] | None = None,
) -> list[dict[str, Any]]:
    """The table as records, one per handle, at full precision.

    Parameters
    ----------
    times
        The table's moments in seconds, shape ``(n_times,)`` (or a scalar).
    x, y, speed
        Position (m) and speed (m/s) of every handle at those moments, shape
        ``(n_handles, n_times)`` (or ``(n_handles,)`` for a scalar ``times``).
        Select the table's moments before calling, e.g. ``x[:, ::60]``.
    handles
        Handle indices to tabulate, in table order; default :func:`table_handles`.

    Returns
    -------
    list of dict
        ``{"handle": k, "label": "龙头", "values": [{"time": t, "x": ...,
        "y": ..., "speed": ...}, ...]}`` per handle; plain Python numbers,
        unrounded, ready for :func:`experiments.atomic.atomic_write_json`.
    """
    data = _table_data(times, x, y, speed, handles)
    return [
        {
            "handle": k,
            "label": label,
            "values": [
                {"time": t, "x": xv, "y": yv, "speed": sv}
                for t, xv, yv, sv in zip(
                    data.times.tolist(),
                    data.x[i].tolist(),
                    data.y[i].tolist(),
                    data.speed[i].tolist(),
                    strict=True,
                )
            ],
        }
        for i, (k, label) in enumerate(zip(data.handles, data.labels, strict=True))
    ]


def table_grid(
    times: Any,
    x: Any,
    y: Any,
    speed: Any,
    handles: Sequence[int] | None = None,
) -> tuple[list[str], list[list[str]]]:
    """The table as text cells, the common source of the Markdown and CSV forms.

    Parameters
    ----------
    times, x, y, speed, handles
        As for :func:`handle_table`.

    Returns
    -------
    header : list of str
        ``""`` (the quantity column, unnamed as in the templates) followed by
        one :func:`time_label` per moment.
    rows : list of list of str
        ``[label, value, ...]``: first ``x`` then ``y`` of every handle, then
        the speed of every handle; values formatted by :func:`format_value`.
    """
    data = _table_data(times, x, y, speed, handles)
    header = [""] + [time_label(t) for t in data.times]
    rows: list[list[str]] = []
    for i, k in enumerate(data.handles):
        for axis, values in (("x", data.x[i]), ("y", data.y[i])):
            rows.append([position_label(k, axis, data.n_handles)] + _formatted(values))
    for i, k in enumerate(data.handles):
        rows.append([speed_label(k, data.n_handles)] + _formatted(data.speed[i]))
    return header, rows


def _formatted(values: np.ndarray) -> list[str]:
    return [format_value(v) for v in values.tolist()]


def table_markdown(
    times: Any,
    x: Any,
    y: Any,
    speed: Any,
    handles: Sequence[int] | None = None,
) -> str:
    """The table as a GitHub-flavoured Markdown table (values right-aligned).

    Parameters are as for :func:`handle_table`; the cells are those of
    :func:`table_grid`. The text ends with a newline.
    """
    header, rows = table_grid(times, x, y, speed, handles)
    lines = [
        _markdown_line(header),
        _markdown_line([":---"] + ["---:"] * (len(header) - 1)),
    ]
    lines.extend(_markdown_line(row) for row in rows)
    return "\n".join(lines) + "\n"


def _markdown_line(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def table_csv(
    times: Any,
    x: Any,
    y: Any,
    speed: Any,
    handles: Sequence[int] | None = None,
) -> str:
    """The table as CSV text (``\\n`` line ends), the cells of :func:`table_grid`."""
    header, rows = table_grid(times, x, y, speed, handles)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


_TEXT_RENDERERS: dict[str, Callable[..., str]] = {
    ".md": table_markdown,
    ".csv": table_csv,
}


def write_table(
    path: Path,
    times: Any,
    x: Any,
    y: Any,
    speed: Any,
    handles: Sequence[int] | None = None,
) -> Path:
    """Write the table to ``path`` atomically, in the format its suffix names.

    Parameters
    ----------
    path
        ``*.md`` (:func:`table_markdown`), ``*.csv`` (:func:`table_csv`) or
        ``*.json`` (the records of :func:`handle_table`, full precision).
    times, x, y, speed, handles
        As for :func:`handle_table`.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        return atomic_write_json(path, handle_table(times, x, y, speed, handles))
    if suffix not in _TEXT_RENDERERS:
        raise ValueError(f"unknown table format {path.suffix!r} of {path}; use .md, .csv or .json")
    return atomic_write_text(path, _TEXT_RENDERERS[suffix](times, x, y, speed, handles))
