"""The "Studio" tab: a test, its specifications, instant runs in a run list, runs
overlaid, a run's design back into the controls, "fly it" live, the linear analysis.

Everything it computes comes from the headless API (``uotcs_core.experiments.studio``):
``run_test`` for a run, ``analyze`` for the analysis, so the tab shows the numbers
``uotcs test`` and ``uotcs analyze`` print. Runs and analyses are jobs of the studio's
fair scheduler (``app.studio_jobs``: one job per tab, tabs in turn, a CPU budget, the
computing in the studio's own process, a timeout on every run); a click while the tab's
job waits or runs is refused before any work, and told once every few seconds. A
flight's watch waits on a pool of its own. The callbacks here only read widgets, start a
job and say what happened.

The run list keeps the newest :data:`MAX_RUNS` runs (issue 29): each run holds its whole
trajectory (~1.4 MB for a 25 s test), and a tab pressing "simulate" without pause grew
the lab by ~160 MB a minute. The oldest run goes when a newer one comes, and the tab
is told (a notice the first time, at most once a minute; the status line every time).
A closed tab's panel lets its runs, designs and analysis go at once (:meth:`release`).
"""

from __future__ import annotations

import threading

from uotcs_core.experiments import studio
from uotcs_core.experiments.studio.flights import flight_lesson, lesson_as_test
from uotcs_core.experiments.lessons.schema import metric_label as metric_words
from uotcs_core.experiments.studio.specs import SPEC_METRICS, check_specs
from uotcs_core.model.bench import PLANTS
from uotcs_core.signals import AXES
import viser.uplot as up

from ..live.drivers import is_manual
from ..server.isolation import Throttle
from ..live.limits import RefusedChange
from ..notify import notify
from ..live.own_controller import OwnConfig
from ..safe_markdown import safe_markdown
from ..studio.charts import OVERLAY_SIGNALS, bode, off_plot, overlay, s_plane
from ..studio.flight import FlightAbandoned, check_flight, flight_timeout, watch_flight
from ..studio.jobs import BUSY_NOTICE_S, BusyError, StudioProcessError, TabJob, TabWait
from ..studio.tables import (
    STUDIO_CSS,
    events_table,
    flight_table,
    margins_table,
    notes_list,
    poles_table,
    runlist_table,
    specs_table,
)
from .common import guarded

__all__ = ["StudioPanel", "RUN_TIMEOUT_S", "LESSON_TEST", "test_label", "MAX_RUNS"]

# s of CPU time for one instant run (an LQR ramp takes tens of seconds), in the studio's process:
# CPU, not wall time, so that a run waiting for the CPU of a busy machine is not stopped for it
RUN_TIMEOUT_S = 30.0
LESSON_TEST = "the loaded lesson's test"
NO_RUN = "(no run yet)"
# the specification sheet's downloads: button -> (file name, writer)
SHEETS = {"CSV": ("uotcs_specs.csv", studio.spec_sheet_csv), "markdown": ("uotcs_specs.md", studio.spec_sheet_markdown)}
MAX_OVERLAID = 4  # new runs are overlaid while fewer than this are
# Runs a tab's list keeps (the oldest goes first). A run holds its trajectory, ~1.4 MB for
# a 25 s test (12 501 samples of 14 signals): 20 make ~28 MB a tab, ~0.7 GB for a full
# lab of 25 tabs at most, and are more rows than the table shows at once or a student
# compares (the overlay draws 4); the CSV/JSON export keeps the rows of those dropped.
MAX_RUNS = 20
DROPPED_TITLE = "Oldest run dropped"
INTRO = (
    "Test the design of the **Controller** tab: choose a test and its specifications, press "
    "**simulate** (the whole test runs headless in a moment) and compare runs. The test fixes the rig's "
    "parameters and start; choose the rig below. Every number of the charts is in the tables."
)
RIGS = {p.label or name: name for name, p in PLANTS.items()}


def test_label(name: str, test) -> str:
    return f"{name}: {test.title}"


