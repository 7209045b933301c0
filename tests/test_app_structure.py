"""The app's shape: no import circle among its modules, one scheduler (the loop), names
imported from the module that defines them, logging rather than printed tracebacks."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import uotcs_lab
from uotcs_lab.panels.view import SessionView
from uotcs_lab.live.session import View

APP = Path(uotcs_lab.__file__).resolve().parent
SOURCES = sorted(p for p in APP.rglob("*.py") if "__pycache__" not in p.parts)
#: app/'s rooms (issue 25): what lives in each is its package's docstring (docs/design.md, "The house")
ROOMS = ("server", "live", "scene", "panels", "studio", "classroom")


def _module(path: Path) -> str:
    parts = path.relative_to(APP).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The app modules ``path`` imports (relative or as ``uotcs_lab.…``), anywhere in it:
    a function-level import closes a circle as surely as one at the top."""
    here = _module(path).split(".") if _module(path) else []
    package = here if path.name == "__init__.py" else here[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
            elif node.module and node.module.split(".")[0] == "uotcs_lab":
                base, node.module = [], node.module.split(".", 1)[1] if "." in node.module else ""
            else:
                continue
            target = ".".join(base + (node.module.split(".") if node.module else []))
            for alias in node.names:  # ``from . import viser_compat`` names a module
                sub = f"{target}.{alias.name}" if target else alias.name
                out.add(sub if _exists(sub) else target)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("uotcs_lab."):
                    out.add(alias.name.split(".", 1)[1])
    return {m for m in out if m and _exists(m)}


def _exists(module: str) -> bool:
    p = APP.joinpath(*module.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def _graph() -> dict[str, set[str]]:
    return {_module(p) or "__init__": _imports(p) for p in SOURCES}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle as a path, or None (depth-first search with colours)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n) :] + [n]
            if state.get(n) is None and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if state.get(m) is None and (found := visit(m)):
            return found
    return None


def test_no_import_circle_in_app():
    graph = _graph()
    assert {"live.loop", "live.session", "live.inputs", "live.run_state", "panels.view"} <= set(graph)
    assert "live.session" in graph["live.loop"] and "live.inputs" in graph["live.session"]  # the scan sees imports
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_cycle_finder_would_see_one():
    assert _cycle({"loop": {"session"}, "session": {"inputs"}, "inputs": {"loop"}}) == [
        "inputs",
        "loop",
        "session",
        "inputs",
    ]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_session_and_limits_reexport_nothing():
    # Importers take a name from the module that defines it (the core's, or app's own).
    for name in ("live/session", "live/limits"):
        tree = ast.parse((APP / f"{name}.py").read_text(encoding="utf-8"))
        defined = {n.name for n in tree.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
        defined |= {
            t.id
            for n in tree.body
            if isinstance(n, (ast.Assign, ast.AnnAssign))
            for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
            if isinstance(t, ast.Name)
        }
        exported = next(n.value for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "__all__")
        names = {e.value for e in exported.elts}
        assert names <= defined, f"app/{name}.py re-exports {sorted(names - defined)}"


def test_no_copies_of_the_cores_constants():
    text = "\n".join(p.read_text(encoding="utf-8") for p in SOURCES)
    assert not re.search(r"^\s*(AXES|STOPS|DT|LW_RANGE|LIMITS)\s*=", text, re.M)
    assert "Stops()" not in text and "1e12" not in text
    assert not re.search(r"class Range\b", text)


def test_one_scheduler_the_loop():
    # The loop is the only thread that runs periodically; others are one-shot workers.
    starts = {p.relative_to(APP).as_posix(): p.read_text(encoding="utf-8").count("threading.Thread(") for p in SOURCES}
    assert {k: v for k, v in starts.items() if v} == {
        "live/loop.py": 1,  # the loop
        # the one-off warm-up; with --workers, a worker's class beat (its hub calls are IPC, kept
        # off the loop thread) and the parent's one-off wait for its workers' "ready"
        "main.py": 3,
        "server/startup.py": 1,  # one name look-up with a timeout (long work: isolation's pool)
        "server/origins.py": 1,  # the same: the machine's own names for the Host check, looked up once with a timeout
        "server/memory.py": 1,  # the reaper of closed tabs: asleep until a tab closes (no period of its own)
        "studio/jobs.py": 1,  # the studio's scheduler: asleep until a tab's job comes (no period of its own)
        "studio/process.py": 1,  # in the studio's own process: the reader of its jobs (exits with the lab)
        # the parent's acceptor, its reader per worker and its health beat (a process with no
        # loop: it steps nothing, it checks that each worker answers); the hub's server
        "server/workers.py": 3,
        "server/class_hub.py": 1,
        # a course's lab on JupyterHub: its one exchange a second with the class service
        # (network calls, kept off the loop and the class beat)
        "classroom/course_link.py": 1,
    }
    assert "REFRESHER" not in "\n".join(p.read_text(encoding="utf-8") for p in SOURCES)


def test_the_tab_view_is_the_loops_view_interface():
    assert isinstance(SessionView.__new__(SessionView), View)
    for name in ("push_scene", "push_plots", "push_lesson", "push_inside"):
        assert callable(getattr(SessionView, name))


def test_no_printed_tracebacks_in_app():
    offenders = [
        p.name
        for p in SOURCES
        if "print_exc" in p.read_text(encoding="utf-8") or "import traceback" in p.read_text(encoding="utf-8")
    ]
    assert offenders == []


def test_one_notification_helper():
    calls = {p.relative_to(APP).as_posix() for p in SOURCES if ".add_notification(" in p.read_text(encoding="utf-8")}
    assert calls == {"notify.py"}


def test_app_lives_in_rooms_with_at_most_ten_modules_at_its_top():
    """app/ is rooms whose names say what lives there, not one flat room (issue 25)."""
    top = sorted(p.name for p in APP.glob("*.py"))
    assert len(top) <= 10, top
    for room in ROOMS:
        init = APP / room / "__init__.py"
        assert init.is_file() and ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))), room
    assert {p.parent.name for p in SOURCES if p.parent != APP} == set(ROOMS)
