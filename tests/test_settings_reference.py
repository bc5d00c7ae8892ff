"""The settings reference (tisearch.config.settings.settings_reference): one complete row per setting.

Each row's default is read back as TOML and must load into the schema's own default, so the
reference cannot print a default the loader would not give.
"""

from __future__ import annotations

import sys
from dataclasses import MISSING

import pytest

from tisearch.config import scenario as sc
from tisearch.config.hypotheses import Transition
from tisearch.config.settings import _specs, settings_reference
from tisearch.config.sightings import Find

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

KEYS = ["section", "name", "type", "unit", "default", "check", "doc"]
SECTIONS = {**sc._SECTIONS, "reported_areas": sc.ReportedArea, "aircraft": sc.AircraftGroup,
            "hypotheses": sc.Hypothesis, "hypotheses.finds": Find, "hypotheses.transitions": Transition,
            "forcing": sc.ForcingTable}


def test_every_row_has_the_keys_as_one_line_strings():
    rows = settings_reference()
    for row in rows:
        assert list(row) == KEYS
        assert all(isinstance(v, str) and "\n" not in v for v in row.values()), row
        assert row["name"] and row["type"] and row["unit"] and row["doc"] and row["default"], row


def test_every_setting_of_the_schema_has_one_row():
    rows = settings_reference()
    keys = [(r["section"], r["name"]) for r in rows]
    assert len(keys) == len(set(keys))
    expected = {(sec, f.name) for sec, cls in SECTIONS.items() for f in _specs(cls)}
    expected |= {("", "name"), ("", "description"), ("", "extends")}
    assert set(keys) == expected


@pytest.mark.parametrize("row", [r for r in settings_reference() if r["section"] in SECTIONS],
                         ids=lambda r: f"{r['section']}.{r['name']}")
def test_a_rows_default_loads_as_the_schemas_default(row):
    f = next(f for f in _specs(SECTIONS[row["section"]]) if f.name == row["name"])
    want = sc.STEERING_DEFAULTS.get(row["section"], {}).get(f.name, f.default)
    if want is MISSING:
        assert row["default"] == "(required)"
    elif want is None:
        assert row["default"] == "(unset)"
    else:
        got = f.metadata["kind"].coerce(tomllib.loads(f"v = {row['default']}")["v"], None)
        assert got == want
        if row["section"] in sc._SECTIONS and row["section"] != "aircraft":
            assert got == sc.default(f"{row['section']}.{row['name']}")


def test_units_and_checks_in_words():
    rows = {(r["section"], r["name"]): r for r in settings_reference()}
    assert rows[("search", "speed_kmh")]["unit"] == "km/h"
    assert rows[("search", "speed_kmh")]["check"] == "> 0"
    assert rows[("drift", "tracers")]["check"] == ">= 1"
    assert rows[("dsmc", "beta")]["default"] == "-1.5" and rows[("mdsmc", "beta")]["default"] == "-0.5"
    assert rows[("drift", "method")]["check"] == "one of " + ", ".join(sc.METHODS)
    assert rows[("search", "days")]["type"] == "list of date"
