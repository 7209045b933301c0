"""Issue 24, item 4 "Names", part 3: every label a student or instructor reads is words
with units, never an identifier -- the metrics (``lesson_schema.METRIC_LABELS``), the
controls (``limits.CONTROL_LABELS``, checked against a real tab's widget labels), and the
lesson tasks, whose quoted control names must be labels of a real tab, with the tab and
folder they sit in."""

from __future__ import annotations

import re
import time
import tomllib
from pathlib import Path

import pytest

from uotcs_core.control import AXIS_KINDS
from uotcs_core.experiments.lessons.schema import CONTROL_NAMES, METRIC_LABELS, METRICS, Outcome
from uotcs_core.experiments.lessons import LESSON_DIR, load_lesson
from uotcs_core.experiments.studio.specs import SPEC_METRICS, Spec
from uotcs_core.controls import CONTROL_LABELS
from uotcs_lab.panels.lesson_controls import widgets_of
from uotcs_lab import viser_compat
from _labtools import wait_until

LESSONS = sorted(Path(LESSON_DIR).glob("*.toml"))
TOKEN = "labels-test-token-0123456789"


@pytest.fixture(scope="module")
def lab_options():
    return {"max_sessions": 2, "instructor_token": TOKEN}


def test_every_metric_has_words_and_no_outcome_or_spec_shows_an_identifier():
    assert set(METRICS) | set(SPEC_METRICS) <= set(METRIC_LABELS)
    identifiers = re.compile(r"\w+_\w+|<=|>=")
    for path in LESSONS:
        for o in load_lesson(path).outcomes:
            assert not identifiers.search(o.describe()), (path.name, o.describe())
    assert Outcome("elevation", "overshoot_pct", "<=", 5.0).describe() == "elevation overshoot ≤ 5 % (step 1)"
    assert (
        Outcome("elevation", "settling_time_s", "<=", 10.0, of="compare").describe()
        == "ghost's elevation settling time ≤ 10 s (step 1)"
    )
    assert (
        Outcome("pitch", "steady_state_error", "between", (-0.5, 0.5)).describe()
        == "pitch steady-state error between -0.5° and 0.5° (step 1)"
    )
    assert (
        Outcome("motors", "saturated_pct", ">=", 5.0, after_step=0).describe()
        == "time at a thrust limit ≥ 5 % (from the start)"
    )
    for metric in SPEC_METRICS:
        axis = {"peak_thrust_N": "motors", "time_on_stop_s": "any"}.get(metric, "elevation")
        assert not identifiers.search(Spec(metric, axis, 1.0).words())
    from uotcs_lab.panels.studio import _METRICS

    assert not any(identifiers.search(label) for label in _METRICS) and "settling time (s)" in _METRICS


# --------------------------------------------------------------------------- a real tab's labels
def gui_tree(tab) -> dict:
    """Every widget a tab was ever sent (``uuid -> {type, label, options, path}``), with
    its props as updated since; ``path``: the labels of its tab and folders, outermost first."""
    nodes, tabs = {}, {}
    for m in list(tab.messages):
        kind = m.get("type", "")
        if kind.startswith("Gui") and "props" in m and "uuid" in m:
            nodes[m["uuid"]] = {"type": kind, "parent": m.get("container_uuid"), "props": dict(m["props"])}
        elif kind == "GuiUpdateMessage" and m.get("uuid") in nodes:
            nodes[m["uuid"]]["props"].update(m.get("updates", {}))
    for n in nodes.values():
        for label, cid in viser_compat.wire_tabs(n["props"]):
            tabs[cid] = label
    out = {}
    for uuid, n in nodes.items():
        path, parent = [], n["parent"]
        while parent is not None and parent != "root":
            if parent in tabs:
                path.insert(0, f"{tabs[parent]} tab")
                parent = next(
                    (
                        nodes[u]["parent"]
                        for u, x in nodes.items()
                        if parent in (c for _, c in viser_compat.wire_tabs(x["props"]))
                    ),
                    None,
                )
            elif parent in nodes:
                path.insert(0, nodes[parent]["props"].get("label") or "")
                parent = nodes[parent]["parent"]
            else:
                break
        out[uuid] = {
            "type": n["type"],
            "label": n["props"].get("label"),
            "path": path,
            "options": tuple(n["props"].get("options") or ()),
        }
    return out


