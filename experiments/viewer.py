"""An interactive motion viewer: one self-contained HTML file per motion.

``bench-dragon view q1|q2|q4`` writes ``q1_viewer.html`` (coiling in, every
second from 0 s to 300 s), ``q2_viewer.html`` (the last 60 s before the
termination moment, every 0.5 s, and the moment itself) or ``q4_viewer.html``
(the turnaround, every second from -100 s to 100 s). The file needs nothing
but a browser: the motion is inlined as JSON, drawn with plain JavaScript on a
``<canvas>``, and no resource is fetched from anywhere.

The page has a time slider, play/pause, the benches drawn as their true
rectangles (each spans its two handles, extends ``hole_offset`` beyond each
along its axis and is ``width`` wide) coloured by speed with a legend, a
tooltip with a bench's index, handle positions and speeds, the path (the
spiral; for q4 the S-curve, the spirals and the disc), for q2 the contacting
pair and the contact point at the termination moment, and a readout
(``id="readout"``) of the time and the head's position to 6 decimals.

The URL's hash drives it, so that a headless browser can check it:
``#t=150`` (the frame nearest 150 s), ``frame=K``, ``bench=K`` (select bench K,
0-based), ``probe=x,y`` (select the bench under the point (x, y) m, as a hover
there would), ``zoom=Z`` and ``at=x,y`` (magnify Z times about (x, y) m) and
``contact`` (q2: the last frame, zoomed to the contact), joined by ``&``.
JavaScript errors are written into ``id="errors"`` and the page sets
``data-state="ready"`` on ``<html>`` once it has drawn.

The numbers come from the scenario API (:mod:`solvers.scenario`), which checks
every motion against the independent solver; positions and speeds are
inlined rounded to 6 decimals, the contest's precision.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from experiments.atomic import atomic_write_text
from experiments.progress import Progress

__all__ = ["FILE_NAMES", "WHICH", "ViewerSettings", "render_html", "run", "viewer_data"]

WHICH: tuple[str, ...] = ("q1", "q2", "q4")
"""The motions a viewer can show."""
FILE_NAMES: dict[str, str] = {which: f"{which}_viewer.html" for which in WHICH}
"""The file each viewer is written to, inside the output directory."""
DECIMALS = 6
"""Decimals of the inlined positions and speeds (the contest's precision)."""
PATH_DECIMALS = 4
"""Decimals of the inlined path polylines (drawing only)."""
Q2_WINDOW_S = 60.0
"""How long before the termination moment the q2 viewer starts (s)."""
Q2_STEP_S = 0.5
"""Frame step of the q2 viewer (s)."""


@dataclass(frozen=True)
class ViewerSettings:
    """Which motion the viewer shows.

    Attributes
    ----------
    which
        ``q1`` (coiling in, 0 .. 300 s), ``q2`` (the last 60 s up to the
        termination moment) or ``q4`` (the turnaround, -100 .. 100 s).

    Raises
    ------
    ValueError
        If ``which`` is not one of :data:`WHICH`.
    """

    which: str

    def __post_init__(self) -> None:
        if self.which not in WHICH:
            raise ValueError(f"which must be one of {', '.join(WHICH)}, got {self.which!r}")


def run(
    settings: ViewerSettings,
    out: Path,
    progress: Progress | None = None,
    *,
    scenario: Any = None,
) -> dict:
    """Solve the motion, build the viewer and write it atomically into ``out``.

    Parameters
    ----------
    settings
        Which viewer.
    out
        An existing output directory.
    progress
        Where the steps are reported (silent by default).
    scenario
        A :class:`solvers.CoilingScenario` (q1, q2) or
        :class:`solvers.TurnaroundScenario` (q4); the contest's by default.

    Returns
    -------
    dict
        ``files`` (the file name, in a list), ``frames``, ``from_s`` and
        ``to_s``, as :func:`experiments.animate.run` returns.
    """
    progress = progress or Progress("view", stream=None)
    out = Path(out)
    name = FILE_NAMES[settings.which]
    with progress.step(f"solving the {settings.which} motion and checking it"):
        data = viewer_data(settings.which, scenario)
    with progress.step(f"writing {name}"):
        atomic_write_text(out / name, render_html(data))
    times = data["times"]
    return {"files": [name], "frames": len(times), "from_s": times[0], "to_s": times[-1]}


def viewer_data(which: str, scenario: Any = None) -> dict:
    """The viewer's inlined data: frames, dragon, path, legend range, contact.

    Parameters
    ----------
    which
        ``q1``, ``q2`` or ``q4`` (see :class:`ViewerSettings`).
    scenario
        The scenario to show; the contest's by default.

    Returns
    -------
    dict
        JSON-ready: ``times`` (s, full precision), ``x``, ``y``, ``speed``
        (one list of handles per frame, rounded to :data:`DECIMALS`),
        ``dragon``, ``paths``, ``markers``, ``disc``, ``extent``,
        ``speed_range``, ``contact`` (q2; otherwise None), ``checks``.
    """
    which = ViewerSettings(which).which
    if which == "q4":
        from solvers import TurnaroundScenario

        scenario = scenario if scenario is not None else TurnaroundScenario()
        frames, extra = _turnaround_frames(scenario)
    else:
        from solvers import CoilingScenario

        scenario = scenario if scenario is not None else CoilingScenario()
        frames, extra = _coiling_frames(scenario, which)
    return _data(which, scenario.dragon, frames, extra)


def design_viewer_html(scenario: Any, geometry: Any, title: str) -> str:
    """The viewer of ``scenario``'s dragon on another S-curve (a designed one), as HTML.

    The motion is the turnaround NLP's on ``geometry``, checked against the
    independent solver as in Task 4, -100 .. 100 s around the entry.
    """
    frames, extra = _turnaround_frames(scenario, geometry, title)
    return render_html(_data("q4", scenario.dragon, frames, extra))


def _data(which: str, dragon: Any, frames: tuple, extra: dict) -> dict:
    times, x, y, speed, checks = frames
    return {
        "which": which,
        "title": extra["title"],
        "subtitle": extra["subtitle"],
        "times": [float(t) for t in times],
        "x": _rounded(x.T, DECIMALS),
        "y": _rounded(y.T, DECIMALS),
        "speed": _rounded(speed.T, DECIMALS),
        "dragon": {
            "n_benches": int(dragon.n_benches),
            "hole_offset": float(dragon.hole_offset),
            "width": float(dragon.width),
        },
        "paths": extra["paths"],
        "markers": extra.get("markers", []),
        "disc": extra.get("disc"),
        "extent": [float(x.min()), float(x.max()), float(y.min()), float(y.max())],
        "speed_range": [float(speed.min()), float(speed.max())],
        "contact": extra.get("contact"),
        "checks": {key: float(value) for key, value in checks.items()},
    }


def _rounded(values: np.ndarray, decimals: int) -> list:
    """Nested lists of ``values`` rounded to ``decimals`` (negative zero made 0)."""
    return (np.round(np.asarray(values, float), decimals) + 0.0).tolist()


def _polyline(
    label: str, colour: str, width: float, xy: tuple[np.ndarray, np.ndarray], on_top: bool = False
) -> dict:
    """A path piece to draw: under the benches, or (``on_top``) over them too."""
    x, y = xy
    return {
        "label": label,
        "colour": colour,
        "width": width,
        "on_top": on_top,
        "x": _rounded(x, PATH_DECIMALS),
        "y": _rounded(y, PATH_DECIMALS),
    }


def _coiling_frames(scenario: Any, which: str) -> tuple[tuple, dict]:
    """Frames, spiral and (q2) the contact of a coiling scenario."""
    from formulation.paths import ArchimedeanSpiral
    from solvers.independent.rectangles import CORNER_NAMES, bench_corners
    from solvers.numerics.path_eval import PathEvaluator

    extra: dict[str, Any] = {}
    if which == "q1":
        latest = min(300.0, scenario.reachable_time())
        times = np.arange(0.0, math.floor(latest) + 1.0)
        motion = scenario.motion(times)
        x, y, speed = motion.x, motion.y, motion.speed
        extra["title"] = "Task 1: coiling in"
        extra["subtitle"] = (
            f"pitch {scenario.pitch:g} m, head at {scenario.head_speed:g} m/s, "
            f"every second from {times[0]:g} s to {times[-1]:g} s"
        )
        checks = dict(motion.checks)
    else:
        stop = scenario.termination()
        end = float(stop.time)
        before = np.arange(max(0.0, end - Q2_WINDOW_S), end - 1e-9, Q2_STEP_S)
        motion = scenario.motion(before)
        last = stop.trajectory
        times = np.append(before, end)
        x = np.hstack([motion.x, last.x[:, :1]])
        y = np.hstack([motion.y, last.y[:, :1]])
        speed = np.hstack([motion.speed, last.speed[:, :1]])
        i, j = (int(k) for k in stop.pair)
        bench, corner_name = stop.corner
        corners = bench_corners(last.x[:, 0], last.y[:, 0], scenario.dragon)
        point = corners[int(bench), CORNER_NAMES.index(corner_name)]
        extra["contact"] = {
            "frame": len(times) - 1,
            "time": end,
            "pair": [i, j],
            "corner": [int(bench), str(corner_name)],
            "edge": [int(stop.edge[0]), str(stop.edge[1])],
            "point": [float(point[0]), float(point[1])],
            "gap": float(stop.contact_gap),
        }
        extra["title"] = "Task 2: the last minute before the first contact"
        extra["subtitle"] = (
            f"termination at t = {end:.6f} s: benches {i + 1} and {j + 1} touch "
            f"(indices {i}, {j}); every {Q2_STEP_S:g} s from {times[0]:.6f} s"
        )
        checks = {**dict(motion.checks), **dict(stop.checks)}
    spiral = ArchimedeanSpiral(scenario.pitch)
    top = float(np.max(_polar_angle(x, y, scenario.pitch))) + 2.0 * math.pi
    angle = np.linspace(0.0, top, int(np.clip(40 * top, 2000, 12000)))
    points = PathEvaluator(spiral, spiral.params).points(angle)
    extra["paths"] = [_polyline("spiral", "#b8b8b8", 1.0, points)]
    return (times, x, y, speed, checks), extra


def _polar_angle(x: np.ndarray, y: np.ndarray, pitch: float) -> np.ndarray:
    """Polar angle on the spiral r = pitch theta / (2 pi), from the radius."""
    return 2.0 * math.pi * np.hypot(x, y) / pitch


def _turnaround_frames(
    scenario: Any, geometry: Any = None, title: str = "Task 4: turning around on the S-curve"
) -> tuple[tuple, dict]:
    """Frames of the turnaround, the S-curve, the spirals and the disc.

    ``geometry`` is another S-curve for the scenario's dragon (a designed one),
    default the scenario's own.
    """
    from formulation.turnaround import TurnaroundPath
    from solvers.numerics.path_eval import PathEvaluator
    from solvers.scenario import _turnaround_motion

    earliest, latest = scenario.supported_times()
    times = np.arange(max(-100.0, math.ceil(earliest)), min(100.0, math.floor(latest)) + 1.0)
    geometry = scenario.geometry if geometry is None else geometry
    motion, _, checks = _turnaround_motion(scenario, geometry, times, True)
    path = TurnaroundPath(geometry)
    evaluator = PathEvaluator(path, path.params)
    _, joint, end = geometry.joints
    u_max, u_min = float(motion.u.max()) + 5.0, float(motion.u.min())
    pieces = [
        ("in-spiral", "#9a9a9a", 1.0, np.linspace(0.0, u_max, 6000)),
        ("arc 1", "#d62728", 3.0, np.linspace(joint, 0.0, 300)),
        ("arc 2", "#ff7f0e", 3.0, np.linspace(end, joint, 300)),
        ("out-spiral", "#17becf", 1.0, np.linspace(min(u_min, end), end, 3000)),
    ]
    markers = [
        {"label": label, "x": float(point[0]), "y": float(point[1])}
        for label, point in (
            ("entry", geometry.entry),
            ("tangent point", geometry.tangent_point),
            ("exit", geometry.exit),
        )
    ]
    extra = {
        "title": title,
        "subtitle": (
            f"in-spiral pitch {geometry.pitch:g} m, disc radius {geometry.radius:g} m, "
            f"arcs {geometry.arc1.radius:.4f} m and {geometry.arc2.radius:.4f} m, "
            f"S-curve {geometry.length:.6f} m; t = 0: the head enters the S-curve"
        ),
        "paths": [
            _polyline(label, colour, width, evaluator.points(u), on_top=label.startswith("arc"))
            for label, colour, width, u in pieces
        ],
        "markers": markers,
        "disc": {"radius": float(geometry.radius)},
    }
    return (times, motion.x, motion.y, motion.speed, checks), extra


def render_html(data: dict) -> str:
    """The viewer page for ``data`` (from :func:`viewer_data`), self-contained.

    Parameters
    ----------
    data
        The viewer's data; inlined as JSON in ``<script id="viewer-data">``.

    Returns
    -------
    str
        The complete HTML document.
    """
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False)
    payload = payload.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    title = _escape(data["title"])
    return (
        _PAGE.replace("@@TITLE@@", title)
        .replace("@@SUBTITLE@@", _escape(data["subtitle"]))
        .replace("@@CONTACT_BUTTON@@", _CONTACT_BUTTON if data.get("contact") else "")
        .replace("@@DATA@@", payload)
    )


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


