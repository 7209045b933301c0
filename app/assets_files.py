"""The lab's static files (``assets/``, installed as ``uotcs_lab.assets``), read once.

Read through ``importlib.resources``, so they are found in a wheel, a zip or the
repository alike. Names are plain file names: ``tests/test_assets.py`` checks that every
name the code passes here exists in the package.
"""

from __future__ import annotations

import base64
from functools import lru_cache
from importlib.resources import files

__all__ = ["read_asset", "data_uri", "style_tag"]

_PACKAGE = "uotcs_lab.assets"
_MIME = {".svg": "image/svg+xml", ".png": "image/png", ".ico": "image/x-icon"}


def _file(name: str):
    if not name or "/" in name or "\\" in name or name.startswith("."):
        raise ValueError(f"asset name {name!r}: allowed a plain file name in {_PACKAGE}")
    return files(_PACKAGE).joinpath(name)


@lru_cache(maxsize=None)
def read_asset(name: str) -> str:
    """The text of asset ``name`` (UTF-8), cached: every tab gets the same string."""
    return _file(name).read_text(encoding="utf-8")


@lru_cache(maxsize=None)
def data_uri(name: str) -> str:
    """Asset ``name`` as a ``data:`` URI, for an ``<img src>`` (viser serves no files of ours)."""
    suffix = name[name.rfind(".") :].lower() if "." in name else ""
    if suffix not in _MIME:
        raise ValueError(f"asset {name!r}: allowed image types {', '.join(_MIME)}")
    return f"data:{_MIME[suffix]};base64," + base64.b64encode(_file(name).read_bytes()).decode("ascii")


def style_tag() -> str:
    """``lab.css`` in a ``<style>`` element: added once to a tab, it styles every block of it."""
    return "<style>" + read_asset("lab.css") + "</style>"
