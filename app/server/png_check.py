"""The picture a tab sends for the PNG download, checked before anything decodes it.

The lab asks a tab for a render of its view at a size it chose (``panels/export``), and
the tab answers with whatever bytes it likes: a 140 KB PNG whose header says 6000 x 6000
pixels decodes to 144 MB of RGBA, and viser's ``get_render`` decoded every answer (then
the lab encoded it again) -- one such answer took the lab from 257 to 732 MB, four tabs
with 9000 x 9000 to a peak of 2,153 MB (issue 29). So the answer is read here before any
decoder sees it (``viser_compat.get_render_png`` hands over the raw bytes):

* at most :func:`max_png_bytes` bytes: what an uncompressed PNG of the asked size takes,
  and a margin;
* a PNG: the signature, then an intact IHDR chunk (length, name, CRC);
* the IHDR's width and height are exactly the asked ones, and at most ``max_pixels``;
* 8-bit RGBA or RGB, the formats a browser's canvas encodes, no unknown compression,
  filter or interlace method.

Nothing decodes it afterwards either: the checked bytes are the download, as the browser
made them. Plain Python (no viser).
"""

from __future__ import annotations

import zlib

__all__ = ["PictureRefused", "png_problem", "max_png_bytes", "PNG_SIGNATURE", "CANVAS_FORMATS"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
CANVAS_FORMATS = {(8, 6): ("RGBA", 4), (8, 2): ("RGB", 3)}  # (bit depth, colour type) -> name, bytes a pixel
_IHDR_END = 8 + 4 + 4 + 13 + 4  # signature, length, name, the 13 bytes, CRC
_MARGIN = 64 * 1024  # bytes for chunk headers and the ancillary chunks a browser adds (colour profile, dpi)


class PictureRefused(ValueError):
    """The tab's picture is not the one asked for (the message names what it was and what is allowed)."""


def max_png_bytes(width: int, height: int) -> int:
    """Bytes a PNG of ``width`` x ``height`` RGBA may take: its raw rows (a filter byte and
    4 bytes a pixel) stored without compression (deflate's stored blocks add 5 bytes per
    65,535), and a margin."""
    raw = height * (1 + 4 * width)
    return raw + 5 * (raw // 65535 + 1) + _MARGIN


def png_problem(data, width: int, height: int, *, max_pixels: int) -> str | None:
    """Why ``data`` is not a PNG of ``width`` x ``height`` pixels the lab may take, in
    words naming what it is and what is allowed, or None. Reads at most its first 33
    bytes: nothing is decompressed."""
    if not isinstance(data, (bytes, bytearray)):
        return f"a picture given as {type(data).__name__}; allowed: the bytes of a PNG"
    if not data:
        return "no picture (the browser could not capture its 3D view); allowed: a PNG of the view -- try again"
    most = max_png_bytes(width, height)
    if len(data) > most:
        return (
            f"a picture of {len(data):,} bytes; allowed: at most {most:,} bytes for the {width}x{height} pixels asked"
        )
    if not data.startswith(PNG_SIGNATURE):
        return f"a picture that is no PNG (it begins {bytes(data[:8])!r}); allowed: a PNG"
    if len(data) < _IHDR_END or data[8:16] != b"\x00\x00\x00\x0dIHDR":
        return "a PNG whose first chunk is no intact IHDR (its size and format); allowed: a PNG as a browser writes it"
    if zlib.crc32(data[12:29]) != int.from_bytes(data[29:33], "big"):
        return "a PNG whose IHDR chunk fails its CRC; allowed: a PNG as a browser writes it"
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    depth, colour, compression, filtering, interlace = data[24:29]
    if (w, h) != (width, height):
        return f"a picture of {w}x{h} pixels (as its header says); allowed: the {width}x{height} pixels that were asked"
    if w * h > max_pixels:
        return f"a picture of {w}x{h} = {w * h:,} pixels; allowed: at most {max_pixels:,}"
    if (depth, colour) not in CANVAS_FORMATS:
        return f"a PNG of bit depth {depth} and colour type {colour}; allowed: " + " or ".join(
            f"{d}-bit {name}" for (d, _), (name, _) in CANVAS_FORMATS.items()
        )
    if compression != 0 or filtering != 0 or interlace not in (0, 1):
        return (
            f"a PNG with compression method {compression}, filter method {filtering}, interlace {interlace}; "
            "allowed: 0, 0 and 0 or 1 (the only ones PNG defines)"
        )
    return None
