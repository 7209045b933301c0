"""What one student costs on a JupyterHub course: CPU and memory of their lab and their server.

Starts the test's hub (``jupyterhub_course.HubCourse``: JupyterHub, configurable-http-proxy,
local process servers, the class service as docs/jupyterhub/uotcs_class.py configures it),
logs ``--students`` users in with Chromium, opens each one's lab through the hub (one tab,
the free lab running, as a student first opens it), then samples over ``--seconds``:

* each student's **lab** process (what jupyter-server-proxy starts): CPU in cores (its CPU
  seconds over the window) and resident memory;
* each student's **Jupyter server** (the hub's single-user server that proxies the lab);
* the **class service** (one for the course).

The browsers run on the same machine here but are not counted: on a course they are the
students' laptops. Prints one line per process and run, then the range over the runs, with
the load average before and after. ``python benchmarks/bench_jupyterhub.py --runs 3``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "browser"))
_spec = importlib.util.spec_from_file_location("jupyterhub_course", ROOT / "benchmarks" / "jupyterhub_course.py")
H = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(H)


def _parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def _service_pid(hub) -> int | None:
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if b"uotcs_lab.classroom.course_service" in (proc / "cmdline").read_bytes():
                    return int(proc.name)
            except OSError:
                pass
    return None


def one_run(students: list[str], seconds: float) -> list[tuple[str, float, float]]:
    from playwright.sync_api import sync_playwright

    from conftest import CHROMIUM, FLAGS, spare_the_software_gpu

    H.STUDENTS = tuple(students)  # the hub's allowed users
    hub = H.HubCourse(Path(tempfile.mkdtemp(prefix="uotcs-hub-bench-")))
    out = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
            pages = []
            for user in students:
                ctx = browser.new_context(viewport={"width": 1280, "height": 720})
                spare_the_software_gpu(ctx)
                page = ctx.new_page()
                hub.login(page, user)
                page.goto(f"{hub.url}/user/{user}/uotcs-lab/", timeout=180_000)
                pages.append(page)
            for page in pages:
                page.get_by_text("elevation setpoint (deg)").first.wait_for(timeout=180_000)
            print(
                f"  {len(students)} labs open through the hub; {seconds:g} s to settle, {seconds:g} s measured",
                flush=True,
            )
            time.sleep(seconds)  # past the page's first seconds (its GUI and meshes)
            watched = []
            for user in students:
                (lab,) = hub.lab_pids(user)
                watched += [(f"{user}'s lab", lab), (f"{user}'s Jupyter server", _parent(lab))]
            service = _service_pid(hub)
            if service is not None:
                watched.append(("the class service", service))
            before = {pid: H.process_usage(pid) for _, pid in watched}
            t0 = time.monotonic()
            time.sleep(seconds)
            dt = time.monotonic() - t0
            for name, pid in watched:
                cpu, rss = H.process_usage(pid)
                out.append((name, (cpu - before[pid][0]) / dt, rss))
            browser.close()
    finally:
        hub.stop()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--students", type=int, default=2, help="students logged in at once (default 2)")
    p.add_argument(
        "--seconds", type=float, default=20.0, help="the measured window, after as long to settle (default 20)"
    )
    p.add_argument("--runs", type=int, default=3, help="hubs started one after the other (default 3)")
    args = p.parse_args(argv)
    if (why := H.missing()) is not None:
        print(f"bench_jupyterhub: {why}", file=sys.stderr)
        return 2
    students = [f"student{k}" for k in range(1, args.students + 1)]
    load0 = os.getloadavg()[0]
    runs = []
    for k in range(args.runs):
        print(f"run {k + 1} of {args.runs} (load {os.getloadavg()[0]:.2f})", flush=True)
        rows = one_run(students, args.seconds)
        for name, cores, rss in rows:
            print(f"  {name:28s} {cores:5.2f} cores  {rss:6.0f} MB resident")
        runs.append(rows)
    print(
        f"\nover {args.runs} run(s), {args.students} students each, load {load0:.2f} before, {os.getloadavg()[0]:.2f} after:"
    )
    for kind in ("lab", "Jupyter server", "class service"):
        got = [(c, m) for rows in runs for name, c, m in rows if name.endswith(kind)]
        if got:
            cores, mb = [c for c, _ in got], [m for _, m in got]
            print(
                f"  {'a student' + chr(39) + 's ' + kind if kind != 'class service' else 'the class service':28s} "
                f"{min(cores):.2f}-{max(cores):.2f} cores, {min(mb):.0f}-{max(mb):.0f} MB resident"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
