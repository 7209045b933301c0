"""Small helpers shared by the lab's test files (imported by name: pytest puts tests/ on sys.path)."""

from __future__ import annotations

import time


def wait_until(predicate, timeout: float = 10.0) -> bool:
    """Poll ``predicate`` every 50 ms until it holds (True) or ``timeout`` s pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def open_session(lab, raw_tab, *, built=lambda s: s.view is not None):
    """Open a raw tab on ``lab``; returns ``(tab, session)`` once ``built(session)`` holds
    (default: its view exists, so every widget has been sent)."""
    before = set(lab.sessions)
    t = raw_tab(lab.port)
    assert wait_until(
        lambda: any(c not in before and s is not None and built(s) for c, s in list(lab.sessions.items()))
    )
    return t, lab.sessions[next(c for c in lab.sessions if c not in before)]


def notified(tab, text: str, timeout: float = 10.0) -> dict:
    """The first notification the tab got whose title or body holds ``text``."""
    return tab.wait_for(
        lambda m: (
            m.get("type") == "NotificationShowMessage" and (text in m["props"]["body"] or text in m["props"]["title"])
        ),
        timeout,
    )


def markdowns(tab, text: str) -> list[str]:
    """Every markdown text (new or updated) sent to the tab that contains ``text``."""
    from uotcs_lab.viser_compat import wire_markdown

    out = []
    for m in list(tab.messages):
        md = wire_markdown(m)
        if md and text in md:
            out.append(md)
    return out


def camera_message() -> dict:
    return {
        "type": "ViewerCameraMessage",
        "wxyz": [1.0, 0.0, 0.0, 0.0],
        "position": [1.0, -1.5, 0.5],
        "fov": 0.9,
        "near": 0.01,
        "far": 100.0,
        "image_height": 720,
        "image_width": 1280,
        "look_at": [0.0, 0.0, 0.0],
        "up_direction": [0.0, 0.0, 1.0],
    }
