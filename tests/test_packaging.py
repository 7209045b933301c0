"""The wheel holds everything the installed lab needs, under the project's own names.

The repository keeps app/, lessons/ and assets/ as top-level folders; pyproject.toml maps
them to ``uotcs_lab``, ``uotcs_core.lesson_files`` and ``uotcs_lab.assets``. A new
subpackage or data file that the mapping forgets would work in a checkout and break in a
``pip install``: this test builds the wheel and compares. (.ci/clean_room.py then
installs that wheel in a fresh venv and runs it from another folder.)
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# repository folder -> installed package path, and which files ship from it
MAPPING = {
    "uotcs_core": ("uotcs_core", ("*.py",)),
    "app": ("uotcs_lab", ("*.py",)),
    "lessons": ("uotcs_core/lesson_files", ("*.toml", "*.py")),
    "assets": ("uotcs_lab/assets", ("*.css", "*.html", "*.svg", "*.png", "*.ico", "*.md", "*.py")),
}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--outdir", str(out), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (path,) = out.glob("uotcs_lab-*.whl")
    with zipfile.ZipFile(path) as zf:
        yield {name: zf.read(name) for name in zf.namelist()}


def test_every_source_and_data_file_is_in_the_wheel(wheel):
    missing = []
    for folder, (package, patterns) in MAPPING.items():
        for pattern in patterns:
            for f in (ROOT / folder).rglob(pattern):
                if "__pycache__" in f.parts:
                    continue
                name = f"{package}/{f.relative_to(ROOT / folder).as_posix()}"
                if wheel.get(name) != f.read_bytes():
                    missing.append(name)
    assert not missing, f"not in the wheel (or different): {missing}"


def test_only_the_projects_own_top_level_names_are_installed(wheel):
    tops = {name.split("/")[0] for name in wheel if not name.endswith(".dist-info") and "/" in name}
    tops = {t for t in tops if not t.endswith(".dist-info")}
    assert tops == {"uotcs_core", "uotcs_lab"}, tops


def test_the_commands_point_at_the_installed_names(wheel):
    (entry,) = [v for k, v in wheel.items() if k.endswith("entry_points.txt")]
    text = entry.decode()
    assert "uotcs = uotcs_core.cli:main" in text
    assert "uotcs-lab = uotcs_lab.main:main" in text


def test_every_imported_third_party_package_is_declared(wheel):
    """Modules the installed code imports must be dependencies (test-only ones are extras)."""
    import ast
    import tomllib

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    declared = {d.split(">")[0].split("=")[0].split("<")[0].split("[")[0].strip().lower() for d in deps}
    stdlib = set(sys.stdlib_module_names)
    imported = set()
    for name, data in wheel.items():
        if not name.endswith(".py"):
            continue
        for node in ast.walk(ast.parse(data)):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    # sympy is imported only by the offline derivation (the `derive` extra), gymnasium only by
    # uotcs_core.envs (the `gym` extra), jupyterhub and tornado only by the class service (the
    # `jupyterhub` extra); each says so when missing
    extras = {"sympy", "gymnasium", "jupyterhub", "tornado"}
    third_party = imported - stdlib - {"uotcs_core", "uotcs_lab"} - extras
    hub_users = sorted(
        n
        for n, data in wheel.items()
        if n.endswith(".py")
        and (
            b"import jupyterhub" in data
            or b"from jupyterhub" in data
            or b"from tornado" in data
            or b"import tornado" in data
        )
    )
    assert hub_users == ["uotcs_lab/classroom/course_service.py"], hub_users
    assert third_party <= declared, f"imported but not declared: {sorted(third_party - declared)}"


def test_the_lessons_are_found_through_the_package():
    from uotcs_core.experiments.lessons import LESSON_DIR, list_lessons, shipped_lessons_dir

    assert LESSON_DIR == shipped_lessons_dir() == ROOT / "lessons"  # an editable install maps the folder
    assert "fig11" in list_lessons()


def test_ci_runs_exactly_readmes_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    command = next(line for line in readme.splitlines() if "pytest" in line and line.startswith("python3"))
    assert command in ci.splitlines(), f".ci/run does not run README's test command {command!r}"
    assert "-n 2" in command  # both cores: the suite's time budget counts on it
