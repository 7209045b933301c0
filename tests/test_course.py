"""A course on JupyterHub without the hub: the rows' wire format, the class's state, and a
lab joined to a class service (issue 28). The same service behind a real JupyterHub, in
Chromium, is tests/browser/test_jupyterhub_browser.py.

The service here is :class:`Course` behind a small HTTP server that does what the hub's
``HubAuth`` does for the real one: it maps a token to its user, and refuses the rest.
"""

from __future__ import annotations

import json
import math
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from uotcs_core.experiments.lessons import load_lesson, run_lesson
from uotcs_lab.classroom.course import GONE_AFTER_S, LABS_PER_USER, Course, CourseError
from uotcs_lab.classroom.course_link import CONNECTED, UNREACHABLE, CourseLink
from uotcs_lab.classroom.overview import Progress, Row, RoundResult, results_csv, round_csv
from uotcs_lab.classroom.wire import MAX_ROWS, WireError, rows_from_json, rows_to_json
from uotcs_core.experiments.mystery import Diagnosis, Draw, score
from _labtools import notified, open_session, wait_until

ROOT = Path(__file__).resolve().parents[1]
TOKENS = {"token-alice": "alice", "token-bob": "bob"}


def _rows() -> list[Row]:
    lesson = load_lesson("fig11")
    run = run_lesson(lesson, 12.0)  # some outcomes done, some still measuring
    truth, answer = Draw("front rotor thrust loss", 4.0, 0.2), Diagnosis.checked("no fault")
    return [
        Row("alice tab 0", Progress.now(lesson, 2, 1, 12.0, run.results), False, "Alice"),
        Row("alice tab 1", None, False, ""),
        Row(
            "alice tab 2", Progress.start(lesson, 1), False, "x", RoundResult("r1", answer, score(truth, answer), truth)
        ),
    ]


# ------------------------------------------------------------------ the wire
def test_rows_travel_as_json_and_come_back_the_same():
    rows = _rows()
    back = rows_from_json(json.loads(json.dumps(rows_to_json(rows))))
    assert results_csv(back) == results_csv(rows) and round_csv(back) == round_csv(rows)
    assert [r.progress.statuses for r in back if r.progress] == [r.progress.statuses for r in rows if r.progress]


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda d: d[0].update(tab=7), "rows[0].tab: int; allowed: text"),
        (lambda d: d[0].update(tab="x" * 201), "rows[0].tab: 201 characters"),
        (lambda d: d[0]["progress"]["statuses"][0]["outcome"].update(metric="rm -rf"), "metric 'rm -rf' is unknown"),
        (lambda d: d[0]["progress"]["statuses"][0]["outcome"].update(op="=="), "op '==' is unknown"),
        (lambda d: d[0]["progress"]["statuses"][0].update(state="won"), "state 'won' is unknown"),
        (
            lambda d: d[0]["progress"]["statuses"][0].update(passed="yes"),
            "passed: 'yes'; allowed: true or false or null",
        ),
        (lambda d: d[0]["progress"].update(run=-1), "run: -1; allowed: a whole number"),
        (lambda d: d[0]["progress"].update(duration=float("inf")), "duration: inf; allowed: a finite time"),
        (lambda d: d[0]["progress"].update(statuses={"a": 1}), "statuses: dict; allowed: a list"),
        (lambda d: d[2]["mystery"]["answer"].update(component="the moon"), "component 'the moon' is unknown"),
        (lambda d: d[2]["mystery"]["truth"].update(name="gremlins"), "truth.name 'gremlins' is unknown"),
        (lambda d: d[0].pop("progress"), "rows[0].progress is missing"),
        (lambda d: d.__setitem__(0, "not a row"), "rows[0]: a str; allowed: an object"),
        (lambda d: d.extend([d[1]] * MAX_ROWS), f"allowed: a list of at most {MAX_ROWS}"),
    ],
)
def test_a_row_that_is_not_one_is_refused_by_name(change, words):
    data = json.loads(json.dumps(rows_to_json(_rows())))
    change(data)
    with pytest.raises(WireError, match=None) as exc:
        rows_from_json(data)
    assert words in str(exc.value), str(exc.value)


