"""The studio's own process: instant runs and analyses computed off the lab's GIL.

A CPU-bound job on a thread of the lab shares the interpreter lock with the loop and
viser's event loop, and takes it in 5 ms slices each time they let go of it: one tab
pressing "simulate" without pause took another tab's scene from 39 to 17 Hz, five tabs
to 6.2 Hz (issue 29). So the studio's computing runs here, in one child process per lab
process (each ``--workers`` worker has its own), started on first use and warmed at once
(imports and numba kernels: the first run of a lab no longer stalls every tab):

* niced (``NICE``): when the lab and its studio want the same core, the lab gets three
  quarters of it; not more, or the studio starves on a machine busy with other work (at
  nice 10 and load 8-15 a first run took 7-49 s: docs/measurements.md);
* a run is stopped after its budget of CPU seconds (``_cpu_limit``), not of wall time:
  a niced process waits for the CPU of a busy machine, and must not be stopped for that;
* numba on one thread: the studio never holds more than the one core its budget counts
  (``app.studio_jobs``), measured as this process's CPU time per job;
* it reads its jobs from stdin on a thread of its own and exits at end of file, also in
  the middle of a job: a lab that stops, or is killed, leaves no process behind;
* frames are an 8-byte length and a pickle (both ends are the lab's own code, over a
  pipe nobody else holds); its stdout carries frames only, anything printed goes to stderr.

Jobs are named (``JOBS``): a frame can only ask for one of them.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import pickle
import queue
import select
import signal
import subprocess
import sys
import threading
import time

__all__ = ["StudioProcess", "StudioProcessError", "JOBS", "NICE"]

NICE = 5  # the child's niceness: CFS weight 335 against the lab's 1024 (a quarter of a shared core)
_HEADER = 8


class StudioProcessError(RuntimeError):
    """The studio's process could not run a job (it failed to start, stopped, or broke the
    protocol); the next job starts a new one."""


# ------------------------------------------------------------------ the jobs (child side)
def _warm() -> float:
    """Import the studio and run each rig's kernels once: what the first run would compile
    or load from numba's cache. Returns the seconds it took."""
    t0 = time.perf_counter()
    from uotcs_core.experiments import studio
    from uotcs_core.model.bench import PLANTS

    test = studio.get_test("step_m30_0")
    for plant in PLANTS:  # the kernels of both rigs (the controllers are the same code on either)
        studio.run_test(test, "flc", plant=plant, duration=0.2)
    studio.analyze(test, "flc", n_freq=10)
    return time.perf_counter() - t0


@contextlib.contextmanager
def _cpu_limit(seconds: float, what: str):
    """Stop the job (RunTimeout) once this process has spent ``seconds`` of CPU on it.
    CPU, not wall time: a niced process on a busy machine waits for the CPU, and a run
    must not be stopped for waiting (run_test's own ``timeout_s`` counts wall time)."""
    from uotcs_core.experiments.studio.run import RunTimeout

    def stop(_signum, _frame):
        raise RunTimeout(f"{what} took more than {seconds:g} s of CPU time and was stopped")

    previous = signal.signal(signal.SIGPROF, stop)
    signal.setitimer(signal.ITIMER_PROF, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, previous)


def _run(test, controller, plant, specs, cpu_s, label):
    """``run_test`` within ``cpu_s`` seconds of CPU."""
    from uotcs_core.control import ControllerConfig
    from uotcs_core.experiments import studio

    with _cpu_limit(cpu_s, f"the run of {getattr(test, 'name', test)!r}"):
        run = studio.run_test(test, controller, plant=plant, specs=specs, label=label)
    if not isinstance(run.design, ControllerConfig):
        # The operator's class: loaded here under a module name of this process, which the
        # lab cannot import; the lab puts its own copy of the class back.
        run.design = None
    return run


def _analyze(test, design, plant, n_freq):
    from uotcs_core.experiments import studio

    return studio.analyze(test, design, plant=plant, n_freq=n_freq)


def _lesson(lesson, cpu_s):
    """The expected outcomes of ``lesson``'s headless run (``run_lesson``), within ``cpu_s``
    seconds of CPU: a ``linear`` lesson's panel shows them (``app.panels.lesson``)."""
    from uotcs_core.experiments.lessons import run_lesson

    with _cpu_limit(cpu_s, f"the headless run of lesson {getattr(lesson, 'name', lesson)!r}"):
        return run_lesson(lesson).results


JOBS = {"warm": _warm, "run": _run, "analyze": _analyze, "lesson": _lesson}


