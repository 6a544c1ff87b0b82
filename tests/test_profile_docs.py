"""docs/profile.md is generated from the schema: it fails here when the two drift."""

from gateway.profile_docs import markdown
from tests.conftest import ROOT


def test_profile_reference_matches_the_schema() -> None:
    doc = (ROOT / "docs" / "profile.md").read_text()
    assert doc == markdown(), "docs/profile.md is stale: run `python -m gateway.profile_docs > docs/profile.md`"


def test_the_bounds_table_in_docs_safety_is_the_schemas() -> None:
    from gateway.profile_docs import bounds_markdown

    assert bounds_markdown() in (ROOT / "docs" / "safety.md").read_text()


def test_the_multi_camera_example_on_the_page_is_a_valid_profile() -> None:
    import yaml

    from gateway.cells import camera_profile, cell_safety, layout_of
    from gateway.layout import check_layout
    from gateway.profile import profile_from_dict
    from gateway.profile_docs import EXAMPLE

    profile = profile_from_dict(yaml.safe_load(EXAMPLE))
    check_layout(profile)
    (plan,) = layout_of(profile).plans()
    assert plan.cameras == ("left", "right") and (plan.modbus_unit_id, plan.canopen_node_id) == (1, 32)
    assert camera_profile(profile, "right").safety.frame_timeout_s == 0.8
    assert cell_safety(profile, 0).clear_time_s == 2.0
    assert EXAMPLE in (ROOT / "docs" / "profile.md").read_text()
