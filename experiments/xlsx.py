"""Fill the contest's xlsx templates with positions and speeds.

The contest hands out ``result1.xlsx``, ``result2.xlsx`` and ``result4.xlsx``
with every label in place and the number cells empty; the answer is the same
workbook with the numbers filled in. This module fills them.

Why not openpyxl
----------------
Loading ``result1.xlsx`` with openpyxl, setting its 202 272 number cells and
saving it takes about 3 s, and rewrites every part of the workbook (styles,
shared strings, sheet XML) in openpyxl's own way. An xlsx file is a zip of XML
parts, and only the sheet parts change. So this module copies every zip
member of the template unchanged except those sheets; in each sheet it keeps
everything outside the number area byte for byte (labels, shared-string
references, styles, column widths, page setup) and writes the number cells,
``<c r="B2" s="1"><v>8.800000</v></c>``, itself, keeping the template cell's
style. That takes about 0.5 s. The tests read the result back with openpyxl,
an independent reader.

Layout
------
A template sheet has labels in row 1 (columns B, C, ...: one per moment, or
the three quantities of ``result2``) and in column A (rows 2, 3, ...: one per
handle or per handle coordinate); the number area is the rectangle they
span. The writer checks that the rectangle has exactly the shape of the data
and that every row label names the handle (and coordinate) the row receives,
so a wrong template or transposed data cannot be written silently.
"""

from __future__ import annotations

import functools
import html
import posixpath
import re
import zipfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np

from experiments.atomic import atomic_write
from experiments.tables import (
    DECIMALS,
    handle_label,
    position_label,
    require_finite,
    speed_label,
)

__all__ = [
    "POSITION_SHEET",
    "SNAPSHOT_COLUMNS",
    "SPEED_SHEET",
    "template_path",
    "write_motion_workbook",
    "write_snapshot_workbook",
]

POSITION_SHEET = "位置"
"""Sheet of ``result1``/``result4`` with rows ``x`` and ``y`` of every handle."""

SPEED_SHEET = "速度"
"""Sheet of ``result1``/``result4`` with one row of speeds per handle."""

SNAPSHOT_COLUMNS = ("横坐标x (m)", "纵坐标y (m)", "速度 (m/s)")
"""Column labels (B, C, D) of ``result2``: x, y and speed of each handle."""

_OFFICE_REL = "http://schemas.openxmlformats.org/officeDocument/2006/relationships"
_PACKAGE_REL = "http://schemas.openxmlformats.org/package/2006/relationships"
_MAIN = "http://schemas.openxmlformats.org/spreadsheetml/2006/main"
_RELS_ROOT = "_rels/.rels"
_COMPRESS_LEVEL = 1

_SHEET_DATA = re.compile(r"<sheetData\b[^>]*?(?:/>|>(?P<body>.*?)</sheetData>)", re.S)
_ROW = re.compile(r"<row\b(?P<attrs>[^>]*?)(?:/>|>(?P<body>.*?)</row>)", re.S)
_CELL = re.compile(r"<c\b(?P<attrs>[^>]*?)(?:/>|>(?P<body>.*?)</c>)", re.S)
_ATTR = re.compile(r"""([\w:.-]+)\s*=\s*(?:"([^"]*)"|'([^']*)')""")
_SPANS = re.compile(r"""\sspans\s*=\s*(?:"[^"]*"|'[^']*')""")
_CELL_FIELDS = re.compile(
    r"""(<c\b(?:(?=[^>]*?\sr\s*=\s*["']([A-Z]+))|)(?:(?=[^>]*?\ss\s*=\s*["'](\d+))|)"""
    r"[^>]*?(?:/>|>.*?</c>))",
    re.S,
)
_SHARED_ITEM = re.compile(r"<si\b[^>]*?(?:/>|>(?P<body>.*?)</si>)", re.S)
_TEXT = re.compile(r"<t\b[^>]*?(?:/>|>(?P<text>.*?)</t>)", re.S)
_PHONETIC = re.compile(r"<rPh\b.*?</rPh>", re.S)
_VALUE = re.compile(r"<v\b[^>]*?(?:/>|>(?P<text>.*?)</v>)", re.S)


def template_path(name: str) -> Path:
    """Path of a contest template shipped with the package, e.g. ``result1.xlsx``."""
    path = resources.files("experiments") / "templates" / name
    if not isinstance(path, Path):
        raise RuntimeError(f"templates must be installed as files, found {path!r}")
    if not path.is_file():
        raise FileNotFoundError(f"no template {name!r} in {path.parent}")
    return path