_CONTACT_BUTTON = '<button id="contact" type="button">Show contact</button>'

_PAGE = r"""<!DOCTYPE html>
<html lang="en" data-state="loading">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@@TITLE@@</title>
<style>
  * { box-sizing: border-box; }
  html, body { margin: 0; height: 100%; font: 14px/1.35 system-ui, sans-serif; color: #222; }
  body { display: flex; flex-direction: column; }
  header { padding: 6px 12px 2px; }
  header h1 { font-size: 17px; margin: 0; }
  header p { margin: 2px 0 0; color: #555; font-size: 12.5px; }
  #errors { display: none; background: #fee; color: #900; padding: 4px 12px;
            font: 12px monospace; white-space: pre-wrap; }
  #controls { display: flex; gap: 8px; align-items: center; padding: 6px 12px;
              border-bottom: 1px solid #ddd; flex-wrap: wrap; }
  #controls button, #controls select { font: inherit; padding: 2px 8px; }
  #slider { flex: 1 1 300px; min-width: 200px; }
  #readout { font: 13px ui-monospace, monospace; padding: 4px 12px; background: #f6f6f6;
             border-bottom: 1px solid #ddd; white-space: pre; }
  #main { flex: 1 1 auto; display: flex; min-height: 360px; }
  #stage { position: relative; flex: 1 1 auto; overflow: hidden; }
  #view { position: absolute; left: 0; top: 0; cursor: crosshair; }
  #side { width: 330px; flex: 0 0 330px; border-left: 1px solid #ddd; padding: 8px 10px;
          overflow-y: auto; font-size: 12.5px; }
  #legend { display: flex; gap: 8px; align-items: stretch; margin-bottom: 10px; }
  #legend-bar { width: 22px; height: 180px; border: 1px solid #444; }
  #legend-ticks { position: relative; height: 180px; width: 90px;
                  font: 12px ui-monospace, monospace; }
  #legend-ticks span { position: absolute; left: 0; transform: translateY(-50%); }
  #legend-ticks span::before { content: ""; display: inline-block; width: 6px;
                               border-top: 1px solid #444; vertical-align: middle;
                               margin-right: 4px; }
  #side h2 { font-size: 13px; margin: 10px 0 4px; }
  #bench-info { font: 11.5px ui-monospace, monospace; white-space: pre; min-height: 5em; }
  #tooltip { position: absolute; display: none; pointer-events: none; background: #fffffff0;
             border: 1px solid #666; padding: 4px 6px; font: 12px ui-monospace, monospace;
             white-space: pre; box-shadow: 1px 1px 4px #0003; }
  .hint { color: #666; }
</style>
</head>
<body>
<div id="errors" data-count="0"></div>
<script>
(function () {
  var box = document.getElementById("errors");
  function report(text) {
    box.setAttribute("data-count", String(Number(box.getAttribute("data-count")) + 1));
    box.style.display = "block";
    box.appendChild(document.createTextNode(text + "\n"));
  }
  window.onerror = function (message, source, line, column) {
    report("Uncaught error: " + message + " (line " + line + ":" + column + ")");
    return false;
  };
  window.addEventListener("unhandledrejection", function (event) {
    report("Unhandled rejection: " + event.reason);
  });
  window.reportViewerError = report;
})();
</script>
<header>
  <h1>@@TITLE@@</h1>
  <p>@@SUBTITLE@@</p>
</header>
<div id="controls">
  <button id="play" type="button">Play</button>
  <input id="slider" type="range" min="0" max="0" step="1" value="0" aria-label="time">
  <label>speed <select id="rate">
    <option value="1">1&times;</option><option value="5">5&times;</option>
    <option value="10" selected>10&times;</option><option value="30">30&times;</option>
  </select></label>
  <button id="fit" type="button">Fit</button>
  @@CONTACT_BUTTON@@
</div>
<div id="readout" data-frame="" data-time="" data-x="" data-y="">&nbsp;</div>
<div id="main">
  <div id="stage"><canvas id="view"></canvas><div id="tooltip"></div></div>
  <div id="side">
    <h2>Speed (m/s)</h2>
    <div id="legend"><div id="legend-bar"></div><div id="legend-ticks"></div></div>
    <div class="hint">Fill: mean speed of a bench's two handles. Red outline: the head
      bench; red dot: the head's front handle.</div>
    <h2>Bench</h2>
    <div id="bench-info" data-bench="">hover a bench</div>
    <h2>Help</h2>
    <div class="hint">Hover a bench for its handles; click to pin it. Wheel: zoom;
      drag: pan; arrow keys: step; space: play/pause. URL hash: #t=150&amp;bench=3,
      zoom=8&amp;at=x,y.</div>
    <h2>Checks</h2>
    <div id="checks" class="hint"></div>
  </div>
</div>
<script type="application/json" id="viewer-data">@@DATA@@</script>
<script>
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("viewer-data").textContent);
  var N = D.times.length, H = D.x[0].length, B = H - 1;
  var HOLE = D.dragon.hole_offset, HALF_W = 0.5 * D.dragon.width;
  var VIRIDIS = ["#440154", "#482878", "#3e4989", "#31688e", "#26828e", "#1f9e89",
                 "#35b779", "#6ece58", "#b5de2b", "#fde725"].map(function (h) {
    return [parseInt(h.slice(1, 3), 16), parseInt(h.slice(3, 5), 16), parseInt(h.slice(5, 7), 16)];
  });
  var vmin = D.speed_range[0], vmax = D.speed_range[1];
  if (!(vmax > vmin)) { vmin -= 0.5e-6; vmax += 0.5e-6; }

  var canvas = document.getElementById("view"), ctx = canvas.getContext("2d");
  var stage = document.getElementById("stage"), slider = document.getElementById("slider");
  var readout = document.getElementById("readout"), info = document.getElementById("bench-info");
  var tooltip = document.getElementById("tooltip"), playButton = document.getElementById("play");
  var state = { frame: 0, selected: -1, pinned: false, playing: false, simTime: 0, last: 0,
                view: null, width: 0, height: 0, drag: null, mouse: null };
  slider.max = String(N - 1);

  function colour(v) {
    var s = Math.min(1, Math.max(0, (v - vmin) / (vmax - vmin))) * (VIRIDIS.length - 1);
    var k = Math.min(VIRIDIS.length - 2, Math.floor(s)), f = s - k;
    var a = VIRIDIS[k], b = VIRIDIS[k + 1], rgb = [0, 1, 2].map(function (c) {
      return Math.round(a[c] + f * (b[c] - a[c]));
    });
    return "rgb(" + rgb.join(",") + ")";
  }

  function decimalsFor(span) {
    return Math.max(2, Math.min(6, Math.ceil(-Math.log10(span / 4)) + 1));
  }

  function buildLegend() {
    var stops = [];
    for (var k = 0; k <= 20; k++) { stops.push(colour(vmin + (vmax - vmin) * k / 20)); }
    document.getElementById("legend-bar").style.background =
      "linear-gradient(to top, " + stops.join(", ") + ")";
    var ticks = document.getElementById("legend-ticks"), digits = decimalsFor(vmax - vmin);
    for (var i = 0; i <= 4; i++) {
      var span = document.createElement("span");
      span.style.top = (100 - 25 * i) + "%";
      span.textContent = (vmin + (vmax - vmin) * i / 4).toFixed(digits);
      ticks.appendChild(span);
    }
  }

  function corners(f, j) {
    // bench j spans handles j (front) and j + 1 (rear); the convention of
    // solvers.independent.rectangles.bench_corners
    var xs = D.x[f], ys = D.y[f];
    var fx = xs[j], fy = ys[j], rx = xs[j + 1], ry = ys[j + 1];
    var dx = fx - rx, dy = fy - ry, d = Math.hypot(dx, dy), ex = dx / d, ey = dy / d;
    var nx = -ey, ny = ex;
    fx += HOLE * ex; fy += HOLE * ey; rx -= HOLE * ex; ry -= HOLE * ey;
    return [[fx + HALF_W * nx, fy + HALF_W * ny], [fx - HALF_W * nx, fy - HALF_W * ny],
            [rx - HALF_W * nx, ry - HALF_W * ny], [rx + HALF_W * nx, ry + HALF_W * ny]];
  }

  function pick(px, py) {
    // the bench whose rectangle holds (px, py); of several, the most central one
    var xs = D.x[state.frame], ys = D.y[state.frame], best = -1, bestScore = Infinity;
    for (var j = 0; j < B; j++) {
      var cx = 0.5 * (xs[j] + xs[j + 1]), cy = 0.5 * (ys[j] + ys[j + 1]);
      var dx = xs[j] - xs[j + 1], dy = ys[j] - ys[j + 1], d = Math.hypot(dx, dy);
      var ex = dx / d, ey = dy / d, along = (px - cx) * ex + (py - cy) * ey;
      var across = -(px - cx) * ey + (py - cy) * ex, halfU = 0.5 * d + HOLE;
      if (Math.abs(along) <= halfU && Math.abs(across) <= HALF_W) {
        var score = Math.abs(along) / halfU;
        if (score < bestScore) { bestScore = score; best = j; }
      }
    }
    return best;
  }

  function fitView() {
    var e = D.extent, pad = 1.0, r = D.disc ? D.disc.radius : 0;
    var x0 = Math.min(e[0], -r) - pad, x1 = Math.max(e[1], r) + pad;
    var y0 = Math.min(e[2], -r) - pad, y1 = Math.max(e[3], r) + pad;
    var scale = Math.min(state.width / (x1 - x0), state.height / (y1 - y0));
    state.view = { cx: 0.5 * (x0 + x1), cy: 0.5 * (y0 + y1), scale: scale, fit: scale };
  }

  function toScreen(x, y) {
    var v = state.view;
    return [state.width / 2 + (x - v.cx) * v.scale, state.height / 2 - (y - v.cy) * v.scale];
  }

  function toWorld(sx, sy) {
    var v = state.view;
    return [v.cx + (sx - state.width / 2) / v.scale, v.cy - (sy - state.height / 2) / v.scale];
  }

  function resize() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(200, stage.clientWidth), h = Math.max(200, stage.clientHeight);
    var old = state.view;
    state.width = w; state.height = h;
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    canvas.style.width = w + "px"; canvas.style.height = h + "px";
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    if (!old) { fitView(); } else {
      var zoom = old.scale / old.fit; fitView();
      state.view.cx = old.cx; state.view.cy = old.cy; state.view.scale = state.view.fit * zoom;
    }
  }

  function polygon(points) {
    ctx.beginPath();
    for (var k = 0; k < points.length; k++) {
      var p = toScreen(points[k][0], points[k][1]);
      if (k === 0) { ctx.moveTo(p[0], p[1]); } else { ctx.lineTo(p[0], p[1]); }
    }
    ctx.closePath();
  }

  function drawPolyline(path, alpha) {
    ctx.beginPath();
    for (var k = 0; k < path.x.length; k++) {
      var p = toScreen(path.x[k], path.y[k]);
      if (k === 0) { ctx.moveTo(p[0], p[1]); } else { ctx.lineTo(p[0], p[1]); }
    }
    ctx.save(); ctx.globalAlpha = alpha;
    ctx.strokeStyle = path.colour; ctx.lineWidth = path.width; ctx.stroke(); ctx.restore();
  }

  function drawMarkers() {
    ctx.font = "bold 12px system-ui, sans-serif";
    D.markers.forEach(function (m) {
      var p = toScreen(m.x, m.y);
      ctx.fillStyle = "#000"; ctx.beginPath(); ctx.arc(p[0], p[1], 4, 0, 2 * Math.PI); ctx.fill();
      ctx.lineWidth = 3; ctx.strokeStyle = "rgba(255,255,255,0.9)";
      ctx.strokeText(m.label, p[0] + 7, p[1] - 7); ctx.fillText(m.label, p[0] + 7, p[1] - 7);
    });
  }

  function drawPathsOnTop() {
    D.paths.forEach(function (path) { if (path.on_top) { drawPolyline(path, 0.8); } });
    drawMarkers();
  }

  function drawPaths() {
    if (D.disc) {
      var c = toScreen(0, 0);
      ctx.save(); ctx.setLineDash([6, 4]); ctx.strokeStyle = "#555"; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.arc(c[0], c[1], D.disc.radius * state.view.scale, 0, 2 * Math.PI);
      ctx.stroke(); ctx.restore();
    }
    D.paths.forEach(function (path) { drawPolyline(path, 1); });
  }

  function drawBenches(f) {
    var speed = D.speed[f], thin = Math.min(1, 0.02 * state.view.scale);
    for (var j = B - 1; j >= 0; j--) {
      polygon(corners(f, j));
      ctx.fillStyle = colour(0.5 * (speed[j] + speed[j + 1])); ctx.fill();
      ctx.strokeStyle = "rgba(0,0,0,0.55)"; ctx.lineWidth = Math.max(0.4, thin); ctx.stroke();
    }
    polygon(corners(f, 0)); ctx.strokeStyle = "#d00000"; ctx.lineWidth = 2; ctx.stroke();
    if (state.view.scale > 30) {
      ctx.fillStyle = "#222";
      for (var k = 0; k < H; k++) {
        var p = toScreen(D.x[f][k], D.y[f][k]);
        ctx.beginPath();
        ctx.arc(p[0], p[1], Math.min(4, 0.0275 * state.view.scale), 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    var head = toScreen(D.x[f][0], D.y[f][0]);
    ctx.fillStyle = "#e00000"; ctx.beginPath(); ctx.arc(head[0], head[1], 4.5, 0, 2 * Math.PI);
    ctx.fill();
  }

  function drawContact(f) {
    var c = D.contact;
    if (!c || f !== c.frame) { return; }
    ctx.save(); ctx.strokeStyle = "#ff00c8"; ctx.lineWidth = 3;
    c.pair.forEach(function (j) { polygon(corners(f, j)); ctx.stroke(); });
    var p = toScreen(c.point[0], c.point[1]);
    ctx.lineWidth = 2.5; ctx.beginPath(); ctx.arc(p[0], p[1], 11, 0, 2 * Math.PI); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(p[0] - 17, p[1]); ctx.lineTo(p[0] - 8, p[1]);
    ctx.moveTo(p[0] + 8, p[1]); ctx.lineTo(p[0] + 17, p[1]); ctx.stroke();
    ctx.font = "bold 13px system-ui, sans-serif"; ctx.fillStyle = "#b0008c";
    var label = "first contact: benches " + (c.pair[0] + 1) + " & " + (c.pair[1] + 1);
    ctx.lineWidth = 4; ctx.strokeStyle = "rgba(255,255,255,0.95)";
    ctx.strokeText(label, p[0] + 16, p[1] - 14); ctx.fillText(label, p[0] + 16, p[1] - 14);
    ctx.restore();
  }

  function drawOverlay(f) {
    var note = D.contact ? (f === D.contact.frame ? "termination moment: first contact"
      : "contact at the last frame") : "frame " + (f + 1) + " of " + N;
    var clock = "t = " + D.times[f].toFixed(3) + " s";
    ctx.font = "12px system-ui, sans-serif";
    var boxWidth = ctx.measureText(note).width;
    ctx.font = "bold 15px system-ui, sans-serif";
    boxWidth = Math.max(boxWidth, ctx.measureText(clock).width) + 16;
    ctx.fillStyle = "rgba(255,255,255,0.92)"; ctx.fillRect(8, 8, boxWidth, 44);
    ctx.fillStyle = "#111"; ctx.fillText(clock, 16, 27);
    ctx.font = "12px system-ui, sans-serif"; ctx.fillText(note, 16, 44);
    // scale bar
    var metres = [0.5, 1, 2, 5, 10, 20, 50], m = metres[0];
    for (var k = 0; k < metres.length; k++) {
      if (metres[k] * state.view.scale <= 140) { m = metres[k]; }
    }
    var len = m * state.view.scale, y = state.height - 16;
    ctx.fillStyle = "rgba(255,255,255,0.92)"; ctx.fillRect(8, y - 20, len + 50, 28);
    ctx.strokeStyle = "#111"; ctx.lineWidth = 2; ctx.beginPath();
    ctx.moveTo(16, y - 5); ctx.lineTo(16, y); ctx.lineTo(16 + len, y); ctx.lineTo(16 + len, y - 5);
    ctx.stroke(); ctx.fillStyle = "#111"; ctx.fillText(m + " m", 22 + len, y + 2);
  }

  function drawSelection(f) {
    if (state.selected < 0) { return; }
    polygon(corners(f, state.selected));
    ctx.strokeStyle = "#000"; ctx.lineWidth = 3; ctx.stroke();
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 1; ctx.stroke();
  }

  function pad(text, width) { while (text.length < width) { text = " " + text; } return text; }

  function benchName(j) {
    if (j === 0) { return "head"; }
    return j === B - 1 ? "tail" : "body";
  }

  function benchText(f, j) {
    var s = D.speed[f], xs = D.x[f], ys = D.y[f];
    function row(name, k) {
      return pad(name + " " + k, 9) + pad(xs[k].toFixed(6), 11) + pad(ys[k].toFixed(6), 11) +
        pad(s[k].toFixed(6), 10);
    }
    return "bench " + (j + 1) + " of " + B + " (" + benchName(j) + "), index " + j + "\n" +
      pad("handle", 9) + pad("x (m)", 11) + pad("y (m)", 11) + pad("v (m/s)", 10) + "\n" +
      row("front", j) + "\n" + row("rear", j + 1);
  }

  function updateInfo() {
    var f = state.frame, j = state.selected;
    if (j < 0) {
      info.textContent = "hover a bench"; info.setAttribute("data-bench", "");
      info.removeAttribute("data-corners"); tooltip.style.display = "none"; return;
    }
    var text = benchText(f, j);
    info.textContent = text + (state.pinned ? "\n(pinned: click to release)" : "");
    info.setAttribute("data-bench", String(j));
    info.setAttribute("data-front", JSON.stringify([D.x[f][j], D.y[f][j], D.speed[f][j]]));
    info.setAttribute("data-rear",
      JSON.stringify([D.x[f][j + 1], D.y[f][j + 1], D.speed[f][j + 1]]));
    info.setAttribute("data-corners", JSON.stringify(corners(f, j)));
    if (state.mouse) {
      tooltip.textContent = text; tooltip.style.display = "block";
      var left = state.mouse[0] + 14, top = state.mouse[1] + 14;
      if (left + tooltip.offsetWidth > state.width) {
        left = state.mouse[0] - tooltip.offsetWidth - 10;
      }
      if (top + tooltip.offsetHeight > state.height) {
        top = state.mouse[1] - tooltip.offsetHeight - 10;
      }
      tooltip.style.left = left + "px"; tooltip.style.top = top + "px";
    } else { tooltip.style.display = "none"; }
  }

  function updateReadout() {
    var f = state.frame, t = D.times[f], x = D.x[f][0], y = D.y[f][0];
    readout.setAttribute("data-frame", String(f));
    readout.setAttribute("data-time", String(t));
    readout.setAttribute("data-x", x.toFixed(6));
    readout.setAttribute("data-y", y.toFixed(6));
    readout.textContent = "t = " + t.toFixed(6) + " s    head (x, y) = (" + x.toFixed(6) +
      ", " + y.toFixed(6) + ") m    v = " + D.speed[f][0].toFixed(6) + " m/s    frame " +
      (f + 1) + "/" + N;
  }

  function draw() {
    var f = state.frame;
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, state.width, state.height);
    drawPaths(); drawBenches(f); drawPathsOnTop(); drawContact(f); drawSelection(f); drawOverlay(f);
    updateReadout(); updateInfo();
  }

  function setFrame(f) {
    state.frame = Math.max(0, Math.min(N - 1, Math.round(f)));
    slider.value = String(state.frame);
    draw();
  }

  function nearestFrame(t) {
    var best = 0;
    for (var k = 1; k < N; k++) {
      if (Math.abs(D.times[k] - t) < Math.abs(D.times[best] - t)) { best = k; }
    }
    return best;
  }

  function zoomTo(x, y, zoom) {
    state.view.cx = x; state.view.cy = y; state.view.scale = state.view.fit * zoom;
  }

  function showContact() {
    if (!D.contact) { return; }
    setPlaying(false);
    zoomTo(D.contact.point[0], D.contact.point[1], Math.max(1, 110 / state.view.fit));
    setFrame(D.contact.frame);
  }

  function applyHash() {
    var hash = window.location.hash.replace(/^#/, ""), params = {};
    hash.split("&").forEach(function (part) {
      if (!part) { return; }
      var k = part.indexOf("=");
      params[decodeURIComponent(k < 0 ? part : part.slice(0, k))] =
        k < 0 ? "" : decodeURIComponent(part.slice(k + 1));
    });
    var frame = state.frame;
    if ("t" in params) { frame = nearestFrame(Number(params.t)); }
    if ("frame" in params) { frame = Number(params.frame); }
    if ("zoom" in params) {
      var at = ("at" in params ? params.at : state.view.cx + "," + state.view.cy)
        .split(",").map(Number);
      zoomTo(at[0], at[1], Number(params.zoom));
    }
    state.frame = Math.max(0, Math.min(N - 1, Math.round(frame)));
    if ("bench" in params) {
      var j = Math.round(Number(params.bench));
      if (j >= 0 && j < B) { state.selected = j; state.pinned = true; }
    }
    if ("probe" in params) {
      var p = params.probe.split(",").map(Number);
      state.selected = pick(p[0], p[1]); state.pinned = state.selected >= 0;
    }
    if ("contact" in params) { showContact(); return; }
    setFrame(state.frame);
  }

  function setPlaying(on) {
    state.playing = on; playButton.textContent = on ? "Pause" : "Play";
    if (on) {
      if (state.frame >= N - 1) { state.frame = 0; }
      state.simTime = D.times[state.frame]; state.last = 0;
      window.requestAnimationFrame(tick);
    }
  }

  function tick(now) {
    if (!state.playing) { return; }
    if (state.last) {
      state.simTime += (now - state.last) / 1000 * Number(document.getElementById("rate").value);
    }
    state.last = now;
    var f = state.frame;
    while (f < N - 1 && D.times[f + 1] <= state.simTime) { f++; }
    if (f !== state.frame) { setFrame(f); }
    if (f >= N - 1) { setPlaying(false); return; }
    window.requestAnimationFrame(tick);
  }

  function mousePosition(event) {
    var r = canvas.getBoundingClientRect();
    return [event.clientX - r.left, event.clientY - r.top];
  }

  canvas.addEventListener("mousemove", function (event) {
    var m = mousePosition(event);
    if (state.drag) {
      state.view.cx = state.drag.cx - (m[0] - state.drag.x) / state.view.scale;
      state.view.cy = state.drag.cy + (m[1] - state.drag.y) / state.view.scale;
      state.drag.moved = true; draw(); return;
    }
    state.mouse = m;
    if (!state.pinned) { var w = toWorld(m[0], m[1]); state.selected = pick(w[0], w[1]); }
    draw();
  });
  canvas.addEventListener("mouseleave", function () {
    state.mouse = null; state.drag = null;
    if (!state.pinned) { state.selected = -1; }
    draw();
  });
  canvas.addEventListener("mousedown", function (event) {
    var m = mousePosition(event);
    state.drag = { x: m[0], y: m[1], cx: state.view.cx, cy: state.view.cy, moved: false };
  });
  canvas.addEventListener("mouseup", function (event) {
    var drag = state.drag; state.drag = null;
    if (drag && drag.moved) { return; }
    var m = mousePosition(event), w = toWorld(m[0], m[1]), j = pick(w[0], w[1]);
    if (state.pinned && (j === state.selected || j < 0)) { state.pinned = false; }
    else if (j >= 0) { state.selected = j; state.pinned = true; }
    draw();
  });
  canvas.addEventListener("wheel", function (event) {
    event.preventDefault();
    var m = mousePosition(event), before = toWorld(m[0], m[1]);
    state.view.scale *= Math.exp(-0.0015 * event.deltaY);
    state.view.scale = Math.max(0.2 * state.view.fit,
                                Math.min(2000 * state.view.fit, state.view.scale));
    var after = toWorld(m[0], m[1]);
    state.view.cx += before[0] - after[0]; state.view.cy += before[1] - after[1];
    draw();
  }, { passive: false });
  slider.addEventListener("input", function () {
    setPlaying(false); setFrame(Number(slider.value));
  });
  playButton.addEventListener("click", function () { setPlaying(!state.playing); });
  document.getElementById("fit").addEventListener("click", function () { fitView(); draw(); });
  var contactButton = document.getElementById("contact");
  if (contactButton) { contactButton.addEventListener("click", showContact); }
  document.addEventListener("keydown", function (event) {
    if (event.target === slider) { return; }
    if (event.key === "ArrowRight") { setPlaying(false); setFrame(state.frame + 1); }
    else if (event.key === "ArrowLeft") { setPlaying(false); setFrame(state.frame - 1); }
    else if (event.key === " ") { event.preventDefault(); setPlaying(!state.playing); }
  });
  window.addEventListener("resize", function () {
    state.mouse = null;  // the pointer is no longer over what it was over
    if (!state.pinned) { state.selected = -1; }
    resize(); draw();
  });
  window.addEventListener("hashchange", applyHash);

  var checks = document.getElementById("checks"), lines = [];
  Object.keys(D.checks).forEach(function (k) {
    lines.push(k + ": " + D.checks[k].toExponential(2));
  });
  checks.textContent = lines.length ? "agreement with the independent solver\n" + lines.join("\n")
    : "no independent checks recorded";
  checks.style.whiteSpace = "pre";

  buildLegend();
  resize();
  applyHash();
  document.documentElement.setAttribute("data-state", "ready");
})();
</script>
</body>
</html>
"""


if __name__ == "__main__":
    sys.exit(
        run(
            ViewerSettings(sys.argv[1] if len(sys.argv) > 1 else "q4"),
            Path("results"),
            Progress("view"),
        )
        and 0
    )
