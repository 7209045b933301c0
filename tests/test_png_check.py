"""The picture a tab sends for the PNG download is checked before anything decodes it
(issue 29, item 3): app/server/png_check.py on crafted PNGs, then a real lab whose raw tab answers
the render request itself -- a small PNG whose header says 6000 x 6000, one of too many
bytes, and the right one, which still downloads byte for byte."""

from __future__ import annotations

import importlib.util
import time
import zlib
from pathlib import Path

import pytest

from uotcs_lab.panels.export import MAX_PIXELS
from uotcs_lab.server.png_check import max_png_bytes, png_problem

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("bench_png_bomb", ROOT / "benchmarks" / "bench_png_bomb.py")
P = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(P)


def _with_ihdr(data: bytes, **fields) -> bytes:
    """``data`` with IHDR fields replaced (and its CRC made right again)."""
    ihdr = bytearray(data[16:29])
    for name, (offset, size) in {
        "width": (0, 4),
        "height": (4, 4),
        "depth": (8, 1),
        "colour": (9, 1),
        "interlace": (12, 1),
    }.items():
        if name in fields:
            ihdr[offset : offset + size] = fields[name].to_bytes(size, "big")
    body = b"IHDR" + bytes(ihdr)
    return data[:12] + body + zlib.crc32(body).to_bytes(4, "big") + data[33:]


# --------------------------------------------------------------------------- the check
def test_the_header_is_read_and_must_say_the_size_that_was_asked():
    good = P.png_of_zeros(64, 48)
    assert png_problem(good, 64, 48, max_pixels=MAX_PIXELS) is None
    bomb = P.png_of_zeros(6000, 6000)
    assert len(bomb) < 200_000  # small on the wire, 144 MB decoded
    assert png_problem(bomb, 1280, 720, max_pixels=MAX_PIXELS) == (
        "a picture of 6000x6000 pixels (as its header says); allowed: the 1280x720 pixels that were asked"
    )
    # the same bomb's header, cut to its first 33 bytes: the check never needs more
    assert png_problem(bomb[:33], 1280, 720, max_pixels=MAX_PIXELS) == png_problem(
        bomb, 1280, 720, max_pixels=MAX_PIXELS
    )
    assert "64x49 pixels" in png_problem(_with_ihdr(good, height=49), 64, 48, max_pixels=MAX_PIXELS)


def test_bytes_pixels_and_format_have_limits_named_in_the_refusal():
    good = P.png_of_zeros(64, 48)
    most = max_png_bytes(64, 48)
    padded = P.png_of_zeros(64, 48, extra=most)
    assert (
        f"a picture of {len(padded):,} bytes; allowed: at most {most:,} bytes for the 64x48 pixels asked"
        == png_problem(padded, 64, 48, max_pixels=MAX_PIXELS)
    )
    assert png_problem(good, 64, 48, max_pixels=1000) == "a picture of 64x48 = 3,072 pixels; allowed: at most 1,000"
    assert "colour type 3; allowed: 8-bit RGBA or 8-bit RGB" in png_problem(
        _with_ihdr(good, colour=3), 64, 48, max_pixels=MAX_PIXELS
    )
    assert "bit depth 16" in png_problem(_with_ihdr(good, depth=16), 64, 48, max_pixels=MAX_PIXELS)
    assert "interlace 2" in png_problem(_with_ihdr(good, interlace=2), 64, 48, max_pixels=MAX_PIXELS)
    broken = good[:20] + b"\xff" + good[21:]  # the height changed, the CRC not
    assert "fails its CRC" in png_problem(broken, 64, 48, max_pixels=MAX_PIXELS)
    assert "is no PNG (it begins b'GIF89a" in png_problem(b"GIF89a" + good[6:], 64, 48, max_pixels=MAX_PIXELS)
    assert "no intact IHDR" in png_problem(good[:8] + good[12:], 64, 48, max_pixels=MAX_PIXELS)
    assert "could not capture" in png_problem(b"", 64, 48, max_pixels=MAX_PIXELS)
    assert "given as str" in png_problem("\x89PNG", 64, 48, max_pixels=MAX_PIXELS)
    # an honest, incompressible PNG of the lab's largest size still fits its limit
    assert max_png_bytes(2560, 1440) > 1440 * (1 + 4 * 2560) > 14_000_000


# --------------------------------------------------------------------------- in a lab
@pytest.fixture
def decodes(monkeypatch):
    """Every decode of a picture in this process (viser's get_render decodes with imageio)."""
    import imageio.v3 as iio

    calls = []
    real = iio.imread

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(iio, "imread", counting)
    return calls


def _ask(lab, payload_for) -> tuple:
    """A tab presses the PNG button and answers the lab's render request with
    ``payload_for(width, height)``; (the request, its notices, its downloads, the payload,
    the bytes of the downloads)."""
    tab = P.Tab(lab.port)  # the benchmark's raw tab: every message with its time
    try:
        button = tab.uuid(P.PNG_BUTTON)
        time.sleep(1.0)  # the rest of the tab's widgets and its session's first beats
        t0 = time.monotonic()
        tab.set(button, True)
        assert P.answer_canvas(tab, t0), "the lab did not ask for the canvas's size"
        request = tab.wait_for(lambda m: m.get("type") == "GetRenderRequestMessage", 15, since=t0)
        assert request is not None, "the lab sent no render request"
        request = request[1]
        payload = payload_for(request["width"], request["height"])
        tab.send({"type": "GetRenderResponseMessage", "payload": payload, "render_uuid": request["render_uuid"]})
        tab.wait_for(lambda m: m.get("type") in ("NotificationShowMessage", "FileTransferStartDownload"), 15, since=t0)
        time.sleep(0.3)
        parts = b"".join(m["content"] for _, m in tab.find(lambda m: m.get("type") == "FileTransferPart", t0))
        return request, tab.notices("", since=t0), P.downloads(tab, t0), payload, parts
    finally:
        tab.close()


def test_a_small_png_that_says_6000_squared_is_refused_and_never_decoded(lab, no_tabs_left, decodes):
    request, notices, files, payload, _ = _ask(lab, lambda w, h: P.png_of_zeros(6000, 6000))
    assert (request["width"], request["height"]) == P.CANVAS and len(payload) < 200_000
    assert notices == [
        "Not applied: No PNG: the browser sent a picture of 6000x6000 pixels (as its header says); "
        "allowed: the 1280x720 pixels that were asked"
    ]
    assert files == [] and decodes == []  # before: viser decoded it (144 MB of RGBA) and the lab encoded it again


def test_a_png_of_too_many_bytes_is_refused(lab, no_tabs_left, decodes):
    most = max_png_bytes(*P.CANVAS)
    _, notices, files, payload, _ = _ask(lab, lambda w, h: P.png_of_zeros(w, h, extra=most))
    assert notices == [
        f"Not applied: No PNG: the browser sent a picture of {len(payload):,} bytes; allowed: at most "
        f"{most:,} bytes for the 1280x720 pixels asked"
    ]
    assert files == [] and decodes == []


def test_the_picture_asked_for_still_downloads_as_the_browser_sent_it(lab, no_tabs_left, decodes):
    _, notices, files, payload, parts = _ask(lab, lambda w, h: P.png_of_zeros(w, h))
    assert notices == [] and len(files) == 1 and files[0].startswith("uotcs_view_") and files[0].endswith(".png")
    assert parts == payload and decodes == []  # its bytes, not a decoded and encoded copy
