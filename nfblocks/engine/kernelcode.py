"""Compiled code per block kind: each kernel of a :class:`~nfblocks.Block`
behind one C entry point, compiled once and cached on disk.

The compiled backend (:mod:`nfblocks.engine.plan`) never generates code per
loop.  What it needs of a block is one *entry* per kernel, a numba
``cfunc`` with the C signature

``int32 entry(double t, double *x, double *u, double *y, double *a,
int64 *I, int64 d)``

that reads the block's sizes and the places of its params and constants
from the integer descriptor ``I[d:]`` (``nx``, ``ni``, ``no``, then per
field an offset into the float data ``a`` or the integer data ``I`` and
the array's shape), builds the named tuple ``p`` the kernel expects, and
calls the kernel on ``x[:nx]``, ``u[:ni]`` and ``y[:no]``; it returns 0,
or 1 when the kernel raised.  Which data go where is decided by
:class:`Fields`, from the *types* of the block's params and constants:

=======================  ==================================================
field value              where the entry reads it
=======================  ==================================================
float                    ``a[I[d + k]]``
float64 array            a view of ``a`` at ``I[d + k]``, shape from ``I``
int                      ``I[d + k]`` itself
bool                     ``I[d + k] != 0``
integer array            a view of ``I`` (as int64), shape from ``I``
None, str, a tuple of    written into the entry's source (part of its
those and numbers,       cache key)
other arrays
=======================  ==================================================

So one entry serves every block of the same kind whose fields have the
same types -- any number of joints, partitions or regressor terms, any
gains -- and a loop is only a new arrangement of entries that exist.

Disk cache
----------
An entry is generated as a small module in ``kernels/`` of the nfblocks
cache (:func:`cache_info`), named by a hash of its source,
of the source files of the kernel and of everything it calls in the same
top-level package (followed through their globals), and of the numba,
Python and nfblocks versions -- never of an install path, so every
environment with the same versions shares the compiled code.  numba's own
cache (``cache=True``) keeps the machine code beside it; a module is
marked good (a ``.ok`` file) once its entry agreed with the Python kernel
on a random input.  The kernel is handed to the module as a global before
it runs, so kernels defined in a script (``__main__``) cache too; only
closures, lambdas and code without a source file compile in memory, once
per process.

Before compiling, one line on stderr says which kernels and about how
long (from the compile times recorded in the cache, else a default); the
times are recorded for the next estimate.

The driver (``_driver.py``, :func:`driver`), compiled with the
intrinsics of this module, is loaded from the same folder.  What an entry
is made of (:class:`Fields`, :class:`Data`, the entry's source) is in
``_entry_source.py``; the estimates, the status line and the helper
process of a batch of compiles in ``_kernel_jobs.py``; the cache folders
and :func:`cache_info`, :func:`cache_clear` in ``_codecache.py``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import threading
import time
import types as _pytypes

import numpy as np

from ._codecache import (_estimates, _record_time, _source_files, _write,
                         cache_clear, cache_info, kernels_dir)
from ._entry_source import Data, Fields, KernelError, _source
from ._kernel_jobs import _Helper, _estimate, _kernel_name, _status
from .compiled import _importable, _quiet_ssa_check

try:                                       # numba is a default dependency
    import numba
    from numba import types as _nt
except ImportError:                        # pragma: no cover - no numba
    numba = None

__all__ = ['Fields', 'Data', 'Entry', 'entries_for', 'entries_of',
           'KernelError', 'COMPILED', 'kernels_dir', 'cache_info',
           'cache_clear']

#: Version of the entry template (part of every cache key).
TEMPLATE_VERSION = 1

#: Number of entries compiled (not loaded from the disk cache) in this
#: process.
COMPILED = 0


# ---------------------------------------------------------------------------
# intrinsics used by the entries and the driver
# ---------------------------------------------------------------------------

if numba is not None:
    from llvmlite import ir as _ir
    from numba.core import cgutils as _cgutils
    from numba.extending import intrinsic as _intrinsic
    from numba.np.arrayobj import make_array as _make_array, \
        populate_array as _populate_array

    _F8P = _nt.CPointer(_nt.float64)
    _I8P = _nt.CPointer(_nt.int64)
    #: The C signature of every entry.
    ENTRY_SIG = _nt.int32(_nt.float64, _F8P, _F8P, _F8P, _F8P, _I8P,
                          _nt.int64)

    @_intrinsic
    def pview(typingctx, ptr, off, shape):
        """The C array of ``shape`` at ``ptr + off`` (``ptr`` a typed C
        pointer; no bounds, no owner): a view of the data behind an
        entry's pointers."""
        if not (isinstance(ptr, _nt.CPointer) and isinstance(
                off, _nt.Integer) and isinstance(shape, _nt.BaseTuple)
                and all(isinstance(s, _nt.Integer) for s in shape)):
            return None
        retty = _nt.Array(ptr.dtype, len(shape), 'C')

        def codegen(context, builder, sig, args):
            out = _make_array(retty)(context, builder)
            dims = [context.cast(builder, v, t, _nt.intp) for v, t in
                    zip(_cgutils.unpack_tuple(builder, args[2]),
                        sig.args[2])]
            itemsize = context.get_constant(
                _nt.intp, context.get_abi_sizeof(
                    context.get_data_type(retty.dtype)))
            strides, acc = [], itemsize
            for d in reversed(dims):
                strides.insert(0, acc)
                acc = builder.mul(acc, d)
            start = context.cast(builder, args[1], sig.args[1], _nt.intp)
            _populate_array(out, data=builder.gep(args[0], [start]),
                            shape=dims, strides=strides, itemsize=itemsize,
                            meminfo=None)
            return out._getvalue()

        return retty(ptr, off, shape), codegen

    @_intrinsic
    def call_entry(typingctx, fn, t, x, u, y, a, i, d):
        """Call the entry at address ``fn`` with the data at the integer
        addresses ``x``, ``u``, ``y``, ``a``, ``i`` and descriptor offset
        ``d``; its int32 status."""
        if not all(isinstance(v, _nt.Integer) for v in (fn, x, u, y, a, i,
                                                         d)):
            return None
        sig = _nt.int32(_nt.int64, _nt.float64, _nt.int64, _nt.int64,
                        _nt.int64, _nt.int64, _nt.int64, _nt.int64)

        def codegen(context, builder, sig_, args):
            dp = _ir.DoubleType().as_pointer()
            ip = _ir.IntType(64).as_pointer()
            fnty = _ir.FunctionType(_ir.IntType(32), [
                _ir.DoubleType(), dp, dp, dp, dp, ip, _ir.IntType(64)])
            ints = [context.cast(builder, v, t, _nt.int64)
                    for v, t in zip(args, sig_.args)]
            f = builder.inttoptr(ints[0], fnty.as_pointer())
            return builder.call(f, [
                context.cast(builder, args[1], sig_.args[1], _nt.float64),
                *[builder.inttoptr(v, dp) for v in ints[2:6]],
                builder.inttoptr(ints[6], ip), ints[7]])

        return sig, codegen

    @_intrinsic
    def int_array_at(typingctx, addr, n):
        """The int64 C array of ``n`` entries at the integer address
        ``addr`` (the plan's integer data, whose address the float data
        carries)."""
        if not (isinstance(addr, _nt.Integer) and isinstance(n, _nt.Integer)):
            return None
        retty = _nt.Array(_nt.int64, 1, 'C')

        def codegen(context, builder, sig, args):
            out = _make_array(retty)(context, builder)
            a64 = context.cast(builder, args[0], sig.args[0], _nt.int64)
            data = builder.inttoptr(a64, _ir.IntType(64).as_pointer())
            size = context.cast(builder, args[1], sig.args[1], _nt.intp)
            itemsize = context.get_constant(_nt.intp, 8)
            _populate_array(out, data=data, shape=[size], strides=[itemsize],
                            itemsize=itemsize, meminfo=None)
            return out._getvalue()

        return retty(addr, n), codegen
