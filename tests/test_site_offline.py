"""The docs site reads with no network: its math renders, and no page asks for anything online.

* Static: no ``<script src>``, ``<link href>`` (stylesheet, font, icon, preload ...), ``<img>``
  / ``<iframe>`` / ``<source>`` source, inline ``style``, ``@import`` or ``url()`` of the built
  site's HTML and CSS names an ``http(s)://`` (or protocol-relative) address. Plain hyperlinks
  (``<a href>``) and navigational ``<link rel>`` (canonical, alternate ...) may.
* In a browser: headless Chromium opens pages with formulas from ``file://`` with every host
  unresolvable and a dead proxy, and after the scripts ran (``--dump-dom``) every
  ``pymdownx.arithmatex`` span and div holds a MathJax ``mjx-container``, no raw ``\\(`` /
  ``\\[`` and no TeX error; MathJax's fonts loaded (none failed); and Chromium's net log shows
  no request of the page to a non-``file:`` address. A canary page that does load from the
  network proves the net-log check sees such requests.

The site is built with ``mkdocs build --strict`` (skipped if mkdocs or mkdocs-material is not
installed: ``pip install -e '.[docs]'``); the browser part is skipped where no Chromium is
found (``$CHROMIUM`` names one explicitly). MathJax is vendored in ``docs/assets/mathjax/`` by
``python -m experiments.vendor_docs_assets``.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

MATH_PAGES = ["01-coiling-in", "02-termination", "04-turnaround"]
"""Pages rendered in the browser (02 uses ``\\boldsymbol``, which MathJax autoloads)."""

REMOTE = re.compile(r"^\s*(?:[a-z][a-z0-9+.-]*:)?//", re.IGNORECASE)
"""An address that leaves the machine: ``http://``, ``https://``, ``ws://``, ``//host/``..."""

LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:", "chrome:", "chrome-extension:")

NAVIGATIONAL_RELS = {"canonical", "alternate", "prev", "next", "author", "license", "help"}
"""``<link rel>`` values that are only hyperlinks: a browser fetches nothing for them."""

CSS_URL = re.compile(r"""url\(\s*(['"]?)(.*?)\1\s*\)|@import\s+(['"])(.*?)\3""", re.IGNORECASE)


def remote(address: str) -> bool:
    """Whether ``address`` (a URL, possibly relative) names something off this machine."""
    address = address.strip()
    return bool(REMOTE.match(address)) and not address.lower().startswith(LOCAL_SCHEMES)


def css_remote_urls(css: str) -> list[str]:
    """The ``url()`` and ``@import`` addresses of a style sheet that leave the machine."""
    found = [m.group(2) if m.group(2) is not None else m.group(4) for m in CSS_URL.finditer(css)]
    return [url for url in found if url and remote(url)]


class _AssetLinks(HTMLParser):
    """Collects the addresses an HTML page makes a browser fetch (not its hyperlinks)."""

    FETCHED = {
        "script": ("src",),
        "img": ("src", "srcset"),
        "iframe": ("src",),
        "frame": ("src",),
        "source": ("src", "srcset"),
        "video": ("src", "poster"),
        "audio": ("src",),
        "track": ("src",),
        "embed": ("src",),
        "object": ("data",),
        "input": ("src",),
    }

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.remote: list[str] = []
        self._in_style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = {name: value or "" for name, value in attrs}
        names = self.FETCHED.get(tag, ())
        if tag == "link":
            rels = set(values.get("rel", "").lower().split())
            if not rels <= NAVIGATIONAL_RELS or not rels:
                names = ("href", "imagesrcset")
        for name in names:
            for address in re.split(r",\s*", values.get(name, "")):
                if address and remote(address.split()[0]):
                    self.remote.append(f"<{tag} {name}={address!r}>")
        if "style" in values:
            self.remote += [f"<{tag} style> url({u})" for u in css_remote_urls(values["style"])]
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        if tag == "style":
            self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self.remote += [f"<style> {u}" for u in css_remote_urls(data)]


def html_remote_assets(text: str) -> list[str]:
    """What an HTML page would fetch from off this machine (hyperlinks excluded)."""
    parser = _AssetLinks()
    parser.feed(text)
    parser.close()
    return parser.remote


