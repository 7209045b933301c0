"""The clean-room check: the wheel, installed in a fresh venv, used from another folder.

What a student or a university server does is ``pip install <the project>``, not an
editable install inside the checkout. This builds the wheel, installs it into a new
virtual environment outside the repository and, from an empty folder, runs the first
commands a new user runs. Any failure ends the CI run (exit 1) with what was printed.

    python3 .ci/clean_room.py [--keep]
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
READY_TIMEOUT_S = 240  # a first start compiles the numba kernels into a cold cache


def step(text: str) -> None:
    print(f"::: clean room: {text}", flush=True)


def run(argv, cwd, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=900, **kw)
    if proc.returncode != 0:
        print(proc.stdout[-4000:], proc.stderr[-4000:], sep="\n", file=sys.stderr)
        raise SystemExit(f"clean room: {' '.join(map(str, argv))} exited with {proc.returncode}")
    return proc


def expect(condition: bool, what: str) -> None:
    if not condition:
        raise SystemExit(f"clean room: FAILED: {what}")


def serve_and_fetch(exe: Path, cwd: Path, *extra: str) -> None:
    """Start ``uotcs-lab --lesson fig11 --port 0 [extra]``, wait for its URL, fetch the page, stop it."""
    proc = subprocess.Popen(
        [str(exe), "--lesson", "fig11", "--port", "0", *extra],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    try:
        deadline = time.monotonic() + READY_TIMEOUT_S
        url = None
        while time.monotonic() < deadline and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line.rstrip())
            print(f"    uotcs-lab | {line.rstrip()}", flush=True)
            if "ready" in line.lower():
                found = re.search(r"http://[\w.\[\]:-]+/\S*", line)
                url = found.group(0) if found else None
        expect(url is not None, "uotcs-lab never said it was ready with a URL:\n" + "\n".join(lines))
        expect("fig11" in " ".join(lines), "the startup lines do not name the lesson fig11")
        with urllib.request.urlopen(url, timeout=10) as page:
            html = page.read().decode("utf-8", "replace")
        expect(page.status == 200 and "<html" in html.lower(), f"{url} did not answer with the page")
        step(f"uotcs-lab served its page at {url} ({len(html)} bytes)")
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()


def main() -> int:
    keep = "--keep" in sys.argv
    root = Path(tempfile.mkdtemp(prefix="uotcs-clean-room-"))
    try:
        step("building the wheel")
        dist = root / "dist"
        run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(REPO)], cwd=root)
        wheel = next(dist.glob("uotcs_lab-*.whl"))
        step(f"installing {wheel.name} into a fresh venv")
        venv = root / "venv"
        run([sys.executable, "-m", "venv", str(venv)], cwd=root)
        bin_dir = venv / "bin"
        run([str(bin_dir / "python"), "-m", "pip", "install", "-q", str(wheel)], cwd=root)
        work = root / "elsewhere"
        work.mkdir()
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
        env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
        uotcs = str(bin_dir / "uotcs")

        # The installed package must not be able to see the checkout.
        where = run(
            [
                str(bin_dir / "python"),
                "-c",
                "import uotcs_core, uotcs_lab; print(uotcs_core.__file__); print(uotcs_lab.__file__)",
            ],
            cwd=work,
            env=env,
        ).stdout
        expect(str(REPO) not in where and "site-packages" in where, f"imported from the checkout: {where}")
        bad = subprocess.run([str(bin_dir / "python"), "-c", "import app"], cwd=work, env=env, capture_output=True)
        expect(bad.returncode != 0, "the wheel installs a top-level package named 'app'")

        out = run([uotcs, "list"], cwd=work, env=env).stdout
        expect("fig11" in out and "fig16" in out, "uotcs list does not list the scenarios")
        step("uotcs list: ok")

        out = run([uotcs, "lesson", "list"], cwd=work, env=env).stdout
        expect(len(out.splitlines()) >= 12 and "fig11" in out, f"uotcs lesson list is short:\n{out}")
        step(f"uotcs lesson list: {len(out.splitlines())} lessons")

        run([uotcs, "run", "fig11", "--out", "fig11"], cwd=work, env=env)
        made = work / "fig11"
        expect((made / "a1.csv").is_file() and (made / "metrics.json").is_file(), "run fig11 wrote no CSV/JSON")
        expect((made / "fig11.png").stat().st_size > 10_000, "run fig11 wrote no PNG")
        json.loads((made / "metrics.json").read_text())
        step("uotcs run fig11 --out fig11: CSV, metrics.json and PNG")

        run([uotcs, "report", "--section", "table2", "--out", "report"], cwd=work, env=env)
        report = (work / "report" / "reproduction.md").read_text()
        expect("Table 2 and eq. (8)" in report, "the report has no Table 2 section")
        step("uotcs report --section table2 --out report: ok")

        serve_and_fetch(bin_dir / "uotcs-lab", work)
        serve_and_fetch(bin_dir / "uotcs-lab", work, "--workers", "2")  # a classroom: the worker module is in the wheel
        step("passed")
        return 0
    finally:
        if keep:
            print(f"kept {root}")
        else:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
