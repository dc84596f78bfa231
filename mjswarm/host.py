"""The machine a mission is flown on: its CPU class, recorded beside every result, and the pin.

Modelled-compute missions are bit-identical on one CPU class; across classes (AVX-512 or not)
the last bits of the floating point below the project can differ and a closed loop can drift
(docs/reproducibility.md). Flipping each layer's switch on one machine
(``benchmarks/cpu_layers.py``) found one layer that changes mission outcomes and has a switch:
OpenBLAS, which picks its kernels per CPU (numpy's and CasADi's copies both read
``OPENBLAS_CORETYPE``), and runs as many threads as there are cores. :func:`pin_numerics` pins
the Haswell kernels on every x86-64 CPU with AVX2 and FMA (MuJoCo's floor), so an AVX-512 machine
runs the same kernels as an AVX2 one, and one thread, so that the core count does not matter.
numba's target and numpy's SIMD dispatch were flipped too and change nothing. Every stored run
names the CPU and the BLAS kernel that flew it, the versions of the libraries that decide its
bits (:func:`library_versions`) and the code that flew it (:func:`code_version`).
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

BLAS_CORETYPE = "Haswell"  # OpenBLAS kernels pinned on x86-64 CPUs with AVX2 + FMA
BLAS_THREADS = "1"  # OpenBLAS threads: a thread count changes MUMPS's sums (Ipopt missions)
# Distributions whose versions decide a result's bits: a mission's (numpy and its SIMD baseline,
# scipy, MuJoCo, CasADi with Ipopt, Clarabel, numba, dm_control's scene) and a campaign's (torch,
# gpytorch, BoTorch: the GP fit and the acquisition).
LIBRARIES = (
    "numpy", "scipy", "mujoco", "casadi", "clarabel", "numba", "dm-control",
    "torch", "gpytorch", "botorch",
)  # fmt: skip

# SIMD levels, best first: (label, numpy CPU features that must all be present).
_SIMD_LEVELS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("AVX-512", ("AVX512F", "AVX512CD", "AVX512BW", "AVX512VL")),
    ("AVX2+FMA", ("AVX2", "FMA3")),
    ("AVX", ("AVX",)),
    ("SSE4.2", ("SSE42",)),
    ("NEON", ("ASIMD",)),
)


def _cpuinfo(*keys: str) -> str:
    """The first non-empty value of one of ``keys`` in ``/proc/cpuinfo`` ("" if there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip() in keys and value.strip():
                    return " ".join(value.split())
    except OSError:
        pass
    return ""


def cpu_flags() -> set[str]:
    """The CPU's feature flags from ``/proc/cpuinfo`` (empty where there is none)."""
    return set(_cpuinfo("flags", "Features").split())


def pin_numerics() -> str | None:
    """Pin OpenBLAS before numpy or CasADi load it; returns the core type in force.

    Kernels: ``OPENBLAS_CORETYPE`` Haswell on x86-64 with AVX2 and FMA (elsewhere those kernels
    would not run). Threads: ``OPENBLAS_NUM_THREADS`` 1, because its default is the core count
    and one thread against two changes an Ipopt mission (``benchmarks/cpu_layers.py``; two
    against four changes nothing, nor does any count a QP mission), at no cost in speed. A value
    the user or the machine set is kept. Must run before the first ``import numpy`` of the
    process (``mjswarm/__init__.py`` does it); worker processes inherit it through the
    environment.
    """
    if "OPENBLAS_CORETYPE" not in os.environ and platform.machine().lower() in ("x86_64", "amd64"):
        if {"avx2", "fma"} <= cpu_flags():
            os.environ["OPENBLAS_CORETYPE"] = BLAS_CORETYPE
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    return os.environ.get("OPENBLAS_CORETYPE")


@lru_cache(maxsize=1)
def blas_kernel() -> str:
    """The kernel family OpenBLAS runs (numpy's copy, as threadpoolctl reports it), or ``?``."""
    from threadpoolctl import threadpool_info

    pools = threadpool_info()
    kinds = {i.get("architecture") for i in pools if i.get("internal_api") == "openblas"}
    return "/".join(sorted(str(k) for k in kinds if k)) or "?"


@lru_cache(maxsize=1)
def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else the platform's), or its arch."""
    model = _cpuinfo("model name", "Model", "Hardware")
    return model or platform.processor() or platform.machine() or "unknown"


def _umath() -> Any:
    """The compiled core of numpy, which reports its CPU features and SIMD baseline."""
    try:
        from numpy._core import _multiarray_umath
    except ImportError:  # pragma: no cover - numpy < 2 keeps it in numpy.core
        from numpy.core import _multiarray_umath
    return _multiarray_umath


@lru_cache(maxsize=1)
def simd_level() -> str:
    """The widest SIMD level this CPU offers to numpy's dispatch (e.g. ``AVX2+FMA``)."""
    features = _umath().__cpu_features__
    for label, needed in _SIMD_LEVELS:
        if all(features.get(f) for f in needed):
            return label
    return "baseline"


def cpu_description() -> str:
    """``<model> (<SIMD level>, OpenBLAS <kernel>)``: what decides the last bits of a result."""
    return f"{cpu_model()} ({simd_level()}, OpenBLAS {blas_kernel()})"


def host_description() -> str:
    """One line on this host: architecture, CPU and SIMD level, cores, Python."""
    return (
        f"{platform.machine()}, {cpu_description()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )


@lru_cache(maxsize=1)
def numpy_baseline() -> str:
    """The SIMD baseline numpy was compiled for (e.g. ``X86_V2``): it fixes its sum orders."""
    return " ".join(_umath().__cpu_baseline__) or "none"


@lru_cache(maxsize=1)
def _library_versions() -> tuple[tuple[str, str], ...]:
    out = []
    for name in LIBRARIES:
        try:
            out.append((name, version(name)))
        except PackageNotFoundError:
            out.append((name, "absent"))
    out.insert(1, ("numpy-baseline", numpy_baseline()))
    return tuple(out)


def library_versions() -> dict[str, str]:
    """Installed version of every library in LIBRARIES, and numpy's SIMD baseline."""
    return dict(_library_versions())


def _source_digest(package_dirs: list[Path]) -> str:
    """sha256 (12 hex digits) over the package's ``.py`` files, by relative path and content."""
    digest = hashlib.sha256()
    for folder in package_dirs:
        for path in sorted(folder.rglob("*.py")):
            digest.update(str(path.relative_to(folder.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


@lru_cache(maxsize=1)
def code_version() -> str:
    """The code that runs: a git commit, or a release with a digest of its sources.

    In a source checkout the commit (``+dirty`` if mjswarm/ or tuning/ is modified); installed
    from a wheel, the package version and a digest of the installed ``.py`` files.
    """
    from mjswarm.resources import source_root  # noqa: PLC0415 - keeps this module numpy-free

    root = source_root()
    if root is not None:
        try:
            git = ["git", "-C", str(root)]
            sha = subprocess.run(git + ["rev-parse", "--short", "HEAD"], capture_output=True,
                                 text=True, timeout=5, check=True).stdout.strip()  # fmt: skip
            dirty = subprocess.run(git + ["status", "--porcelain", "--", "tuning", "mjswarm"],
                                   capture_output=True, text=True, timeout=5,
                                   check=True).stdout.strip()  # fmt: skip
            return sha + ("+dirty" if dirty else "")
        except (OSError, subprocess.SubprocessError):
            pass
    here = Path(__file__).resolve().parent
    packages = [d for d in (here, here.parent / "tuning") if d.is_dir()]
    try:
        release = version("mjswarm")
    except PackageNotFoundError:
        release = "unknown"
    return f"{release} src {_source_digest(packages)}"
