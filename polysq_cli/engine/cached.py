"""Kernels called from Python only as loaded from numba's cache (``CacheLoaded``)."""

from __future__ import annotations

import contextlib
import hashlib
import pickle
import subprocess
import sys
import warnings
from pathlib import Path


class CacheLoaded:
    """Call a cached kernel only as loaded from numba's cache, never as compiled in this process.

    With numba 0.68 a kernel that calls other kernels (``kernels.stepper.run_steps``) gives
    results that differ in the last bits between the process that compiled it and processes that
    load it from the cache (fresh compile and cache load are each consistent). A run resumed in
    another process, or compared with one, would then not be bit-identical. This wrapper compiles
    a signature that is not in the cache in a child process, which writes it to the cache, and
    loads it here from the cache, so that every process runs the same machine code. Where the
    cache cannot be written (the child fails or the load still misses), it compiles here: every
    process then compiles, which is consistent too.
    """

    def __init__(self, dispatcher):
        self.dispatcher = dispatcher

    def __call__(self, *args):
        d = self.dispatcher
        if d.overloads:  # compiling is disabled once a signature is loaded: a new one raises
            try:
                return d(*args)
            except TypeError:
                sig = tuple(d.typeof_pyval(a) for a in args)
                if sig in d.overloads:
                    raise
        else:
            sig = tuple(d.typeof_pyval(a) for a in args)
        self.load(sig)
        return d(*args)

    def load(self, sig: tuple) -> None:
        """Make ``sig`` callable, from the cache (compiled there by a child if missing)."""
        d = self.dispatcher
        d.disable_compile(False)
        try:
            if sig not in d.overloads and not _in_cache(d, sig):
                with _compile_lock(d):
                    # Another process may have compiled it while this one waited for the lock.
                    if not _in_cache(d, sig):
                        _compile_in_child(d, sig)
            d.compile(sig)  # loads it from the cache
        finally:
            if d.signatures:
                d.disable_compile()


def _in_cache(dispatcher, sig: tuple) -> bool:
    """Whether numba's cache index holds ``sig`` for the kernel's current source, read from the
    index alone (``Cache.load_overload`` would also load and link the code, which the
    ``compile`` that follows does again)."""
    cache = dispatcher._cache
    if not hasattr(cache, "_cache_file"):
        return True  # a kernel without a cache: nothing a child could write, compile here
    key = cache._index_key(sig, dispatcher.targetctx.codegen())
    return key in cache._cache_file._load_index()


@contextlib.contextmanager
def _compile_lock(dispatcher):
    """An exclusive lock on the kernel in its cache folder, held while a child compiles it, so
    that processes started together (a sweep's cases, the test suite and its warm-up,
    ``engine.warm``) compile a missing kernel once: the others wait, then load it. No lock
    where the folder cannot be written or ``fcntl`` is missing (each process then compiles)."""
    try:
        import fcntl
        folder = Path(dispatcher._cache._cache_path)
        handle = open(folder / f"{dispatcher.py_func.__qualname__}.compile-lock", "a")
    except (AttributeError, ImportError, OSError):
        yield
        return
    with handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


_CHILD = """
import importlib, pickle, sys
path, module, name, sig = pickle.load(sys.stdin.buffer)
sys.path[:] = path
getattr(importlib.import_module(module), name).compile(sig)
"""


def _compile_in_child(dispatcher, sig: tuple) -> None:
    """Compile ``sig`` of ``dispatcher`` in a child Python (same interpreter, path and
    environment), which saves it to numba's cache."""
    func = dispatcher.py_func
    job = pickle.dumps((sys.path, func.__module__, func.__qualname__, sig))
    done = subprocess.run([sys.executable, "-c", _CHILD], input=job, capture_output=True)
    if done.returncode != 0:
        tail = done.stderr.decode(errors="replace").strip().splitlines()[-1:] or ["?"]
        warnings.warn(f"compiling {func.__qualname__} in a child process failed ({tail[0]}); "
                      "compiling here: results may differ in the last bits from processes that "
                      "load it from numba's cache", RuntimeWarning, stacklevel=4)


def refresh_kernel_cache(package: str = "polysq_cli.kernels") -> bool:
    """Drop every cached kernel of ``package`` when any of its source files changed.

    numba checks a cache entry only against the source file of the kernel itself, not against
    the kernels it calls from other files: after an edit of ``law_hertz_mindlin.py`` the cached
    ``stepper.run_steps`` would still run the old law. A digest of all the package's sources is
    kept beside numba's cache index; when it differs, every kernel's cache index in the package
    is emptied (they recompile on their next call) and the digest is stored. Call it before any
    kernel runs. Returns True when it dropped the caches. A cache folder that cannot be written
    is left alone (numba then compiles every process anyway).
    """
    import importlib
    import pkgutil

    from numba.core.dispatcher import Dispatcher

    pkg = importlib.import_module(package)
    folder = Path(pkg.__file__).parent
    sha = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        sha.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    digest = sha.hexdigest()
    kernels = []
    for info in pkgutil.iter_modules([str(folder)]):
        module = importlib.import_module(f"{package}.{info.name}")
        kernels += [obj for obj in vars(module).values()
                    if isinstance(obj, Dispatcher) and hasattr(obj._cache, "_cache_path")]
    if not kernels:
        return False
    stamp = Path(kernels[0]._cache._cache_path) / "polysq-kernel-sources.sha256"
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for kernel in kernels:
            kernel._cache.flush()
        stamp.write_text(digest)
    except OSError:
        return False
    return True
