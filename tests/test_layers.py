"""The core's layers: imports only go down, and no module imports itself round a circle.

    signals  <  model  <  stepper  <  control, simulation, metrics  <  experiments  <  envs  <  cli

(``simulation`` and ``control`` are siblings: the simulation takes any object with the
controller interface; ``__init__`` may import ``model`` only.) The app is checked by
tests/test_app_structure.py; the core never imports the app or viser.
"""

from __future__ import annotations

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "uotcs_core"
RANK = {
    "signals": 0,
    "registry": 0,
    "controls": 0.5,
    "model": 1,
    "stepper": 1.5,
    "control": 2,
    "simulation": 2,
    "metrics": 2,
    "experiments": 3,
    "envs": 4,
    "cli": 5,
    "cli_checks": 5,
    "__init__": 1,
    # SPEC §6's import paths: plain modules that hand over the layered module (the same rank)
    "dynamics": 1,
    "equilibrium": 1,
    "kinematics": 1,
    "fuzzy": 2,
}
ALLOWED_SAME_RANK = {("control", "simulation"): False, ("simulation", "control"): False}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _module_of(path: Path) -> str:
    rel = path.relative_to(CORE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Project modules ``path`` imports (relative imports resolved)."""
    here = _module_of(path)
    package = here if path.name == "__init__.py" else here.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [f"{target}.{a.name}" for a in node.names]
            out |= {n for n in names if _is_module(n)} or {target}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return {m for m in out if m.startswith("uotcs_core")}


def _is_module(name: str) -> bool:
    rel = Path(*name.split("."))
    return (CORE.parent / rel).with_suffix(".py").is_file() or (CORE.parent / rel / "__init__.py").is_file()


def _graph() -> dict[str, set[str]]:
    return {_module_of(p): _imports(p) - {_module_of(p)} for p in CORE.rglob("*.py") if "__pycache__" not in p.parts}


def test_imports_only_go_down_the_layers():
    upward = []
    for module, targets in _graph().items():
        for target in targets:
            a, b = _layer(module), _layer(target)
            if a == b or b == "__init__" and target == "uotcs_core":
                continue
            if RANK[b] > RANK[a] or (RANK[b] == RANK[a] and (a, b) in ALLOWED_SAME_RANK):
                upward.append(f"{module} -> {target}")
    assert not upward, f"imports that go up (or sideways between siblings): {upward}"


def test_no_import_circles_in_the_core():
    graph = _graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if nxt not in graph:
                continue
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, f"import circles: {cycles}"


def test_the_core_never_imports_the_app_or_gui_code():
    for path in CORE.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom) and not node.level
                else []
            )
            for name in names:
                assert not name.split(".")[0] in ("viser", "uotcs_lab", "app"), f"{path}: imports {name}"


def test_the_spec_import_paths_are_the_layered_modules_themselves_without_an_import_hook():
    """SPEC §6 names uotcs_core.dynamics, .equilibrium, .kinematics and .fuzzy; they are plain
    modules (no MetaPathFinder in sys.meta_path) that give the layered module object itself."""
    import importlib
    import subprocess
    import sys

    pairs = {
        "uotcs_core.dynamics": "uotcs_core.model.dynamics",
        "uotcs_core.equilibrium": "uotcs_core.model.equilibrium",
        "uotcs_core.kinematics": "uotcs_core.model.kinematics",
        "uotcs_core.fuzzy": "uotcs_core.control.fuzzy",
    }
    for spec_path, layered in pairs.items():
        assert importlib.import_module(spec_path) is importlib.import_module(layered), spec_path
    from uotcs_core.dynamics import accelerations, energy  # noqa: F401  (SPEC §6's names)
    from uotcs_core.fuzzy import MACVICAR_WHELAN, PAPER_TABLE, RuleBase  # noqa: F401

    # in a fresh interpreter, imported first by the SPEC path, and no finder of ours installed
    code = (
        "import sys, uotcs_core.fuzzy as f, uotcs_core.control.fuzzy as g; "
        "print(f is g, any(type(x).__module__.startswith('uotcs') for x in sys.meta_path))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "False"], out


def test_only_the_stepper_calls_the_kernels():
    """One closed-loop stepper (``uotcs_core.stepper``): outside the model layer no module
    of the core or the app imports the compiled kernels, so every loop steps through it."""
    root = CORE.parent
    callers = []
    for path in list(CORE.rglob("*.py")) + list((root / "app").rglob("*.py")):
        if "__pycache__" in path.parts or path.parent.name == "model" and path.parent.parent == CORE:
            continue
        if path == CORE / "stepper.py":
            continue
        text = path.read_text(encoding="utf-8")
        if "_kernels" in text and any(
            isinstance(n, (ast.Import, ast.ImportFrom)) and "_kernels" in ast.unparse(n)
            for n in ast.walk(ast.parse(text))
        ):
            callers.append(str(path.relative_to(root)))
    assert not callers, f"kernels called outside the stepper: {callers}"
