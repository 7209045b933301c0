"""numba's on-disk cache is forgotten when what the kernels are built from changes.

numba itself keys a cached function on its bytecode and its own file's time stamp only, so a
changed compile flag or inlined function from another file kept old machine code (a docs
table once came out of a stale fast-math cache). ``_numba_cache`` closes that gap.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numba

from uotcs_core.model import _generated_dynamics, _kernels, _numba_cache

_MODULE = textwrap.dedent("""
    import importlib.util, os, sys
    import numba
    spec = importlib.util.spec_from_file_location("_numba_cache", sys.argv[1])
    guard = importlib.util.module_from_spec(spec); spec.loader.exec_module(guard)

    @numba.njit(cache=True)
    def f(x):
        return x + 1.0

    flushed = guard.forget_if_stale([f], stamp="probe", extra=os.environ["PROBE_FLAGS"])
    f(1.0)
    print(flushed, sum(f.stats.cache_hits.values()))
""")


def _run(folder: Path, flags: str) -> str:
    env = {"PATH": "/usr/bin:/bin", "PROBE_FLAGS": flags, "NUMBA_CACHE_DIR": str(folder / "cache")}
    done = subprocess.run(
        [sys.executable, str(folder / "probe.py"), _numba_cache.__file__],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return done.stdout.strip()


def test_a_changed_fingerprint_forgets_the_cached_machine_code(tmp_path):
    (tmp_path / "probe.py").write_text(_MODULE, encoding="utf-8")
    assert _run(tmp_path, "fastmath=True") == "True 0"  # first build: nothing to reuse
    assert _run(tmp_path, "fastmath=True") == "False 1"  # same inputs: the cache is used
    assert _run(tmp_path, "fastmath=False") == "True 0"  # a flag changed: rebuilt, not reused
    assert _run(tmp_path, "fastmath=False") == "False 1"


def test_the_kernels_fingerprint_covers_the_inlined_terms_and_the_flags():
    dispatchers = [v for v in vars(_kernels).values() if isinstance(v, numba.core.registry.CPUDispatcher)]
    files = {d.py_func.__code__.co_filename for d in dispatchers}
    assert {_kernels.__file__, _generated_dynamics.__file__} <= files
    assert _numba_cache.fingerprint(dispatchers, "fastmath=False") != _numba_cache.fingerprint(
        dispatchers, "fastmath=True"
    )


def test_the_serial_and_parallel_batch_kernels_have_caches_of_their_own():
    # numba names a cache after the function (module, name, line), not its flags: with one
    # function behind both, the first compiled served the other (the "serial" one woke threads)
    for serial, parallel in (
        (_kernels.rk4_batch_serial, _kernels.rk4_batch),
        (_kernels.accel_rows_serial, _kernels.accel_rows_parallel),
    ):
        assert serial.py_func.__qualname__ != parallel.py_func.__qualname__
        assert serial._cache._cache_file._index_path != parallel._cache._cache_file._index_path
        assert serial.targetoptions.get("parallel") is not True and parallel.targetoptions["parallel"] is True
