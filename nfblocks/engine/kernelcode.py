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
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import threading
import time
import types as _pytypes

import numpy as np

from .compiled import (_importable, _quiet_ssa_check, _source_files, _write,
                       reachable)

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


class KernelError(Exception):
    """A kernel cannot be compiled into an entry (the message says why)."""


def kernels_dir():
    """The folder of the entry modules: ``kernels/`` in the nfblocks cache
    (``$NFBLOCKS_CACHE_DIR``, else ``$XDG_CACHE_HOME/nfblocks``, else
    ``~/.cache/nfblocks``)."""
    from .._cache import cache_root
    return str(cache_root() / 'kernels')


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
# Fields: where each param and constant of a block lives
# ---------------------------------------------------------------------------

_FLOAT, _FARRAY, _INT, _BOOL, _IARRAY, _BAKED = 'f', 'F', 'i', 'b', 'I', 'c'


def _kind(value, where):
    """``(kind, ndim)`` of one field value (see the module docstring)."""
    if isinstance(value, (bool, np.bool_)):
        return _BOOL, 0
    if isinstance(value, (int, np.integer)):
        return _INT, 0
    if isinstance(value, (float, np.floating)):
        return _FLOAT, 0
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return _kind(value.item(), where)
        if value.dtype == np.float64:
            return _FARRAY, value.ndim
        if value.dtype.kind in 'iu' and value.dtype.itemsize <= 8 and (
                value.dtype.kind == 'i' or value.dtype.itemsize < 8):
            return _IARRAY, value.ndim
        if value.dtype.kind in 'biuf':
            return _BAKED, value.ndim
        raise KernelError(f"{where} is an array of dtype {value.dtype}")
    _literal(value, where)                 # raises for what cannot be baked
    return _BAKED, 0


