"""The ``uotcs`` command line: every ordinary mistake is one line, exit 2, no traceback.

The battery below is the list of issue 8 (and what we found beside it). Each case must be
refused before any work starts; the work itself is not run here (the commands that do
work are tested in test_scenarios, test_linearization, test_lessons, test_report).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from _cli import run_uotcs
from uotcs_core import cli


@pytest.fixture
def paths(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("not a folder\n")
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("Lw = [1, 2\n")
    bad_value = tmp_path / "value.toml"
    bad_value.write_text('Lw = "abc"\n')
    unknown_key = tmp_path / "unknown.toml"
    unknown_key.write_text("Lwx = 0.2\n")
    empty = tmp_path / "empty"
    empty.mkdir()
    return {
        "tmp": tmp_path,
        "afile": afile,
        "bad_toml": bad_toml,
        "bad_value": bad_value,
        "unknown_key": unknown_key,
        "empty": empty,
    }


# (arguments with {placeholders}, the words the one line must contain)
BATTERY = [
    # run --out: unwritable, under a file, onto an existing file
    ("run fig11 --out /proc/uotcs-test/out", ["--out", "/proc/uotcs-test/out", "cannot be created"]),
    ("run fig11 --out {afile}", ["--out", "afile", "is a file, not a folder"]),
    ("run fig11 --out {afile}/x", ["--out", "afile/x", "is a file, so a folder cannot be made inside it"]),
    # run --duration / --every
    ("run fig11 --out {tmp}/o --duration 1e9", ["--duration", "1e9", "allowed above 0 up to 600 s"]),
    ("run fig11 --out {tmp}/o --duration 0", ["--duration", "0", "allowed above 0 up to 600 s"]),
    ("run fig11 --out {tmp}/o --duration -5", ["--duration", "-5", "allowed above 0"]),
    ("run fig11 --out {tmp}/o --duration nan", ["--duration", "nan", "allowed above 0"]),
    ("run fig11 --out {tmp}/o --duration soon", ["--duration", "'soon' is not a number"]),
    ("run fig11 --out {tmp}/o --every -3", ["--every", "-3", "allowed 1 to 1000"]),
    ("run fig11 --out {tmp}/o --every 0", ["--every", "0", "allowed 1 to 1000"]),
    ("run fig11 --out {tmp}/o --every 2.5", ["--every", "'2.5' is not a whole number"]),
    ("run fig99 --out {tmp}/o", ["scenario", "fig99", "fig6", "fig16"]),
    ("run fig11 --out {tmp}/o --plant lab", ["--plant", "'lab'", "'paper', 'bench'"]),
    ("tune --plant ideal --quick", ["--plant", "'ideal'", "'paper', 'bench'"]),
    ("report --plant real", ["--plant", "'real'", "'paper', 'bench'"]),
    ("run --out {tmp}/o", ["required", "scenario"]),
    ("run fig11", ["required", "--out"]),
    # --params, before and after the command
    ("--params {tmp}/missing.toml list", ["--params", "missing.toml", "no such file"]),
    ("list --params {tmp}/missing.toml", ["--params", "missing.toml", "no such file"]),
    ("run fig11 --out {tmp}/o --params {empty}", ["--params", "is not a file"]),
    ("list --params {bad_toml}", ["--params", "not valid TOML"]),
    ("list --params {bad_value}", ["--params", "Params.Lw must be a number in m", "'abc'"]),
    ("list --params {unknown_key}", ["--params", "unknown key(s) ['Lwx']", "valid keys"]),
    # linearize
    ("linearize --elevation -30 --thrust -1", ["--thrust", "-1", "allowed 0 to 2 N"]),
    ("linearize --elevation 0 --pitch 1e9", ["--pitch", "1e9", "allowed -60 to 60 deg"]),
    ("linearize --elevation 0 --lw 5", ["--lw", "5", "allowed 0.05 to 0.6 m"]),
    ("linearize --elevation 120", ["--elevation", "120", "allowed -45 to 45 deg"]),
    ("linearize --elevation level", ["--elevation", "'level' is not a number"]),
    ("linearize", ["required", "--elevation"]),
    # calibrate, tune, report: bad output paths refused before minutes of work
    ("calibrate --out {empty}", ["--out", "is a folder", "a file name"]),
    ("calibrate --out {afile}/rig.toml", ["--out", "afile/rig.toml", "is a file"]),
    ("tune --out {afile}", ["--out", "is a file, not a folder"]),
    ("tune --out {afile}/x --quick", ["--out", "is a file, so a folder"]),
    ("tune --rigs 0 --quick", ["--rigs", "0", "allowed 1 to 10000"]),
    ("tune --seed -1 --quick", ["--seed", "-1", "allowed 0 to"]),
    ("tune --kind lqr", ["--kind", "invalid choice", "'pid', 'flc', 'both'"]),
    ("report --out {afile}/x.md", ["--out", "takes a folder", "reproduction.md"]),
    ("report --out {afile}/x", ["--out", "is a file, so a folder"]),
    ("report --section everything", ["--section", "'everything'", "'table2', 'figures', 'advantage', 'fairfight'"]),
    # lessons
    ("lesson check nope", ["lesson = 'nope'", "unknown lesson", "fig11"]),
    ("lesson list --lessons {tmp}/no-such-folder", ["--lessons", "no such folder"]),
    ("lesson check --lessons {afile}", ["--lessons", "is not a folder"]),
    ("lesson check --lessons {empty}", ["--lessons", "holds no lesson"]),
    ("lesson check {tmp}/missing.toml", ["missing.toml", "no such lesson file"]),
    ("lesson gains fuzzy elevation", ["kind", "invalid choice", "'flc'"]),
    ("lesson", ["required", "ACTION"]),
    # the design studio: test and analyze
    ("test", ["TEST (missing)", "uotcs test --list", ".toml"]),
    ("test nope", ["TEST nope", "unknown test 'nope'", "step_m30_0", "verification", ".toml"]),
    ("test {tmp}/none.toml", ["TEST", "none.toml", "no such test file"]),
    ("test {bad_toml}", ["bad.toml: line", "not valid TOML"]),
    ("test {unknown_key}", ["unknown.toml: Lwx = 0.2", "unknown key"]),
    (
        "test step_m30_0 --controller fuzzy",
        ["--controller fuzzy", "allowed: a kind (flc, flc-linear, pid", "FILE.py:ClassName"],
    ),
    ("test step_m30_0 --controller pid,pd,flc", ["--controller pid,pd,flc", "ELEVATION,PITCH"]),
    ("test step_m30_0 --controller pid,lqr", ["--controller pid,lqr", "LQR is a multivariable controller"]),
    ("test step_m30_0 --controller {tmp}/none.py:C", ["--controller", "none.py: no such file"]),
    ("test step_m30_0 --controller {afile}.py", ["--controller", "give FILE.py:ClassName"]),
    ("test step_m30_0 --spec {tmp}/none.toml", ["--spec", "none.toml", "no such file"]),
    ("test step_m30_0 --spec {bad_toml}", ["bad.toml", "not valid TOML"]),
    ("test step_m30_0 --spec {unknown_key}", ["unknown.toml: Lwx = 0.2", "unknown key", "specs"]),
    ("test step_m30_0 --out {afile}", ["--out", "is a file, not a folder"]),
    ("test step_m30_0 --plant lab", ["--plant", "'lab'", "'paper', 'bench'"]),
    ("test step_m30_0 --params {bad_value}", ["--params", "Params.Lw must be a number in m"]),
    ("analyze step_m30_0 --controller {tmp}/mine.py:C", ["--controller", "needs a built-in kind"]),
    ("analyze nope", ["TEST nope", "unknown test"]),
    ("analyze", ["required", "TEST"]),
    ("analyze step_m30_0 --controller pd,lqr", ["--controller pd,lqr", "LQR is a multivariable"]),
    # the command itself
    ("frobnicate", ["COMMAND", "'frobnicate'", "'run'", "'lesson'"]),
    ("", ["required", "COMMAND"]),
]


@pytest.mark.parametrize("argv, words", BATTERY, ids=[a or "(nothing)" for a, _ in BATTERY])
def test_a_mistake_is_one_line_and_exit_2(paths, argv, words):
    args = [part.format(**paths) for part in argv.split()]
    res = run_uotcs(*args)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    assert lines[0].startswith("uotcs") and ": error: " in lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_nothing_is_written_when_a_later_option_is_bad(tmp_path):
    out = tmp_path / "never"
    assert run_uotcs("run", "fig11", "--out", str(out), "--params", str(tmp_path / "none.toml")).returncode == 2
    assert not out.exists()


def test_the_global_options_work_after_the_command_too(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text("Lw = 0.25\n")
    before = run_uotcs("--params", str(rig), "linearize", "--elevation", "-30", "--lw", "0.25")
    after = run_uotcs("linearize", "--elevation", "-30", "--lw", "0.25", "--params", str(rig), "--second-model")
    assert before.returncode == after.returncode == 0
    assert before.stdout != after.stdout  # --second-model after the command took effect
    second = run_uotcs("--second-model", "linearize", "--elevation", "-30", "--lw", "0.25", "--params", str(rig))
    assert second.stdout == after.stdout


def test_linearize_says_when_there_is_no_oscillation():
    res = run_uotcs("linearize", "--elevation", "45", "--lw", "0.05")
    assert res.returncode == 0
    assert "nan" not in res.stdout
    assert "T ≤ 0: no oscillation here" in res.stdout


@pytest.mark.parametrize(
    "command",
    [
        "list",
        "run",
        "linearize",
        "calibrate",
        "tune",
        "report",
        "lesson",
        "lesson list",
        "lesson check",
        "lesson gains",
        "test",
        "analyze",
    ],
)
def test_every_option_has_a_help_text(command):
    res = run_uotcs(*command.split(), "--help")
    assert res.returncode == 0
    assert "--params" in res.stdout and "--second-model" in res.stdout
    parser = cli.build_parser()
    # every option of the subcommand is described (argparse prints the help next to it)
    sub = parser._subparsers._group_actions[0].choices[command.split()[0]]  # argparse has no public walk
    if len(command.split()) == 2:
        sub = sub._subparsers._group_actions[0].choices[command.split()[1]]
    for action in sub._actions:
        assert action.help, (command, action.dest)


def test_help_names_units_and_allowed_names():
    text = " ".join(run_uotcs("run", "--help").stdout.split())
    assert "in s, more than 0 up to 600" in text and "fig6, fig7a" in text and "--params FILE" in text
    text = " ".join(run_uotcs("report", "--help").stdout.split())
    assert "table2, figures, advantage, fairfight" in text
    text = " ".join(run_uotcs("linearize", "--help").stdout.split())
    assert "in deg" in text and "in N" in text and "in m" in text


def test_a_bug_still_shows_its_traceback(monkeypatch):
    def broken(args):
        raise TypeError("a bug in the program")

    monkeypatch.setattr(cli, "cmd_list", broken)
    with pytest.raises(TypeError, match="a bug"):
        cli.main(["list"])


def test_out_of_memory_is_one_line(monkeypatch, tmp_path):
    def hungry(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr("uotcs_core.experiments.scenarios.run_scenario", hungry)
    res = run_uotcs("run", "fig11", "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and res.stderr.strip().splitlines()[-1].endswith(
        "not enough memory for this run (try a shorter --duration or fewer --rigs)"
    )


def test_a_full_disk_while_writing_is_one_line(monkeypatch, tmp_path):
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "o" / "a1.csv"))

    monkeypatch.setattr("uotcs_core.simulation.Trajectory.to_csv", full)
    res = run_uotcs("run", "fig11", "--out", str(tmp_path / "o"), "--duration", "0.1")
    assert res.returncode == 2
    assert res.stderr.strip().splitlines()[-1].endswith("a1.csv: No space left on device")


def test_the_installed_command_prints_no_traceback(tmp_path):
    """Once through the real console script: what a user's shell runs."""
    exe = subprocess.run(
        [sys.executable, "-c", "import shutil; print(shutil.which('uotcs') or '')"], capture_output=True, text=True
    ).stdout.strip()
    argv = [exe] if exe else [sys.executable, "-m", "uotcs_core.cli"]
    proc = subprocess.run(
        [*argv, "run", "fig11", "--out", str(tmp_path), "--duration", "1e9"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_lesson_list_prints_every_shipped_lesson_with_its_title():
    res = run_uotcs("lesson", "list")
    assert res.returncode == 0, res.stderr
    names = [line.split()[0] for line in res.stdout.splitlines()]
    assert "fig11" in names and "meet_the_rig" in names
    assert all(len(line.split()) > 1 for line in res.stdout.splitlines())  # a title beside each name


def test_lesson_list_of_an_empty_folder_says_so(tmp_path):
    res = run_uotcs("lesson", "list", "--lessons", str(tmp_path))
    assert res.returncode == 1 and "no lessons found in" in res.stderr


def test_report_writes_markdown_and_images_together(tmp_path):
    res = run_uotcs("report", "--section", "table2", "--out", str(tmp_path / "rep"))
    assert res.returncode == 0, res.stderr
    text = (tmp_path / "rep" / "reproduction.md").read_text()
    assert "Table 2 and eq. (8)" in text and (tmp_path / "rep" / "img").is_dir()
    assert "report: [1/1] section table2" in res.stderr  # progress on stderr


def test_the_report_goes_to_docs_only_inside_the_repository(tmp_path, monkeypatch):
    from pathlib import Path

    root = Path(cli.__file__).resolve().parents[1]
    monkeypatch.chdir(root)
    assert cli.default_report_dir() == root / "docs"
    monkeypatch.chdir(tmp_path)
    assert cli.default_report_dir() == Path("uotcs-report")
