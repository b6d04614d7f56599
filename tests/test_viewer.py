"""The interactive motion viewer (``experiments.viewer``), checked in a real headless browser.

The pages are loaded by one headless Chromium per test module, driven over the
DevTools protocol (``tests/browser.py``: each page opened fresh in a new tab and
read after its scripts ran, as ``--headless --dump-dom`` / ``--screenshot`` did),
driven by the URL hash (``#t=150``, ``#probe=x,y``, ``#contact``); the state
the page drew is read back from its DOM (``id="readout"``, ``id="bench-info"``,
``id="errors"``) and compared with the solver's numbers, computed here by the
scenario API for the moment the page shows. Without a Chromium on the PATH the
browser tests skip; the structure and inlined data are checked regardless.

The fast tier uses small dragons (10 or 30 benches, well under a second per
viewer); the contest's three viewers are the ``slow`` tier.
"""

from __future__ import annotations

import io
import json
import re
import shutil
from collections.abc import Iterator
from dataclasses import FrozenInstanceError
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from browser import Browser

from experiments.viewer import FILE_NAMES, WHICH, ViewerSettings, render_html, run, viewer_data
from formulation.dragon import Dragon
from solvers import CoilingScenario, TurnaroundScenario
from solvers.independent.rectangles import bench_corners

BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
needs_browser = pytest.mark.skipif(
    BROWSER is None, reason="no headless browser: neither chromium nor chromium-browser on PATH"
)
SHOWN = 5e-7 + 1e-12
"""A number shown to 6 decimals is within this of the true value."""
MAX_BYTES = 5_000_000
"""Largest acceptable viewer file."""
DOM_VIEWPORT = (780, 437)
"""The viewport (px) ``chromium --headless --dump-dom`` gave the page: the DOM is the same."""
SCREEN = (1300, 950)
"""The viewport (px) of the screenshots."""

SMALL = {
    "q1": CoilingScenario(dragon=Dragon(n_benches=10)),
    "q2": CoilingScenario(dragon=Dragon(n_benches=10)),
    "q4": TurnaroundScenario(ratio=1.6, dragon=Dragon(n_benches=30)),
}
"""Small, fast scenarios of the three viewers (the q4 one is not the contest's S-curve)."""


# --------------------------------------------------------------------------- #
# helpers
# --------------------------------------------------------------------------- #
class _Elements(HTMLParser):
    """Attributes of every element with an id, and the text of the viewer's data script."""

    def __init__(self) -> None:
        super().__init__()
        self.by_id: dict[str, dict[str, str]] = {}
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.data = ""
        self._in_data = False

    def handle_starttag(self, tag, attrs):
        attributes = {k: v if v is not None else "" for k, v in attrs}
        self.tags.append((tag, attributes))
        if "id" in attributes:
            self.by_id[attributes["id"]] = {"tag": tag, **attributes}
        self._in_data = attributes.get("id") == "viewer-data"

    def handle_endtag(self, tag):
        self._in_data = False

    def handle_data(self, data):
        if self._in_data:
            self.data += data


def parse(html: str) -> _Elements:
    elements = _Elements()
    elements.feed(html)
    elements.close()
    return elements


def dump_dom(browser: Browser, page: Path, fragment: str) -> _Elements:
    """The page's DOM after its scripts ran, opened (fresh) at ``page#fragment``."""
    dom = parse(browser.dump_dom(f"{page.resolve().as_uri()}#{fragment}", DOM_VIEWPORT))
    assert dom.by_id, f"no DOM dumped: {browser.stderr_tail()}"
    return dom


def screenshot(browser: Browser, page: Path, fragment: str, name: str) -> np.ndarray:
    """An RGB screenshot (floats 0..1) of ``page#fragment`` at 1300 x 950, kept as ``name``."""
    import matplotlib.image

    png = browser.screenshot(f"{page.resolve().as_uri()}#{fragment}", SCREEN)
    (browser.workdir / f"{name}.png").write_bytes(png)
    return matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3]


def head_shown(dom: _Elements) -> tuple[float, float, float, int]:
    """(time, x, y, frame) of the readout."""
    readout = dom.by_id["readout"]
    return (
        float(readout["data-time"]),
        float(readout["data-x"]),
        float(readout["data-y"]),
        int(readout["data-frame"]),
    )


def assert_clean(dom: _Elements) -> None:
    """The page ran to the end with no JavaScript error."""
    assert dom.by_id["errors"]["data-count"] == "0"
    html = next(attributes for tag, attributes in dom.tags if tag == "html")
    assert html["data-state"] == "ready"


def pixels_near(image: np.ndarray, rgb: tuple[int, int, int], tol: float = 14) -> int:
    """How many pixels are within ``tol`` (0..255 per channel) of colour ``rgb``."""
    return int(np.all(np.abs(image * 255.0 - np.array(rgb)) <= tol, axis=-1).sum())


