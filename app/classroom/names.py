"""Students' display names: checked when typed, escaped wherever they are shown.

A student may type a name in their tab (``app.panels.name``) so that the instructor's
class overview and its CSV say who is who (the tab id stays beside it: two equal names
are still two rows). A name is what a person typed, so it is treated as hostile text:

* :func:`check_name` takes it trimmed, 1 to :data:`MAX_NAME` characters, printable only
  (no control characters, line breaks, tabs, zero-width or other format characters);
  an empty field means "no name". Anything else is refused with the reason;
* :func:`name_markdown` escapes it for a markdown block (viser renders raw HTML and
  markdown there): ``<`` and ``&`` become entities and markdown's punctuation is
  backslash-escaped, so ``**Bob**``, ``<img onerror=…>`` or a ``|`` in a table cell show
  as typed and do nothing;
* :func:`csv_cell` neutralises a leading ``=``, ``+``, ``-``, ``@`` (and tab or carriage
  return): a spreadsheet would run such a cell as a formula (CSV injection). It gets a
  leading apostrophe, which spreadsheets show as the text itself.
"""

from __future__ import annotations

import re

from ..live.limits import RefusedChange

__all__ = ["MAX_NAME", "NO_NAME", "check_name", "name_markdown", "csv_cell"]

MAX_NAME = 40  # characters: a full name fits, a paragraph does not
MAX_SENT = 1000  # longer text is not echoed back in the refusal
NO_NAME = "(no name)"  # the row of a tab without a name while the instructor requires one
_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")
_FORMULA = ("=", "+", "-", "@", "\t", "\r")


def check_name(text) -> str:
    """``text`` as a display name: trimmed (runs of spaces made one), or "" for no name.

    Raises RefusedChange saying why for anything else (not text, too long, a character
    that cannot be shown)."""
    if not isinstance(text, str):
        raise RefusedChange(f"a name must be text, not {type(text).__name__}; allowed: 1 to {MAX_NAME} characters")
    if len(text) > MAX_SENT:
        raise RefusedChange(f"the name has {len(text)} characters; allowed: 1 to {MAX_NAME}")
    name = text.strip()  # a pasted line break or tab at either end goes
    bad = next((c for c in name if not c.isprintable()), None)
    if bad is not None:
        raise RefusedChange(
            f"the name holds a character that cannot be shown (U+{ord(bad):04X}); allowed: "
            f"letters, digits, spaces and punctuation, 1 to {MAX_NAME} characters"
        )
    name = re.sub(" {2,}", " ", name)  # only printable characters and spaces are left
    if len(name) > MAX_NAME:
        raise RefusedChange(f"the name has {len(name)} characters; allowed: 1 to {MAX_NAME}")
    return name


def name_markdown(name: str) -> str:
    """``name`` for a markdown block or table cell: shown as typed, never markup."""
    escaped = _MARKDOWN.sub(r"\\\1", str(name))
    return escaped.replace("&", "&amp;").replace("<", "&lt;")


def csv_cell(text) -> str:
    """``text`` for a CSV cell a spreadsheet will open: a leading formula character is
    neutralised with an apostrophe (``=1+1`` -> ``'=1+1``)."""
    text = "" if text is None else str(text)
    return "'" + text if text.startswith(_FORMULA) else text
