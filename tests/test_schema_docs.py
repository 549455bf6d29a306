"""The docs' configuration key tables are the engine's schema, word for word."""

from __future__ import annotations

from pathlib import Path

import pytest

from relnav import schema_doc
from relnav.config import schema

DOCS = Path(__file__).resolve().parent.parent / "docs"


@pytest.mark.parametrize("name, style", [("log-format.md", "table"), ("engine-api.md", "block")])
def test_the_docs_key_tables_are_generated_from_the_schema(name: str, style: str) -> None:
    text = (DOCS / name).read_text(encoding="utf-8")
    assert f"<!-- config-keys:{style}:begin -->" in text, f"{name} lost its key-table markers"
    assert schema_doc.update(text) == text, (
        f"docs/{name} differs from the schema: run `python scripts/config_docs.py`"
    )


def test_every_schema_key_is_in_the_docs() -> None:
    table = (DOCS / "log-format.md").read_text(encoding="utf-8")
    for key in schema():
        assert f"| `{key['key']}` |" in table


def test_a_changed_schema_shows_in_the_table() -> None:
    keys = [dict(key) for key in schema()]
    keys[7] = keys[7] | {"default": 0.07}
    assert "[0.07]" in schema_doc.render_table(keys)
    assert "[0.07]" not in schema_doc.render_table()


def test_check_mode_reports_a_stale_file(tmp_path: Path) -> None:
    fresh = schema_doc.update("<!-- config-keys:table:begin -->\n<!-- config-keys:table:end -->\n")
    (tmp_path / "a.md").write_text(fresh.replace("[0.05]", "[0.5]", 1), encoding="utf-8")
    assert schema_doc.refresh(tmp_path, check=True) == [tmp_path / "a.md"]
    assert (tmp_path / "a.md").read_text(encoding="utf-8") != fresh
    assert schema_doc.refresh(tmp_path) == [tmp_path / "a.md"]
    assert (tmp_path / "a.md").read_text(encoding="utf-8") == fresh
    assert schema_doc.refresh(tmp_path, check=True) == []