def distinct_colours(image: np.ndarray) -> int:
    return len(np.unique(np.round(image * 255).astype(np.uint8).reshape(-1, 3), axis=0))


def expected_head(scenario, t: float) -> tuple[float, float]:
    """The head's position at ``t`` (s), solved afresh by the scenario API."""
    motion = scenario.motion([t])
    return float(motion.x[0, 0]), float(motion.y[0, 0])


def build(which: str, scenario, out: Path) -> Path:
    run(ViewerSettings(which), out, scenario=scenario)
    return out / FILE_NAMES[which]


# --------------------------------------------------------------------------- #
# fixtures: each viewer built once
# --------------------------------------------------------------------------- #
@pytest.fixture(scope="module")
def small_pages(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("viewer-small")
    return {which: build(which, SMALL[which], out) for which in WHICH}


@pytest.fixture(scope="module")
def contest_pages(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("viewer-contest")
    return {which: build(which, None, out) for which in WHICH}


@pytest.fixture(scope="module")
def browser(tmp_path_factory) -> Iterator[Browser]:
    """One headless Chromium for the module's page checks; it must exit cleanly at the end."""
    tmp = tmp_path_factory.mktemp("browser")
    flags = ("--disable-gpu", "--no-sandbox", "--no-first-run", "--disable-dev-shm-usage")
    profile = f"--user-data-dir={tmp / 'chromium-profile'}"
    with Browser(BROWSER, tmp, *flags, "--hide-scrollbars", profile) as chromium:
        yield chromium
    assert chromium.process.returncode == 0, chromium.stderr_tail()


# --------------------------------------------------------------------------- #
# settings, summary, structure
# --------------------------------------------------------------------------- #
def test_settings_are_validated_and_frozen():
    for which in WHICH:
        assert ViewerSettings(which).which == which
    with pytest.raises(ValueError, match=r"which.*q1, q2, q4.*'q3'"):
        ViewerSettings("q3")
    with pytest.raises(FrozenInstanceError):
        ViewerSettings("q1").which = "q2"  # type: ignore[misc]


def test_run_writes_one_file_and_returns_the_summary(tmp_path):
    summary = run(ViewerSettings("q1"), tmp_path, scenario=SMALL["q1"])
    assert summary == {"files": ["q1_viewer.html"], "frames": 301, "from_s": 0.0, "to_s": 300.0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["q1_viewer.html"]  # no temporary left


@pytest.mark.parametrize("which", WHICH)
def test_page_structure_and_inlined_data(small_pages, which):
    page = small_pages[which]
    html = page.read_text(encoding="utf-8")
    dom = parse(html)
    for element_id, tag in (
        ("readout", "div"),
        ("slider", "input"),
        ("play", "button"),
        ("view", "canvas"),
        ("legend", "div"),
        ("tooltip", "div"),
        ("errors", "div"),
        ("viewer-data", "script"),
    ):
        assert dom.by_id[element_id]["tag"] == tag, element_id
    assert dom.by_id["slider"]["type"] == "range"
    assert dom.by_id["viewer-data"]["type"] == "application/json"
    # self-contained: no external resource, no URL at all
    assert "http://" not in html and "https://" not in html
    for tag, attributes in dom.tags:
        for key in ("src", "href"):
            assert key not in attributes, f"<{tag} {key}=...>: the page must load nothing"
    assert not re.search(r"\b(fetch|XMLHttpRequest|import\s*\()", html)
    data = json.loads(dom.data)
    n_frames, n_handles = len(data["times"]), SMALL[which].dragon.n_handles
    assert np.shape(data["x"]) == np.shape(data["y"]) == np.shape(data["speed"])
    assert np.shape(data["x"]) == (n_frames, n_handles)
    # the inlined numbers are the solver's, to 6 decimals, at a frame in the middle
    k = n_frames // 2
    if which == "q2":
        k = n_frames - 2  # the last frame is the termination moment, checked below
    motion = SMALL[which].motion([data["times"][k]])
    for name, solved in (("x", motion.x), ("y", motion.y), ("speed", motion.speed)):
        np.testing.assert_allclose(data[name][k], solved[:, 0], rtol=0, atol=SHOWN)
    # the legend spans the speeds drawn
    legend = [np.min(data["speed"]), np.max(data["speed"])]
    np.testing.assert_allclose(data["speed_range"], legend, rtol=0, atol=SHOWN)


def test_render_escapes_the_payload():
    """A '</script>' inside the data cannot end the data script early."""
    data = viewer_data("q1", SMALL["q1"])
    html = render_html({**data, "title": "a </script> b", "subtitle": "<b>"})
    dom = parse(html)
    assert json.loads(dom.data)["title"] == "a </script> b"
    assert "<title>a &lt;/script&gt; b</title>" in html


def test_q2_data_ends_at_the_termination_moment(small_pages):
    scenario = SMALL["q2"]
    data = json.loads(parse(small_pages["q2"].read_text(encoding="utf-8")).data)
    stop = scenario.termination()
    contact = data["contact"]
    assert contact["frame"] == len(data["times"]) - 1
    assert data["times"][-1] == contact["time"] == stop.time
    assert tuple(contact["pair"]) == tuple(stop.pair)
    np.testing.assert_allclose(data["x"][-1], stop.trajectory.x[:, 0], rtol=0, atol=SHOWN)
    # the marked point is the touching corner, on (within 1e-6 m of) the other bench's edge
    corners = bench_corners(stop.trajectory.x[:, 0], stop.trajectory.y[:, 0], scenario.dragon)
    other = corners[stop.edge[0]]
    edge = ["front end", "right side", "rear end", "left side"].index(stop.edge[1])
    a, b = other[edge], other[(edge + 1) % 4]
    p = np.array(contact["point"])
    cross = (b - a)[0] * (p - a)[1] - (b - a)[1] * (p - a)[0]
    assert abs(cross / np.linalg.norm(b - a)) < 1e-6
    assert np.all(np.diff(data["times"]) > 0) and data["times"][-1] - data["times"][0] <= 60.0


def test_q4_data_draws_the_s_curve(small_pages):
    geometry = SMALL["q4"].geometry
    data = json.loads(parse(small_pages["q4"].read_text(encoding="utf-8")).data)
    paths = {path["label"]: path for path in data["paths"]}
    assert set(paths) == {"in-spiral", "arc 1", "arc 2", "out-spiral"}
    # arc 1 runs from the tangent point to the entry, arc 2 from the exit to the tangent point
    ends = {
        "arc 1": (geometry.tangent_point, geometry.entry),
        "arc 2": (geometry.exit, geometry.tangent_point),
    }
    for label, (start, end) in ends.items():
        xs, ys = paths[label]["x"], paths[label]["y"]
        np.testing.assert_allclose([xs[0], ys[0]], start, atol=1e-4)
        np.testing.assert_allclose([xs[-1], ys[-1]], end, atol=1e-4)
        # every point of an arc is on its circle
        arc = geometry.arc1 if label == "arc 1" else geometry.arc2
        radius = np.hypot(np.array(xs) - arc.centre[0], np.array(ys) - arc.centre[1])
        np.testing.assert_allclose(radius, arc.radius, atol=2e-4)
    assert data["disc"]["radius"] == geometry.radius


# --------------------------------------------------------------------------- #
# in the browser (fast tier: small dragons)
# --------------------------------------------------------------------------- #
def _check_slider(browser: Browser, page: Path, scenario, fragments: tuple[str, str]) -> None:
    """Two hash times: the readout differs and shows the solver's head position."""
    shown = []
    for fragment in fragments:
        dom = dump_dom(browser, page, fragment)
        assert_clean(dom)
        t, x, y, _ = head_shown(dom)
        ex, ey = expected_head(scenario, t)
        assert abs(x - ex) <= SHOWN and abs(y - ey) <= SHOWN, (fragment, x, y, ex, ey)
        shown.append((t, x, y))
    assert shown[0][0] != shown[1][0]
    assert (shown[0][1], shown[0][2]) != (shown[1][1], shown[1][2])


def _check_probe(browser: Browser, page: Path, scenario, t: float, bench: int) -> None:
    """A hover at the centre of ``bench`` selects it and reports its true rectangle."""
    motion = scenario.motion([t])
    x, y = motion.x[:, 0], motion.y[:, 0]
    centre = 0.5 * (x[bench] + x[bench + 1]), 0.5 * (y[bench] + y[bench + 1])
    dom = dump_dom(browser, page, f"t={t}&probe={centre[0]:.9f},{centre[1]:.9f}")
    assert_clean(dom)
    info = dom.by_id["bench-info"]
    assert int(info["data-bench"]) == bench
    corners = bench_corners(x, y, scenario.dragon)[bench]
    np.testing.assert_allclose(json.loads(info["data-corners"]), corners, rtol=0, atol=5e-6)
    front, rear = json.loads(info["data-front"]), json.loads(info["data-rear"])
    np.testing.assert_allclose(
        front, [x[bench], y[bench], motion.speed[bench, 0]], rtol=0, atol=SHOWN
    )
    np.testing.assert_allclose(
        rear, [x[bench + 1], y[bench + 1], motion.speed[bench + 1, 0]], rtol=0, atol=SHOWN
    )


@needs_browser
@pytest.mark.parametrize("which", WHICH)
def test_browser_slider_moves_the_dragon(small_pages, browser, which):
    times = json.loads(parse(small_pages[which].read_text(encoding="utf-8")).data)["times"]
    first, middle = times[0], times[len(times) // 2]
    _check_slider(browser, small_pages[which], SMALL[which], (f"t={first}", f"t={middle}"))


@needs_browser
def test_browser_hover_reports_the_bench(small_pages, browser):
    _check_probe(browser, small_pages["q1"], SMALL["q1"], 120.0, 4)


@needs_browser
def test_browser_screenshot_is_not_blank(small_pages, browser):
    image = screenshot(browser, small_pages["q1"], "t=60", "small-q1")
    assert image.shape[0] > 500 and image.shape[1] > 500
    assert distinct_colours(image) > 100
    assert np.mean(np.all(image > 0.97, axis=-1)) < 0.97  # not all white


# --------------------------------------------------------------------------- #
# the contest's viewers (slow tier)
# --------------------------------------------------------------------------- #
@pytest.mark.slow
@pytest.mark.parametrize("which", WHICH)
def test_contest_page_is_small_and_self_contained(contest_pages, which):
    page = contest_pages[which]
    assert page.stat().st_size < MAX_BYTES
    html = page.read_text(encoding="utf-8")
    assert "http://" not in html and "https://" not in html
    data = json.loads(parse(html).data)
    expected = {"q1": (0.0, 300.0, 301), "q4": (-100.0, 100.0, 201)}
    if which in expected:
        assert (data["times"][0], data["times"][-1], len(data["times"])) == expected[which]


@pytest.mark.slow
@needs_browser
def test_contest_q1_slider_and_hover(contest_pages, browser):
    scenario = CoilingScenario()
    _check_slider(browser, contest_pages["q1"], scenario, ("t=0", "t=150"))
    _check_probe(browser, contest_pages["q1"], scenario, 300.0, 100)
    image = screenshot(browser, contest_pages["q1"], "t=300", "contest-q1")
    assert distinct_colours(image) > 200


@pytest.mark.slow
@needs_browser
def test_contest_q2_marks_the_contact(contest_pages, browser):
    scenario = CoilingScenario()
    stop = scenario.termination()
    page = contest_pages["q2"]
    first = json.loads(parse(page.read_text(encoding="utf-8")).data)["times"][0]
    dom = dump_dom(browser, page, f"t={first}")
    assert_clean(dom)
    t, x, y, _ = head_shown(dom)
    ex, ey = expected_head(scenario, t)
    assert abs(x - ex) <= SHOWN and abs(y - ey) <= SHOWN
    dom = dump_dom(browser, page, "contact")
    assert_clean(dom)
    t, x, y, frame = head_shown(dom)
    assert t == stop.time and frame == 120
    assert abs(x - stop.trajectory.x[0, 0]) <= SHOWN and abs(y - stop.trajectory.y[0, 0]) <= SHOWN
    magenta = (255, 0, 200)  # the pair's outline and the contact ring
    assert pixels_near(screenshot(browser, page, "contact", "q2-contact"), magenta) > 200
    assert pixels_near(screenshot(browser, page, f"t={first}", "q2-first"), magenta) == 0


@pytest.mark.slow
@needs_browser
def test_contest_q4_draws_the_s_curve(contest_pages, browser):
    scenario = TurnaroundScenario()
    _check_slider(browser, contest_pages["q4"], scenario, ("t=-100", "t=37"))
    orange = (255, 127, 14)  # the second arc
    image = screenshot(browser, contest_pages["q4"], "t=-100", "q4-start")
    assert pixels_near(image, orange, tol=30) > 150
    assert distinct_colours(image) > 200


@needs_browser
def test_design_viewer_shows_the_dragon_on_a_designed_curve(browser, tmp_path):
    """The viewer of ``bench-dragon design``: a curve whose exit is not -P.

    The head is at u = -t (arc length past the entry at 1 m/s): the independent
    solver's own construction of that curve places it, with no chain solved.
    """
    from experiments.viewer import design_viewer_html
    from formulation.turnaround import s_curve
    from solvers.independent import turnaround_reference

    scenario = SMALL["q4"]
    geometry = s_curve(scenario.pitch, scenario.radius, 1.2, 16.0, 16.6)
    page = tmp_path / "design_viewer.html"
    page.write_text(design_viewer_html(scenario, geometry, "a designed curve"), encoding="utf-8")
    curve = turnaround_reference.construct_s_curve(
        scenario.pitch, scenario.radius, 1.2, 16.0, exit_theta=16.6
    )
    for fragment in ("t=5", "t=12"):
        dom = dump_dom(browser, page, fragment)
        assert_clean(dom)
        t, x, y, _ = head_shown(dom)
        ex, ey = turnaround_reference.points(curve, np.array([-scenario.head_speed * t]))
        assert abs(x - ex[0]) <= SHOWN and abs(y - ey[0]) <= SHOWN, (fragment, x, y)
