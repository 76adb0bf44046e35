"""The scenario keys' reference is generated from the settings records (vsplan.settings.reference)."""

from dataclasses import fields
from pathlib import Path

from vsplan.settings.fields import Table, read_settings
from vsplan.settings.records import TABLE_KEYS
from vsplan.settings.reference import DESCRIBED_TABLES, scenario_reference

DOCS = Path(__file__).resolve().parents[1] / "docs" / "reference" / "scenario.md"


def test_the_docs_reference_is_the_generated_one():
    assert DOCS.read_text() == scenario_reference(), "run: python -m vsplan.settings.reference > " + str(DOCS)


def test_every_key_of_a_described_table_has_its_doc_its_reader_and_a_row():
    page = scenario_reference()
    for name, settings, _ in DESCRIBED_TABLES:
        keys = [f.name for f in fields(settings)]
        assert tuple(keys) == TABLE_KEYS[name]  # the reader's known keys are the fields
        for f in fields(settings):
            assert f.metadata["doc"] and "read" in f.metadata, f"{name}.{f.name}"
            assert f"| `{f.name}` |" in page
            if f.default is None:  # unset by default: the starter shows an example
                assert "example" in f.metadata, f"{name}.{f.name}"
        assert read_settings(Table({}, name, TABLE_KEYS[name]), settings) == settings()  # defaults