def _literal(value, where):
    """Source of a constant value written into an entry."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, str, int)):
        return repr(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else \
            f"float({repr(value)!r})"
    if isinstance(value, tuple):
        inner = ', '.join(_literal(v, where) for v in value)
        return f"({inner},)" if value else '()'
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        dt = arr.dtype.newbyteorder('<').str
        arr = arr.astype(dt)
        return (f"_const_array({arr.tobytes().hex()!r}, {dt!r}, "
                f"{tuple(arr.shape)!r})")
    raise KernelError(f"{where} is a {type(value).__name__}, which compiled "
                      f"code cannot hold")


class Fields:
    """The layout of one block's kernel tuple ``p``: each field's kind
    (module docstring), and the values written into the entry.

    Parameters
    ----------
    block : nfblocks.Block

    Attributes
    ----------
    names : tuple of str
        The fields (params, then constants).
    kinds : tuple of (str, int)
        ``(kind, ndim)`` per field.
    baked : dict
        ``{name: source}`` of the values written into the entry.
    signature : tuple
        What an entry is compiled for (with the kernel).
    """

    def __init__(self, block):
        self.names = tuple(block._fields)
        p = block.p
        kinds, baked = [], {}
        for name in self.names:
            value = getattr(p, name)
            where = f"field {name!r} of block {block.name!r}"
            kind = _kind(value, where)
            if kind[0] == _BAKED:
                baked[name] = _literal(value, where)
            kinds.append(kind)
        self.kinds = tuple(kinds)
        self.baked = baked
        self.signature = (self.names, self.kinds,
                          tuple(sorted(baked.items())))

    def expressions(self):
        """The source of each field's value in the entry (``d`` the
        descriptor offset, the field descriptors after the three sizes)."""
        out, k = [], 3
        for name, (kind, ndim) in zip(self.names, self.kinds):
            if kind == _BAKED:
                out.append(f"B_{name}")
                continue
            if kind == _FLOAT:
                out.append(f"ap[ip[d + {k}]]")
                k += 1
            elif kind == _INT:
                out.append(f"ip[d + {k}]")
                k += 1
            elif kind == _BOOL:
                out.append(f"ip[d + {k}] != 0")
                k += 1
            else:
                base = 'ap' if kind == _FARRAY else 'ip'
                shape = ', '.join(f"ip[d + {k + 1 + j}]" for j in range(ndim))
                out.append(f"_pview({base}, ip[d + {k}], ({shape},))")
                k += 1 + ndim
        return out

    def pack(self, values, data):
        """Append the block's field descriptors to ``data`` (a
        :class:`Data`): floats (params and float constants) to its float
        area, integers and integer arrays to its integer area."""
        for name, (kind, ndim) in zip(self.names, self.kinds):
            v = values[name]
            if kind == _BAKED:
                continue
            if kind == _FLOAT:
                data.ints.append(data.float_slot(float(v)))
            elif kind == _INT:
                data.ints.append(int(v))
            elif kind == _BOOL:
                data.ints.append(1 if v else 0)
            elif kind == _FARRAY:
                arr = np.asarray(v, dtype=float)
                data.ints.append(data.float_slot(arr.reshape(-1)))
                data.ints.extend(int(s) for s in arr.shape)
            else:
                arr = np.asarray(v)
                data.int_array(arr)
                data.ints.extend(int(s) for s in arr.shape)


class Data:
    """The float and integer data of a plan while it is laid out.

    Parameters
    ----------
    fbase : int
        Where the float area starts in the final ``a``.
    """

    def __init__(self, fbase=0):
        self.fbase = fbase
        self.floats = []                   # chunks (float or 1-D array)
        self.nfloat = 0
        self.ints = []
        self._arrays = []                  # (index in ints, int64 array)

    def float_slot(self, value):
        """Append a float or a 1-D float array; its offset in ``a``."""
        off = self.fbase + self.nfloat
        self.floats.append(value)
        self.nfloat += 1 if np.ndim(value) == 0 else np.size(value)
        return off

    def int_array(self, arr):
        """Append a reference to an integer array (laid out after the
        descriptors by :meth:`finish`)."""
        self._arrays.append((len(self.ints),
                             np.asarray(arr).astype(np.int64).reshape(-1)))
        self.ints.append(-1)

    def descriptor(self, block, fields, values):
        """Append the descriptor of ``block`` (``nx, ni, no`` then its
        fields); its offset in ``I``."""
        d = len(self.ints)
        self.ints.extend((block.nstates, block.ninputs, block.noutputs))
        fields.pack(values, self)
        return d

    def float_array(self):
        """The float area as one array."""
        out = np.empty(self.nfloat)
        k = 0
        for chunk in self.floats:
            if np.ndim(chunk) == 0:
                out[k] = chunk
                k += 1
            else:
                out[k:k + chunk.size] = chunk
                k += chunk.size
        return out

    def finish(self):
        """The integer data ``I`` (int64): the integers, then the integer
        arrays, the references patched."""
        ints = list(self.ints)
        pos = len(ints)
        for idx, arr in self._arrays:
            ints[idx] = pos
            pos += arr.size
        parts = [np.array(ints, dtype=np.int64)] + [a for _, a in
                                                    self._arrays]
        return np.concatenate(parts) if len(parts) > 1 else parts[0]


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


def _source(fields, role):
    """The entry module's source (``K`` the kernel, injected)."""
    exprs = fields.expressions()
    ptuple = f"_P({', '.join(exprs)}{',' if len(exprs) == 1 else ''})"
    baked = [f"B_{name} = {src}" for name, src in fields.baked.items()]
    return '\n'.join([
        '"""Generated by nfblocks.engine.kernelcode (do not edit)."""',
        "import numba as _numba",
        "from numba import carray as _carray",
        "from nfblocks.engine.kernelcode import ENTRY_SIG as _SIG, "
        "pview as _pview",
        "from nfblocks.engine.compiled import _const_array",
        "from nfblocks.blocks._block import _tuple_type",
        "",
        "K = _INJECTED_K           # the kernel, set before this module runs",
        "CACHE = _INJECTED_CACHE   # numba's disk cache, set likewise",
        f"_P = _tuple_type({fields.names!r})",
        *baked,
        "_K = _numba.njit(nogil=True, cache=False)(K)",
        "",
        "",
        "@_numba.cfunc(_SIG, cache=CACHE)",
        "def entry(t, xp, up, yp, ap, ip, d):",
        "    x = _carray(xp, (ip[d],))",
        "    u = _carray(up, (ip[d + 1],))",
        f"    y = _carray(yp, (ip[d + {0 if role == 'update' else 2}],))",
        f"    p = {ptuple}",
        "    try:",
        "        _K(t, x, u, p, y)",
        "    except Exception:",
        "        return 1",
        "    return 0",
        "",
    ])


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


_TIMES_FILE = 'compile_times.json'


def _estimates():
    try:
        with open(os.path.join(kernels_dir(), _TIMES_FILE)) as fh:
            data = json.load(fh)
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _record_time(name, seconds):
    folder = kernels_dir()
    path = os.path.join(folder, _TIMES_FILE)
    data = _estimates()
    data[name] = round(float(seconds), 3)
    try:
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, 'w') as fh:
            json.dump(data, fh, indent=0, sort_keys=True)
        os.replace(tmp, path)
    except OSError:
        pass


