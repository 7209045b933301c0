"""The Studio tab in a real browser, at 1280x720 and 1600x1000: simulate a run and see its
PASS/FAIL row, overlay two runs, the linear analysis' tables and plots; and axe-core over
the lab's panels (no serious or critical violation in what the project writes). Then as a
student at 1280x720: the operator's own controller class chosen in the Controller tab, a
fault test chosen, a spec of one's own added and the sheet downloaded, the run simulated
and flown live on the rig with the instant run's numbers.

Screenshots go to /tmp/studio/ (looked at by hand when the layout changes).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lab_page import TEST_LIGHTING, choose, close_toasts, open_tab, text_input, view_picture, wait_until, widget_uuid
from uotcs_core.control import ControllerConfig
from uotcs_core.experiments import studio
from uotcs_lab.live.own_controller import OwnConfig

pytestmark = pytest.mark.browser

SHOTS = Path("/tmp/studio")
SHOTS.mkdir(parents=True, exist_ok=True)
AXE = Path(__file__).resolve().parent / "vendor" / "axe.min.js"
OWN = Path(__file__).resolve().parents[2] / "examples" / "policy_controller.py"
# What the project writes: our HTML blocks (classes "lab-…"); the rest of the page is viser's.
OURS_JS = """(targets) => targets.map(t => { const el = document.querySelector(t);
  return !!(el && el.closest('[class*="lab-"]')); })"""


@pytest.fixture(scope="module")
def lab(chromium_ready):
    """The lab with the operator's own controller class (``uotcs-lab --controller``)."""
    from uotcs_lab.main import Lab

    lab = Lab("127.0.0.1", 0, max_sessions=4, controller=f"{OWN}:TrainedPolicy", lighting=TEST_LIGHTING)
    assert lab.ready.wait(30), "the lab's loop did not start"
    yield lab
    lab.stop()


def _scroll_to(page, locator) -> None:
    """Scroll to a chart; the studio draws a chart anew when its runs change, so retry once
    it has settled."""
    for _ in range(5):
        try:
            locator.scroll_into_view_if_needed(timeout=3000)
            return
        except Exception:
            page.wait_for_timeout(500)
    locator.scroll_into_view_if_needed(timeout=3000)


def _studio(page):
    page.get_by_role("tab", name="Studio").click()
    page.get_by_role("button", name="simulate").wait_for(timeout=10_000)


def _axe(page) -> list[dict]:
    """Serious and critical violations on the page, each node marked ours or viser's."""
    page.add_script_tag(path=str(AXE))
    result = page.evaluate("async () => JSON.stringify(await axe.run(document, {resultTypes: ['violations']}))")
    out = []
    for v in json.loads(result)["violations"]:
        if v["impact"] not in ("serious", "critical"):
            continue
        targets = [n["target"][0] for n in v["nodes"] if isinstance(n["target"][0], str)]
        ours = page.evaluate(OURS_JS, targets)
        out.append(
            {
                "id": v["id"],
                "impact": v["impact"],
                "ours": [t for t, o in zip(targets, ours) if o],
                "viser": len(targets) - sum(ours),
                "help": v["help"],
            }
        )
    return out


