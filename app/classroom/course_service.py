"""The class service of a JupyterHub course: the instructor's desk across every student's lab.

JupyterHub starts it as a managed service (``c.JupyterHub.services``, docs/jupyterhub.md)
with ``python -m uotcs_lab.classroom.course_service``; the hub's proxy serves it at
``/services/uotcs-class/``. Two kinds of callers, both known to the hub:

* **The instructor's browser** logs in with the hub's own OAuth (``HubOAuthenticated``):
  a member of the instructors group (``--instructors``, default ``instructors``) or a hub
  admin gets the desk -- the class by hub user name, push a lesson, lock/unlock a control,
  broadcast, require names, mystery fault rounds, and the results as CSV and as Moodle and
  Canvas gradebook files (``app.classroom.gradebook``). Anyone else gets 403, a student's
  token too. The forms carry the hub's XSRF token.
* **Each student's lab** (``app.classroom.course_link``) posts ``api/lab`` once a second
  with the student's own hub token: its rows, and it gets the actions back. The hub says
  whose token it is; the rows are filed under that name, and the answer never holds
  another student's rows.

Whether a user is an instructor is asked of the hub with the service's own token
(``GET /hub/api/users/NAME``: its ``admin`` flag and ``groups``), cached for ``ROLE_CACHE_S``
-- so a user added to the group gets the desk within that time, without logging in again.

The state is a :class:`~app.classroom.course.Course`; this module is only its web face
(tornado, which JupyterHub itself runs on). No viser here.
"""

from __future__ import annotations

import argparse
import html
import json
import logging
import os
import signal
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

from uotcs_core.controls import CONTROL_LABELS, CONTROL_NAMES

from .course import REPORT_RATE, Course, CourseError
from .overview import results_csv, round_csv, where_text

__all__ = ["make_app", "main", "SERVICE_NAME", "INSTRUCTORS_GROUP", "desk_page", "overview_html"]

SERVICE_NAME = "uotcs-class"
INSTRUCTORS_GROUP = "instructors"
ROLE_CACHE_S = 10.0
MAX_BODY = 256_000  # bytes of one lab's report: 64 rows of 64 outcomes fit
LOG = logging.getLogger("uotcs_lab.course")

_ESC = html.escape


# ------------------------------------------------------------------ the page (no tornado)


def overview_html(course: Course) -> str:
    """The class table: one line per student's tab, every cell escaped (names and titles
    come from students' labs and lesson files)."""
    students = course.students()
    rows = course.rows()
    head = "<tr><th>student</th><th>tab</th><th>lesson</th><th>where</th><th>outcomes</th><th>mystery round</th></tr>"
    lines = []
    for r in rows:
        p = r.progress
        lesson = "—" if p is None else f"{_ESC(p.title)} <small>({_ESC(p.name)})</small>"
        passed, failed, open_ = p.counts() if p is not None else (0, 0, 0)
        outcomes = "—" if p is None or not p.statuses else f"{passed} passed · {failed} failed · {open_} open"
        mystery = "—" if r.mystery is None else _ESC(r.mystery.status)
        if r.mystery is not None and r.mystery.score is not None:
            mystery += " · " + ("correct" if r.mystery.score.correct else "not correct")
        lines.append(
            f"<tr><td>{_ESC(r.name)}</td><td>{_ESC(r.tab)}</td><td>{lesson}</td><td>{_ESC('free lab' if p is None else where_text(p))}</td>"
            f"<td>{outcomes}</td><td>{mystery}</td></tr>"
        )
    live = sum(1 for _, (_, here) in students.items() if here)
    count = f"<p id='count'>{live} student(s) with a lab running · {len(rows)} tab(s) · {len(students)} seen</p>"
    if not lines:
        return count + "<p><em>No student's lab has reported yet.</em></p>"
    return count + f"<table id='class'>{head}{''.join(lines)}</table>"


