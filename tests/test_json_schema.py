"""docs/json-schema.md documents every key of every ``qN.json``, and no key that no file has.

The page has a section "Keys common to every file" and one section per file
(``## q1.json`` .. ``## q5.json``), each with a table whose rows start with a
key path in backticks. Key paths are dotted (``contact.corner.bench``); the
elements of a list of objects are ``name[]`` (``sweep[].pitch_m``). The keys
under ``scenario`` are covered by the page's generated table (tests/test_docs.py
runs it), and the keys under ``seconds.<stage>`` are step names: neither is
listed here.

Two rules of the page are applied before comparing:

* A row whose meaning says "same keys as `X`" documents an object whose keys
  are those of ``X``: the keys under it are compared as keys under ``X``.
* Some objects have keys that depend on the data (:data:`EITHER_OR`): the page
  documents both variants, so a file that shows one variant expects the other
  too.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from experiments.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "json-schema.md"
COMMON = "Keys common to every file"
TASK_NAMES = [task.name for task in TASKS]

ROW_KEY = re.compile(r"^\|\s*`([^`]+)`\s*\|")
SAME_KEYS = re.compile(r"same keys as `([^`]+)`", re.IGNORECASE)

EITHER_OR: dict[str, dict[str, tuple[tuple[str, ...], tuple[str, ...]]]] = {
    # An approach is collision-free (with its nearest miss) or not (with where an overlap is
    # proven); the certificates above and below the answer are approaches too.
    "q3": {
        "sweep[]": (
            ("certified_min_gap_m", "nearest_miss")
            + ("nearest_miss.gap", "nearest_miss.time", "nearest_miss.pair"),
            ("overlap_proven_at_s", "overlapping_benches", "no_contact_before_s"),
        )
    },
    # A point on a spiral has the spiral's polar angle, a point on an arc the angle at its centre;
    # the peak handle's location has the keys of the head's.
    "q5": {"where.head": (("spiral_polar_angle_theta_rad",), ("angle_at_arc_centre_rad",))},
}
"""Task -> object path -> its two alternative sets of keys (relative to the object)."""


def page_rows() -> list[tuple[str, str, str]]:
    """(level-2 heading, documented key path, its table row) for every row of the page."""
    found, heading = [], ""
    for line in PAGE.read_text(encoding="utf-8").splitlines():
        if line.startswith("## "):
            heading = line[3:].strip()
        elif match := ROW_KEY.match(line):
            found.append((heading, match[1], line))
    return found


def page_sections() -> dict[str, dict[str, str]]:
    """Level-2 heading -> {documented key path: its table row}."""
    sections: dict[str, dict[str, str]] = {}
    for heading, key, row in page_rows():
        sections.setdefault(heading, {})[key] = row
    return sections


def section_of(task: str, sections: dict[str, dict[str, str]]) -> dict[str, str]:
    """The rows of the section ``## qN.json``."""
    title = f"{task}.json"
    assert title in sections, f"{PAGE.name} has no section '## {title}'"
    return sections[title]


def key_paths(value, path: str = "") -> set[str]:
    """Every key path of a JSON value, but none under ``scenario`` or ``seconds.<stage>``."""
    found = set()
    if isinstance(value, dict):
        for key, item in value.items():
            child = f"{path}.{key}" if path else key
            found.add(child)
            if child != "scenario" and not child.startswith("seconds."):
                found |= key_paths(item, child)
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, dict):
                found |= key_paths(item, f"{path}[]")
    return found


def same_keys(rows: dict[str, str]) -> dict[str, str]:
    """Object path -> the path whose keys it has, from the rows that say "same keys as `X`"."""
    return {key: match[1] for key, row in rows.items() if (match := SAME_KEYS.search(row))}


def under(path: str, prefix: str) -> bool:
    """Whether ``path`` is a key of the object ``prefix``, or of the elements of the list."""
    return path.startswith((prefix + ".", prefix + "[]."))


def as_documented(paths: set[str], aliases: dict[str, str]) -> set[str]:
    """The paths with every key under an alias rewritten as a key under its target."""
    longest_first = sorted(aliases, key=len, reverse=True)
    result = set()
    for path in paths:
        for _ in range(len(aliases) + 1):  # an alias may lead to another one
            alias = next((a for a in longest_first if under(path, a)), None)
            if alias is None:
                break
            path = aliases[alias] + path[len(alias) :]
        result.add(path)
    return result


def with_alternatives(paths: set[str], task: str) -> set[str]:
    """The paths, plus both variants of every data-dependent object that is present."""
    expected = set(paths)
    for prefix, variants in EITHER_OR.get(task, {}).items():
        if any(path.startswith(prefix + ".") for path in paths):
            expected |= {f"{prefix}.{key}" for keys in variants for key in keys}
    return expected


def expected_keys(task: str, data: dict, rows: dict[str, str]) -> set[str]:
    """The key paths of one file, as the page writes them."""
    return with_alternatives(as_documented(key_paths(data), same_keys(rows)), task)


def read_result(results: dict[str, Path], task: str) -> dict:
    return json.loads((results[task] / f"{task}.json").read_text(encoding="utf-8"))


@pytest.mark.slow
@pytest.mark.parametrize("task", TASK_NAMES)
def test_page_documents_exactly_the_keys_of_the_file(task, small_results):
    sections = page_sections()
    common, own = sections[COMMON], section_of(task, sections)
    rows = {**common, **own}
    expected = expected_keys(task, read_result(small_results, task), rows)

    targets = {
        target for target in same_keys(rows).values() if not any(under(key, target) for key in rows)
    }
    missing = sorted(expected - set(rows))
    stale = sorted(set(own) - expected)
    assert not (targets or missing or stale), (
        f"{PAGE.name} and {task}.json disagree:\n"
        f"  keys of {task}.json missing from the page: {missing}\n"
        f"  keys in '## {task}.json' that {task}.json does not have: {stale}\n"
        f"  'same keys as' targets not documented: {sorted(targets)}"
    )


@pytest.mark.slow
def test_every_common_key_is_in_some_file(small_results):
    sections = page_sections()
    common = sections[COMMON]
    found = set()
    for task in TASK_NAMES:
        rows = {**common, **section_of(task, sections)}
        found |= expected_keys(task, read_result(small_results, task), rows)
    stale = sorted(set(common) - found)
    assert not stale, f"keys in '## {COMMON}' of {PAGE.name} that no qN.json has: {stale}"


def test_page_has_a_section_per_file_and_each_key_once():
    sections = page_sections()
    absent = [f"## {title}" for title in (COMMON, *(f"{t}.json" for t in TASK_NAMES))]
    absent = [title for title in absent if title[3:] not in sections]
    rows = [(heading, key) for heading, key, _ in page_rows()]
    repeated = sorted(
        {f"{heading}: {key}" for heading, key in rows if rows.count((heading, key)) > 1}
    )
    assert not (absent or repeated), (
        f"{PAGE.name}: sections missing: {absent}; keys documented twice: {repeated}"
    )