else:                                      # pragma: no cover - no numba
    pview = call_entry = int_array_at = ENTRY_SIG = None


# ---------------------------------------------------------------------------
# Entry modules
# ---------------------------------------------------------------------------

_LOCK = threading.RLock()
_ENTRIES = {}                  # key -> Entry (this process)
_MEMORY = {}                   # (id(fn), signature) -> (fn, Entry)


class Entry:
    """One compiled kernel entry.

    Attributes
    ----------
    address : int
        The C function's address.
    cfunc : numba CFunc
    cache : str
        ``'disk (warm)'``, ``'disk (new)'``, ``'disk (in process)'`` or
        ``'memory: <why>'``.
    seconds : float
        Time to compile or load it.
    """

    __slots__ = ('address', 'cfunc', 'cache', 'seconds')

    def __init__(self, cfunc, cache, seconds):
        self.cfunc, self.cache, self.seconds = cfunc, cache, seconds
        self.address = cfunc.address


def _why_not_cacheable(fn):
    """Why ``fn``'s entry cannot use the disk cache, or ''."""
    qual = getattr(fn, '__qualname__', '') or ''
    if '<' in qual:
        return f"{getattr(fn, '__module__', '?')}.{qual} is a closure or lambda"
    if getattr(fn, '__closure__', None):
        return f"{qual} is a closure"
    code = getattr(fn, '__code__', None)
    if code is None:
        return f"{fn!r} is not a Python function"
    if not os.path.isfile(code.co_filename):
        return f"{qual} has no source file ({code.co_filename})"
    return ''