def test_studio_runs_overlay_and_analysis(browser, lab):
    page, s = open_tab(browser, lab, reuse_first=False)
    try:
        page.set_viewport_size({"width": 1280, "height": 720})
        close_toasts(page)
        _studio(page)
        panel = s.view.handles["studio"]
        page.get_by_role("button", name="simulate").click()
        wait_until(lambda: len(panel.runs) == 1 and not panel.job.busy, 30, page, "the first run")
        row = page.locator("table.lab-studio", has_text="Run list")
        row.get_by_text("PASS").first.wait_for(timeout=10_000)
        s.inputs.set_controller(ControllerConfig("pid", "pid"))  # a second design: it fails fig. 11's 10 %
        page.get_by_role("button", name="simulate").click()
        wait_until(lambda: len(panel.runs) == 2 and not panel.job.busy, 30, page, "the second run")
        row.get_by_text("FAIL").first.wait_for(timeout=10_000)
        assert row.locator("tbody tr").count() == 2
        page.get_by_role("button", name="analyze").click()
        wait_until(lambda: panel.analysis is not None and not panel.job.busy, 30, page, "the analysis")
        page.get_by_text("Closed-loop poles of pid").wait_for(timeout=10_000)
        for size in ((1280, 720), (1600, 1000)):
            page.set_viewport_size({"width": size[0], "height": size[1]})
            chart = page.get_by_text("elevation (deg) of the checked runs")
            _scroll_to(page, chart)
            assert chart.is_visible()
            for k, label in ((1, "flc"), (2, "pid")):  # both runs' lines: the chart's legend names them
                assert page.get_by_text(f"run {k}: {label}").count() >= 1
            page.wait_for_timeout(400)
            close_toasts(page)  # viser's "software WebGL" notice
            page.screenshot(path=str(SHOTS / f"studio_runs_{size[0]}x{size[1]}.png"))
            bode = page.get_by_text("Bode magnitude, elevation loop (dB)")
            _scroll_to(page, bode)
            assert bode.is_visible() and page.get_by_text("closed-loop poles, s-plane (Re, Im)").is_visible()
            page.wait_for_timeout(400)
            close_toasts(page)
            page.screenshot(path=str(SHOTS / f"studio_analysis_{size[0]}x{size[1]}.png"))
        bad = _axe(page)
        (SHOTS / "axe_studio.json").write_text(json.dumps(bad, indent=2))
        ours = [v for v in bad if v["ours"]]
        assert ours == [], f"serious/critical accessibility violations in the lab's own content: {ours}"
    finally:
        page.close()


def test_a_fault_test_with_ones_own_spec_and_controller_flies_live(browser, lab):
    page, s = open_tab(browser, lab, reuse_first=False)
    try:
        page.set_viewport_size({"width": 1280, "height": 720})
        close_toasts(page)
        panel = s.view.handles["studio"]
        page.get_by_role("tab", name="Controller").click()
        choose(page, "elevation controller", "own: TrainedPolicy")
        wait_until(lambda: isinstance(s.inputs.snapshot().config, OwnConfig), 10, page, "the own class chosen")
        _studio(page)
        choose(page, "test", "fault_rotor_loss")
        wait_until(lambda: panel.chosen_test().name == "fault_rotor_loss", 10, page, "the fault test chosen")
        page.get_by_text("front rotor loses 30 %").first.wait_for(timeout=10_000)
        n_specs = len(panel.specs)
        choose(page, "new spec: metric (unit)", "peak thrust")
        choose(page, "new spec: axis", "motors")
        limit = text_input(page, widget_uuid(s, "new spec: limit, at most (the metric's unit)"))
        limit.fill("0.4")
        wait_until(lambda: panel.limit.value == 0.4, 10, page, "the typed limit")
        page.get_by_role("button", name="add spec").click()
        wait_until(lambda: len(panel.specs) == n_specs + 1, 10, page, "the new spec")
        assert (panel.specs[-1].metric, panel.specs[-1].axis, panel.specs[-1].max) == ("peak_thrust_N", "motors", 0.4)
        with page.expect_download() as sheet:
            page.get_by_role("button", name="markdown").click()
        assert Path(sheet.value.path()).read_text(encoding="utf-8") == studio.spec_sheet_markdown(panel.specs)
        page.get_by_role("button", name="simulate").click()
        wait_until(lambda: len(panel.runs) == 1 and not panel.job.busy, 30, page, "the instant run")
        table = page.locator("table.lab-studio", has_text="Run list")
        table.get_by_text("own: TrainedPolicy").first.wait_for(timeout=10_000)
        assert table.get_by_text("PASS").count() + table.get_by_text("FAIL").count() >= len(panel.specs)
        s.inputs.set_speed(4.0)  # 25 s of the test in about 6 s
        before = view_picture(page)
        page.get_by_role("button", name="fly it").click()
        wait_until(lambda: s.inputs.snapshot().lesson is not None and s.run.t > 6.0, 20, page, "the flight under way")
        assert abs(view_picture(page) - before).mean() > 0.1  # the rig is drawn where the flight has it
        page.wait_for_timeout(300)
        close_toasts(page)
        page.screenshot(path=str(SHOTS / "studio_flight_1280x720.png"))
        wait_until(lambda: 1 in panel.flown, 40, page, "the flight's check")
        assert "identical" in panel.flown[1], panel.flown[1]
        page.locator(".lab-studio", has_text="identical").first.wait_for(timeout=10_000)
    finally:
        page.close()