def _standing_html(course: Course) -> str:
    parts = []
    for name, (_, _, state, reason) in course.controls().items():
        why = f" — {_ESC(reason)}" if reason else ""
        parts.append(f"{_ESC(CONTROL_LABELS[name])} <b>{_ESC(state)}</b>{why}")
    locks = "; ".join(parts) or "every control as each student's lesson says"
    rnd = course.round
    mystery = "none" if rnd is None else f"{_ESC(rnd['round'])} on {_ESC(rnd['lesson'])}"
    names = "required" if course.name_required else "not required"
    monitor = "hidden from students" if course.monitor_hidden else "shown"
    return (
        f"<p id='standing'>Controls: {locks}. Names: {names}. Health monitor: {monitor}. Mystery round: {mystery}.</p>"
    )


def _form(xsrf: str, what: str, body: str, button: str) -> str:
    return (
        f"<form method='post' action='desk/action'><input type='hidden' name='_xsrf' value='{_ESC(xsrf)}'>"
        f"<input type='hidden' name='what' value='{what}'>{body} <button type='submit' id='{what}'>{button}</button></form>"
    )


def _options(pairs, selected=None) -> str:
    return "".join(
        f"<option value='{_ESC(v)}'{' selected' if v == selected else ''}>{_ESC(t)}</option>" for v, t in pairs
    )


def desk_page(course: Course, user: str, xsrf: str, message: str = "") -> str:
    """The instructor's desk: the class (refreshed every 2 s), the actions, the downloads."""
    lessons = _options(((e.name, f"{e.group}: {e.title} ({e.name})") for e in course.lessons()), course.pushed)
    controls = _options((n, CONTROL_LABELS[n]) for n in CONTROL_NAMES)
    rounds = _options((n, n) for n in course.offered_rounds())
    note = f"<p id='message' class='note'>{_ESC(message)}</p>" if message else ""
    token = _ESC(xsrf)  # the hub checks it on the page's own requests too (its fetch of the class)
    return f"""<!doctype html><html><head><meta charset='utf-8'><title>UOTCS Lab · class desk</title>
<style>body{{font-family:system-ui,sans-serif;margin:1.5em;max-width:70em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #bbb;padding:.25em .6em;text-align:left}}form{{margin:.4em 0}}
.note{{background:#eef6ee;padding:.4em .8em;border-left:4px solid #4a4}}section{{margin:1em 0}}</style></head>
<body><h1>UOTCS Lab · class desk</h1><p>Signed in to the hub as <b>{_ESC(user)}</b>.</p>{note}
<section><h2>Class</h2><div id='overview'>{overview_html(course)}</div></section>
<section><h2>Actions</h2>{_standing_html(course)}
{_form(xsrf, "push", f"<label>lesson <select name='lesson'>{lessons}</select></label>", "push lesson to every student")}
{
        _form(
            xsrf,
            "control",
            f"<label>control <select name='control'>{controls}</select></label> <label>state <select name='state'>"
            "<option value='locked'>lock</option><option value='unlocked'>unlock</option>"
            "<option value=''>as the lesson says</option></select></label> "
            "<label>reason <input name='reason' maxlength='120'></label>",
            "set for every student",
        )
    }
{_form(xsrf, "broadcast", "<label>message <input name='message' maxlength='200' size='60'></label>", "broadcast")}
{
        _form(
            xsrf,
            "require_name",
            "<label><input type='checkbox' name='on' value='1'> require a display name</label>",
            "set",
        )
    }
</section><section><h2>Mystery fault rounds</h2>
{
        _form(
            xsrf,
            "round_start",
            f"<label>lesson <select name='lesson'>{rounds}</select></label> <label>seed <input name='seed' value='0' size='6'></label>",
            "hand out mystery faults",
        )
    }
{_form(xsrf, "round_reveal", "", "reveal the truth in every lab")} {_form(xsrf, "round_end", "", "end the round")}
{
        _form(
            xsrf,
            "monitor",
            "<label><input type='checkbox' name='hidden' value='1'> hide the health monitor</label>",
            "set",
        )
    }
</section><section><h2>Results</h2><p><a id='csv' href='desk/results.csv'>results (CSV)</a> ·
<a id='rounds' href='desk/rounds.csv'>mystery rounds (CSV)</a> · <a id='moodle' href='desk/moodle.csv'>Moodle gradebook</a> ·
<a id='canvas' href='desk/canvas.csv'>Canvas gradebook</a></p></section>
<script>setInterval(function(){{fetch('desk/overview',{{headers:{{'X-XSRFToken':'{
        token
    }'}}}}).then(function(r){{return r.ok?r.text():null}})
.then(function(t){{if(t!==null)document.getElementById('overview').innerHTML=t}})}},2000);</script>
</body></html>"""


