"""Tests of the output writers: atomic files, filled xlsx templates, the 7-handle table.

The xlsx files are read back with openpyxl, a reader independent of the writer
(which edits the sheet XML itself), and compared with the untouched template.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import stat
import statistics
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import openpyxl
import pytest

from experiments import atomic
from experiments.atomic import atomic_write, atomic_write_json, atomic_write_text
from experiments.tables import (
    CONTEST_TABLE_HANDLES,
    handle_label,
    handle_table,
    table_csv,
    table_markdown,
    time_label,
    write_table,
)
from experiments.xlsx import (
    POSITION_SHEET,
    SPEED_SHEET,
    template_path,
    write_motion_workbook,
    write_snapshot_workbook,
)

N_HANDLES = 224

# ---------------------------------------------------------------------------
# Helpers


def random_motion(shape: tuple[int, ...], seed: int) -> tuple[np.ndarray, ...]:
    """x, y, speed of the given shape, with values that are awkward to round.

    Besides random numbers of all magnitudes they hold tiny negatives (which
    must not become ``-0``), exact zeros, values a hair below and above a
    rounding half-way point, and large values.
    """
    rng = np.random.default_rng(seed)
    arrays = []
    for scale in (10.0, 10.0, 1.0):
        a = rng.normal(size=shape) * scale * 10.0 ** rng.integers(-7, 3, size=shape)
        flat = a.reshape(-1)
        flat[:6] = [-1e-9, 0.0, -4.9e-7, 1.0000005, -2.5e-6, 123456.7890125]
        arrays.append(a)
    return tuple(arrays)


def expected_number(v: float) -> float:
    return round(float(v), 6)


@dataclass
class Written:
    """A workbook written from known data, with the template it came from."""

    path: Path
    template: Path
    out: openpyxl.Workbook
    reference: openpyxl.Workbook
    data: dict[str, np.ndarray]  # sheet name -> values of its number area


def write_and_load(
    tmp_path: Path,
    name: str,
    writer: Callable[..., None],
    arrays: tuple[np.ndarray, ...],
    data: Callable[[openpyxl.Workbook], dict[str, np.ndarray]],
) -> Written:
    template = template_path(name)
    path = tmp_path / name
    writer(template, path, *arrays)
    out = openpyxl.load_workbook(path)
    reference = openpyxl.load_workbook(template)
    return Written(path, template, out, reference, data(reference))


def motion_data(x: np.ndarray, y: np.ndarray, speed: np.ndarray) -> dict[str, np.ndarray]:
    """The number area of each motion sheet: x and y rows interleaved, speeds."""
    position = np.empty((2 * x.shape[0], x.shape[1]))
    position[0::2], position[1::2] = x, y
    return {POSITION_SHEET: position, SPEED_SHEET: speed}


@pytest.fixture(
    scope="module",
    # result1's template (449 x 302 styled cells) takes openpyxl seconds to load twice; its
    # writer is result4's (the same sheets, 201 columns), which the fast tier keeps
    params=[pytest.param("result1.xlsx", marks=pytest.mark.slow), "result4.xlsx", "result2.xlsx"],
)
def written(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Written:
    name = request.param
    tmp_path = tmp_path_factory.mktemp(name.removesuffix(".xlsx"))
    if name == "result2.xlsx":
        arrays = random_motion((N_HANDLES,), seed=2)

        def data(reference: openpyxl.Workbook) -> dict[str, np.ndarray]:
            return {reference.sheetnames[0]: np.column_stack(arrays)}

        return write_and_load(tmp_path, name, write_snapshot_workbook, arrays, data)
    n_times = 301 if name == "result1.xlsx" else 201
    arrays = random_motion((N_HANDLES, n_times), seed=n_times)
    return write_and_load(
        tmp_path, name, write_motion_workbook, arrays, lambda _: motion_data(*arrays)
    )


def files_in(directory: Path) -> list[str]:
    return sorted(os.listdir(directory))


# ---------------------------------------------------------------------------
# The filled workbooks


@pytest.mark.slow
def test_sheets_are_the_templates(written: Written) -> None:
    assert written.out.sheetnames == written.reference.sheetnames
    assert set(written.data) <= set(written.out.sheetnames)


def test_every_label_equals_the_template(written: Written) -> None:
    for sheet in written.reference.sheetnames:
        reference, out = written.reference[sheet], written.out[sheet]
        assert (out.max_row, out.max_column) == (reference.max_row, reference.max_column)
        labels = 0
        for row in reference.iter_rows():
            for cell in row:
                if cell.value is not None:
                    assert out[cell.coordinate].value == cell.value, cell.coordinate
                    labels += 1
        n_rows, n_columns = written.data[sheet].shape
        assert labels == n_rows + n_columns


def style_of(cell: openpyxl.cell.Cell) -> tuple[str, ...]:
    """What a cell looks like (openpyxl's style proxies do not compare by value)."""
    parts = (cell.font, cell.border, cell.fill, cell.alignment, cell.protection)
    return (*map(repr, parts), cell.number_format)


def test_labels_keep_their_style(written: Written) -> None:
    for sheet in written.data:
        reference, out = written.reference[sheet], written.out[sheet]
        labels = [c.coordinate for c in reference[1]] + [c.coordinate for c in reference["A"]]
        for coordinate in labels:
            assert style_of(out[coordinate]) == style_of(reference[coordinate]), coordinate
        assert out.column_dimensions["A"].width == reference.column_dimensions["A"].width


def test_number_cells_keep_the_template_style(written: Written) -> None:
    for sheet in written.data:
        reference, out = written.reference[sheet], written.out[sheet]
        n_rows, n_columns = written.data[sheet].shape
        for row, column in [(2, 2), (1 + n_rows, 1 + n_columns), (3, 1 + n_columns // 2)]:
            assert style_of(out.cell(row, column)) == style_of(reference.cell(row, column))


def test_every_number_cell_holds_the_rounded_value(written: Written) -> None:
    for sheet, values in written.data.items():
        n_rows, n_columns = values.shape
        cells = list(
            written.out[sheet].iter_rows(
                min_row=2, max_row=1 + n_rows, min_col=2, max_col=1 + n_columns, values_only=True
            )
        )
        assert len(cells) == n_rows
        for i, row in enumerate(cells):
            assert len(row) == n_columns
            for j, value in enumerate(row):
                assert isinstance(value, float), (sheet, i, j, value)
                assert value == expected_number(values[i, j]), (sheet, i, j)


def test_no_negative_zero_and_only_changed_sheets_differ(written: Written) -> None:
    with zipfile.ZipFile(written.template) as t, zipfile.ZipFile(written.path) as o:
        assert o.namelist() == t.namelist()
        changed = [n for n in t.namelist() if t.read(n) != o.read(n)]
        assert len(changed) == len(written.data)
        assert all(n.startswith("xl/worksheets/") for n in changed)
        for name in changed:
            assert b">-0.000000<" not in o.read(name)


def test_template_labels_name_the_handles() -> None:
    """The contest's row labels are exactly what ``handle_label`` says."""
    sheet = openpyxl.load_workbook(template_path("result2.xlsx")).active
    labels = [sheet.cell(2 + k, 1).value for k in range(N_HANDLES)]
    assert labels == [handle_label(k, N_HANDLES) for k in range(N_HANDLES)]


# ---------------------------------------------------------------------------
# Refusing bad input


def motion(n_handles: int = N_HANDLES, n_times: int = 301) -> tuple[np.ndarray, ...]:
    return random_motion((n_handles, n_times), seed=0)


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        (motion(n_times=300), "300"),
        (motion(n_handles=223), "446"),
        ((motion()[0], motion()[1][:, :300], motion()[2]), "one shape"),
        ((motion()[0][0], motion()[1][0], motion()[2][0]), "2-D"),
    ],
)
def test_shape_mismatch_raises_and_writes_nothing(
    tmp_path: Path, arrays: tuple[np.ndarray, ...], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        write_motion_workbook(template_path("result1.xlsx"), tmp_path / "r1.xlsx", *arrays)
    assert files_in(tmp_path) == []


def test_shape_message_names_both_shapes(tmp_path: Path) -> None:
    with pytest.raises(ValueError) as error:
        write_motion_workbook(
            template_path("result1.xlsx"), tmp_path / "r.xlsx", *motion(n_times=7)
        )
    message = str(error.value)
    assert "301" in message and "(224, 7)" in message


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_value_raises_and_keeps_old_file(tmp_path: Path, bad: float) -> None:
    out = tmp_path / "result1.xlsx"
    out.write_bytes(b"old")
    x, y, speed = motion()
    speed = speed.copy()
    speed[100, 200] = bad
    with pytest.raises(ValueError, match=r"speed.*\(100, 200\)"):
        write_motion_workbook(template_path("result1.xlsx"), out, x, y, speed)
    assert out.read_bytes() == b"old"
    assert files_in(tmp_path) == ["result1.xlsx"]


def test_snapshot_with_nan_raises(tmp_path: Path) -> None:
    x, y, speed = random_motion((N_HANDLES,), seed=1)
    x[223] = np.nan
    with pytest.raises(ValueError, match="x"):
        write_snapshot_workbook(template_path("result2.xlsx"), tmp_path / "r2.xlsx", x, y, speed)
    assert files_in(tmp_path) == []


def test_wrong_template_raises(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no sheet"):
        write_motion_workbook(template_path("result2.xlsx"), tmp_path / "a.xlsx", *motion())
    with pytest.raises(ValueError, match="3 .B1..D1."):
        write_snapshot_workbook(
            template_path("result1.xlsx"), tmp_path / "b.xlsx", *random_motion((448,), 0)
        )
    assert files_in(tmp_path) == []


def test_mislabelled_template_raises(tmp_path: Path) -> None:
    """A row whose label names another handle is refused, not filled."""
    template = tmp_path / "swapped.xlsx"
    with (
        zipfile.ZipFile(template_path("result4.xlsx")) as source,
        zipfile.ZipFile(template, "w") as target,
    ):
        for name in source.namelist():
            data = source.read(name)
            if name == "xl/worksheets/sheet2.xml":
                data = data.replace("第7节龙身  (m/s)".encode(), "第8节龙身  (m/s)".encode())
            target.writestr(name, data)
    with pytest.raises(ValueError, match=r"A9 is labelled '第8节龙身  \(m/s\)'"):
        write_motion_workbook(template, tmp_path / "r4.xlsx", *motion(n_times=201))
    assert files_in(tmp_path) == ["swapped.xlsx"]


def test_template_without_cell_references(tmp_path: Path) -> None:
    """Cell references are optional in xlsx; a cell without one follows the previous."""
    template = tmp_path / "bare.xlsx"
    with (
        zipfile.ZipFile(template_path("result2.xlsx")) as source,
        zipfile.ZipFile(template, "w") as target,
    ):
        for name in source.namelist():
            data = source.read(name)
            if name == "xl/worksheets/sheet1.xml":
                # Column A is where a row's first cell goes without a reference.
                data = re.sub(rb'<c r="A[0-9]+"', b"<c", data)
                assert data.count(b'<c r="') == 3
            target.writestr(name, data)
    arrays = random_motion((N_HANDLES,), seed=4)
    write_snapshot_workbook(template, tmp_path / "r2.xlsx", *arrays)
    sheet = openpyxl.load_workbook(tmp_path / "r2.xlsx").active
    rows = list(sheet.iter_rows(values_only=True))
    assert rows[0] == (None, "横坐标x (m)", "纵坐标y (m)", "速度 (m/s)")
    for k, row in enumerate(rows[1:]):
        assert row == (handle_label(k), *(expected_number(a[k]) for a in arrays))


def test_missing_output_directory_is_named(tmp_path: Path) -> None:
    missing = tmp_path / "no" / "such"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        write_motion_workbook(template_path("result1.xlsx"), missing / "r1.xlsx", *motion())


# ---------------------------------------------------------------------------
# Atomic files


def test_atomic_write_replaces_and_returns_path(tmp_path: Path) -> None:
    target = tmp_path / "a.txt"
    target.write_text("old")
    assert atomic_write(target, lambda tmp: tmp.write_text("new")) == target
    assert target.read_text() == "new"
    assert files_in(tmp_path) == ["a.txt"]


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_atomic_write_keeps_old_file_when_writer_raises(
    tmp_path: Path, error: BaseException
) -> None:
    target = tmp_path / "a.txt"
    target.write_text("old")

    def write(tmp: Path) -> None:
        tmp.write_text("half")
        raise error

    with pytest.raises(type(error)):
        atomic_write(target, write)
    assert target.read_text() == "old"
    assert files_in(tmp_path) == ["a.txt"]


def test_atomic_write_leaves_nothing_for_a_new_file_when_writer_raises(tmp_path: Path) -> None:
    def write(tmp: Path) -> None:
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(tmp_path / "new.txt", write)
    assert files_in(tmp_path) == []


def test_atomic_write_directory_errors_name_the_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    missing = tmp_path / "missing"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        atomic_write_text(missing / "a.txt", "x")
    plain_file = tmp_path / "file"
    plain_file.write_text("")
    with pytest.raises(NotADirectoryError, match=str(plain_file)):
        atomic_write_text(plain_file / "a.txt", "x")
    with pytest.raises(IsADirectoryError):
        atomic_write_text(missing.parent, "x")
    # Running as root, the directory would be writable whatever its mode.
    monkeypatch.setattr(atomic.os, "access", lambda path, mode: False)
    with pytest.raises(PermissionError, match=str(tmp_path)):
        atomic_write_text(tmp_path / "a.txt", "x")
    assert files_in(tmp_path) == ["file"]


def test_atomic_write_permissions(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        fresh = atomic_write_text(tmp_path / "fresh.txt", "x")
        assert stat.S_IMODE(fresh.stat().st_mode) == 0o644
        kept = tmp_path / "kept.txt"
        kept.write_text("old")
        kept.chmod(0o600)
        atomic_write_text(kept, "new")
        assert stat.S_IMODE(kept.stat().st_mode) == 0o600
    finally:
        os.umask(umask)


def test_atomic_write_text_keeps_newlines_and_unicode(tmp_path: Path) -> None:
    text = "龙头\r\nx\n"
    path = atomic_write_text(tmp_path / "t.txt", text)
    assert path.read_bytes() == text.encode("utf-8")


def test_atomic_write_json_numpy_and_precision(tmp_path: Path) -> None:
    obj = {
        "sum": 0.1 + 0.2,
        "f64": np.float64(1 / 3),
        "f32": np.float32(0.1),
        "i": np.int64(7),
        "b": np.bool_(True),
        "array": np.array([[1.5, 2.0], [np.pi, -0.0]]),
        "label": "龙尾（后）",
    }
    path = atomic_write_json(tmp_path / "o.json", obj)
    text = path.read_text(encoding="utf-8")
    assert "0.30000000000000004" in text and "龙尾（后）" in text
    assert text.endswith("\n") and '\n  "sum"' in text
    back = json.loads(text)
    assert back["f64"] == 1 / 3
    assert back["f32"] == float(np.float32(0.1))
    assert back["i"] == 7 and back["b"] is True
    assert back["array"] == [[1.5, 2.0], [np.pi, -0.0]]


@pytest.mark.parametrize("bad", [float("nan"), np.array([1.0, np.inf]), object()])
def test_atomic_write_json_refuses_and_writes_nothing(tmp_path: Path, bad: object) -> None:
    with pytest.raises((ValueError, TypeError)):
        atomic_write_json(tmp_path / "o.json", {"v": bad})
    assert files_in(tmp_path) == []


# ---------------------------------------------------------------------------
# Labels and the 7-handle table

TABLE_TIMES = np.array([0.0, 60.0, 120.0, 180.0, 240.0, 300.0])
TABLE_LABELS = ["龙头", "第1节龙身", "第51节龙身", "第101节龙身", "第151节龙身", "第201节龙身"]
TABLE_LABELS.append("龙尾（后）")


def test_handle_label() -> None:
    assert [handle_label(k) for k in (0, 1, 221, 222, 223)] == [
        "龙头",
        "第1节龙身",
        "第221节龙身",
        "龙尾",
        "龙尾（后）",
    ]
    assert [handle_label(k, 4) for k in range(4)] == ["龙头", "第1节龙身", "龙尾", "龙尾（后）"]
    for k in (-1, 224):
        with pytest.raises(ValueError):
            handle_label(k)
    with pytest.raises(TypeError):
        handle_label(1.0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("t", "label"),
    [
        (0, "0 s"),
        (-100.0, "-100 s"),
        (np.float64(300), "300 s"),
        (-0.0, "0 s"),
        (412.4738381234, "412.473838 s"),
        (0.5, "0.500000 s"),
    ],
)
def test_time_label(t: float, label: str) -> None:
    assert time_label(t) == label


def test_time_label_refuses_nan() -> None:
    with pytest.raises(ValueError):
        time_label(float("nan"))


def table_input(seed: int = 5) -> tuple[np.ndarray, ...]:
    return (TABLE_TIMES, *random_motion((N_HANDLES, TABLE_TIMES.size), seed))


def test_handle_table_records() -> None:
    times, x, y, speed = table_input()
    records = handle_table(times, x, y, speed)
    assert [r["handle"] for r in records] == list(CONTEST_TABLE_HANDLES)
    assert [r["label"] for r in records] == TABLE_LABELS
    for record in records:
        k = record["handle"]
        assert [v["time"] for v in record["values"]] == TABLE_TIMES.tolist()
        assert [v["x"] for v in record["values"]] == x[k].tolist()
        assert [v["y"] for v in record["values"]] == y[k].tolist()
        assert [v["speed"] for v in record["values"]] == speed[k].tolist()


def expected_row_labels() -> list[str]:
    positions = [f"{label}{axis} (m)" for label in TABLE_LABELS for axis in "xy"]
    return positions + [f"{label} (m/s)" for label in TABLE_LABELS]


def expected_row_values(x: np.ndarray, y: np.ndarray, speed: np.ndarray) -> list[list[float]]:
    handles = list(CONTEST_TABLE_HANDLES)
    positions = [row for k in handles for row in (x[k], y[k])]
    return [[round(v, 6) for v in row.tolist()] for row in positions + [speed[k] for k in handles]]


def check_grid(rows: list[list[str]], x: np.ndarray, y: np.ndarray, speed: np.ndarray) -> None:
    header, body = rows[0], rows[1:]
    assert header == ["", "0 s", "60 s", "120 s", "180 s", "240 s", "300 s"]
    assert [row[0] for row in body] == expected_row_labels()
    for row, want in zip(body, expected_row_values(x, y, speed), strict=True):
        assert all(len(cell.split(".")[1]) == 6 for cell in row[1:])
        assert [float(cell) for cell in row[1:]] == want
        assert not any(cell.startswith("-0.000000") for cell in row)


def test_table_markdown_rows_and_columns() -> None:
    times, x, y, speed = table_input()
    lines = table_markdown(times, x, y, speed).splitlines()
    assert len(lines) == 2 + 21
    cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]
    assert cells[1] == [":---"] + ["---:"] * 6
    check_grid([cells[0]] + cells[2:], x, y, speed)


def test_table_csv_rows_and_columns() -> None:
    times, x, y, speed = table_input()
    text = table_csv(times, x, y, speed)
    assert "\r" not in text
    check_grid(list(csv.reader(io.StringIO(text))), x, y, speed)


def test_table_of_one_moment() -> None:
    x, y, speed = random_motion((N_HANDLES,), seed=3)
    header = table_csv(412.4738381234, x, y, speed).splitlines()[0]
    assert header == ",412.473838 s"
    with pytest.raises(ValueError, match="shape"):
        table_csv([1.0, 2.0], x, y, speed)


def test_table_refuses_bad_input() -> None:
    times, x, y, speed = table_input()
    x = x.copy()
    x[51, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        table_markdown(times, x, y, speed)
    x[51, 2] = 0.0
    with pytest.raises(ValueError, match="same shape"):
        table_csv(times, x, y[:100], speed)
    with pytest.raises(ValueError):
        handle_table(times, x, y, speed, handles=(0, 224))


def test_write_table_formats(tmp_path: Path) -> None:
    times, x, y, speed = table_input()
    md = write_table(tmp_path / "t.md", times, x, y, speed)
    assert md.read_text(encoding="utf-8") == table_markdown(times, x, y, speed)
    csv_path = write_table(tmp_path / "t.csv", times, x, y, speed)
    assert csv_path.read_text(encoding="utf-8") == table_csv(times, x, y, speed)
    js = write_table(tmp_path / "t.json", times, x, y, speed)
    assert json.loads(js.read_text(encoding="utf-8")) == handle_table(times, x, y, speed)
    with pytest.raises(ValueError, match="format"):
        write_table(tmp_path / "t.txt", times, x, y, speed)
    assert files_in(tmp_path) == ["t.csv", "t.json", "t.md"]


# ---------------------------------------------------------------------------
# Timing (opt-in: BENCH_DRAGON_TIMING=1)


def openpyxl_fill(template: Path, out: Path, x: np.ndarray, y: np.ndarray, s: np.ndarray) -> None:
    """The straightforward writer the fast one replaces, for the timing only."""
    workbook = openpyxl.load_workbook(template)
    position, speed = workbook[POSITION_SHEET], workbook[SPEED_SHEET]
    for k, (xs, ys, ss) in enumerate(zip(x.tolist(), y.tolist(), s.tolist(), strict=True)):
        for j, (xv, yv, sv) in enumerate(zip(xs, ys, ss, strict=True), start=2):
            position.cell(2 + 2 * k, j).value = round(xv, 6)
            position.cell(3 + 2 * k, j).value = round(yv, 6)
            speed.cell(2 + k, j).value = round(sv, 6)
    workbook.save(out)


@pytest.mark.skipif(not os.environ.get("BENCH_DRAGON_TIMING"), reason="set BENCH_DRAGON_TIMING=1")
def test_timing_fast_writer_against_openpyxl(tmp_path: Path) -> None:
    template, arrays = template_path("result1.xlsx"), motion()

    def median_seconds(writer: Callable[..., None]) -> float:
        times = []
        for _ in range(5):
            start = time.perf_counter()
            writer(template, tmp_path / "r1.xlsx", *arrays)
            times.append(time.perf_counter() - start)
        return statistics.median(times)

    slow, fast = median_seconds(openpyxl_fill), median_seconds(write_motion_workbook)
    print(f"\nresult1 fill, median of 5: openpyxl {slow:.3f} s, fast writer {fast:.3f} s")
    assert fast < slow
