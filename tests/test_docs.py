"""Every number a snippet in the docs shows is what the snippet prints today.

A ```python block followed by a plain ``` block is run, and its output must equal that
block. ``python tests/test_docs.py`` rewrites the output blocks (after a change that is
meant to move the numbers); the test then checks that nobody forgot.
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

import pytest

DOCS = [Path(__file__).resolve().parents[1] / "docs" / name for name in ("controllers.md", "gym.md")]
_PAIR = re.compile(r"```python\n(?P<code>.*?)```\n\n```\n(?P<out>.*?)```", re.S)


def _run(code: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "<docs snippet>", "exec"), {"__name__": "__docs__"})
    return out.getvalue()


def _snippets():
    for doc in DOCS:
        for k, m in enumerate(_PAIR.finditer(doc.read_text(encoding="utf-8"))):
            yield pytest.param(doc, m.group("code"), m.group("out"), id=f"{doc.name}[{k}]")


@pytest.mark.parametrize("doc, code, shown", list(_snippets()))
def test_a_snippets_output_is_what_the_doc_shows(doc, code, shown):
    assert _run(code) == shown, f"{doc.name} is stale: run `python tests/test_docs.py`"


def _update() -> None:
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        text = _PAIR.sub(lambda m: f"```python\n{m.group('code')}```\n\n```\n{_run(m.group('code'))}```", text)
        doc.write_text(text, encoding="utf-8")
        print(f"updated {doc}")


if __name__ == "__main__":
    sys.exit(_update())


DESIGN = Path(__file__).resolve().parents[1] / "docs" / "design.md"


def _resolve(dotted: str):
    """The object a dotted name of the journey names: the longest importable module, then attributes."""
    import importlib

    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def test_the_design_journey_names_real_code():
    """docs/design.md's journey of a slider (browser to kernel to scene) names modules,
    classes and functions that exist where it says: a move or a rename that leaves the
    picture behind fails here."""
    text = DESIGN.read_text(encoding="utf-8")
    journey = re.search(r"<!-- journey -->(.*?)<!-- /journey -->", text, re.S).group(1)
    names = re.findall(r"`((?:uotcs_lab|uotcs_core)\.[\w.]+)`", journey)
    assert len(names) >= 12, names
    for name in names:
        assert callable(_resolve(name)), name
