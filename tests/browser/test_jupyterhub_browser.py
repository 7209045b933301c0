"""A course on a real JupyterHub, in Chromium: two students' labs and the instructor's desk (issue 28).

``benchmarks/jupyterhub_course.HubCourse`` starts JupyterHub with configurable-http-proxy,
the dummy authenticator and local process servers, and the class service as
docs/jupyterhub/uotcs_class.py configures it. Each student logs in to the hub and opens
``/user/NAME/uotcs-lab/`` (jupyter-server-proxy starts their lab in their server, which
joins the class with the server's token); the instructor opens the service's page through
the hub's OAuth. Then, each checked where a user sees it: the desk lists both students by
hub name; a pushed lesson, a lock and a broadcast reach both labs; the results CSV and the
Moodle and Canvas files hold both students; a student gets 403 at the desk (browser and
token), a desk form without the hub's XSRF token does nothing, a lab report signed by a
cookie is refused. And before all that, the lab itself behind the hub's two proxies: a
student's slider moves the simulated rig (the lab's own CSV) and the picture.

Without jupyterhub or configurable-http-proxy the test skips -- unless
``UOTCS_REQUIRE_JUPYTERHUB=1`` (.ci/run sets it and installs both), where it fails.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import os
import time
from pathlib import Path

import pytest

from conftest import CHROMIUM, FLAGS, spare_the_software_gpu
from lab_page import close_toasts, raise_elevation_setpoint, wait_until

# In the browser group (tests/conftest.py), never beside another test's pages: with a group of
# its own its three pages ran beside the browser group's, the load reached 10 on 2 cores, and
# README's command took 682 s against 528 s the run before (one clean-clone run each).
pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("jupyterhub_course", ROOT / "benchmarks" / "jupyterhub_course.py")
H = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(H)

SIZE = {"width": 1280, "height": 720}
SHOTS = Path(os.environ.get("UOTCS_SHOTS", "/tmp/jupyterhub"))
MESSAGE = "Rotors off in five minutes"
REASON = "we compare saturation next"


@pytest.fixture(scope="module")
def course(chromium_ready, tmp_path_factory):
    reason = H.missing()
    if reason is not None:
        if os.environ.get("UOTCS_REQUIRE_JUPYTERHUB") == "1":
            pytest.fail(f"the JupyterHub test is required (UOTCS_REQUIRE_JUPYTERHUB=1) but {reason}")
        pytest.skip(reason)
    hub = H.HubCourse(tmp_path_factory.mktemp("hub"))
    yield hub
    hub.stop()


def _login(browser, hub, user: str, then: str = ""):
    """A browser context of ``user``'s own, logged in (``HubCourse.login``)."""
    ctx = browser.new_context(viewport=SIZE, accept_downloads=True)
    spare_the_software_gpu(ctx)
    page = ctx.new_page()
    hub.login(page, user, then)
    return ctx, page


def _notice(page, text: str, timeout: float = 20.0) -> None:
    page.get_by_text(text).first.wait_for(timeout=timeout * 1000)