def _portable(exc: BaseException) -> BaseException:
    """``exc`` as it can cross the pipe: itself if it pickles back, else a built-in of its
    kind (ValueError, TimeoutError) with its message, else a StudioProcessError with the
    child's traceback (for the lab's log)."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        pass
    text = f"{type(exc).__name__}: {exc}"
    for kind in (TimeoutError, ValueError, TypeError):
        if isinstance(exc, kind):
            return kind(text)
    return StudioProcessError(text)


def _read_frame(stream) -> bytes | None:
    """One frame from a blocking binary stream; None at end of file."""
    head = stream.read(_HEADER)
    if len(head) < _HEADER:
        return None
    n = int.from_bytes(head, "little")
    body = stream.read(n)
    return body if len(body) == n else None


def _write_all(stream, data: bytes) -> None:
    """All of ``data`` to an unbuffered stream (one write to a pipe may take only part)."""
    view = memoryview(data)
    while view:
        view = view[stream.write(view) :]


def _serve() -> None:
    frames = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)  # a print anywhere in a job must not break the frames
    try:
        os.nice(NICE)
    except OSError:  # not allowed here: the budget still bounds the studio
        pass
    import numba

    numba.set_num_threads(1)
    inbox: queue.Queue = queue.Queue()

    def read() -> None:
        while True:
            frame = _read_frame(sys.stdin.buffer)
            if frame is None:
                os._exit(0)  # the lab went away: stop now, even in the middle of a job
            inbox.put(frame)

    threading.Thread(target=read, name="uotcs-studio-inbox", daemon=True).start()
    while True:
        job_id, kind, packed = pickle.loads(inbox.get())  # (int, str, bytes): always readable
        c0 = time.process_time()
        try:
            args = pickle.loads(packed)
        except Exception as exc:
            ok, value = (
                False,
                StudioProcessError(
                    f"the studio's {kind}: its arguments cannot be read here ({type(exc).__name__}: {exc})"
                ),
            )
        else:
            try:
                ok, value = True, JOBS[kind](*args)
            except Exception as exc:
                ok, value = False, _portable(exc)
                if isinstance(value, StudioProcessError):  # a bug: its traceback goes to the lab's log with it
                    value = StudioProcessError(f"{value}\n{logging.Formatter().formatException(sys.exc_info())}")
        cpu = time.process_time() - c0
        try:
            data = pickle.dumps((job_id, ok, value, cpu), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:
            data = pickle.dumps(
                (
                    job_id,
                    False,
                    StudioProcessError(f"{kind}: its result cannot be sent back ({type(exc).__name__}: {exc})"),
                    cpu,
                )
            )
        _write_all(frames, len(data).to_bytes(_HEADER, "little") + data)


# ------------------------------------------------------------------ the lab's handle (parent side)
class StudioProcess:
    """The lab's handle on its studio process: :meth:`call` runs one job there at a time
    (a lock), starting the process first if it is not running. A job that overruns its
    ``timeout`` kills the process (the next call starts a new one)."""

    def __init__(self, module: str | None = None):
        # This package's own name: uotcs_lab when installed, app inside the repository.
        self.module = module or f"{__package__}.process"  # this module (uotcs_lab.studio.process)
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._next = 0
        self.starts = 0  # processes started so far

    @property
    def pid(self) -> int | None:
        proc = self._proc
        return proc.pid if proc is not None and proc.poll() is None else None

    def call(self, kind: str, *args, timeout: float) -> tuple[object, float]:
        """Run job ``kind`` with ``args``; returns (its value, the process's CPU seconds
        for it). The job's own exception is raised as it is (ValueError, TimeoutError...);
        StudioProcessError if the process failed, TimeoutError if ``timeout`` s passed."""
        if kind not in JOBS:
            raise ValueError(f"studio job {kind!r}; allowed: {', '.join(JOBS)}")
        with self._lock:
            proc = self._running()
            self._next += 1
            job = self._next
            packed = pickle.dumps(args, protocol=pickle.HIGHEST_PROTOCOL)
            data = pickle.dumps((job, kind, packed), protocol=pickle.HIGHEST_PROTOCOL)
            try:
                _write_all(proc.stdin, len(data).to_bytes(_HEADER, "little") + data)
                frame = self._reply(proc, time.monotonic() + timeout)
            except TimeoutError:
                self._stop(proc)
                raise TimeoutError(f"the studio's {kind} did not finish within {timeout:g} s") from None
            except (OSError, EOFError) as exc:
                self._stop(proc)
                raise StudioProcessError(f"the studio's process stopped during a {kind} ({exc})") from None
            try:
                job_id, ok, value, cpu = pickle.loads(frame)
            except Exception as exc:  # a class the lab cannot import: the pipe is fine, the answer is not
                raise StudioProcessError(
                    f"the studio's {kind}: its answer cannot be read here ({type(exc).__name__}: {exc})"
                ) from None
            if job_id != job:  # one job at a time: another answer means the pipe is out of step
                self._stop(proc)
                raise StudioProcessError(f"the studio's process answered job {job_id} to job {job}")
        if not ok:
            raise value
        return value, cpu

    def _running(self) -> subprocess.Popen:
        if self._proc is None or self._proc.poll() is not None:
            try:
                self._proc = subprocess.Popen(
                    [sys.executable, "-m", self.module],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    bufsize=0,
                    close_fds=True,
                )
            except OSError as exc:
                raise StudioProcessError(f"the studio's process could not start ({exc})") from None
            self.starts += 1
        return self._proc

    @staticmethod
    def _reply(proc: subprocess.Popen, deadline: float) -> bytes:
        fd = proc.stdout.fileno()
        head = _read_exactly(fd, _HEADER, deadline)
        return _read_exactly(fd, int.from_bytes(head, "little"), deadline)

    def _stop(self, proc: subprocess.Popen) -> None:
        try:
            proc.kill()
            proc.wait(5.0)
        except (OSError, subprocess.TimeoutExpired):
            pass
        for stream in (proc.stdin, proc.stdout):
            try:
                stream.close()
            except OSError:
                pass
        if self._proc is proc:
            self._proc = None

    def close(self) -> None:
        """Stop the process (its stdin closes: it exits at once), waiting a moment for it."""
        with self._lock:
            proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            proc.stdin.close()
            proc.wait(5.0)
        except (OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
        proc.stdout.close()


def _read_exactly(fd: int, n: int, deadline: float) -> bytes:
    chunks, left = [], n
    while left:
        wait = deadline - time.monotonic()
        if wait <= 0 or not select.select([fd], [], [], wait)[0]:
            raise TimeoutError
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            raise EOFError("end of file")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


if __name__ == "__main__":
    # Serve as the package's module, not as __main__: the exceptions sent back must be
    # classes the lab can import (uotcs_lab.studio.process.StudioProcessError).
    importlib.import_module(f"{__package__}.process")._serve()