# ------------------------------------------------------------------ the class
def test_a_lab_is_filed_under_its_hub_user_and_gets_actions_in_order():
    course = Course()
    data = rows_to_json(_rows()[:1])
    first = course.report("alice", "lab1", data, 1, 0)
    assert first["actions"] == [] and first["seq"] == 0
    assert [r.name for r in course.rows()] == ["alice"]  # the hub's name, not the typed "Alice"
    course.push("fig12")
    course.set_control("elevation_setpoint", "locked", "  we   compare  ")
    course.broadcast("hello\nclass")
    answer = course.report("alice", "lab1", data, 1, first["seq"], first["epoch"])
    assert answer["actions"] == [
        ["push", "fig12"],
        ["control", "elevation_setpoint", "locked", "we compare"],
        ["broadcast", "hello class"],
    ]
    again = course.report("alice", "lab1", data, 1, answer["seq"], answer["epoch"])
    assert again["actions"] == []


def test_a_late_lab_gets_the_standing_state_not_the_history():
    course = Course()
    course.push("fig11")
    course.broadcast("an old message")
    course.set_control("gains", "locked")
    course.set_control("thrust", "unlocked")
    course.set_control("thrust", None)  # given back: nothing stands
    course.require_name(True)
    round_id = course.start_round("mystery_fault", seed=3)
    course.reveal_round()
    answer = course.report("bob", "lab9", [], 0, 0)
    assert answer["actions"][:3] == [["push", "fig11"], ["control", "gains", "locked", ""], ["require_name", True]]
    assert answer["actions"][3][:2] == ["diagnosis", "start"] and answer["actions"][3][2]["round"] == round_id
    assert answer["actions"][4] == ["diagnosis", "reveal", round_id]
    # A lab of an earlier service (another epoch) starts from the standing state too.
    assert course.report("bob", "lab9", [], 0, answer["seq"], "another-epoch")["actions"] == answer["actions"]
    course.end_round()
    assert all(a[0] != "diagnosis" for a in course.report("bob", "lab10", [], 0, 0)["actions"])


@pytest.mark.parametrize(
    "act, words",
    [
        (lambda c: c.push("../../etc/passwd"), "is not in the lesson folder; allowed: "),
        (lambda c: c.set_control("warp", "locked"), "unknown control 'warp'; allowed: elevation_setpoint"),
        (lambda c: c.set_control("gains", "welded"), "lock state 'welded'"),
        (lambda c: c.set_control("gains", "locked", "x" * 500), "the reason has 500 characters"),
        (lambda c: c.broadcast("   "), "the message is empty"),
        (lambda c: c.broadcast("x" * 201), "the message has 201 characters"),
        (lambda c: c.start_round("fig11"), "has no [mystery] table; allowed: mystery_fault"),
        (lambda c: c.reveal_round(), "no mystery fault round to reveal"),
        (lambda c: c.report("alice", "../x", [], 0, 0), "lab '../x'; allowed: 1 to 40 letters and digits"),
        (lambda c: c.report("alice", "lab1", [], -3, 0), "tabs '-3'"),
        (lambda c: c.report("alice", "lab1", [], 0, True), "after 'True'"),
    ],
)
def test_the_class_refuses_what_it_cannot_do_by_name(act, words):
    with pytest.raises(CourseError) as exc:
        act(Course())
    assert words in str(exc.value), str(exc.value)


def test_gone_labs_keep_their_results_and_a_student_cannot_fill_the_class():
    now = [0.0]
    course = Course(clock=lambda: now[0])
    course.report("alice", "lab1", rows_to_json(_rows()[:1]), 1, 0)
    now[0] += GONE_AFTER_S + 1
    assert course.students() == {"alice": (0, False)}
    (row,) = course.rows()
    assert row.tab == "alice tab 0 (server gone)" and row.progress is not None  # kept for the CSV
    for k in range(3 * LABS_PER_USER):
        course.report("bob", f"lab{k}", [], 1, 0)
    assert sum(1 for e in course.labs() if e.user == "bob") == LABS_PER_USER
    assert any(e.user == "alice" for e in course.labs())  # bob's labs never pushed out alice's


# ------------------------------------------------------------------ a lab joined to a service
class _Service:
    """Course behind HTTP, the hub's part played by ``TOKENS`` (``HubAuth``: token -> user)."""

    def __init__(self):
        self.course = Course()
        course = self.course

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                user = TOKENS.get(self.headers.get("Authorization", "").removeprefix("token "))
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                if user is None or self.path != "/services/uotcs-class/api/lab":
                    self.send_response(403 if user is None else 404)
                    self.end_headers()
                    return
                d = json.loads(body)
                try:
                    answer = json.dumps(course.report(user, d["lab"], d["rows"], d["tabs"], d["after"], d.get("epoch")))
                except ValueError as exc:
                    self.send_response(400)
                    self.end_headers()
                    self.wfile.write(str(exc).encode())
                    return
                self.send_response(200)
                self.end_headers()
                self.wfile.write(answer.encode())

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/services/uotcs-class/"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def stop(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def service():
    s = _Service()
    yield s
    s.stop()


