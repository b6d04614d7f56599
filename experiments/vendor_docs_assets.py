"""Vendor the docs site's math renderer, so the built site needs no network.

``python -m experiments.vendor_docs_assets`` fetches the npm package ``mathjax`` at
:data:`VERSION` with ``npm pack`` (the npm registry's own client), checks the tarball against
the pinned :data:`INTEGRITY`, and extracts only what the site uses into ``docs/assets/mathjax/``
(replacing what is there):

* ``tex-mml-chtml.js``: MathJax with the TeX input and the CommonHTML output, the same
  component the site used to load from a CDN;
* ``output/chtml/fonts/woff-v2/``: the CommonHTML fonts (MathJax finds them relative to the
  script, so they are loaded from the site, never from a CDN);
* ``input/tex/extensions/``: the TeX extensions MathJax autoloads when a formula uses them
  (``\\boldsymbol`` does) or ``\\require`` asks for them; the bundle of all of them is left out;
* ``LICENSE`` (Apache-2.0) and ``SOURCE.txt`` (where the files come from).

The result is committed (about 1.9 MB), so ``mkdocs build`` needs neither npm nor a network;
rerun this only to change the version. ``mkdocs.yml`` loads
``assets/mathjax/tex-mml-chtml.js`` after ``javascripts/mathjax.js`` (the configuration).
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path, PurePosixPath

VERSION = "3.2.2"
INTEGRITY = (
    "sha512-Bt+SSVU8eBG27zChVewOicYs7Xsdt40qm4+UpHyX7k0/"
    "O9NliPc+x77k1/FEsPsjKPZGJvtRZM1vO+geW0OhGw=="
)
"""The npm registry's integrity of ``mathjax-3.2.2.tgz`` (``npm view mathjax@3.2.2 dist``)."""

DEST = Path(__file__).resolve().parent.parent / "docs" / "assets" / "mathjax"


def wanted(name: str) -> str | None:
    """Where the tarball member ``name`` goes below :data:`DEST`, or None to leave it out."""
    path = PurePosixPath(name)
    if path.parts[:1] != ("package",):
        return None
    rel = PurePosixPath(*path.parts[1:])
    if str(rel) == "LICENSE":
        return "LICENSE"
    if rel.parts[:1] != ("es5",):
        return None
    inner = PurePosixPath(*rel.parts[1:])
    if str(inner) == "tex-mml-chtml.js":
        return str(inner)
    if inner.parent == PurePosixPath("output/chtml/fonts/woff-v2") and inner.suffix == ".woff":
        return str(inner)
    if (
        inner.parent == PurePosixPath("input/tex/extensions")
        and inner.suffix == ".js"
        and inner.name != "all-packages.js"
    ):
        return str(inner)
    return None


def fetch(workdir: Path) -> Path:
    """``npm pack mathjax@VERSION`` into ``workdir``; the tarball, its integrity checked."""
    npm = shutil.which("npm")
    if npm is None:
        raise SystemExit("npm is needed to fetch mathjax (Debian: apt-get install npm)")
    out = subprocess.run(
        [npm, "pack", f"mathjax@{VERSION}", "--json", "--pack-destination", str(workdir)],
        check=True,
        capture_output=True,
        text=True,
        cwd=workdir,
    ).stdout
    tarball = workdir / json.loads(out)[0]["filename"]
    digest = base64.b64encode(hashlib.sha512(tarball.read_bytes()).digest()).decode()
    if f"sha512-{digest}" != INTEGRITY:
        raise SystemExit(f"{tarball.name}: integrity sha512-{digest} is not the pinned {INTEGRITY}")
    return tarball


def extract(tarball: Path, dest: Path = DEST) -> list[str]:
    """Replace ``dest`` by the wanted members of ``tarball``; return their paths below it."""
    if dest.exists():
        shutil.rmtree(dest)
    written = []
    with tarfile.open(tarball, "r:gz") as tar:
        for member in tar.getmembers():
            target = wanted(member.name) if member.isfile() else None
            if target is None:
                continue
            path = dest / target
            path.parent.mkdir(parents=True, exist_ok=True)
            source = tar.extractfile(member)
            assert source is not None
            path.write_bytes(source.read())
            written.append(target)
    for needed in ("tex-mml-chtml.js", "LICENSE", "input/tex/extensions/boldsymbol.js"):
        if needed not in written:
            raise SystemExit(f"{tarball.name} has no {needed}: is {VERSION} a MathJax 3?")
    (dest / "SOURCE.txt").write_text(
        f"MathJax {VERSION} (Apache-2.0, see LICENSE): files of the npm package mathjax@{VERSION}\n"
        f"({INTEGRITY}), es5/ flattened into this folder.\n"
        "Written by `python -m experiments.vendor_docs_assets`; do not edit by hand.\n",
        encoding="utf-8",
    )
    return sorted(written)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", type=Path, default=DEST, help="folder to write (replaced)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        written = extract(fetch(Path(tmp)), args.dest)
    size = sum(p.stat().st_size for p in args.dest.rglob("*") if p.is_file())
    print(f"mathjax {VERSION}: {len(written)} files, {size / 1e6:.2f} MB in {args.dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