def _key(fn, fields, source):
    from .._version import __version__
    h = hashlib.sha256(source.encode())
    h.update(f"{TEMPLATE_VERSION}|{numba.__version__}|{__version__}|"
             f"{sys.version}|{fn.__module__}|{fn.__qualname__}".encode())
    files = _source_files([fn])
    for path in sorted(files):             # contents only: not the path
        h.update(hashlib.sha256(files[path]).digest())
    with open(__file__, 'rb') as f:
        h.update(hashlib.sha256(f.read()).digest())
    return h.hexdigest()[:24]


def _load_module(modname, path, source, inject, cache):
    """Run the generated ``source`` as module ``modname`` (from its file
    ``path``, so numba's cache locates it; in memory when None) with the
    globals ``inject`` and ``_INJECTED_CACHE = cache`` set first."""
    mod = _pytypes.ModuleType(modname)
    mod.__file__ = path or f'<{modname}>'
    mod.__dict__.update(inject)
    mod.__dict__['_INJECTED_CACHE'] = bool(cache)
    code = compile(source, path or f'<{modname}>', 'exec')
    sys.modules[modname] = mod
    try:
        exec(code, mod.__dict__)
    except BaseException:
        sys.modules.pop(modname, None)
        raise
    return mod


def _lookup(fn, fields, role):
    """``(key, source, path or None, why_memory, entry or None)``."""
    source = _source(fields, role)
    why = _why_not_cacheable(fn)
    if why:
        hit = _MEMORY.get((id(fn), fields.signature, role))
        if hit is not None and hit[0] is fn:
            return None, source, None, why, hit[1]
        return None, source, None, why, None
    key = _key(fn, fields, source)
    ent = _ENTRIES.get(key)
    path = os.path.join(kernels_dir(), f"_nfblocks_kernel_{key}.py")
    return key, source, path, '', ent


def entries_for(block, *, status=True):
    """``(update entry or None, output entry or None)`` of ``block``,
    compiling what is not cached (one line on stderr first, when
    ``status``).

    Raises
    ------
    KernelError
        numba cannot compile a kernel, or the compiled kernel disagrees
        with the Python one.
    """
    return entries_of([block], status=status)[0]