def _code_size(fn):
    """Lines of source of ``fn`` and of the functions it calls
    (:func:`~nfblocks.engine.compiled.reachable`): what numba will
    type."""
    import inspect
    lines = 0
    for obj in reachable([fn], modules=False):
        try:
            lines += len(inspect.getsourcelines(obj)[0])
        except (OSError, TypeError):
            lines += 20
    return lines


def _estimate(est, fn):
    """Seconds to compile ``fn``: as last recorded, else from the size of
    its code (about 0.4 s plus 0.03 s a line, measured on the bundled
    kernels)."""
    name = _kernel_name(fn)
    if name in est:
        return est[name]
    return 0.4 + 0.03 * _code_size(fn)


def _kernel_name(fn):
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', fn)}"


def _status(todo, seconds, stream=None):
    """The one line before compiling the kernels ``todo`` (``[(block,
    role, kernel, lookup)]``), about ``seconds`` in all."""
    stream = sys.stderr if stream is None else stream
    names = sorted({getattr(fn, '__name__', str(fn)) for _, _, fn, _ in todo})
    blocks = sorted({b.name for b, _, _, _ in todo})
    print(f"nfblocks: compiling {len(todo)} block kernel"
          f"{'s' if len(todo) != 1 else ''} "
          f"({', '.join(names)}) of blocks {', '.join(blocks)}, about "
          f"{seconds:.0f} s; once per kind and install, cached in "
          f"{kernels_dir()}", file=stream, flush=True)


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


class _Helper:
    """A process that compiles a share of the kernels into the disk
    cache (``python -c`` with the blocks pickled on its stdin: it imports
    nothing of the user's script)."""

    def __init__(self, proc):
        self.proc = proc

    @classmethod
    def start(cls, share):
        """``(helper or None, {(id(block), role)} it compiles)``."""
        if not share:
            return None, set()
        import pickle
        import subprocess
        try:
            payload = pickle.dumps([(b, r) for b, r in share])
        except Exception:                  # a block that does not pickle
            return None, set()
        try:
            proc = subprocess.Popen(
                [sys.executable, '-c',
                 'from nfblocks.engine.kernelcode import _helper_main; '
                 '_helper_main()'],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL)
            proc.stdin.write(payload)
            proc.stdin.close()
        except OSError:
            return None, set()
        return cls(proc), {(id(b), r) for b, r in share}

    def wait(self):
        try:
            self.proc.wait()
        except KeyboardInterrupt:
            self.stop()
            raise

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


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
    from . import plan
    return bool(plan._DRIVER)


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
# The cache folder as a whole
# ---------------------------------------------------------------------------

def _folder_stats(path):
    files = size = 0
    for root, _, names in os.walk(path):
        for name in names:
            try:
                size += os.path.getsize(os.path.join(root, name))
                files += 1
            except OSError:
                pass
    return files, size


def cache_info():
    """What the compiled-code cache holds.

    Returns
    -------
    dict
        ``root`` (the folder), and for ``kernels`` (the block kernel
        entries and the driver, :mod:`nfblocks.engine.kernelcode`) and
        ``compiled`` (the per-loop modules of ``backend='compiled-inline'``):
        ``path``, ``modules`` (generated modules marked good), ``files``
        and ``bytes`` (everything in the folder, numba's machine code
        included); ``kernels`` also lists ``entries``: ``{kernel: compile
        seconds}`` as last recorded.

    Examples
    --------
    >>> import nfblocks.engine.kernelcode as kc
    >>> sorted(kc.cache_info())
    ['compiled', 'kernels', 'root']
    """
    from .._cache import cache_root
    root = cache_root()
    out = {'root': str(root)}
    for key in ('kernels', 'compiled'):
        path = root / key
        files, size = _folder_stats(path)
        try:
            mods = sum(1 for n in os.listdir(path) if n.endswith('.ok'))
        except OSError:
            mods = 0
        out[key] = {'path': str(path), 'modules': mods, 'files': files,
                    'bytes': size}
    out['kernels']['entries'] = _estimates()
    return out


def cache_clear():
    """Empty the compiled-code cache (``kernels/`` and ``compiled/`` of the
    nfblocks cache; built FMUs are left alone); the number of files
    removed.  Code loaded in this process stays loaded."""
    import shutil
    from .._cache import cache_root
    root = cache_root()
    removed = 0
    for key in ('kernels', 'compiled'):
        path = root / key
        removed += _folder_stats(path)[0]
        shutil.rmtree(path, ignore_errors=True)
    return removed