# ---------------------------------------------------------------------------
# What to write


@dataclass(frozen=True)
class _SheetFill:
    """The numbers for one template sheet and the labels they belong under.

    ``values[i, j]`` goes to row ``2 + i``, column ``2 + j`` (B is column 2).
    ``row_labels[i]`` is the label column A must show in row ``2 + i`` and
    ``column_labels[j]``, if given, the label row 1 must show in column
    ``2 + j``; both are compared with all whitespace removed, since the
    templates space their labels irregularly (``第1节龙身  (m/s)``).
    """

    sheet: str | int  # sheet name, or position in the workbook's sheet order
    values: np.ndarray  # (n_rows, n_columns), finite
    row_labels: Sequence[str]
    column_labels: Sequence[str] | None
    origin: str  # where the values come from, for error messages


def write_motion_workbook(
    template: Path, out: Path, x: np.ndarray, y: np.ndarray, speed: np.ndarray
) -> None:
    """Fill a motion template (``result1.xlsx``, ``result4.xlsx``) and save it.

    Parameters
    ----------
    template
        The template workbook, with sheets ``位置`` and ``速度``.
    out
        The file to write (atomically: on any error it is left as it was).
    x, y, speed
        Position (m) and speed (m/s) of handle k at the template's j-th moment
        in ``[k, j]``; shape ``(n_handles, n_times)``.

    Raises
    ------
    ValueError
        If the arrays differ in shape, contain a NaN or an infinity, or do not
        match the template: ``位置`` must label exactly ``2 * n_handles`` rows
        (``x`` then ``y`` of each handle, in handle order) and ``速度``
        ``n_handles`` rows, both ``n_times`` time columns.

    Notes
    -----
    Sheet ``位置`` gets ``x[k]`` in row ``2 + 2k`` and ``y[k]`` in row
    ``3 + 2k``, sheet ``速度`` gets ``speed[k]`` in row ``2 + k``; column B
    onward are the template's time columns in order. Each value is stored as
    the number ``round(v, 6)``.
    """
    x, y, speed = _same_shape_arrays(x, y, speed, ndim=2)
    n_handles = x.shape[0]
    origin = f"x, y, speed of shape {x.shape}"
    position = np.empty((2 * n_handles, x.shape[1]))
    position[0::2] = x
    position[1::2] = y
    fills = [
        _SheetFill(
            POSITION_SHEET,
            position,
            [position_label(k, a, n_handles) for k in range(n_handles) for a in "xy"],
            None,
            origin + " (an x and a y row per handle)",
        ),
        _SheetFill(
            SPEED_SHEET,
            speed,
            [speed_label(k, n_handles) for k in range(n_handles)],
            None,
            origin,
        ),
    ]
    _write_workbook(Path(template), Path(out), fills)


def write_snapshot_workbook(
    template: Path, out: Path, x: np.ndarray, y: np.ndarray, speed: np.ndarray
) -> None:
    """Fill the one-moment template (``result2.xlsx``) and save it.

    Parameters
    ----------
    template
        The template workbook; its first sheet is filled.
    out
        The file to write (atomically: on any error it is left as it was).
    x, y, speed
        Position (m) and speed (m/s) of every handle, shape ``(n_handles,)``.

    Raises
    ------
    ValueError
        If the arrays differ in shape, contain a NaN or an infinity, or do not
        match the template: one labelled row per handle and the columns
        ``横坐标x (m)``, ``纵坐标y (m)``, ``速度 (m/s)``.

    Notes
    -----
    Row ``2 + k`` gets handle k's x, y, speed in columns B, C, D, each stored
    as the number ``round(v, 6)``.
    """
    x, y, speed = _same_shape_arrays(x, y, speed, ndim=1)
    n_handles = x.shape[0]
    fill = _SheetFill(
        0,
        np.column_stack([x, y, speed]),
        [handle_label(k, n_handles) for k in range(n_handles)],
        SNAPSHOT_COLUMNS,
        f"x, y, speed of shape {x.shape}",
    )
    _write_workbook(Path(template), Path(out), [fill])