_TESTS = {test_label(n, t): n for n, t in studio.STANDARD_TESTS.items()}
_METRICS = {f"{metric_words(m)} ({unit})": m for m, (unit, _, _) in SPEC_METRICS.items()}  # words, never the identifier
_SPEC_AXES = AXES + ("motors", "any")


class StudioPanel:
    """The Studio tab of one session (built inside the caller's tab)."""

    def __init__(self, gui, session, view, own=None):
        self.gui, self.session, self.view, self.own = gui, session, view, own
        self.client = session.client
        self.runs = studio.RunList()
        self.designs: dict[int, object] = {}  # run id -> the config the tab flew (OwnConfig too)
        self.flown: dict[int, str] = {}  # run id -> what its flight showed
        self.boxes: dict[int, object] = {}  # run id -> its overlay checkbox
        self.job, self.flight_job = TabJob(), TabWait()
        self.job.jobs.warm()  # the lab's first tab starts the studio's process (imports, kernels) now
        self._busy_notice = Throttle(BUSY_NOTICE_S)  # "busy": told once every few seconds, not per click
        self.analysis = None
        self.closed = False  # the tab closed: jobs still running keep nothing (release)
        self._drop_notice = Throttle(60.0)  # "oldest run dropped": told once a minute at most
        self._lock = threading.RLock()
        self._charts: dict[str, object] = {}
        self._off_plot = None  # the markdown under the s-plane naming the poles its scale leaves out
        self._overlay = None
        gui.add_html(STUDIO_CSS)
        gui.add_markdown(INTRO)
        with gui.add_folder("Test and specifications"):
            self._build_test(gui)
        with gui.add_folder("Simulate"):
            self.rig = gui.add_dropdown(
                "rig flown", tuple(RIGS), hint="paper: the ideal rig; bench: rotor lag, dead zone and encoders"
            )
            self.simulate = gui.add_button(
                "simulate",
                hint="Runs the chosen test headless with the Controller tab's design and adds a row to the run list",
            )
            self.status = gui.add_markdown("*Ready.*")
        with gui.add_folder("Run list"):
            self._build_runlist(gui)
        self.overlay_folder = gui.add_folder("Runs overlaid")
        with self.overlay_folder:
            self.signal = gui.add_dropdown("overlaid signal (unit)", tuple(OVERLAY_SIGNALS))
            self.boxes_folder = gui.add_folder("runs shown")
        self.analysis_folder = gui.add_folder("Linear analysis")
        with self.analysis_folder:
            self._build_analysis(gui)
        self.simulate.on_click(guarded(self.client, self.start_run))
        self.signal.on_update(lambda _: self.redraw_overlay())

    # ------------------------------------------------------------------ building
    def _build_test(self, gui) -> None:
        self.test = gui.add_dropdown(
            "test",
            tuple(_TESTS) + (LESSON_TEST,),
            initial_value=test_label("step_m30_0", studio.get_test("step_m30_0")),
            hint="The standard tests, or the lesson loaded in this tab as a test",
        )
        self.test_text = gui.add_markdown("")
        self.specs: list = []
        self.specs_html = gui.add_html("")
        self.metric = gui.add_dropdown("new spec: metric (unit)", tuple(_METRICS))
        self.axis = gui.add_dropdown("new spec: axis", _SPEC_AXES)
        self.limit = gui.add_number("new spec: limit, at most (the metric's unit)", 10.0, min=0.0, max=1e6, step=0.1)
        self.event = gui.add_number("new spec: at event (0 = every event)", 0, min=0, max=1000, step=1)
        self.spec_buttons = gui.add_button_group("specifications", ("add spec", "remove last", "the test's specs"))
        self.spec_export = gui.add_button_group("export the specification sheet", tuple(SHEETS))
        use_specs = guarded(self.client, self.use_test_specs)

        @self.test.on_update
        def _(event) -> None:
            if event.client is not None:  # a new test brings its own specs
                use_specs(event)

        self.spec_buttons.on_click(guarded(self.client, lambda: self._spec_action(self.spec_buttons.value)))
        self.spec_export.on_click(guarded(self.client, lambda: self.download_specs(self.spec_export.value)))
        self.use_test_specs()

    def _build_runlist(self, gui) -> None:
        self.table = gui.add_html(runlist_table([]))
        self.pick = gui.add_dropdown("selected run", (NO_RUN,))
        self.run_buttons = gui.add_button_group("selected run's", ("reload its design", "fly it", "metrics", "remove"))
        self.events_html = gui.add_html("")
        self.flight_html = gui.add_html("")
        self.export = gui.add_button_group("export the run list", ("CSV", "JSON"))
        self.run_buttons.on_click(guarded(self.client, lambda: self._run_action(self.run_buttons.value)))
        self.export.on_click(guarded(self.client, lambda: self.download(self.export.value)))

    def _build_analysis(self, gui) -> None:
        self.analyze_button = gui.add_button(
            "analyze",
            hint="Closed-loop poles, margins and Bode plots of the "
            "Controller tab's design at the test's operating point",
        )
        self.loop = gui.add_dropdown("Bode plot of the loop", ("elevation", "pitch"))
        self.notes_html = gui.add_html("")
        self.poles_html = gui.add_html("")
        self.margins_html = gui.add_html("")
        self.charts_folder = gui.add_folder("s-plane and Bode plots")
        self.analyze_button.on_click(guarded(self.client, self.start_analysis))
        self.loop.on_update(lambda _: self.draw_analysis())

    # ------------------------------------------------------------------ the test and specs
    def chosen_test(self):
        """The test of the dropdown (the loaded lesson's as a test); RefusedChange if none."""
        label = self.test.value
        if label == LESSON_TEST:
            lesson = self.session.inputs.snapshot().lesson
            if lesson is None:
                raise RefusedChange(
                    "no lesson is loaded in this tab: load one under 'choose a lesson', or choose a standard test"
                )
            try:
                return lesson_as_test(lesson)
            except ValueError as exc:
                raise RefusedChange(f"lesson {lesson.name!r} has no studio test: {exc}") from None
        if label not in _TESTS:
            raise RefusedChange(f"test {label!r} is not offered; allowed: {', '.join(_TESTS)}, {LESSON_TEST}")
        return studio.get_test(_TESTS[label])

    def use_test_specs(self) -> None:
        """The chosen test's own specifications (the instructor's, or the lesson's)."""
        test = self.chosen_test()
        with self._lock:
            self.specs = list(test.specs)
        events = "; ".join(f"{e.index}. {e.description}" for e in test.events())
        # The loaded lesson's test carries the lesson's own title and summary.
        self.test_text.content = (
            f"**{safe_markdown(test.title)}** — {safe_markdown(test.summary)}  \n"
            f"{test.duration_s:g} s; events: {safe_markdown(events)}"
        )
        self._show_specs(test)

    def _show_specs(self, test) -> None:
        self.specs_html.content = specs_table(self.specs, test.title)

    def add_spec(self, metric_label, axis, limit, event) -> None:
        """Add the student's spec (checked against the chosen test; RefusedChange naming the value)."""
        if metric_label not in _METRICS:
            raise RefusedChange(f"spec metric {metric_label!r} is not allowed; allowed: {', '.join(_METRICS)}")
        try:
            ev = int(event)
            if ev != event or ev < 0:
                raise ValueError
        except (TypeError, ValueError):
            raise RefusedChange(
                f"spec event {event!r} is not allowed; allowed: 0 (every event) or an event number 1, 2, …"
            ) from None
        metric = _METRICS[metric_label]
        try:
            spec = studio.Spec(metric, axis, float(limit), ev or None)
        except (TypeError, ValueError) as exc:
            raise RefusedChange(f"spec not added: {exc}") from None
        test = self.chosen_test()
        try:
            check_specs([spec], test)
        except ValueError as exc:
            raise RefusedChange(f"spec not added: {exc}") from None
        with self._lock:
            self.specs.append(spec)
        self._show_specs(test)

    def _spec_action(self, action: str) -> None:
        if action == "add spec":
            self.add_spec(self.metric.value, self.axis.value, self.limit.value, self.event.value)
        elif action == "remove last":
            with self._lock:
                if self.specs:
                    self.specs.pop()
            self._show_specs(self.chosen_test())
        elif action == "the test's specs":
            self.use_test_specs()
        else:
            raise RefusedChange(f"{action!r} is not a specification action")

    def _plant(self) -> str:
        if self.rig.value not in RIGS:
            raise RefusedChange(f"rig {self.rig.value!r} is not allowed; allowed: {', '.join(RIGS)}")
        return RIGS[self.rig.value]

    def _design(self):
        """The Controller tab's design now (RefusedChange for manual thrust)."""
        cfg = self.session.inputs.snapshot().config
        if is_manual(cfg):
            raise RefusedChange("the Controller tab has manual thrust: choose a controller kind to test it")
        return cfg

    # ------------------------------------------------------------------ instant runs
    def start_run(self):
        """ "simulate": the chosen test with the tab's design, as a job; returns its future
        (None for a click refused while the tab's job waits or runs)."""
        if not self.job.admits():  # the cheap check first: a refused click prepares nothing
            return self._busy()
        test, design, plant = self.chosen_test(), self._design(), self._plant()
        with self._lock:
            specs = tuple(self.specs)
        try:
            check_specs(specs, test)
        except ValueError as exc:
            raise RefusedChange(f"not simulated: {exc}") from None
        ahead = self.job.ahead()
        # Before the job starts: its own line ("Run k: ...") must be the last word.
        self.status.content = f"*Simulating {safe_markdown(test.title)} …*" + (
            f" *(after {ahead} job(s) of other tabs)*" if ahead else ""
        )
        try:
            return self.job.start("a run", self._run, test, design, specs, plant)
        except BusyError as exc:
            return self._busy(str(exc))

    def _busy(self, text: str | None = None):
        """A click while this tab's job waits or runs: refused; the tab is told once every
        ``BUSY_NOTICE_S`` (its status line shows the job meanwhile), so a flood of clicks
        costs no work and no notices."""
        if self._busy_notice.ready() is not None:
            raise RefusedChange(
                text
                or f"the studio is still busy with {self.job.what} of this tab; allowed: one "
                "job per tab at a time -- wait for it to finish"
            )
        return None

    def _run(self, compute, test, design, specs, plant):
        """On the studio's scheduler: the run in the studio's process, then its row here."""
        own = isinstance(design, OwnConfig)
        try:
            flown = self.own.current() if own else design  # the operator's file, loaded again if it changed
            run = compute(
                "run",
                test,
                self.own.text if own else design,
                plant,
                specs,
                RUN_TIMEOUT_S,
                self.own.label if own else None,
            )
        except (ValueError, TimeoutError) as exc:  # a diverged run, a timeout, a controller file's mistake
            self.status.content = f"*Not simulated:* {safe_markdown(exc)}"
            notify(self.client, "Not simulated", exc)
            return None
        except StudioProcessError as exc:
            self.status.content = f"*Not simulated:* {self._process_failed(exc)}"
            return None
        if own:
            run.design = flown  # the class as the lab loaded it (the studio's process loads its own)
        with self._lock:
            if self.closed:  # the tab closed while it ran: nobody to show it to
                return None
            k = self.runs.add(run)
            self.designs[k] = design
            dropped = self._drop_oldest()
        verdict = "PASS" if run.passed else "FAIL"
        self.status.content = (
            f"Run {k}: **{verdict}** ({sum(r.passed for r in run.results)}/{len(run.results)} "
            f"specs), {test.duration_s:g} s simulated in {run.elapsed_s:.2f} s"
            + (
                f"; {self._dropped_words(dropped)} dropped from the list (it keeps the newest {MAX_RUNS})"
                if dropped
                else ""
            )
        )
        for _, box in dropped:
            if box is not None:
                box.remove()
        if dropped and self._drop_notice.ready() is not None:
            notify(
                self.client,
                DROPPED_TITLE,
                f"The run list keeps the newest {MAX_RUNS} runs: "
                f"{self._dropped_words(dropped)} went to make room. Export the list (CSV or JSON) to keep "
                "the rows of every run you want.",
                color="yellow",
                seconds=10.0,
            )
        self._add_box(k, run)
        self.refresh()
        return k

    def _process_failed(self, exc: StudioProcessError, title: str = "Not simulated") -> str:
        """The studio's process failed (it stopped, or a bug): the whole story to the lab's
        log (a traceback from the process included), a sentence to the tab; returns it."""
        self.session.log.error("the studio's process failed: %s", exc)
        words = "the studio's process failed (the lab's log says why); press the button again"
        notify(self.client, title, words)
        return words

    def _drop_oldest(self) -> list:
        """Drop the oldest runs beyond :data:`MAX_RUNS` (caller holds the lock); returns
        [(run id, its overlay checkbox or None)] of those dropped."""
        dropped = []
        while len(self.runs) > MAX_RUNS:
            k = self.runs.ids()[0]
            self.runs.remove(k)
            self.designs.pop(k, None)
            self.flown.pop(k, None)
            dropped.append((k, self.boxes.pop(k, None)))
        return dropped

    @staticmethod
    def _dropped_words(dropped: list) -> str:
        ids = [k for k, _ in dropped]
        return f"run {ids[0]}" if len(ids) == 1 else "runs " + ", ".join(str(k) for k in ids)

    def _add_box(self, k: int, run) -> None:
        with self._lock:
            shown = sum(bool(b.value) for b in self.boxes.values())
        with self.boxes_folder:
            box = self.gui.add_checkbox(
                f"overlay run {k}: {run.label}", shown < MAX_OVERLAID, hint=f"{run.test.title}, {run.plant} rig"
            )
        box.on_update(lambda _: self.redraw_overlay())
        with self._lock:
            self.boxes[k] = box

    def refresh(self) -> None:
        """The run list table, the run picker and the overlay, from the run list."""
        with self._lock:
            entries = [(k, name, run, self.designs.get(k), self.flown.get(k, "")) for k, (name, run) in self.runs]
            options = tuple(f"run {k}: {run.label}" for k, (_, run) in self.runs) or (NO_RUN,)
        self.table.content = runlist_table(entries)
        keep = self.pick.value if self.pick.value in options else options[-1]
        self.pick.options = options
        self.pick.value = keep
        self.redraw_overlay()

    def selected(self) -> int:
        """The id of the picked run; RefusedChange if there is none."""
        value = self.pick.value
        with self._lock:
            for k, (_, run) in self.runs:
                if value == f"run {k}: {run.label}":
                    return k
        raise RefusedChange(f"no run {value!r} in the run list: simulate one first")

    def _entry(self, k: int):
        """(run ``k``, its design); RefusedChange once it left the list (a newer run pushed it out)."""
        with self._lock:
            if k not in self.designs:
                raise RefusedChange(
                    f"run {k} is no longer in the run list (it keeps the newest {MAX_RUNS} runs); choose another run"
                )
            return self.runs[k], self.designs[k]

    def _run_action(self, action: str) -> None:
        k = self.selected()
        if action == "reload its design":
            self.reload_design(k)
        elif action == "fly it":
            self.fly(k)
        elif action == "metrics":
            self.events_html.content = events_table(k, self._entry(k)[0])
        elif action == "remove":
            self._entry(k)
            with self._lock:
                if k not in self.designs:
                    return  # dropped meanwhile: gone either way
                self.runs.remove(k)
                self.designs.pop(k, None)
                box = self.boxes.pop(k, None)
            if box is not None:
                box.remove()
            self.events_html.content = ""
            self.refresh()
        else:
            raise RefusedChange(f"{action!r} is not an action on a run")

    def reload_design(self, k: int) -> None:
        """Put run ``k``'s design back into the Controller tab (its lock permitting)."""
        run, design = self._entry(k)
        if isinstance(design, OwnConfig):
            design = self.own.config()
        self.session.inputs.set_controller(design)
        handles = getattr(self.view, "handles", None) or {}
        if "controller" in handles:  # gain fields per kind; the lesson panel's follower sets the rest
            handles["controller"].rebuild_gains()
        self.status.content = f"Run {k}'s design ({run.label}) is in the Controller tab."

    # ------------------------------------------------------------------ fly it
    def fly(self, k: int):
        """Fly run ``k``'s test live in this tab and check the flight against the run (a job)."""
        run, kept = self._entry(k)
        design = self.own.config() if isinstance(kept, OwnConfig) else kept
        try:
            lesson = flight_lesson(run.test, design, title=f"Studio flight of run {k}: {run.test.title}")
        except ValueError as exc:
            raise RefusedChange(str(exc)) from None
        if self.flight_job.busy:
            raise RefusedChange("a flight is still being flown in this tab; wait for its check")
        panel = getattr(self.view, "lesson", None)
        if panel is not None:
            if not panel.install(lesson):
                return None
        else:  # a tab without a lesson panel (tests): the session alone
            self.session.inputs.apply_lesson(lesson)
        self.flight_html.content = (
            f'<p class="lab-studio-note">Flying run {k} live ({run.test.duration_s:g} s of '
            "simulated time): the check follows when it ends.</p>"
        )
        # run and design travel with the job: newer runs may push run k out of the list meanwhile
        return self.flight_job.start("a flight", self._check_flight, k, lesson, run, kept)

    def _check_flight(self, k: int, lesson, run, design):
        try:
            rows = watch_flight(self.session, lesson, flight_timeout(lesson.duration_s))
        except (FlightAbandoned, TimeoutError) as exc:
            if self.closed:
                return None
            self.flight_html.content = f'<p class="lab-studio-note">Flight of run {k} not checked: {exc}</p>'
            notify(self.client, "Flight not checked", exc, color="yellow")
            return None
        check = check_flight(k, run, rows, design)
        with self._lock:
            if self.closed:
                return None
            if k in self.designs:  # still in the list
                self.flown[k] = (
                    f"identical ({check.samples} samples)"
                    if check.identical
                    else f"NOT identical (largest difference {check.max_difference:.3g})"
                )
        self.flight_html.content = flight_table(check)
        self.refresh()
        notify(
            self.client,
            f"Flight of run {k}",
            "identical to the instant run, sample for sample"
            if check.identical
            else "differs from the instant run (a control changed during the flight?)",
            color="green" if check.identical else "yellow",
        )
        return check

    # ------------------------------------------------------------------ overlay
    def overlaid(self) -> list:
        with self._lock:
            return [(k, run) for k, (_, run) in self.runs if k in self.boxes and self.boxes[k].value]

    def redraw_overlay(self) -> None:
        """The chart of the checked runs (made anew: viser's uPlot keeps its first series)."""
        runs = self.overlaid()
        with self._lock:
            if self._overlay is not None:
                self._overlay.remove()
                self._overlay = None
            if not runs or self.signal.value not in OVERLAY_SIGNALS:
                return
            data, series = overlay(runs, self.signal.value)
            with self.overlay_folder:
                self._overlay = self.gui.add_uplot(
                    data,
                    series,
                    title=f"{self.signal.value} of the checked runs",
                    scales={"x": up.Scale(time=False, auto=True)},
                    aspect=1.6,
                )

    # ------------------------------------------------------------------ export
    def download(self, what: str) -> None:
        """The run list as CSV or JSON, sent to this tab as a download."""
        with self._lock:
            if not len(self.runs):
                raise RefusedChange("the run list is empty: simulate a run first")
            if what == "CSV":
                name, text = "uotcs_runs.csv", self.runs.to_csv()
            elif what == "JSON":
                name, text = "uotcs_runs.json", self.runs.to_json()
            else:
                raise RefusedChange(f"export {what!r} is not offered; allowed: CSV, JSON")
        self._send(name, text)

    def download_specs(self, what: str) -> None:
        """The specifications set now as a sheet (``studio.spec_sheet_csv`` / ``_markdown``)."""
        if what not in SHEETS:
            raise RefusedChange(f"sheet {what!r} is not offered; allowed: {', '.join(SHEETS)}")
        with self._lock:
            specs = list(self.specs)
        if not specs:
            raise RefusedChange("no specifications are set: add a spec or take the test's")
        name, write = SHEETS[what]
        self._send(name, write(specs))

    def _send(self, name: str, text: str) -> None:
        """``text`` to this tab as a file it saves at once (as the lab's other downloads)."""
        if self.client is not None:
            self.client.send_file_download(name, text.encode("utf-8"), save_immediately=True)

    # ------------------------------------------------------------------ linear analysis
    def start_analysis(self):
        """ "analyze": the linear analysis of the tab's design, as a job; returns its future
        (None for a click refused while the tab's job waits or runs)."""
        if not self.job.admits():  # the cheap check first, as for "simulate"
            return self._busy()
        test, design, plant = self.chosen_test(), self.session.inputs.snapshot().config, self._plant()
        if isinstance(design, OwnConfig) or design is None:
            raise RefusedChange(
                "linear analysis needs a built-in controller kind (flc, flc-linear, pid, pd, pid2dof, "
                "lqr); your own class or manual thrust has no linear model here"
            )
        try:
            return self.job.start("an analysis", self._analyze, test, design, plant)
        except BusyError as exc:
            return self._busy(str(exc))

    def _analyze(self, compute, test, design, plant):
        try:
            a = compute("analyze", test, design, plant, 300)
        except (ValueError, TimeoutError) as exc:
            notify(self.client, "Not analysed", exc)
            return None
        except StudioProcessError as exc:
            self._process_failed(exc, "Not analysed")
            return None
        if self.closed:
            return None
        self.analysis = a
        self.notes_html.content = notes_list(a)
        self.poles_html.content = poles_table(a)
        self.margins_html.content = margins_table(a)
        self.draw_analysis()
        return a

    def draw_analysis(self) -> None:
        a = self.analysis
        if a is None:
            return
        loop = self.loop.value if self.loop.value in a.bode else "elevation"
        (mag, mag_s), (ph, ph_s) = bode(a, loop)
        poles, poles_s, poles_scales = s_plane(a)  # framed on the dominant poles (issue 24)
        fast = off_plot(a)
        log = {"x": up.Scale(time=False, distr=3, log=10)}
        with self._lock:
            for h in self._charts.values():
                h.remove()
            if self._off_plot is not None:
                self._off_plot.remove()
            with self.charts_folder:
                s_chart = self.gui.add_uplot(
                    poles, poles_s, title="closed-loop poles, s-plane (Re, Im)", scales=poles_scales, aspect=1.6
                )
                self._off_plot = self.gui.add_markdown(f"*{fast}*") if fast else None
                self._charts = {
                    "s": s_chart,
                    "mag": self.gui.add_uplot(
                        mag, mag_s, title=f"Bode magnitude, {loop} loop (dB)", scales=log, aspect=1.6
                    ),
                    "phase": self.gui.add_uplot(
                        ph, ph_s, title=f"Bode phase, {loop} loop (deg)", scales=log, aspect=1.6
                    ),
                }

    # ------------------------------------------------------------------ the tab closed
    def release(self) -> None:
        """The tab closed (``Session.close``): let the runs, their designs and flights, the
        overlay and the analysis go now, not when the garbage collector next finds the
        tab's widgets (a job still running for it keeps nothing: it sees ``closed``)."""
        self.job.cancel_waiting()  # its job still waiting will not run
        with self._lock:
            self.closed = True
            self.runs = studio.RunList()
            self.designs.clear()
            self.flown.clear()
            self.boxes.clear()
            self.analysis = None
            self._charts = {}
            self._overlay = self._off_plot = None