@pytest.fixture(scope="module")
def real_tab_labels(lab):
    """A real tab of the lab, driven through every controller kind (each has its own gain
    fields): every label and option it was ever sent, with where it sits."""
    # tests/conftest.py by its path: "conftest" may name tests/browser/conftest.py when the
    # browser tests are collected in the same process (the full suite)
    import importlib.util

    spec = importlib.util.spec_from_file_location("uotcs_tests_conftest", Path(__file__).with_name("conftest.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    RawTab = module.RawTab

    before = set(lab.sessions)
    t = RawTab(lab.port)
    try:

        def mine():  # this tab's session (the shared lab may hold other tests' tabs), once its view is built
            return next(
                (
                    s
                    for cid, s in list(lab.sessions.items())
                    if cid not in before and s is not None and s.view is not None
                ),
                None,
            )

        assert wait_until(lambda: mine() is not None, 90)
        session = mine()
        dd = t.widget_uuid("elevation controller")
        for kind in AXIS_KINDS:
            label = session.view.handles["controller"].kinds["elevation"].options[AXIS_KINDS.index(kind)]
            t.set_widget(dd, label)
            time.sleep(0.3)
        t.set_widget(t.widget_uuid("elevation controller"), "FLC (fuzzy)")
        t.set_widget(t.widget_uuid("travel controller"), "PID cascade")
        time.sleep(0.5)
        tree = gui_tree(t)
        handles = {
            name: [viser_compat.widget_uuid(h) for h in widgets_of(session.view.handles, name)]
            for name in CONTROL_NAMES
        }
    finally:
        t.close()
    assert wait_until(lambda: not lab.sessions, 10)
    return tree, handles


_STOP = {"and", "the", "of", "its", "a"}


def _words(text: str) -> set[str]:
    return {w.lower() for w in re.findall(r"[\w–]+", text)}


def _found(word: str, pool: set[str]) -> bool:
    return any(
        w in pool
        for w in (word, word[:-1] if word.endswith("s") else None, word[:-2] if word.endswith("es") else None)
        if w
    )


def test_every_control_is_named_by_the_words_of_its_widgets(real_tab_labels):
    tree, handles = real_tab_labels
    for name in CONTROL_NAMES:
        pool = set()
        for uuid in handles[name]:
            node = tree[uuid]
            pool |= _words(node["label"] or "") | _words(" ".join(node["path"])) | _words(" ".join(node["options"]))
        missing = [w for w in _words(CONTROL_LABELS[name]) - _STOP if not _found(w, pool)]
        assert not missing, f"{name}: {CONTROL_LABELS[name]!r} says {missing}, which none of its widgets does ({pool})"


_QUOTED = re.compile(r"(?<![\w’])'([^']+?)'(?![\w])|“([^”]+)”")


def _quoted(task: str) -> list[str]:
    task = re.sub(r"`[^`]*`", "", task)  # commands and code are not GUI names
    return [a or b for a, b in _QUOTED.findall(task)]


@pytest.mark.parametrize("path", LESSONS, ids=[p.stem for p in LESSONS])
def test_lesson_tasks_name_controls_as_the_gui_labels_them_and_where(path, real_tab_labels):
    tree, _ = real_tab_labels
    labels: dict[str, list[list[str]]] = {}
    options = set()
    for node in tree.values():
        if node["label"]:
            labels.setdefault(node["label"], []).append(node["path"])
        options |= set(node["options"])
    for t in tomllib.loads(path.read_text(encoding="utf-8")).get("tasks", []):
        for q in _quoted(t):
            assert q in labels or q in options, f"{path.name}: {q!r} is no label or choice of the lab's GUI: {t!r}"
            if q not in labels:
                continue
            # It says where: the tab, and every folder on the way (e.g. the collapsed "options").
            assert any(all(part in t for part in p) for p in labels[q]), (
                f"{path.name}: {q!r} sits in {' > '.join(labels[q][0])}; the task does not say so: {t!r}"
            )
        # A control named without quotes, in words that are no label: the trial's "gain (share per motor)".
        assert "share per motor" not in t and "ke2" not in t, t