def _carry_out(course: Course, what: str, arg) -> str:
    """One of the desk's forms (``arg(name)`` reads a field); the words the page shows."""
    if what == "push":
        course.push(arg("lesson"))
        return f"Lesson {arg('lesson')} pushed to every student's lab."
    if what == "control":
        state = arg("state") or None
        course.set_control(arg("control"), state, arg("reason"))
        return (
            f"{CONTROL_LABELS.get(arg('control'), arg('control'))}: {state or 'as the lesson says'}, for every student."
        )
    if what == "broadcast":
        course.broadcast(arg("message"))
        return "Message sent to every student's lab."
    if what == "require_name":
        course.require_name(arg("on") == "1")
        return "Names " + ("required." if arg("on") == "1" else "no longer required.")
    if what == "round_start":
        try:
            seed = int(arg("seed") or 0)
        except ValueError:
            raise CourseError(f"seed {arg('seed')[:20]!r}; allowed: a whole number from 0") from None
        return f"Mystery round {course.start_round(arg('lesson'), seed=seed)} handed out."
    if what == "round_reveal":
        course.reveal_round()
        return "The truth is revealed in every lab."
    if what == "round_end":
        course.end_round()
        return "The round is over."
    if what == "monitor":
        course.hide_monitor(arg("hidden") == "1")
        return "Health monitor " + ("hidden." if arg("hidden") == "1" else "shown.")
    raise CourseError(
        f"unknown action {what[:40]!r}; allowed: push, control, broadcast, require_name, round_start, round_reveal, round_end, monitor"
    )