class _MathText(HTMLParser):
    """The text inside arithmatex elements of a rendered DOM, and what MathJax put there."""

    VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[tuple[str, bool]] = []  # (tag, opens an arithmatex element)
        self.depth = 0  # arithmatex elements open
        self.elements: list[dict] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in self.VOID:
            return
        classes = (dict(attrs).get("class") or "").split()
        opens = "arithmatex" in classes and self.depth == 0
        if opens:
            self.elements.append({"text": "", "containers": 0, "errors": 0})
        if self.depth or opens:
            current = self.elements[-1]
            current["containers"] += tag == "mjx-container"
            current["errors"] += tag == "mjx-merror" or "data-mjx-error" in dict(attrs)
        self.depth += opens
        self.stack.append((tag, opens))

    def handle_endtag(self, tag: str) -> None:
        if tag in self.VOID:
            return
        while self.stack:
            open_tag, opened = self.stack.pop()
            self.depth -= opened
            if open_tag == tag:
                break

    def handle_data(self, data: str) -> None:
        if self.depth:
            self.elements[-1]["text"] += data


def math_elements(text: str) -> list[dict]:
    """Each arithmatex element of HTML ``text``: its text, mjx-containers and TeX errors."""
    parser = _MathText()
    parser.feed(text)
    parser.close()
    return parser.elements


# --- the built site -------------------------------------------------------------------------


def test_the_checks_see_remote_assets():
    page = """<html><head>
        <link rel="stylesheet" href="https://fonts.googleapis.com/css?family=Roboto">
        <link rel="preconnect" href="https://fonts.gstatic.com">
        <link rel="canonical" href="https://example.org/page/">
        <script src="//unpkg.com/x.js"></script><script src="../assets/local.js"></script>
        <style>@import "https://example.org/a.css"; b { background: url(data:image/png;x) }</style>
        </head><body><a href="https://example.org/">a hyperlink</a>
        <img src="figures/local.png"><div style="background: url('http://example.org/i.png')">
        </div></body></html>"""
    assert len(html_remote_assets(page)) == 5
    assert css_remote_urls("@font-face { src: url(https://x.org/f.woff2) } a { b: url(f.woff) }")
    assert not css_remote_urls('a { b: url("data:image/svg+xml;charset=utf-8,<svg/>") }')
    rendered = (
        '<p><span class="arithmatex"><mjx-container><mjx-math></mjx-math></mjx-container></span>'
        '<span class="arithmatex">\\(x\\)</span></p>'
    )
    found = [(e["containers"], e["text"]) for e in math_elements(rendered)]
    assert found == [(1, ""), (0, r"\(x\)")]


def test_site_fetches_nothing_remote(docs_site):
    pages = sorted(docs_site.rglob("*.html"))
    sheets = sorted(docs_site.rglob("*.css"))
    assert pages and sheets
    found = [
        f"{path.relative_to(docs_site)}: {what}"
        for path in pages
        for what in html_remote_assets(path.read_text("utf-8"))
    ] + [
        f"{path.relative_to(docs_site)}: url({url})"
        for path in sheets
        for url in css_remote_urls(path.read_text("utf-8", errors="replace"))
    ]
    assert not found, "the site loads from the network:\n" + "\n".join(found[:20])
    mathjax = docs_site / "assets" / "mathjax"
    assert (mathjax / "tex-mml-chtml.js").is_file(), "run python -m experiments.vendor_docs_assets"
    assert len(list((mathjax / "output" / "chtml" / "fonts" / "woff-v2").glob("*.woff"))) >= 20
    assert (mathjax / "input" / "tex" / "extensions" / "boldsymbol.js").is_file()


# --- in a browser with no network -----------------------------------------------------------


def chromium() -> str | None:
    """A Chromium (or Chrome) binary: ``$CHROMIUM``, else the first on the path."""
    if os.environ.get("CHROMIUM"):
        return shutil.which(os.environ["CHROMIUM"])
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if path := shutil.which(name):
            return path
    return None


PROBE = """<script>
// test_site_offline: once MathJax has typeset and the fonts settled, record every font's status.
window.addEventListener("load", () => {
  MathJax.startup.promise.then(() => document.fonts.ready).then(
    () => report([...document.fonts].map((f) => [f.family, f.status])),
    (err) => report("error: " + err),
  );
  function report(value) {
    const out = document.createElement("pre");
    out.id = "offline-probe";
    out.textContent = JSON.stringify(value);
    document.body.appendChild(out);
  }
});
</script>"""


def browse_offline(url: str, workdir: Path) -> tuple[str, list[str]]:
    """Open ``url`` in headless Chromium with no network: the DOM after its scripts ran, and
    the non-local addresses the page requested (from Chromium's net log)."""
    binary = chromium()
    if binary is None:
        pytest.skip("no Chromium found (Debian: apt-get install chromium; or set $CHROMIUM)")
    workdir.mkdir(parents=True, exist_ok=True)
    netlog = workdir / "netlog.json"
    command = [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--virtual-time-budget=10000",
        f"--user-data-dir={workdir / 'profile'}",
        # No network: every host name fails to resolve, and any proxied request hits a dead port.
        "--host-resolver-rules=MAP * ~NOTFOUND",
        "--proxy-server=127.0.0.1:9",
        # Quiet Chromium's own background requests (they are told apart from the page's anyway).
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--disable-default-apps",
        f"--log-net-log={netlog}",
        "--dump-dom",
        url,
    ]
    run = subprocess.run(command, capture_output=True, text=True, timeout=180)
    assert run.returncode == 0 and run.stdout.strip(), f"chromium failed:\n{run.stderr[-3000:]}"
    return run.stdout, page_requests(netlog)