def _same_shape_arrays(
    x: Any, y: Any, speed: Any, ndim: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the three arrays as finite float arrays of one ``ndim``-D shape."""
    arrays = [
        require_finite(name, values) for name, values in (("x", x), ("y", y), ("speed", speed))
    ]
    shapes = [a.shape for a in arrays]
    if len(set(shapes)) != 1 or len(shapes[0]) != ndim:
        raise ValueError(
            f"x, y and speed must be {ndim}-D arrays of one shape, got shapes "
            f"{shapes[0]}, {shapes[1]}, {shapes[2]}"
        )
    return arrays[0], arrays[1], arrays[2]


# ---------------------------------------------------------------------------
# The template package


@dataclass(frozen=True)
class _Package:
    """The zip members of a workbook and where its sheets are."""

    infos: list[zipfile.ZipInfo]  # in archive order
    data: dict[str, bytes]
    sheets: dict[str, str]  # sheet name -> part name, in workbook order
    shared_strings: list[str]


def _read_package(template: Path) -> _Package:
    """Read the template's zip members and resolve its sheets and shared strings.

    The sheet parts are found the way a spreadsheet program finds them (package
    relationships -> workbook -> workbook relationships), because the file
    names do not say which sheet is which (in ``result1.xlsx`` the sheet
    ``位置`` is ``sheet1.xml``, in other workbooks it need not be).
    """
    try:
        with zipfile.ZipFile(template) as archive:
            infos = archive.infolist()
            data = {info.filename: archive.read(info) for info in infos}
    except zipfile.BadZipFile as error:
        raise ValueError(f"template {template} is not an xlsx (zip) file") from error
    workbook = _related_parts(data, "", _OFFICE_REL + "/officeDocument")
    if len(workbook) != 1:
        raise ValueError(f"template {template} has no unique workbook part")
    workbook_part = workbook[0]
    workbook_xml = ElementTree.fromstring(data[workbook_part])
    targets = dict(_relationships(data, workbook_part))
    sheets = {}
    for sheet in workbook_xml.iter(f"{{{_MAIN}}}sheet"):
        name, rel_id = sheet.get("name", ""), sheet.get(f"{{{_OFFICE_REL}}}id", "")
        if rel_id not in targets:
            raise ValueError(f"template {template}: sheet {name!r} has no part")
        sheets[name] = targets[rel_id][1]
    shared = _related_parts(data, workbook_part, _OFFICE_REL + "/sharedStrings")
    shared_strings = _read_shared_strings(data[shared[0]]) if shared else []
    return _Package(infos, data, sheets, shared_strings)


def _relationships(data: dict[str, bytes], part: str) -> Iterator[tuple[str, tuple[str, str]]]:
    """``(id, (type, target part))`` of every relationship of ``part``."""
    directory, name = posixpath.split(part)
    rels = posixpath.join(directory, "_rels", f"{name}.rels") if part else _RELS_ROOT
    if rels not in data:
        return
    for rel in ElementTree.fromstring(data[rels]).iter(f"{{{_PACKAGE_REL}}}Relationship"):
        target = rel.get("Target", "")
        if rel.get("TargetMode") == "External":
            continue
        if target.startswith("/"):
            resolved = target.lstrip("/")
        else:
            resolved = posixpath.normpath(posixpath.join(directory, target))
        yield rel.get("Id", ""), (rel.get("Type", ""), resolved)


def _related_parts(data: dict[str, bytes], part: str, rel_type: str) -> list[str]:
    return [target for _, (kind, target) in _relationships(data, part) if kind == rel_type]


def _read_shared_strings(xml: bytes) -> list[str]:
    text = xml.decode("utf-8")
    return [_rich_text(m.group("body") or "") for m in _SHARED_ITEM.finditer(text)]


def _rich_text(fragment: str) -> str:
    """Text of a string item (plain or rich text), without phonetic hints."""
    fragment = _PHONETIC.sub("", fragment)
    return html.unescape("".join(m.group("text") or "" for m in _TEXT.finditer(fragment)))


# ---------------------------------------------------------------------------
# Sheet XML


@dataclass(frozen=True)
class _Row:
    """A ``<row>`` of the template, its cells split but not parsed.

    Parsing every cell's attributes costs more than everything else the
    writer does, and only the labels need it; for the other cells the column
    and the style are enough, and a single regular expression finds both.
    """

    number: int
    attrs: str  # the attributes of the row element, as written
    start: int  # span of the row element in the sheet XML
    end: int
    columns: list[int]  # 1-based column of each cell, A = 1
    styles: list[str | None]  # each cell's style index (attribute ``s``)
    cells: list[str]  # each cell as written


@functools.cache
def _column_number(letters: str) -> int:
    """1-based number of a column given by its letters (``A`` = 1, ``AA`` = 27)."""
    number = 0
    for letter in letters:
        number = number * 26 + ord(letter) - ord("A") + 1
    return number


def _column_letters(number: int) -> str:
    """Letters of a 1-based column number (1 = ``A``, 27 = ``AA``)."""
    letters = ""
    while number:
        number, rest = divmod(number - 1, 26)
        letters = chr(ord("A") + rest) + letters
    return letters


def _columns_in_order(references: Iterator[str]) -> Iterator[int]:
    """Column numbers of a row's cells; a cell without a reference follows the previous."""
    column = 0
    for letters in references:
        column = _column_number(letters) if letters else column + 1
        yield column


def _attributes(text: str) -> dict[str, str]:
    return {m[0]: m[1] or m[2] for m in _ATTR.findall(text)}


def _parse_rows(xml: str, body_start: int, body_end: int) -> list[_Row]:
    """The rows of ``xml[body_start:body_end]``, the content of ``<sheetData>``.

    Row and cell references (``r``) are optional in the format; missing ones
    are the previous row's number + 1 and the previous cell's column + 1.
    """
    rows = []
    previous_row = 0
    for match in _ROW.finditer(xml, body_start, body_end):
        row_attrs = _attributes(match.group("attrs"))
        number = int(row_attrs.get("r", previous_row + 1))
        previous_row = number
        found = _CELL_FIELDS.findall(match.group("body") or "")
        cells = [cell for cell, _, _ in found]
        styles = [style or None for _, _, style in found]
        if all(letters for _, letters, _ in found):
            columns = [_column_number(letters) for _, letters, _ in found]
        else:
            columns = list(_columns_in_order(letters for _, letters, _ in found))
        rows.append(_Row(number, match.group("attrs"), *match.span(), columns, styles, cells))
    return rows


def _cell_text(cell: str, shared_strings: Sequence[str]) -> str:
    """What a spreadsheet program shows in a (label) cell, as a string."""
    match = _CELL.fullmatch(cell)
    body = match.group("body") if match else None
    if body is None:
        return ""
    kind = _attributes(match.group("attrs")).get("t", "n")
    if kind == "inlineStr":
        return _rich_text(body)
    value = _VALUE.search(body)
    raw = html.unescape(value.group("text") or "") if value else ""
    if kind == "s" and raw:
        return shared_strings[int(raw)]
    return raw


def _column_labels(rows: Sequence[_Row], shared: Sequence[str]) -> dict[int, str]:
    """Non-blank labels of row 1, columns B onward, by column number."""
    header = [row for row in rows if row.number == 1]
    cells = zip(header[0].columns, header[0].cells, strict=True) if header else iter(())
    return _nonblank({c: _cell_text(x, shared) for c, x in cells if c > 1})


def _row_labels(rows: Sequence[_Row], shared: Sequence[str]) -> dict[int, str]:
    """Non-blank labels of column A, rows 2 onward, by row number."""
    return _nonblank(
        {
            row.number: _cell_text(row.cells[0], shared)
            for row in rows
            if row.number > 1 and row.columns and row.columns[0] == 1
        }
    )


def _nonblank(labels: dict[int, str]) -> dict[int, str]:
    return {position: text for position, text in labels.items() if text.strip()}


def _check_labels(
    where: str,
    found: dict[int, str],
    n_expected: int,
    expected: Sequence[str] | None,
    cell_name: Callable[[int], str],
) -> None:
    """Check that labels sit at positions 2 .. 1 + n_expected and say ``expected``.

    ``found`` maps row (or column) numbers to label texts; ``expected``, if
    given, lists the labels the data belongs under, compared with all
    whitespace removed; ``cell_name`` names the cell of a position.
    """
    wanted = list(range(2, 2 + n_expected))
    if sorted(found) != wanted:
        first, last = (min(found), max(found)) if found else (None, None)
        span = f"{cell_name(first)}..{cell_name(last)}" if found else "none"
        raise ValueError(
            f"{where} has {len(found)} labels ({span}), but the data needs "
            f"{n_expected} ({cell_name(2)}..{cell_name(1 + n_expected)})"
        )
    if expected is None:
        return
    for position, label in zip(wanted, expected, strict=True):
        if "".join(found[position].split()) != "".join(label.split()):
            raise ValueError(
                f"{where}: cell {cell_name(position)} is labelled "
                f"{found[position]!r}, but the data for it is {label!r}"
            )


def _number_texts(values: np.ndarray) -> list[list[str]]:
    """The text of ``round(v, 6)`` for every value, with 6 decimals.

    ``"%.6f" % v`` is correctly rounded, so it reads back as exactly the
    double ``round(v, 6)`` (``np.round`` is not always correctly rounded), and
    it is three times faster than ``repr(round(v, 6))``. A value that rounds
    to zero from below is written ``0.000000``, not ``-0.000000``, as in
    :func:`experiments.tables.format_value`.
    """
    style = f"%.{DECIMALS}f"
    texts = [[style % v for v in row] for row in values.tolist()]
    tiny_negative = (values < 0) & (values > -(10.0**-DECIMALS))
    for i, j in zip(*np.nonzero(tiny_negative), strict=True):
        texts[i][j] = style % (round(float(values[i, j]), DECIMALS) + 0.0)
    return texts


def _fill_sheet(xml: str, fill: _SheetFill, shared: Sequence[str], where: str) -> str:
    """The sheet XML with ``fill.values`` in its number area.

    Every row outside the number area, and in a number row every cell outside
    it, is copied as it is; a number cell keeps the template cell's style.
    """
    sheet_data = _SHEET_DATA.search(xml)
    if sheet_data is None or sheet_data.group("body") is None:
        raise ValueError(f"{where} has no cells")
    rows = _parse_rows(xml, *sheet_data.span("body"))
    n_rows, n_columns = fill.values.shape
    try:
        _check_labels(
            f"{where} row 1",
            _column_labels(rows, shared),
            n_columns,
            fill.column_labels,
            lambda column: f"{_column_letters(column)}1",
        )
        _check_labels(
            f"{where} column A",
            _row_labels(rows, shared),
            n_rows,
            fill.row_labels,
            lambda row: f"A{row}",
        )
    except ValueError as error:
        raise ValueError(f"{error}; the data is {fill.origin}") from None

    texts = _number_texts(fill.values)
    letters = [_column_letters(column) for column in range(2, 2 + n_columns)]
    pieces = []
    cursor = 0
    for row in rows:
        if 2 <= row.number <= 1 + n_rows:
            pieces.append(xml[cursor : row.start])
            pieces.append(_filled_row(row, letters, texts[row.number - 2]))
            cursor = row.end
    pieces.append(xml[cursor:])
    return "".join(pieces)


def _filled_row(row: _Row, letters: Sequence[str], texts: Sequence[str]) -> str:
    """A number row written anew.

    Cells left and right of the number area are kept as they are; the number
    cells (column ``letters[j]`` gets ``texts[j]``) keep the style of the
    template cell they replace.
    """
    last = 1 + len(texts)
    number = row.number
    styles = dict(zip(row.columns, row.styles, strict=True))
    cells = [cell for column, cell in zip(row.columns, row.cells, strict=True) if column < 2]
    for column, (letter, text) in enumerate(zip(letters, texts, strict=True), start=2):
        style = styles.get(column)
        s_attr = f' s="{style}"' if style is not None else ""
        cells.append(f'<c r="{letter}{number}"{s_attr}><v>{text}</v></c>')
    cells.extend(cell for column, cell in zip(row.columns, row.cells, strict=True) if column > last)
    attrs = row.attrs
    if _SPANS.search(attrs):
        # ``spans`` is an optional hint of the row's first:last column; keep it true.
        spans = f' spans="{min(row.columns + [2])}:{max(row.columns + [last])}"'
        attrs = _SPANS.sub(spans, attrs)
    return f"<row{attrs}>{''.join(cells)}</row>"


# ---------------------------------------------------------------------------
# Writing


def _write_workbook(template: Path, out: Path, fills: Sequence[_SheetFill]) -> None:
    """Fill the template's sheets in memory, then write the workbook atomically.

    All checking and XML building happens before the output file is touched.
    """
    package = _read_package(template)
    names = list(package.sheets)
    replaced = {}
    for fill in fills:
        name = names[fill.sheet] if isinstance(fill.sheet, int) else fill.sheet
        if name not in package.sheets:
            raise ValueError(f"template {template} has no sheet {name!r}; its sheets are {names}")
        part = package.sheets[name]
        xml = package.data[part].decode("utf-8")
        where = f"template {template} sheet {name!r}"
        replaced[part] = _fill_sheet(xml, fill, package.shared_strings, where).encode("utf-8")

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w") as archive:
            for info in package.infos:
                member = zipfile.ZipInfo(info.filename, date_time=info.date_time)
                member.compress_type = info.compress_type
                member.external_attr = info.external_attr
                data = replaced.get(info.filename, package.data[info.filename])
                archive.writestr(member, data, compresslevel=_COMPRESS_LEVEL)

    atomic_write(out, write)
