"""The one place that starts Taichi.

``init`` picks the architecture once per process (``cpu``, ``gpu`` or ``auto``) and
the floating-point precision of positions and grids. Everything else asks
:func:`current` what was chosen; outputs record it.

Why probe CUDA ourselves: ``ti.init(arch=ti.gpu)`` can crash the process on a
machine without a GPU during its graphics probe, while ``ti.cuda`` falls back to
the CPU silently. We ask the CUDA driver (through ctypes) and Vulkan (through
Taichi's own query) before choosing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass

import numpy as np

from tisearch.errors import BackendError

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

BACKENDS = ("cpu", "gpu", "auto")
PRECISIONS = ("f32", "f64")


def _short_source_positions() -> bool:
    """Have Taichi's frontend note each kernel statement's source position as one line, "File ..., line N".

    Taichi 1.7 turns every kernel statement into IR through its Python frontend in every process (the
    offline cache keeps the compiled code, not that step), and for every statement it formats a
    caret-marked copy of the source line with ``textwrap`` for its error messages: half the frontend's
    time: the drift kernel's first launch in a process with a warm cache 1.48 -> 0.77 s (its two lanes unroll
    each statement twice), the demo search as a whole process 15.0 -> 14.3 s (``python
    benchmarks/bench_first_launch.py``). The short note names the same file and line.
    ``TISEARCH_TAICHI_SOURCE_HINTS=1`` keeps Taichi's own (for debugging a kernel). Returns whether the
    short notes are in force (False where this Taichi lacks the method).
    """
    if os.environ.get("TISEARCH_TAICHI_SOURCE_HINTS", "").strip() not in ("", "0"):
        return False
    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:
        return False
    if not hasattr(ASTTransformerContext, "get_pos_info"):
        return False

    def get_pos_info(self, node) -> str:
        return f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}\n'

    ASTTransformerContext.get_pos_info = get_pos_info
    return True


@dataclass(frozen=True)
class BackendInfo:
    """What :func:`init` chose.

    Attributes
    ----------
    requested : str
        ``cpu``, ``gpu`` or ``auto`` as asked.
    arch : str
        The Taichi architecture in use (``x64``/``arm64`` for the CPU, ``cuda``, ``vulkan``, ``metal``).
    precision : str
        ``f32`` or ``f64``: the dtype of positions, velocities and grids.
    threads : int
        CPU threads of the kernels (Taichi's ``cpu_max_num_threads``) and of the cosine transforms.
    """

    requested: str
    arch: str
    precision: str
    threads: int = 1

    @property
    def label(self) -> str:
        """What outputs record as their backend, e.g. ``cpu (x64)``."""
        return f"{self.requested} ({self.arch})"

    @property
    def is_gpu(self) -> bool:
        return self.arch in ("cuda", "vulkan", "metal")

    @property
    def dtype(self):
        return np.float32 if self.precision == "f32" else np.float64


_current: BackendInfo | None = None


def _has_cuda() -> bool:
    """True when a CUDA driver is present and reports at least one device."""
    for name in ("libcuda.so.1", "libcuda.so", ctypes.util.find_library("cuda")):
        if not name:
            continue
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        count = ctypes.c_int(0)
        if lib.cuInit(0) == 0 and lib.cuDeviceGetCount(ctypes.byref(count)) == 0:
            return count.value > 0
    return False


def _gpu_arch():
    """The best GPU arch Taichi can use here, or None."""
    import taichi as ti

    if _has_cuda():
        return ti.cuda
    try:
        from taichi._lib import core as _ti_core

        if _ti_core.with_vulkan() and hasattr(_ti_core, "is_vulkan_available"):
            # Without a Vulkan loader and device, Taichi's own probe says no.
            if _ti_core.is_vulkan_available():
                return ti.vulkan
        if _ti_core.with_metal():
            return ti.metal
    except Exception:  # noqa: BLE001 - any failure of the probe means: no GPU
        return None
    return None


def resolve(requested: str | None) -> str:
    """The backend name to use: the argument, else ``TISEARCH_BACKEND``, else ``cpu``."""
    name = (requested or os.environ.get("TISEARCH_BACKEND") or "cpu").lower()
    if name not in BACKENDS:
        raise BackendError(f"--backend/TISEARCH_BACKEND: expected one of {', '.join(BACKENDS)}, got {name!r}")
    return name


def cpu_threads() -> int:
    """The CPU threads a process may use: ``TISEARCH_THREADS``, else the cores it may run on."""
    env = os.environ.get("TISEARCH_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise BackendError(f"TISEARCH_THREADS: expected a whole number >= 1, got {env!r}")
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def init(backend: str | None = None, precision: str = "f32", *, quiet: bool = True,
         threads: int | None = None) -> BackendInfo:
    """Start Taichi once for this process and return what was chosen.

    Parameters
    ----------
    backend : {"cpu", "gpu", "auto"}, optional
        ``gpu`` demands a GPU and fails clearly without one; ``auto`` takes CUDA, then
        Vulkan/Metal, else the CPU. ``None`` reads ``TISEARCH_BACKEND`` (default ``cpu``).
    precision : {"f32", "f64"}
        Default float type of the kernels.
    quiet : bool
        Keep Taichi's banner and warnings off stdout.
    threads : int, optional
        CPU threads for the kernels and transforms (default :func:`cpu_threads`). A worker
        process that shares the machine with others takes its share (:mod:`tisearch.jobs.ensemble`):
        two single-threaded processes fill two cores better than one process's two threads,
        whose kernels wait on each other between launches.

    Returns
    -------
    BackendInfo

    A second call with the same choice is a no-op; a different choice re-initialises
    Taichi (arrays made by kernels of the old run must not be reused).
    """
    global _current
    import taichi as ti

    name = resolve(backend)
    if precision not in PRECISIONS:
        raise BackendError(f"precision: expected one of {', '.join(PRECISIONS)}, got {precision!r}")
    threads = cpu_threads() if threads is None else int(threads)
    if threads < 1:
        raise BackendError(f"threads: expected a whole number >= 1, got {threads}")
    if (_current is not None and _current.requested == name and _current.precision == precision
            and _current.threads == threads):
        return _current

    arch = ti.cpu
    if name in ("gpu", "auto"):
        gpu = _gpu_arch()
        if gpu is None and name == "gpu":
            raise BackendError("--backend gpu: expected a CUDA, Vulkan or Metal device, found none (use cpu or auto)")
        if gpu is not None:
            arch = gpu
    fp = ti.f32 if precision == "f32" else ti.f64
    _short_source_positions()
    ti.init(
        arch=arch,
        default_fp=fp,
        default_ip=ti.i32,
        log_level=ti.ERROR if quiet else ti.INFO,
        offline_cache=True,
        random_seed=0,
        cpu_max_num_threads=threads,
    )
    arch_name = ti.lang.impl.current_cfg().arch.name
    _current = BackendInfo(requested=name, arch=arch_name, precision=precision, threads=threads)
    return _current


def current() -> BackendInfo:
    """The backend chosen by :func:`init`, starting the CPU default if none was."""
    return _current if _current is not None else init()


def describe() -> str:
    """One line for logs and output metadata: ``cpu (x64), f32``."""
    b = current()
    return f"{b.label}, {b.precision}"