def test_the_link_reads_the_hubs_environment():
    assert CourseLink.from_environment({}) is None  # no course: a lab of its own, said nowhere
    assert CourseLink.from_environment({"UOTCS_CLASS_URL": "http://h/s/"}) is None  # no token: alone, logged
    assert (
        CourseLink.from_environment(
            {"UOTCS_CLASS_URL": "ftp://h/", "JUPYTERHUB_API_TOKEN": "t", "JUPYTERHUB_USER": "u"}
        )
        is None
    )
    link = CourseLink.from_environment(
        {"UOTCS_CLASS_URL": "http://h:1/services/uotcs-class", "JUPYTERHUB_API_TOKEN": "t", "JUPYTERHUB_USER": "alice"}
    )
    assert (link.url, link.token, link.user) == ("http://h:1/services/uotcs-class/", "t", "alice")


def test_a_refused_token_or_a_silent_service_leaves_the_lab_alone_and_says_so(service):
    said = []
    link = CourseLink(
        service.url, "token-mallory", "mallory", on_change=lambda state, words: said.append((state, words))
    )
    link.RETRY_S = 0.1
    link.start()
    try:
        assert wait_until(lambda: said, 10)
        assert said[0][0] == UNREACHABLE and "refused this lab's token" in said[0][1] and "runs alone" in said[0][1]
    finally:
        link.stop()
    port = service.server.server_address[1]
    service.stop()
    gone = CourseLink(f"http://127.0.0.1:{port}/services/uotcs-class/", "token-alice", "alice")
    with pytest.raises(OSError):
        gone.exchange()


def test_a_lab_joins_the_class_carries_out_its_actions_and_a_late_tab_joins_the_lesson(service, raw_tab):
    from uotcs_lab.main import Lab

    link = CourseLink(service.url, "token-alice", "alice")
    lab = Lab("127.0.0.1", 0, max_sessions=3, warm=False, course=link)
    try:
        tab, session = open_session(lab, raw_tab)
        assert notified(tab, "Your class")  # connected or connecting: the student is told either way
        assert wait_until(lambda: link.state == CONNECTED, 15)
        assert wait_until(lambda: [r.tab for r in service.course.rows()] == ["alice tab 0"], 15)
        service.course.push("fig11")
        assert notified(tab, "Your instructor started “Fig. 11", 15)
        assert wait_until(
            lambda: [getattr(r.progress, "name", None) for r in service.course.rows()] == ["fig11"], 15
        ), service.course.rows()
        service.course.set_control("elevation_setpoint", "locked", "eyes on the plots")
        assert notified(tab, "eyes on the plots", 15)
        assert lab.desk.overrides_now() == {"elevation_setpoint": "locked"}
        service.course.broadcast("five minutes left")
        assert notified(tab, "five minutes left", 15)
        late, late_session = open_session(lab, raw_tab)  # opened after the push: in the class's lesson
        assert late_session.inputs.snapshot().lesson.name == "fig11"
        # A mystery fault round from the class desk: the tab gets its own draw (seeded by the
        # hub user's tab name) and its round travels back in its row.
        round_id = service.course.start_round("mystery_fault", seed=5)
        assert notified(tab, "A mystery fault round", 15)
        assert session.mystery is not None and session.mystery.round == round_id
        from uotcs_core.experiments.mystery import Assignment

        fields = service.course.round
        expected = Assignment.checked(
            fields["faults"], fields["onset_s"], fields["sizes"], 5, "mystery_fault", round_id
        )
        assert session.mystery.hidden_faults() == expected.draw("alice tab 0").faults()
        assert wait_until(
            lambda: [getattr(r.mystery, "round", None) for r in service.course.rows()] == [round_id, round_id], 15
        )  # both tabs, the late one too
        time.sleep(2.5)  # a second each exchange: none brings the push again
        assert len([m for m in tab.messages if "Your instructor started" in json.dumps(m, default=str)]) == 1
    finally:
        lab.stop()
    assert link._thread is not None and not link._thread.is_alive()  # the lab's stop ends the link