def page_requests(netlog: Path) -> list[str]:
    """The non-local URLs that pages (not Chromium itself) requested, from a net log."""
    text = netlog.read_text("utf-8", errors="replace")
    try:
        log = json.loads(text)
    except json.JSONDecodeError:  # a log cut short at exit lacks its closing brackets
        log = json.loads(text.rstrip().rstrip(",") + "]}")
    start_job = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    urls = []
    for event in log.get("events", []):
        params = event.get("params") or {}
        url = params.get("url", "")
        if event.get("type") != start_job or not url or url.startswith(LOCAL_SCHEMES):
            continue
        # Chromium's own requests (update checks, accounts) have no initiating page.
        if params.get("initiator") != "not an origin" or "file://" in str(
            params.get("network_isolation_key", "")
        ):
            urls.append(url)
    return sorted(set(urls))


@pytest.mark.slow
def test_the_net_log_sees_a_page_going_online(tmp_path):
    canary = tmp_path / "canary.html"
    canary.write_text(
        '<html><head><script src="https://unpkg.com/canary.js"></script></head>'
        '<body><img src="http://example.org/canary.png"></body></html>',
        encoding="utf-8",
    )
    _, requested = browse_offline(canary.as_uri(), tmp_path / "browser")
    assert "https://unpkg.com/canary.js" in requested
    assert "http://example.org/canary.png" in requested


@pytest.mark.slow
@pytest.mark.parametrize("page", MATH_PAGES)
def test_math_renders_offline(docs_site, page, tmp_path):
    built = (docs_site / f"{page}.html").read_text("utf-8")  # use_directory_urls: false
    source_math = math_elements(built)
    assert source_math, f"{page} has no arithmatex math"
    # A copy in the same folder (so every relative address is the same) that reports the fonts.
    probe = docs_site / f"{page}.offline-probe.html"
    probe.write_text(built.replace("</body>", PROBE + "</body>", 1), encoding="utf-8")
    dom, requested = browse_offline(probe.as_uri(), tmp_path / "browser")

    assert not requested, f"{page} requested from the network: {requested}"
    rendered = math_elements(dom)
    assert len(rendered) == len(source_math)
    raw = [e["text"].strip()[:80] for e in rendered if "\\(" in e["text"] or "\\[" in e["text"]]
    assert not raw, f"{page}: {len(raw)} formulas left as raw TeX, e.g. {raw[:3]}"
    untypeset = [e["text"].strip()[:80] for e in rendered if e["containers"] == 0]
    assert not untypeset, f"{page}: {len(untypeset)} formulas without mjx-container"
    assert not sum(e["errors"] for e in rendered), f"{page}: MathJax reported TeX errors"

    report = re.search(r'<pre id="offline-probe">(.*?)</pre>', dom, re.S)
    assert report, f"{page}: MathJax did not finish (no probe report)"
    fonts = json.loads(html.unescape(report.group(1)))
    assert isinstance(fonts, list), f"{page}: MathJax startup failed: {fonts}"
    failed = [family for family, status in fonts if status == "error"]
    assert not failed, f"{page}: fonts failed to load: {failed}"
    loaded = {family for family, status in fonts if status == "loaded"}
    assert {"MJXZERO", "MJXTEX"} <= loaded, f"{page}: MathJax fonts not loaded: {fonts}"


@pytest.mark.parametrize(("page", "which"), [("01-coiling-in", "q1"), ("04-turnaround", "q4")])
def test_chapters_embed_their_viewer_and_the_site_carries_it(docs_site, page, which):
    """The embedded viewer is in the built site and needs no network."""
    from experiments.docs_figures import DOCS_VIEWERS

    assert which in DOCS_VIEWERS
    built = (docs_site / f"{page}.html").read_text("utf-8")
    assert f'<iframe src="viewers/{which}_viewer.html"' in built
    viewer = (docs_site / "viewers" / f"{which}_viewer.html").read_text("utf-8")
    assert "<canvas" in viewer and 'id="readout"' in viewer
    assert not re.search(r'(?:src|href)="https?://', viewer)
