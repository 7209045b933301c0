from pathlib import Path

import pytest

from uotcs_core.experiments.report import table2_section, write_report

DOC = Path(__file__).resolve().parents[1] / "docs" / "reproduction.md"


def test_checked_in_table2_section_is_current():
    text = DOC.read_text(encoding="utf-8")
    assert "<!-- section:table2 -->\n" + table2_section() + "<!-- /section:table2 -->" in text, (
        "docs/reproduction.md is stale: run `uotcs report --section table2`"
    )


def test_write_report_keeps_other_sections(tmp_path):
    path = tmp_path / "reproduction.md"
    path.write_text("# T\n\n<!-- section:other -->\nkeep me\n<!-- /section:other -->\n")
    lines = []
    assert write_report(tmp_path, sections=["table2"], progress=lines.append) == path
    text = path.read_text()
    assert "keep me" in text and "Table 2 and eq. (8)" in text
    assert lines == ["report: [1/1] section table2"]
    write_report(tmp_path, sections=["table2"])  # idempotent
    assert path.read_text() == text


@pytest.mark.timeout(300)  # 50 s at load 7 (every paper figure simulated)
def test_checked_in_figures_section_is_current(tmp_path):
    from uotcs_core.experiments.report import figures_section

    text = DOC.read_text(encoding="utf-8")
    fresh = figures_section(img_dir=tmp_path)
    assert "<!-- section:figures -->\n" + fresh + "<!-- /section:figures -->" in text, (
        "docs/reproduction.md is stale: run `uotcs report`"
    )
    assert (tmp_path / "fig11.png").stat().st_size > 10_000


def test_checked_in_advantage_section_is_current(tmp_path):
    from uotcs_core.experiments.report import advantage_section

    text = DOC.read_text(encoding="utf-8")
    fresh = advantage_section(tmp_path)
    assert "<!-- section:advantage -->\n" + fresh + "<!-- /section:advantage -->" in text, (
        "docs/reproduction.md is stale: run `uotcs report --section advantage`"
    )
    assert (tmp_path / "advantage.png").stat().st_size > 10_000
