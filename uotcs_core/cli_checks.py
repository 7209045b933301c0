"""What every ``uotcs`` option is checked with before any work starts: numbers in a
range, folders and files that can be made, written or read. A failure is a
:class:`UsageError` whose message names the option, the value and what is allowed."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path
from typing import Callable

__all__ = ["UsageError", "number", "output_dir", "output_file", "input_file", "input_dir"]


class UsageError(ValueError):
    """A command-line value that cannot be used: the message names the option, the value
    and what is allowed."""

    def __init__(self, flag: str, value, problem: str):
        super().__init__(f"{flag} {value}: {problem}")


# --------------------------------------------------------------------------- value types
def number(lo: float, hi: float, unit: str, *, lo_open: bool = False, integer: bool = False) -> Callable:
    """An argparse ``type`` for a finite number in [lo, hi] (or (lo, hi] with ``lo_open``)."""
    unit_text = " " + unit if unit else ""
    allowed = f"allowed above {lo:g} up to {hi:g}{unit_text}" if lo_open else f"allowed {lo:g} to {hi:g}{unit_text}"
    kind = "a whole number" if integer else "a number"

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}; {allowed}") from None
        if not math.isfinite(value) or value < lo or value > hi or (lo_open and value == lo):
            raise argparse.ArgumentTypeError(f"{text} is out of range; {allowed}")
        return value

    parse.__name__ = "number"
    return parse


# --------------------------------------------------------------------------- path checks
def _probe_writable(flag: str, folder: Path, shown) -> None:
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".uotcs-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(flag, shown, f"the folder {folder} is not writable ({exc.strerror or exc})") from None


def _make_folder(flag: str, shown, folder: Path, what: str) -> None:
    """Create ``folder`` (and its parents) and check it can be written, or UsageError."""
    for parent in (folder, *folder.parents):
        if parent.exists() and not parent.is_dir():
            raise UsageError(flag, shown, f"{parent} is a file, so {what} cannot be made inside it")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(flag, shown, f"the folder cannot be created ({exc.strerror or exc})") from None
    _probe_writable(flag, folder, shown)


def output_dir(flag: str, path) -> Path:
    """``path`` as a folder that exists (created if missing) and can be written, or UsageError."""
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise UsageError(flag, path, "is a file, not a folder; allowed: a folder (created if missing)")
    _make_folder(flag, path, p, "a folder")
    return p


def output_file(flag: str, path) -> Path:
    """``path`` as a file that can be (over)written, its folder created if missing, or UsageError."""
    p = Path(path).expanduser()
    if p.is_dir():
        raise UsageError(flag, path, "is a folder; allowed: a file name, e.g. rig.toml")
    _make_folder(flag, path, p.parent, p.name)
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(flag, path, "exists and is not writable")
    return p


def input_file(flag: str, path) -> Path:
    p = Path(path).expanduser()
    if not p.exists():
        raise UsageError(flag, path, "no such file")
    if not p.is_file():
        raise UsageError(flag, path, "is not a file")
    if not os.access(p, os.R_OK):
        raise UsageError(flag, path, "is not readable")
    return p


def input_dir(flag: str, path) -> Path:
    p = Path(path).expanduser()
    if not p.is_dir():
        raise UsageError(flag, path, "no such folder" if not p.exists() else "is not a folder")
    return p
