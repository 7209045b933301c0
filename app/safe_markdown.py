"""Lesson and instructor text for a markdown block: markdown yes, scripts and remote images no.

A lesson file's title, summary, intro, tasks, questions and outcome labels, and what the
instructor types (a broadcast, a lock's reason), are shown through viser's markdown
widget. viser 1.1.1 renders it with react-markdown and passes raw HTML through its
``rehypeRawDom`` *unsanitised* (``<script>``, ``<img onerror=…>``, ``<iframe>``), lets
``data:`` URLs through its URL filter, and loads every image it is given. A lesson from
the internet, or a leaked instructor token, could thus run script in every student's tab
or make every tab fetch a remote image (a tracking pixel that tells a stranger who opened
the lesson, and when). :func:`safe_markdown` is the one function every such path calls:

* every ``<`` gets an invisible WORD JOINER (U+2060) after it: ``<`` followed by it opens
  no HTML tag, comment or ``<scheme:…>`` autolink, in text or code alike, and still shows
  as ``<`` (also inside a code span, where an entity such as ``&lt;`` would show as such);
* no image: every ``![`` gets a WORD JOINER between ``!`` and ``[``, so ``![alt](url)`` is
  a ``!`` and, if its URL is an allowed one, a link the student may click -- nothing is
  fetched by itself;
* links only to ``http:``, ``https:`` and ``mailto:``: a link's destination (``](…)``
  inline, ``]: …`` a reference definition) is read as a browser would -- entities and
  backslash escapes resolved, controls and spaces dropped, case ignored -- and any other
  (``javascript:``, ``vbscript:``, ``data:``, ``file:``, relative paths) gets a WORD JOINER
  after its ``]``: the brackets then show as text, no link is made;
* everything else is left as written: bold, italics, lists, headings, quotes, tables,
  code, entities (``&amp;`` shows ``&``: a decoded entity is text, never markup), and bare
  ``https://…`` addresses (GFM links them).
"""

from __future__ import annotations

import html
import re

__all__ = ["safe_markdown", "ALLOWED_SCHEMES"]

ALLOWED_SCHEMES = ("http://", "https://", "mailto:")
_JOIN = "\u2060"  # WORD JOINER: invisible, and no markdown syntax spans it
_IMAGE = re.compile(r"!\[")
# A "]" that may close a link's text: followed (after spaces, tabs and line ends, which the
# check treats as loosely as any parser might) by "(" (an inline link) or ":" (a definition).
_CLOSE = re.compile(r"\](?=\s*[(:])")
_DEST = re.compile(r"\s*[(:]\s*(\S{0,300})")


def _allowed(destination: str) -> bool:
    """Whether a link to ``destination`` (as written) is one of ``ALLOWED_SCHEMES``."""
    url = html.unescape(destination).replace("\\", "")
    url = "".join(c for c in url if c.isprintable() and not c.isspace()).lstrip("<").lower()
    return url.startswith(ALLOWED_SCHEMES)


def _links(text: str) -> str:
    out, last = [], 0
    for m in _CLOSE.finditer(text):
        dest = _DEST.match(text, m.end())
        if dest is not None and _allowed(dest.group(1)):
            continue
        out.append(text[last : m.end()] + _JOIN)
        last = m.end()
    out.append(text[last:])
    return "".join(out)


def safe_markdown(text) -> str:
    """``text`` for a viser markdown block: no HTML, no image, links to http(s) and
    mailto only (see the module docstring)."""
    text = str(text).replace("<", "<" + _JOIN)
    return _links(_IMAGE.sub("!" + _JOIN + "[", text))
