"""The one place that sets numba options for every kernel.

``cache=True`` keeps compiled kernels between processes. fastmath is enabled without ``nnan`` and
``ninf`` because the Newton solvers test their iterates for NaN and Inf.

``error_model="numpy"``: a division by zero gives inf or NaN (integer: 0) as in numpy, which the
kernels and the instability guard test for, instead of numba's default of a Python
ZeroDivisionError. The default compiles a zero test and a raise into every division: a branch
per division, and a loop holding one is never vectorised by LLVM.

Reference counting. numba counts references to every array a function holds (its runtime,
NRT): an atomic increment and decrement per array argument and alias, at every call that LLVM
does not inline. Kernels only read and write the arrays they are given, so for them the count
is pure cost, and it is large where a hot loop calls a big helper with many arrays: a
particle's mesh rows (``geom_mesh._particle_range``, 30 arrays) paid about 290 ns per call in
reference counts alone, and two threads counting the same arrays contend for their cache lines.
Serial kernels are therefore compiled without it (numba's ``_nrt=False``); such a kernel cannot
allocate arrays, which the compiler reports. Parallel kernels keep it (their scheduling
allocates), as do serial kernels that allocate or call parallel ones (``refcounted=True``).

Calls with arrays. Even without reference counts, a call passes about 7 scalars per array
argument, and LLVM does not inline the larger helpers: hot helpers that take arrays are marked
``inline="always"`` (numba inlines them itself) where that was measured to pay. numba cannot do
so inside a ``prange`` loop (its array analysis fails), so a parallel kernel whose rows need
such helpers runs ``prange`` over chunks of rows, each chunk one serial function with the
helpers inlined (``geom_pairs._newton_rows``, ``geom_mesh._particle_range``,
``broadphase._search_range``). Scalar helpers with branches and several return statements are
not inlined by LLVM either: the per-particle rotation helpers of ``integrate`` are marked too
(the angular velocity of 6000 spheres went 44 -> 10 us), and so is the law's contact-point
mass (``law_hertz_mindlin.contact_point_mass``: the pebble bed's law pass 357 -> 331 us).
Scalar helpers pay for a call too: numba flattens tuple arguments, so the Newton solver's
helpers take some 50 scalars each, most of them through the stack. The contact functions on the
path of a warm contact are therefore inlined into ``geom_pairs._newton_rows``
(``geom_polysq.contact_polysq``, ``geom_sq.contact_sq``, ``midway_solve``'s dispatch, the
quadratic solve, ``contact_at``, ``overlap_at``): the pebble bed's warm contacts went 294 -> 156
ns with the quadratic solve (fifteenth session). The general solve and the shape functions stay
calls (several call sites each, and their ``pow`` dominate them). ``int(x)`` of a float is a call
to numba's ``int`` implementation as well: kernels cast with ``np.int64(x)``.


Unsigned indices. numba tests every signed array index for a negative value, to wrap it as
Python does. LLVM removes the test for a loop counter, but not for an index loaded from memory
(a contact row's particles, a particle's shape or material). The hot gathers therefore index
with ``np.uint64(...)`` of such values (they are never negative): the sphere pair pass of the
6000-sphere hopper ran 1.2-1.25 x faster so (twelfth session, a scratch copy of the pass). Beware numba's arithmetic:
uint64 with int64 gives int64 (and a test again), and a variable set to both types in different
branches is unified, so keep -1 sentinels and such out of the unsigned variables.

Serial twins. Entering a parallel loop costs about 1 us even on one thread (OpenMP; an empty
``prange(2)`` kernel called from a jitted loop: 0.9-1.2 us on one thread, 1.3 us on two), and a
sphere step enters seven. ``serial_twin(kernel)`` is the same kernel compiled without
``parallel``, every kernel it calls that is parallel, or calls one, replaced by its own twin
(``prange`` then runs as ``range``): the stepper runs its twin on one thread (``engine.forces``;
the 1500-body sphere and pebble beds 1.12 and 1.07 x faster, benchmarks/RESULTS.md, nineteenth
session). A twin must give the parallel compile's results bit for bit (the thread-count tests
compare them), which holds where the parallel loop's body calls a serial function or is plain
arithmetic on its own rows; a kernel whose serial compile was measured to differ keeps its
parallel compile in the twins (``twin=False``: ``geom_mesh``). A twin is a module attribute
named ``<name>_serial``, so numba caches it apart and ``engine.cached`` compiles it in a child
like any kernel."""

import numba
from numba.core.dispatcher import Dispatcher

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


def jit(func=None, *, refcounted=None, twin=True, **kwargs):
    """``numba.njit`` with the project's options; usable bare (``@jit``) or with overrides.

    ``refcounted``: keep numba's reference counting (module docstring); default True for
    ``parallel=True`` kernels and False for the others. ``twin=False``: a parallel kernel that
    ``serial_twin`` keeps parallel (module docstring).
    """
    options = {"cache": True, "fastmath": FASTMATH, "nogil": True, "error_model": "numpy"}
    options.update(kwargs)
    if refcounted is None:
        refcounted = bool(options.get("parallel", False))
    if not refcounted:
        options["_nrt"] = False
    if func is None:
        return lambda f: _mark(numba.njit(**options)(f), twin)
    return _mark(numba.njit(**options)(func), twin)


def _mark(kernel, twin):
    kernel.polysq_twin = twin
    return kernel


def serial_twin(kernel):
    """The serial twin of ``kernel`` (module docstring); the kernel itself where nothing it
    calls is parallel."""
    return _twin(kernel, {})


def _global_names(code):
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, type(code)):
            names |= _global_names(const)
    return names


def _twin(kernel, memo):
    if id(kernel) in memo:
        return memo[id(kernel)]
    memo[id(kernel)] = kernel  # while its callees are visited (no recursion in kernels)
    func = kernel.py_func
    options = dict(kernel.targetoptions)
    options.pop("nopython", None)  # implied by njit
    parallel = bool(options.pop("parallel", False))
    if parallel and not getattr(kernel, "polysq_twin", True):
        return kernel
    swap = {}
    for name in sorted(_global_names(func.__code__)):
        callee = func.__globals__.get(name)
        if isinstance(callee, Dispatcher):
            twin = _twin(callee, memo)
            if twin is not callee:
                swap[name] = twin
    if not (parallel or swap):
        return kernel
    module = func.__globals__  # the namespace of the kernel's module
    name = f"{func.__name__}_serial"
    twin = module.get(name)
    if twin is None:
        env = dict(module)
        env.update(swap)
        copy = type(func)(func.__code__, env, name, func.__defaults__, func.__closure__)
        copy.__qualname__ = name
        copy.__module__ = func.__module__
        copy.__doc__ = func.__doc__
        copy.__kwdefaults__ = func.__kwdefaults__
        twin = numba.njit(cache=True, **options)(copy)
        module[name] = twin
    memo[id(kernel)] = twin
    return twin
