"""The lab's static files (``assets/``, package ``uotcs_lab.assets``): every one the code
names exists in the package, the HTML blocks use lab.css's classes instead of inline
styles, the stylesheet's colours are the charts' colours, and a tab gets the stylesheet
and the logo."""

from __future__ import annotations

import ast
import base64
import re
import xml.etree.ElementTree as ET
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from uotcs_lab.assets_files import data_uri, read_asset, style_tag
from _labtools import wait_until as _wait

ROOT = Path(__file__).resolve().parents[1]
ASSET_NAME = re.compile(r"^[\w.-]+\.(css|html|svg|png|ico|md)$")
# Files the lab sends a tab to save (e.g. the studio's uotcs_specs.md) are named so; no asset is.
DOWNLOAD_PREFIX = "uotcs_"
# Shipped but not used by the lab's page, with the reason (docs/design.md says more).
UNUSED = {"favicon.svg": "viser 1.1.1 serves its own index.html and icon; it has no favicon option"}


def _referenced() -> dict[str, str]:
    """Asset file names written as string literals in app/ -> the first file naming one."""
    out = {}
    for path in sorted((ROOT / "app").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and ASSET_NAME.match(node.value)
                and not node.value.startswith(DOWNLOAD_PREFIX)
            ):
                out.setdefault(node.value, str(path.relative_to(ROOT)))
    return out


def _css_classes(css: str) -> dict[str, str]:
    """{class: its declarations} for the simple one-class rules of lab.css."""
    css = re.sub(r"/\*.*?\*/", "", css, flags=re.S)
    rules = {}
    for selector, body in re.findall(r"([^{}]+)\{([^}]*)\}", css):
        for cls in re.findall(r"\.(lab-[\w-]+)", selector):
            rules[cls] = rules.get(cls, "") + body
    return rules


def _color(declarations: str, prop: str) -> str:
    return re.search(rf"(?:^|;|\s){prop}:\s*(#[0-9a-fA-F]{{6}})", declarations).group(1).lower()


def test_every_asset_the_code_names_is_in_the_package():
    named = _referenced()
    assert {"lab.css", "logo.svg", "plots_legend.html", "equations.html"} <= set(named)
    package = files("uotcs_lab.assets")
    missing = {name: where for name, where in named.items() if not package.joinpath(name).is_file()}
    assert missing == {}
    for name in named:
        assert read_asset(name) if not name.endswith(".svg") else data_uri(name)


def test_every_shipped_asset_is_used_or_says_why_not():
    shipped = {p.name for p in (ROOT / "assets").iterdir() if p.is_file() and p.suffix != ".py"}
    assert shipped - set(_referenced()) == set(UNUSED)


def test_asset_names_are_plain_file_names():
    assert not [p.name for p in (ROOT / "assets").iterdir() if p.name.startswith(DOWNLOAD_PREFIX)]
    for bad in ("../pyproject.toml", "sub/lab.css", "", ".hidden"):
        with pytest.raises(ValueError, match="allowed a plain file name"):
            read_asset(bad)


@pytest.mark.parametrize("name", ["logo.svg", "favicon.svg"])
def test_the_drawings_are_svg_with_a_viewbox(name):
    root = ET.fromstring(read_asset(name))
    assert root.tag == "{http://www.w3.org/2000/svg}svg" and len(root.get("viewBox").split()) == 4
    uri = data_uri(name)
    assert uri.startswith("data:image/svg+xml;base64,")
    assert base64.b64decode(uri.split(",", 1)[1]).decode("utf-8") == read_asset(name)


def _blocks() -> dict[str, str]:
    """Every HTML block the panels build, for a typical state."""
    from uotcs_core import Params
    from uotcs_lab.panels.equations import STATIC_MATHML, compute, live_mathml
    from uotcs_lab.panels.inside import grid_html, membership_legend, resolve_table, row_text

    table = resolve_table("mvw")
    edited = [row_text(r) for r in table]
    edited[0] = "NB NB zz -- NB NM NS"  # a bad cell, a no-rule cell and a changed one
    x = np.array([0.1, -0.2, 0.05, 0.0, 0.0, 0.0])
    return {
        "grid": grid_html(edited, table),
        "membership legend": membership_legend(),
        "live equations": live_mathml(compute(Params(), x)),
        "static equations": STATIC_MATHML,
        "plots legend": read_asset("plots_legend.html"),
    }


def test_the_blocks_use_the_stylesheet_classes_not_inline_styles():
    classes = _css_classes(read_asset("lab.css"))
    for name, html in _blocks().items():
        assert "style=" not in html, name
        used = set(re.findall(r"class=['\"]([^'\"]+)['\"]", html))
        lab = {c for group in used for c in group.split() if c.startswith("lab-")}
        assert lab and lab <= set(classes), (name, lab - set(classes))


def test_the_grid_still_marks_bad_missing_and_edited_cells():
    grid = _blocks()["grid"]
    assert re.search(r"class='lab-bad lab-outlined'>zz\?<", grid, re.I)
    assert "class='lab-no-rule lab-outlined'>–<" in grid  # "--" where the table has a rule
    from uotcs_lab.panels.inside import grid_html, resolve_table, row_text

    table = resolve_table("mvw")
    rows = [row_text(r) for r in table]
    rows[0] = "<b>x</b> NB NB NB NM NS ZR"
    assert "<b>" not in grid_html(rows, table)  # what a student types is text, not markup


def test_the_stylesheet_colours_are_the_charts_colours():
    from uotcs_lab.panels import inside, plots

    rules = _css_classes(read_asset("lab.css"))
    for cls, key in (("lab-c-main", "main"), ("lab-c-ref", "ref"), ("lab-c-ghost", "ghost"), ("lab-c-fb", "Fb")):
        assert _color(rules[cls], "color") == plots._COLORS[key].lower(), cls
    for k in range(7):
        assert _color(rules[f"lab-line-{k}"], "color") == inside._LINES[k].lower()
        assert _color(rules[f"lab-set-{k}"], "background") == inside._CELLS[k].lower()


def test_a_tab_gets_the_stylesheet_and_the_logo(raw_tab):
    from uotcs_lab.main import Lab

    lab = Lab("127.0.0.1", 0, max_sessions=1, warm=False)
    try:
        tab = raw_tab(lab.port)
        theme = tab.wait_for(lambda m: m.get("type") == "ThemeConfigurationMessage")
        image = theme["titlebar_content"]["image"]
        assert image["image_url_light"] == data_uri("logo.svg") and image["image_alt"] == "UOTCS Lab"
        # One stylesheet per panel (controls and plots): each keeps its look alone.
        assert _wait(
            lambda: (
                len(
                    [
                        m
                        for m in list(tab.messages)
                        if m.get("type") == "GuiHtmlMessage" and m["props"]["content"] == style_tag()
                    ]
                )
                == 2
            )
        )
        tab.wait_for(lambda m: m.get("type") == "GuiHtmlMessage" and "lab-c-main" in m["props"]["content"])
    finally:
        lab.stop()