def entries_of(blocks, *, status=True, stream=None, how=None, also=None):
    """:func:`entries_for` of several blocks, with one status line for all
    the kernels to compile; ``how``, a list, gets where each entry came
    from this time (``'disk (in process)'`` for one already loaded, else
    the entry's ``cache``).

    When several kernels are to compile and the machine has more than one
    core, a helper process compiles part of them into the disk cache
    while this one compiles the rest (and runs ``also()``, the driver's
    load, meanwhile); ``$NFBLOCKS_COMPILE_JOBS=1`` turns the helper off.
    Kernels a helper cannot import by name (closures, ``__main__``)
    compile here; a helper that fails leaves its share to this process.
    """
    if numba is None:
        raise KernelError("numba is not installed")
    plans = []
    todo = []                              # what is not compiled yet
    for block in blocks:
        fields = Fields(block)
        upd, out = block.kernels
        row = []
        for role, fn in (('update', upd), ('output', out)):
            if fn is None:
                row.append(None)
                continue
            look = _lookup(fn, fields, role)
            key, source, path, why, ent = look
            if ent is None and not (path and _warm(path)):
                todo.append((block, role, fn, look))
            row.append((role, fn, fields, look))
        plans.append((block, row))
    share, seconds = _partition(todo, also is not None)
    if todo and status:
        _status(todo, seconds, stream)
    helper, elsewhere = _Helper.start(share)
    if also is not None:
        also()
    try:
        out = []
        for block, row in plans:
            got = []
            for item in row:
                if item is None:
                    got.append(None)
                    continue
                role, fn, fields, look = item
                if (id(block), role) in elsewhere:
                    got.append(item)           # loaded once the helper ends
                    continue
                got.append(_got(block, item, how))
            out.append(got)
        if helper is not None:
            helper.wait()
        for got, (block, _) in zip(out, plans):
            for i, item in enumerate(got):
                if isinstance(item, tuple):
                    got[i] = _got(block, item, how)
    finally:
        if helper is not None:
            helper.stop()
    return [tuple(g) for g in out]


def _got(block, item, how):
    role, fn, fields, look = item
    ent = _entry(block, role, fn, fields, look)
    if how is not None:
        how.append(ent.cache if look[4] is None or
                   ent.cache.startswith('memory') else 'disk (in process)')
    return ent


def _jobs():
    try:
        jobs = int(os.environ.get('NFBLOCKS_COMPILE_JOBS', '0'))
    except ValueError:
        jobs = 0
    if jobs <= 0:
        jobs = min(2, os.cpu_count() or 1)
    return jobs


#: Seconds a helper process takes to start (Python, numba, nfblocks) and
#: the least it must save to be started.
HELPER_START, HELPER_GAIN = 3.5, 1.5


def _partition(todo, driver_pending):
    """``(share, seconds)``: the ``[(block, role)]`` a helper compiles
    (largest first to the less loaded side; only kernels importable by
    name, with a disk cache) and the estimated wall time of it all."""
    est = _estimates()
    ours = driver = 2.5 if driver_pending and not _driver_warm() else 0.0
    if not todo:
        return [], 0.0
    secs = {id(it): _estimate(est, it[2]) for it in todo}
    if len(todo) < 2 or _jobs() < 2:
        return [], ours + sum(secs.values())
    theirs = HELPER_START
    share = []
    items = sorted(todo, key=lambda it: -secs[id(it)])
    for it in items:
        block, role, fn, look = it
        e = secs[id(it)]
        if look[2] is not None and not _importable(fn) and theirs < ours:
            share.append((block, role))
            theirs += e
        else:
            ours += e
    sequential = driver + sum(secs.values())
    if not share or max(ours, theirs) > sequential - HELPER_GAIN:
        return [], sequential              # a helper would not pay
    return share, max(ours, theirs)


def _driver_warm():
    return bool(_DRIVER)


def _helper_main():
    """The helper process: compile the pickled ``[(block, role)]`` of its
    stdin into the disk cache."""
    import pickle
    share = pickle.loads(sys.stdin.buffer.read())
    for block, role in share:
        fn = block.kernels[0 if role == 'update' else 1]
        fields = Fields(block)
        _entry(block, role, fn, fields, _lookup(fn, fields, role))


def _warm(path):
    return os.path.exists(path) and os.path.exists(path[:-3] + '.ok')


