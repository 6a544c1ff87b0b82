"""docs/profile.md is generated from the schema: it fails here when the two drift."""

from gateway.profile_docs import markdown
from tests.conftest import ROOT


def test_profile_reference_matches_the_schema() -> None:
    doc = (ROOT / "docs" / "profile.md").read_text()
    assert doc == markdown(), "docs/profile.md is stale: run `python -m gateway.profile_docs > docs/profile.md`"


def test_the_bounds_table_in_docs_safety_is_the_schemas() -> None:
    from gateway.profile_docs import bounds_markdown

    assert bounds_markdown() in (ROOT / "docs" / "safety.md").read_text()
