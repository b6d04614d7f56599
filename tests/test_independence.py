"""The independent checks share no code with the model they check.

``solvers/independent/`` holds the numpy-only solvers and the exact overlap
certificate that vouch for the CasADi/Ipopt results. They may use numpy, scipy
and the project's input checks (``formulation.validation``, itself
import-free), but not CasADi nor any other part of ``formulation/``: a mistake
in the model must not be repeated by its check. Two tests: what the source
says (every import statement, read with ``ast``), and what actually happens
(importing each module in a fresh interpreter loads no CasADi and no other
formulation module, also through package ``__init__`` files).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "solvers" / "independent"
MODULES = sorted(PACKAGE.glob("*.py"))
ALLOWED_FORMULATION = {"formulation.validation"}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, package: str = "solvers.independent") -> set[str]:
    """Every module an import statement of the file names, relative imports resolved.

    ``from a.b import c`` counts as ``a.b`` and as ``a.b.c`` (c may be a
    module), so ``from formulation import dragon`` is caught. ``package`` is
    the file's package, against which relative imports are resolved.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):  # also imports inside functions
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names if alias.name != "*")
    return found


def forbidden(names: set[str]) -> set[str]:
    """The names that are CasADi or a formulation module other than the allowed ones."""
    # ``from formulation.validation import require_number`` also names
    # formulation.validation.require_number: a function of the allowed module
    allowed = {"formulation"} | ALLOWED_FORMULATION
    bad = set()
    for name in names:
        top = name.split(".")[0]
        inside_allowed = any(name.startswith(f"{ok}.") for ok in ALLOWED_FORMULATION)
        if top == "casadi" or (top == "formulation" and name not in allowed and not inside_allowed):
            bad.add(name)
    return bad


def test_the_package_has_the_modules_this_test_is_about():
    names = {p.stem for p in MODULES}
    assert {"__init__", "certificate", "rectangles", "reference"} <= names


def test_the_import_reader_sees_what_it_must_refuse(tmp_path):
    """The reader itself, on a file with every kind of import statement."""
    sample = tmp_path / "sample.py"
    sample.write_text(
        "import casadi as ca\n"
        "from . import reference\n"
        "from formulation import dragon\n"
        "from formulation.validation import require_number\n"
        "def f():\n"
        "    from formulation.paths import ArchimedeanSpiral\n",
        encoding="utf-8",
    )
    names = imported_modules(sample)
    assert "solvers.independent.reference" in names  # the relative import, resolved
    assert forbidden(names) == {
        "casadi",
        "formulation.dragon",
        "formulation.paths",
        "formulation.paths.ArchimedeanSpiral",
    }


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_no_casadi_and_no_formulation_but_validation_in_the_source(path):
    names = imported_modules(path)
    assert not forbidden(names), f"{path.name} imports {sorted(forbidden(names))}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_importing_loads_no_casadi_and_no_other_formulation_module(path):
    name = module_name(path)
    script = (
        "import importlib, json, sys\n"
        f"importlib.import_module({name!r})\n"
        "print(json.dumps(sorted(m for m in sys.modules "
        "if m.split('.')[0] in ('casadi', 'formulation'))))\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True
    )
    loaded = set(json.loads(run.stdout.strip().splitlines()[-1]))
    assert not any(m.split(".")[0] == "casadi" for m in loaded), f"{name} loads casadi"
    assert loaded <= {"formulation"} | ALLOWED_FORMULATION, f"{name} loads {sorted(loaded)}"