def _entry(block, role, fn, fields, look):
    global COMPILED
    key, source, path, why, ent = look
    if ent is not None:
        return ent
    t0 = time.perf_counter()
    with _LOCK:
        if key is not None:
            ent = _ENTRIES.get(key)
            if ent is not None:
                return ent
            warm = _warm(path)
            modname = f"_nfblocks_kernel_{key}"
            try:
                os.makedirs(os.path.dirname(path), exist_ok=True)
                _write(path, source)
            except OSError as exc:
                why = f"cache folder not writable ({exc})"
        if key is None or why:
            modname = f"_nfblocks_kernel_mem{len(_MEMORY)}"
            path = None
            warm = False
        try:
            with _quiet_ssa_check():
                mod = _load_module(modname, path, source,
                                   {'_INJECTED_K': fn}, path is not None)
        except Exception as exc:
            first = str(exc).strip().splitlines()
            raise KernelError(
                f"numba cannot compile the {role} kernel of block "
                f"{block.name!r} ({type(exc).__name__}: "
                f"{first[0] if first else ''})") from None
        cf = mod.entry
        seconds = time.perf_counter() - t0
        if path is None:
            ent = Entry(cf, f"memory: {why}", seconds)
        else:
            ent = Entry(cf, 'disk (warm)' if warm else 'disk (new)',
                        seconds)
        if not warm:
            check(block, role, fn, fields, ent)
            COMPILED += 1
            _record_time(_kernel_name(fn), time.perf_counter() - t0)
            if path is not None:
                try:
                    open(path[:-3] + '.ok', 'w').close()
                except OSError:
                    pass
        if path is None:
            _MEMORY[(id(fn), fields.signature, role)] = (fn, ent)
        else:
            _ENTRIES[key] = ent
        return ent


def check(block, role, fn, fields, ent):
    """Compare ``ent`` with the Python kernel ``fn`` at a random input
    (KernelError when they disagree)."""
    from ..blocks._block import kernels_agree, probe
    t, x, u = probe(block)
    size = block.nstates if role == 'update' else block.noutputs
    ref = np.zeros(size)
    try:
        # both at the defaults (block.p holds the params of the block's last
        # python-control or scheduled run)
        fn(t, x.copy(), u.copy(), block.param_tuple(None), ref)
    except Exception:                        # the Python kernel itself
        return                               # raises: nothing to compare
    vals = dict(block.param_values(None))
    vals.update(block.constants)
    data = Data()
    d = data.descriptor(block, fields, vals)
    a = np.append(data.float_array(), 0.0)
    I = data.finish()
    y = np.zeros(size + 1)
    import ctypes
    dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64)
    st = ent.cfunc.ctypes(t, x.ctypes.data_as(dp), u.ctypes.data_as(dp),
                          y.ctypes.data_as(dp), a.ctypes.data_as(dp),
                          I.ctypes.data_as(ip), d)
    if st != 0 or not kernels_agree(ref, y[:size]):
        raise KernelError(f"the compiled {role} kernel of block "
                          f"{block.name!r} disagrees with the Python one")


# ---------------------------------------------------------------------------
# The driver
# ---------------------------------------------------------------------------

_DRIVER = []
_DRIVER_LOCK = threading.RLock()


def driver():
    """The driver module (compiled once per install and version; loaded
    from the cache folder, where numba keeps its machine code)."""
    if _DRIVER:
        return _DRIVER[0]
    with _DRIVER_LOCK:
        if _DRIVER:
            return _DRIVER[0]
        here = os.path.join(os.path.dirname(__file__), '_driver.py')
        with open(here, 'rb') as fh:
            src = fh.read()
        import numba
        from .._version import __version__
        h = hashlib.sha256(src)
        h.update(f"{numba.__version__}|{__version__}|{sys.version}".encode())
        kc = os.path.join(os.path.dirname(__file__), 'kernelcode.py')
        with open(kc, 'rb') as fh:
            h.update(fh.read())
        key = h.hexdigest()[:24]
        modname = f"_nfblocks_driver_{key}"
        path = os.path.join(kernels_dir(), f"{modname}.py")
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            _write(path, src.decode())
        except OSError:
            path = here                    # numba caches next to it
        spec = importlib.util.spec_from_file_location(modname, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[modname] = mod
        spec.loader.exec_module(mod)
        _DRIVER.append(mod)
        return mod
