"""Where a published number was computed: ``environment()``, the "environment" key of the
study JSON files (``fairfight.json``, ``uotcs run``'s ``metrics.json``, the studio's
``runs.json``).

What it records is what decides the bits (docs/reproduction.md, "Reproducible on another
machine"): the package versions; the C library, whose libm sin/cos/exp the kernels call
(glibc picks an FMA or a non-FMA variant by the CPU); the CPU and the target numba compiles
the kernels for; the OpenBLAS cores numpy and scipy dispatched to at run time (LAPACK
and BLAS results, the LQR gain among them, differ in the last digits between cores); and
the environment variables that override any of these choices, when set.
"""

from __future__ import annotations

import ctypes
import functools
import os
import platform
import sys
from pathlib import Path

__all__ = ["environment"]

# CPU features that change which code runs: numba's target, glibc's libm variant (FMA,
# AVX2), numpy's and OpenBLAS's kernels (AVX2, AVX-512).
_FLAGS = ("sse4.2", "avx", "avx2", "fma", "avx512f")
# Settings that override those choices (recorded when set): glibc's CPU features (its libm
# variant), OpenBLAS's core, numba's target, numpy's dispatch.
_SETTINGS = (
    "GLIBC_TUNABLES",
    "OPENBLAS_CORETYPE",
    "NUMBA_CPU_NAME",
    "NUMBA_CPU_FEATURES",
    "NPY_DISABLE_CPU_FEATURES",
    "NPY_ENABLE_CPU_FEATURES",
)


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _openblas() -> list[dict]:
    """The OpenBLAS libraries loaded in this process, each with the core it dispatched to
    (the ``*get_corename`` and ``*get_config`` functions OpenBLAS exports; Linux only)."""
    try:
        maps = Path("/proc/self/maps").read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return []
    out = []
    for path in sorted(
        {
            line.split()[-1]
            for line in maps
            if "openblas" in line.rsplit("/", 1)[-1].lower() and line.split()[-1].startswith("/")
        }
    ):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        entry = {"library": Path(path).name}
        for key, names in (
            (
                "core",
                (
                    "scipy_openblas_get_corename64_",
                    "scipy_openblas_get_corename",
                    "openblas_get_corename64_",
                    "openblas_get_corename",
                ),
            ),
            (
                "config",
                (
                    "scipy_openblas_get_config64_",
                    "scipy_openblas_get_config",
                    "openblas_get_config64_",
                    "openblas_get_config",
                ),
            ),
        ):
            for name in names:
                func = getattr(lib, name, None)
                if func is not None:
                    func.restype = ctypes.c_char_p
                    entry[key] = (func() or b"").decode("ascii", "replace").strip()
                    break
        out.append(entry)
    return out


@functools.lru_cache(maxsize=1)
def _environment() -> tuple:
    from importlib import metadata

    import numba
    import numpy
    import scipy
    import scipy.linalg  # noqa: F401  (loads scipy's LAPACK, so that its OpenBLAS is listed)
    from numba.core.registry import cpu_target

    # What numba compiles for (the key of its own cache): the CPU's name and features,
    # NUMBA_CPU_NAME / NUMBA_CPU_FEATURES applied.
    _, target, features = cpu_target.target_context.codegen().magic_tuple()
    enabled = {f[1:] for f in features.split(",") if f.startswith("+")}
    env = {
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "llvmlite": metadata.version("llvmlite"),
        "platform": f"{sys.platform} {platform.machine()}",
        "libc": " ".join(platform.libc_ver()).strip() or "unknown",
        "cpu": _cpu_model(),
        "numba_target": target,
        "cpu_flags": [f for f in _FLAGS if f in enabled],
        "openblas": _openblas(),
        "settings": {k: os.environ[k] for k in _SETTINGS if os.environ.get(k)},
    }
    return tuple(env.items())


def environment() -> dict:
    """Package versions, C library, CPU and BLAS cores of this process (a fresh dict)."""
    import copy

    return copy.deepcopy(dict(_environment()))