@pytest.mark.timeout(480)  # a hub, three servers, two labs compiled on a cold cache, three pages
def test_a_course_on_a_real_jupyterhub(course):
    from playwright.sync_api import sync_playwright

    hub, steps = course, []
    t0 = time.monotonic()

    def step(what: str) -> None:
        steps.append(f"{time.monotonic() - t0:6.1f} s  {what}")

    step(f"hub, proxy and class service up (in {hub.ready_s:.1f} s)")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        try:
            for user in H.STUDENTS[1:]:  # their servers start meanwhile (the hub's API, as a spawn button does)
                status, body = hub.api("POST", f"/hub/api/users/{user}/server")
                assert status in (201, 202), (status, body)
            students = {}
            for user in H.STUDENTS:  # each logs in and starts the lab from the server's proxy
                ctx, page = _login(browser, hub, user)  # the hub starts their server
                page.goto(f"{hub.url}/user/{user}/uotcs-lab/", timeout=180_000)
                page.get_by_text("elevation setpoint (deg)").first.wait_for(timeout=180_000)
                assert f"/user/{user}/uotcs-lab/" in page.url
                _notice(page, f"Connected to your class as {user}.", 30)  # shown for 10 s: read it now
                students[user] = page
                step(f"{user}'s lab open through the hub, joined the class")
            # The lab itself behind the hub's proxies (jupyter-server-proxy's prefix, its websocket,
            # the Host the lab answers to): a student's slider moves the simulated rig and the picture.
            alice = students["alice"]
            close_toasts(alice)
            start, climbed, changed = raise_elevation_setpoint(alice, 6000)
            assert climbed > start + 8.0, f"the simulated elevation went from {start:.1f}° to {climbed:.1f}°"
            assert changed > 0.002, f"only {changed:.2%} of the view's pixels changed"
            step("alice's slider moves her rig and its picture")

            teacher_ctx, desk = _login(browser, hub, H.INSTRUCTOR, f"/services/{H.SERVICE}/")
            desk.get_by_role("heading", name="UOTCS Lab · class desk").wait_for(timeout=30_000)
            for user in H.STUDENTS:  # by hub user name, refreshed by the page itself
                desk.locator("#class td", has_text=user).first.wait_for(timeout=20_000)
            step("the desk lists both students by hub name")

            # A pushed lesson reaches both labs.
            desk.locator("form:has(#push) select[name=lesson]").select_option("fig11")
            desk.locator("#push").click()
            desk.locator("#message", has_text="Lesson fig11 pushed").wait_for(timeout=10_000)
            for page in students.values():
                _notice(page, "Your instructor started “Fig. 11")
            wait_until(lambda: desk.locator("#class td", has_text="fig11").count() >= 2, 20, desk, "fig11 in both rows")
            step("a pushed lesson reached both labs (and their rows)")

            # A lock, with its reason, holds in both labs.
            form = desk.locator("form:has(#control)")
            form.locator("select[name=control]").select_option("elevation_setpoint")
            form.locator("select[name=state]").select_option("locked")
            form.locator("input[name=reason]").fill(REASON)
            desk.locator("#control").click()
            desk.locator("#message", has_text="for every student").wait_for(timeout=10_000)
            for page in students.values():
                _notice(page, f"elevation setpoint — {REASON}")
                slider = page.locator("label", has_text="elevation setpoint (deg)").first.get_attribute("for")
                wait_until(
                    lambda page=page, slider=slider: (
                        page.locator(f'[id="{slider}"]').get_attribute("data-disabled") is not None
                        or page.locator(f'[id="{slider}"] [role=slider]').get_attribute("data-disabled") is not None
                    ),
                    15,
                    page,
                    "the locked slider to grey out",
                )
            step("a lock holds in both labs")

            # A broadcast reaches both.
            desk.locator("form:has(#broadcast) input[name=message]").fill(MESSAGE)
            desk.locator("#broadcast").click()
            for page in students.values():
                _notice(page, MESSAGE)
            step("a broadcast reached both labs")
            SHOTS.mkdir(exist_ok=True)
            desk.screenshot(path=str(SHOTS / "jupyterhub_desk.png"), full_page=True)
            students["alice"].screenshot(path=str(SHOTS / "jupyterhub_student.png"))

            # The results, as CSV and as gradebook files, hold both students' outcomes.
            results = desk.request.get(f"{hub.url}/services/{H.SERVICE}/desk/results.csv")
            assert results.status == 200
            table = list(csv.DictReader(io.StringIO(results.text())))
            for user in H.STUDENTS:
                mine = [r for r in table if r["name"] == user]
                assert mine and all(r["lesson"] == "fig11" and r["outcome"] for r in mine), table
            moodle = list(
                csv.reader(io.StringIO(desk.request.get(f"{hub.url}/services/{H.SERVICE}/desk/moodle.csv").text()))
            )
            assert moodle[0][0] == "Username" and any("fig11" in h for h in moodle[0][1:])
            assert {r[0] for r in moodle[1:]} >= set(H.STUDENTS)
            canvas = list(
                csv.reader(io.StringIO(desk.request.get(f"{hub.url}/services/{H.SERVICE}/desk/canvas.csv").text()))
            )
            assert canvas[0][:5] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section"]
            assert {r[3] for r in canvas[2:]} >= set(H.STUDENTS)
            step("results CSV, Moodle and Canvas files hold both students")

            # A student is refused at the desk: in the browser, and with their own token.
            refused = alice.context.new_page()
            response = refused.goto(f"{hub.url}/services/{H.SERVICE}/")
            assert response.status == 403, response.status
            refused.close()
            for path in ("", "desk/overview", "desk/results.csv"):
                status, _ = hub.api("GET", f"/services/{H.SERVICE}/{path}", token=hub.token_for("alice"))
                assert status == 403, (path, status)
            status, _ = hub.api(
                "POST", f"/services/{H.SERVICE}/desk/action", {"what": "broadcast"}, token=hub.token_for("bob")
            )
            assert status == 403, status
            # A desk form without the hub's XSRF token (another site's page posting with the
            # instructor's cookie) does nothing; a lab report signed by a cookie is refused.
            forged = desk.request.post(
                f"{hub.url}/services/{H.SERVICE}/desk/action", form={"what": "broadcast", "message": "forged"}
            )
            assert forged.status == 403, forged.status
            report = alice.request.post(f"{hub.url}/services/{H.SERVICE}/api/lab", data="{}")
            assert report.status == 403, report.status
            # With her token, alice's report is filed as alice's, whatever it claims, and its
            # answer holds actions only: nothing of bob's.
            status, answer = hub.api(
                "POST",
                f"/services/{H.SERVICE}/api/lab",
                {"lab": "forged1", "rows": [], "tabs": 0, "after": 0},
                token=hub.token_for("alice"),
            )
            assert status == 200 and set(answer) == {"seq", "epoch", "actions"} and "bob" not in str(answer), answer
            step("a student's browser and tokens are refused at the desk; a forged form does nothing")

        finally:
            browser.close()
    usage = {u: [H.process_usage(pid) for pid in hub.lab_pids(u)] for u in H.STUDENTS}
    print("\n".join(["", "the hub test's steps:", *steps]))
    for user, procs in usage.items():
        print(f"{user}'s lab: " + ", ".join(f"{cpu:.1f} CPU s, {rss:.0f} MB resident" for cpu, rss in procs))
    assert all(len(procs) == 1 for procs in usage.values()), usage  # one lab process per student
    # No traceback through the lab's or the service's code. (The hub's own log also holds
    # jupyter-server-proxy's when a closing browser drops a websocket mid-message, and the
    # hub's health check racing its shutdown: theirs, not ours.)
    ours = [
        line
        for line in hub.log().splitlines()
        if 'File "' in line and (str(ROOT / "app") in line or "uotcs_lab" in line or "uotcs_core" in line)
    ]
    assert not ours, "\n".join(ours[:20])