def test_the_docs_show_the_configuration_the_hub_test_runs():
    root = ROOT
    snippet = (root / "docs" / "jupyterhub" / "uotcs_class.py").read_text()
    assert snippet in (root / "docs" / "jupyterhub.md").read_text()  # word for word
    hub_test = (root / "benchmarks" / "jupyterhub_course.py").read_text()
    assert 'SNIPPET = ROOT / "docs" / "jupyterhub" / "uotcs_class.py"' in hub_test and "exec(open(" in hub_test


def test_a_student_who_floods_the_service_is_refused_before_any_work_and_others_are_not():
    from uotcs_lab.classroom.course import REPORT_BURST, REPORT_RATE

    now = [0.0]
    course = Course(clock=lambda: now[0])
    assert all(course.may_report("mallory") for _ in range(int(REPORT_BURST)))
    assert not course.may_report("mallory")
    assert course.may_report("alice")  # her budget is her own
    now[0] += 1.0
    assert sum(course.may_report("mallory") for _ in range(10)) == int(REPORT_RATE)


def test_the_service_outside_a_hub_says_what_it_needs(monkeypatch, capsys, tmp_path):
    from uotcs_lab.classroom import course_service

    monkeypatch.delenv("JUPYTERHUB_SERVICE_URL", raising=False)
    assert course_service.main([]) == 2
    assert "JUPYTERHUB_SERVICE_URL is not set; JupyterHub starts this service" in capsys.readouterr().err
    monkeypatch.setenv("JUPYTERHUB_SERVICE_URL", "http://127.0.0.1:1/")
    assert course_service.main(["--lessons", str(tmp_path / "nowhere")]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_a_students_own_desk_never_reaches_the_class(service, raw_tab):
    """The token of a student's own lab is the student's to read (their server's log): its
    desk acts on that lab alone. The link only sends rows; nothing a lab does is posted."""
    from uotcs_lab.main import Lab

    link = CourseLink(service.url, "token-bob", "bob")
    lab = Lab("127.0.0.1", 0, max_sessions=2, warm=False, course=link)
    try:
        tab, session = open_session(lab, raw_tab)
        assert wait_until(lambda: link.state == CONNECTED, 15)
        session.instructor = True  # as if bob typed his own lab's token
        lab.desk.broadcast(session, "I am the instructor now")
        lab.desk.set_control(session, "gains", "locked")
        time.sleep(2.5)  # two exchanges
        assert service.course.report("probe", "probe1", [], 0, 0)["seq"] == 0  # no action was ever posted
        assert service.course.controls() == {}
        assert [r.name for r in service.course.rows() if r.name == "bob"] == ["bob"]
    finally:
        lab.stop()


def test_a_courses_shared_lessons_folder_comes_from_the_environment(monkeypatch, tmp_path, capsys):
    from uotcs_lab.command_line import LESSONS_ENV, parse_args

    monkeypatch.setenv(LESSONS_ENV, str(tmp_path))
    assert parse_args([]).lesson_dir == tmp_path  # what jupyter-server-proxy's fixed command line gets
    assert parse_args(["--lessons", str(ROOT / "lessons")]).lesson_dir == ROOT / "lessons"  # the flag wins
    monkeypatch.setenv(LESSONS_ENV, str(tmp_path / "gone"))
    with pytest.raises(SystemExit) as exc:
        parse_args([])
    assert exc.value.code == 2
    assert f"{LESSONS_ENV}={tmp_path / 'gone'} does not exist" in capsys.readouterr().err
    # The service offers the same folder's lessons (its --lessons, or the same variable).
    (tmp_path / "week3.toml").write_text((ROOT / "lessons" / "fig11.toml").read_text())
    assert "week3" in [e.name for e in Course(tmp_path).lessons()]


def test_the_desk_page_escapes_what_students_and_lessons_wrote_and_offers_the_pushed_lesson():
    from uotcs_lab.classroom.course_service import desk_page

    course = Course()
    rows = rows_to_json(_rows()[:1])
    rows[0]["tab"] = "<script>alert(1)</script>"
    course.report("mallory<b>", "lab1", rows, 1, 0)
    course.push("fig12")
    page = desk_page(course, "teacher", "xsrf'\"<", "done <i>")
    assert "<script>alert(1)" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "mallory&lt;b&gt;" in page and "done &lt;i&gt;" in page and "xsrf&#x27;&quot;&lt;" in page
    assert "<option value='fig12' selected>" in page