# ------------------------------------------------------------------ the web face (tornado)
def make_app(course: Course, prefix: str = "/", instructors: str = INSTRUCTORS_GROUP, roles=None):
    """The tornado application of the service at ``prefix``. ``roles(name)`` -> (admin,
    groups) overrides the hub lookup (tests)."""
    from jupyterhub.services.auth import HubOAuth, HubOAuthCallbackHandler, HubOAuthenticated
    from jupyterhub.utils import url_path_join
    from tornado import web
    from tornado.httpclient import AsyncHTTPClient, HTTPRequest

    auth = HubOAuth(api_token=os.environ.get("JUPYTERHUB_API_TOKEN", ""), cache_max_age=60)
    cache: dict[str, tuple[float, bool]] = {}
    said: dict[str, str] = {}  # instructor -> what their last action did

    async def is_instructor(name: str) -> bool:
        hit = cache.get(name)
        if hit is not None and time.monotonic() - hit[0] < ROLE_CACHE_S:
            return hit[1]
        if roles is not None:
            admin, groups = roles(name)
        else:
            url = url_path_join(auth.api_url, "users", name)
            request = HTTPRequest(url, headers={"Authorization": f"token {auth.api_token}"}, request_timeout=10)
            try:
                model = json.loads((await AsyncHTTPClient().fetch(request)).body)
            except Exception as exc:  # the hub down or refusing: nobody is let in, one line in the log
                LOG.warning("asking the hub whether %s is an instructor failed: %s", name, exc)
                raise web.HTTPError(503, "the hub does not say who is an instructor just now; try again") from None
            admin, groups = bool(model.get("admin")), list(model.get("groups") or [])
        ok = admin or instructors in groups
        cache[name] = (time.monotonic(), ok)
        if len(cache) > 10_000:
            cache.clear()
        return ok

    class Base(HubOAuthenticated, web.RequestHandler):
        hub_auth = auth

        def write_error(self, status_code: int, **kwargs) -> None:  # one line, never a traceback
            reason = self._reason
            exc = kwargs.get("exc_info", (None, None, None))[1]
            if isinstance(exc, web.HTTPError) and exc.log_message:
                reason = exc.log_message % exc.args if exc.args else exc.log_message
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.finish(f"{status_code}: {reason}\n")

    class Desk(Base):
        async def prepare(self):
            user = self.get_current_user()
            if user is None:
                return  # @web.authenticated sends the browser to the hub's login
            if user.get("kind", "user") != "user" or not await is_instructor(user["name"]):
                raise web.HTTPError(
                    403, "the class desk is for the course's instructors (the hub group %r or an admin)", instructors
                )
            self.set_header("Cache-Control", "no-store")

    class Page(Desk):
        @web.authenticated
        def get(self):
            xsrf = self.xsrf_token
            xsrf = xsrf.decode() if isinstance(xsrf, bytes) else xsrf
            self.finish(desk_page(course, self.current_user["name"], xsrf, said.pop(self.current_user["name"], "")))

    class Overview(Desk):
        @web.authenticated
        def get(self):
            if self.get_argument("format", "html") == "json":
                students = {u: {"tabs": t, "running": live} for u, (t, live) in course.students().items()}
                self.finish({"students": students, "rows": len(course.rows())})
            else:
                self.finish(overview_html(course))

    class Action(Desk):
        @web.authenticated
        def post(self):
            what = self.get_body_argument("what", "")
            try:
                words = _carry_out(course, what, lambda k: self.get_body_argument(k, ""))
            except CourseError as exc:
                words = f"Not done: {exc}"
            LOG.info("%s: %s", self.current_user["name"], words)
            said[self.current_user["name"]] = words  # shown once by the page it goes back to (not in its URL)
            self.redirect(prefix)

    class Download(Desk):
        FILES = {"results.csv": "results", "rounds.csv": "rounds", "moodle.csv": "moodle", "canvas.csv": "canvas"}

        @web.authenticated
        def get(self, name):
            kind = self.FILES.get(name)
            if kind is None:
                raise web.HTTPError(404)
            from . import gradebook

            rows = course.rows()
            body = {
                "results": lambda: results_csv(rows, course.name_required),
                "rounds": lambda: round_csv(rows, course.name_required),
                "moodle": lambda: gradebook.moodle_csv(rows),
                "canvas": lambda: gradebook.canvas_csv(rows),
            }[kind]()
            self.set_header("Content-Type", "text/csv; charset=utf-8")
            self.set_header("Content-Disposition", f'attachment; filename="uotcs-class-{kind}.csv"')
            self.finish(body)

    class Lab(Base):
        """A student's lab, with the student's token (no browser: no XSRF, no redirect)."""

        def post(self):
            if "Authorization" not in self.request.headers:
                raise web.HTTPError(403, "a lab reports with its user's hub token")
            user = self.get_current_user()
            if user is None or user.get("kind", "user") != "user":
                raise web.HTTPError(403, "the hub does not know this token, or it is not a user's")
            if not course.may_report(user["name"]):
                raise web.HTTPError(429, "more than %g reports a second from one user", REPORT_RATE)
            if len(self.request.body) > MAX_BODY:
                raise web.HTTPError(413, "a report of %d bytes; allowed: at most %d", len(self.request.body), MAX_BODY)
            try:
                body = json.loads(self.request.body)
                if not isinstance(body, dict):
                    raise CourseError("the report is not an object")
                answer = course.report(
                    user["name"],
                    body.get("lab"),
                    body.get("rows"),
                    body.get("tabs"),
                    body.get("after"),
                    body.get("epoch"),
                )
            except (ValueError, RecursionError) as exc:  # Wire/CourseError, bad JSON; JSON nested too deep
                raise web.HTTPError(400, "%s", str(exc)[:300]) from None
            self.set_header("Cache-Control", "no-store")
            self.finish(json.dumps(answer))

    class Callback(HubOAuthCallbackHandler):
        hub_auth = auth  # the one that began the login keeps its PKCE verifier

    return web.Application(
        [
            (url_path_join(prefix, "oauth_callback"), Callback),
            (prefix, Page),
            (url_path_join(prefix, "desk/overview"), Overview),
            (url_path_join(prefix, "desk/action"), Action),
            (url_path_join(prefix, r"desk/([a-z]+\.csv)"), Download),
            (url_path_join(prefix, "api/lab"), Lab),
        ],
        cookie_secret=os.urandom(32),
        # No tornado xsrf_cookies: the hub's cookie login checks the hub's XSRF token itself on
        # every POST a cookie signs (a form without it is no login, so 403), and a lab's POST,
        # signed by its token alone, needs none (jupyterhub.services.auth).
        login_url=auth.login_url,
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="uotcs-class-service", description="UOTCS Lab's class service for JupyterHub.")
    p.add_argument(
        "--lessons", type=Path, default=None, help="the shared lessons folder (as the labs' UOTCS_LAB_LESSONS)"
    )
    p.add_argument(
        "--instructors", default=INSTRUCTORS_GROUP, help="the hub group whose members get the desk (and admins)"
    )
    p.add_argument(
        "--ip",
        default=None,
        help="the address to listen on (default: the host of JUPYTERHUB_SERVICE_URL; Zero to JupyterHub: 0.0.0.0)",
    )
    args = p.parse_args(argv)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("uotcs-class: %(message)s"))
    for name in ("uotcs_lab", "tornado.access"):
        logging.getLogger(name).addHandler(handler)
        logging.getLogger(name).setLevel(logging.INFO)
    try:
        import jupyterhub.services.auth  # noqa: F401 -- the hub's OAuth, and tornado with it
    except ImportError:
        print("uotcs-class-service: error: it needs JupyterHub: pip install 'uotcs-lab[jupyterhub]'", file=sys.stderr)
        return 2
    if "JUPYTERHUB_SERVICE_URL" not in os.environ:
        print(
            "uotcs-class-service: error: JUPYTERHUB_SERVICE_URL is not set; JupyterHub starts this service",
            file=sys.stderr,
        )
        return 2
    lessons = args.lessons or (Path(os.environ["UOTCS_LAB_LESSONS"]) if os.environ.get("UOTCS_LAB_LESSONS") else None)
    if lessons is not None and not lessons.is_dir():
        print(f"uotcs-class-service: error: lessons folder {lessons} is not a folder", file=sys.stderr)
        return 2
    from tornado.ioloop import IOLoop

    url = urlparse(os.environ["JUPYTERHUB_SERVICE_URL"])
    prefix = os.environ.get("JUPYTERHUB_SERVICE_PREFIX", f"/services/{SERVICE_NAME}/")
    app = make_app(Course(lessons), prefix, args.instructors)
    app.listen(url.port or 80, args.ip or url.hostname or "127.0.0.1", max_body_size=MAX_BODY * 2)
    LOG.info("serving the class desk at %s (instructors: the hub group %r and admins)", prefix, args.instructors)
    loop = IOLoop.current()

    def stop(_signum, _frame) -> None:  # the hub's SIGTERM at its shutdown, Ctrl+C: a quiet stop
        loop.add_callback_from_signal(loop.stop)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    loop.start()
    LOG.info("stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
