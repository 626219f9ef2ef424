"""The guidance's kernels compiled with numba: the batch simulator's and the sweeps' fast path.

``guidance.kernels.NUMPY`` is the table of the per-tick functions as written; ``kernels(n)``
returns the same table with every function compiled by ``numba.njit`` (nopython, no
fastmath: IEEE arithmetic in numpy's order; ``tests/sim/test_compiled.py`` holds compiled
flights bit-equal to numpy ones). Nothing is rewritten: the compiler reads the very functions
``guidance`` runs. A helper a kernel calls (``semi_line`` in ``paper_desired``) is compiled
with it: the kernel is compiled as a copy of itself whose globals name the compiled helpers,
or a helper's loop twin where numba lacks what the numpy one uses
(``guidance.kernels.COMPILED_TWINS``). ``sim`` kernels (the plant's step, the simulator's
relay) are compiled alike (``compiled_like``).

From ``FUSE_DRONES`` drones up the table is *fused*: compiled through numba's parallel
pipeline, run on one thread, for its loop fusion (each statement of array arithmetic
otherwise allocates and fills its own temporary): ~2x at 10 000 drones, but ~10 us of
scheduling per call, which at 8 drones is more than the kernel. The numbers are the same, so
a large batch stays bit-equal to its runs flown alone. The parallel runtime is numba's
choice: OpenMP here (numba's ``workqueue`` fallback was 5x slower on a 4 000-drone step, and
terminates the process if two threads enter it at once, so fused calls take one process-wide
lock). GNU OpenMP does not survive a ``fork``: the sweep's pool and Dask's workers are
spawned, never forked (a forked child that ran a fused kernel would be terminated by numba).

Compiled code is cached on disk (``_cache_dir``), so only the first flight after an install
or an edit of ``guidance/`` or ``sim/`` pays the compiling (seconds per kernel and argument
types). Without numba installed, or with ``FGCS_KERNELS=numpy`` in the environment,
``kernels()`` is the numpy table: same results, slower.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import threading
import time
import types
import warnings
from functools import cache
from pathlib import Path

from guidance.kernels import COMPILED_TWINS, NUMPY, Kernels

ENV = "FGCS_KERNELS"  # "numpy" forces the reference path
FUSE_DRONES = 2048  # from this many drones up, the fused table (module docstring)
STALE_CACHE_S = 14 * 86400.0  # another sources' cache unused this long is removed [s, Unix]
# a fused helper with nothing to fuse (a loop twin, advance_estimate's few operations) says
# so as it compiles: expected, not a fault
warnings.filterwarnings("ignore", message=r"\s*The keyword argument 'parallel=True' was "
                        "specified but no transformation")


def available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def kernels(n: int = 1) -> Kernels:
    """The compiled table for ``n`` drones when numba is installed and not switched off
    (module docstring), else ``NUMPY``."""
    if os.environ.get(ENV, "").strip().lower() == "numpy" or not available():
        return NUMPY
    return compiled(fused=n >= FUSE_DRONES)


@cache
def compiled(fused: bool = False) -> Kernels:
    """``NUMPY`` with each function compiled (lazily per argument types, on first call)."""
    return Kernels(*(_entered(jit(f, fused), fused) for f in NUMPY[:-1]),
                   name="numba-fused" if fused else "numba")


def compiled_like(table: Kernels, fn: types.FunctionType):
    """``fn`` as ``table`` runs its kernels: itself for ``NUMPY``, else compiled alike."""
    if table.name == NUMPY.name:
        return fn
    fused = table.name == "numba-fused"
    return _entered(jit(fn, fused), fused)


_FUSED = threading.Lock()
_ONE_THREAD = threading.local()  # .set: this thread's numba runs parallel code on 1 thread


def _entered(kernel, fused: bool):
    """``kernel`` behind the wrapper every compiled kernel is called through: Ctrl-C stays a
    ``KeyboardInterrupt`` (``_reraise_interrupt``), and a fused kernel runs behind one
    process-wide lock, on one thread: where numba falls back to its ``workqueue`` threading
    layer (no OpenMP runtime), two threads entering it at once terminate the process (a Dask
    worker with several threads runs two chunks side by side); and numba's thread count is
    per calling thread."""
    def interruptible(*args):
        try:
            return kernel(*args)
        except SystemError as exc:
            _reraise_interrupt(exc)
            raise

    interruptible.__wrapped__ = kernel
    if not fused:
        return interruptible
    import numba

    def locked(*args):
        with _FUSED:
            if not getattr(_ONE_THREAD, "set", False):
                numba.set_num_threads(1)
                _ONE_THREAD.set = True
            return interruptible(*args)

    locked.__wrapped__ = kernel
    return locked


def _reraise_interrupt(exc: SystemError) -> None:
    """Raise the ``KeyboardInterrupt`` behind ``exc``, if one is. A SIGINT that arrives while
    compiled code runs is acted on at the next Python bytecode, and compiled code runs some as
    it returns: numba boxes each returned array with its type, unpickled by a Python callback
    (``numba.core.serialize._numba_unpickle``, memoised). The interrupt raises in the first
    such callback, numba carries on to the next array, and that callback returns with the
    interrupt set, which Python reports as ``SystemError: ... returned a result with an
    exception set`` caused by it. A sweep stopped with Ctrl-C then exited 1 with a traceback,
    not 130 with its resume hint: 14 stops in 95 (random moments, ``fgcs sweep``, 1 worker)."""
    cause: BaseException | None = exc
    while cause is not None:
        if isinstance(cause, KeyboardInterrupt):
            raise cause.with_traceback(None) from None
        cause = cause.__cause__ or cause.__context__


@cache
def jit(fn: types.FunctionType, fused: bool = False):
    """``fn`` compiled by numba, with the plain functions of ours that it calls (found in
    its globals, from a ``guidance`` or ``sim`` module) compiled first and bound in its
    place; a helper with a loop twin (``guidance.kernels.COMPILED_TWINS``) by its twin.
    ``fused``: numba's parallel pipeline on one thread, for its loop fusion (module
    docstring)."""
    import numba

    _cache_dir()
    helpers = {}
    for name in fn.__code__.co_names:
        ref = fn.__globals__.get(name)
        if (isinstance(ref, types.FunctionType) and ref is not fn
                and ref.__module__.split(".")[0] in ("guidance", "sim")):
            helpers[name] = jit(COMPILED_TWINS.get(ref, ref), fused)
    if helpers or fused:
        fn = types.FunctionType(fn.__code__, {**fn.__globals__, **helpers}, fn.__name__,
                                fn.__defaults__, fn.__closure__)
        if fused:  # its own entry in numba's cache (keyed by the qualified name)
            fn.__qualname__ += "__fused"
    if fused:
        return numba.njit(cache=True, nogil=True, parallel=True)(fn)
    return numba.njit(cache=True, nogil=True)(fn)


@cache
def _cache_dir() -> Path:
    """Numba's cache, in a directory named by a hash of every source a kernel may inline.
    Numba checks only the compiled function's own file for changes; a kernel inlines its
    helpers from other modules, so an edit there would otherwise load stale machine code.
    Every edit or upgrade leaves the previous directory behind (a few to 30 MB): those not
    used for ``STALE_CACHE_S`` are removed; the one in use is touched."""
    import numba

    digest = hashlib.sha256(numba.__version__.encode())
    root = Path(__file__).resolve().parent.parent
    for src in sorted([*root.glob("guidance/*.py"), *root.glob("sim/*.py")]):
        digest.update(src.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = base / "formation-gcs" / "numba" / digest.hexdigest()[:16]
    numba.config.CACHE_DIR = str(path)
    path.mkdir(parents=True, exist_ok=True)
    os.utime(path)
    now_s = time.time()
    for other in path.parent.iterdir():
        try:
            stale = other != path and now_s - other.stat().st_mtime > STALE_CACHE_S
        except OSError:  # removed meanwhile by another process
            continue
        if stale and other.is_dir():
            shutil.rmtree(other, ignore_errors=True)
    return path
