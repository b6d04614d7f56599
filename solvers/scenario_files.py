"""Scenario files: a TOML file of field values, or the ``scenario`` section of a ``qN.json``.

A scenario file holds flat keys, the same names as the CLI's options with
``_`` for ``-`` (the dragon's fields at the top level too)::

    # variant.toml
    pitch = 0.6
    head_speed = 1.2
    n_benches = 100

Every key is optional and defaults to the contest's value. A ``qN.json``
written by ``bench-dragon qN`` is read the same way: its ``scenario`` section
is the full resolved scenario of that run, so ``bench-dragon qN --scenario
results/qN.json`` repeats it exactly (JSON keeps every float to the bit).

Every problem is one :class:`ScenarioFileError` (a ``ValueError``) whose
message names the file and the key: a missing file, malformed TOML or JSON,
an unknown key (the allowed ones are listed), a wrong type or a value out of
range.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from formulation.validation import check_value

SCENARIO_SECTION = "scenario"
"""The key of a result JSON's section that holds the resolved scenario."""


class ScenarioFileError(ValueError):
    """A scenario file that cannot be read or holds a bad key or value."""


def read_scenario_file(path: str | Path) -> dict[str, Any]:
    """The raw key -> value mapping of a TOML or JSON scenario file (not yet checked).

    ``.json`` files are read as JSON (the ``scenario`` section if there is
    one), anything else as TOML.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioFileError(f"scenario file {str(path)!r} does not exist") from None
    except IsADirectoryError:
        raise ScenarioFileError(f"scenario file {str(path)!r} is a directory") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioFileError(f"scenario file {str(path)!r} cannot be read: {error}") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise ScenarioFileError(f"{path}: not valid JSON: {error}") from None
        if isinstance(data, dict) and isinstance(data.get(SCENARIO_SECTION), dict):
            data = data[SCENARIO_SECTION]
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise ScenarioFileError(f"{path}: not valid TOML: {error}") from None
    if not isinstance(data, dict):
        raise ScenarioFileError(f"{path}: expected a table of key = value pairs")
    return data


def check_scenario_values(
    values: Mapping[str, Any], specs: Mapping[str, dict], source: str
) -> dict[str, Any]:
    """``values`` with every key known and every value of its field's kind and range.

    Parameters
    ----------
    values
        Key -> value, e.g. from :func:`read_scenario_file`.
    specs
        The allowed keys with their :func:`formulation.validation.spec` metadata.
    source
        Where the values came from, for the messages (the file's path).

    Raises
    ------
    ScenarioFileError
        Naming the source and the first bad key.
    """
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ScenarioFileError(
            f"{source}: unknown key {unknown[0]!r}; allowed keys: {', '.join(specs)}"
        )
    checked = {}
    for key, value in values.items():
        try:
            checked[key] = check_value(key, value, specs[key])
        except ValueError as error:
            raise ScenarioFileError(f"{source}: key {key!r}: {error}") from None
    return checked


def load_scenario(path: str | Path, specs: Mapping[str, dict]) -> dict[str, Any]:
    """Read and check a scenario file against the allowed keys: :func:`read_scenario_file`
    then :func:`check_scenario_values`."""
    return check_scenario_values(read_scenario_file(path), specs, str(path))
