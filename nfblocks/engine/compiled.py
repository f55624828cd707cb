"""The compiled backend: one generated numba module per loop, integrated by
CyRK's C++ solvers.

:func:`compile_loop` reads a loop through :mod:`nfblocks.engine.graph`
(nested interconnects flattened into their leaves, the maps
``U = A Y + B u`` and ``y = Cy Y + Dy u``, the evaluation order of
:func:`~nfblocks.engine.scheduled.compile_interconnect`), and generates the
source of **one Python module** that evaluates the whole loop in compiled
code:

``rhs(dy, t, y, args)``
    a numba ``cfunc`` with CyRK's diffeq signature
    ``void(double*, double, double*, double*)``: it counts the evaluation,
    caps the time at ``tcap``, interpolates the external inputs, builds
    every block's named tuple ``p`` from ``args``, evaluates the leaf
    outputs in schedule order into a workspace, gathers each leaf's inputs
    with literal index and gain code, and calls the update kernels into
    ``dy``;
``rhs_impl(dy, t, x, args, u)``, ``out_impl(t, x, u, args, y)``
    the same evaluation over arrays with a given input (the cfunc wraps
    ``rhs_impl``); ``out(t, x, args, y)`` interpolates the inputs from
    ``args`` first, ``outputs_all`` loops ``out_impl`` over the columns of
    a time grid.

numba inlines the kernels into ``rhs_impl`` and ``out_impl`` at its IR
level, and those into the cfunc and ``outputs_all``
(``nfblocks.blocks._block._njit``), so LLVM optimises each entry point as
one function: the blocks' sizes and other constants fold into it, and a
kernel call costs no argument passing or reference counting.  The views of
``args`` (params, workspace) and of the states are made by an intrinsic
that writes pointer, shape and strides directly (no slice clamping, no
runtime reshape call).

Every leaf must be an :class:`nfblocks.Block` whose kernels numba compiles
(:func:`nfblocks.blocks._block.jit_kernels`) or a continuous-time
`control.StateSpace` (summing junctions, gains, transfer functions
converted by `control.interconnect`), whose A, B, C, D are written into the
generated code as literal sums over its nonzero entries (a summing junction
becomes ``W[5] = W[0] - W[3]``).
Anything else raises :class:`NotCompilable` naming the leaf and the reason.

This is ``backend='compiled-inline'``.  One limit follows from the
inlining: numba's ``try``/``except`` does not catch an exception raised
inside a kernel inlined at its IR level, so a kernel that raises during
the integration is reported on stderr ("Exception ignored") and the run
goes on with what the kernel left in its output.  ``backend='compiled'``
(:mod:`nfblocks.engine.plan`) calls each kernel as a function of its own,
catches it, and stops the run with a :class:`~nfblocks.SimulationError`.

The ``args`` vector
-------------------
One float64 vector carries everything that may change between runs, so a
loop compiles once per *structure*:

==================  =========================================================
slots               content
==================  =========================================================
``0``               evaluation counter (``nfev``), incremented by ``rhs``
``1``               ``tcap``: blocks are evaluated at ``min(t, tcap)``
``2``               ``nt``, the length of the input grid (1: constant)
``3``, ``4``        set by ``rhs`` when a kernel raised (flag, time): the
                    backend then reports a failure instead of a result
params              each block's params in field order (scalars, then
                    arrays flattened in C order); the generated code makes
                    views of them (``_view``), never copies
workspace           leaf outputs ``Y``, gathered leaf inputs, a zero input,
                    the interpolated external input ``u``
grid                ``nt`` times, then the ``ninputs x nt`` values (row per
                    input), interpolated as :func:`nfblocks.simulate` does:
                    ``idx = clip(searchsorted(grid, t, 'left'), 1, nt - 1)``
                    and a linear weight
==================  =========================================================

A block's *constants* are structure: they are written into the generated
module (module-level arrays and numbers, exact), and the module defines the
named-tuple classes (same field names as the blocks' own) the kernels
receive.  Params are packed by :meth:`CompiledLoop.pack` from a
python-control params dict merged over the blocks' defaults exactly as
``InterconnectedSystem._update_params`` merges them, so changing ``Kp``
between runs compiles nothing (:data:`COMPILE_COUNT` counts the modules
built in this process).

Disk cache
----------
The generated source is written to ``$NFBLOCKS_CACHE_DIR/compiled`` (else
``~/.cache/nfblocks/compiled``) under a name hashed from the source, the
numba, nfblocks and Python versions and the source files of the kernels'
modules; it is imported by path and every function carries numba's
``cache=True``, so a new process that meets a loop structure it has seen
loads machine code instead of compiling (a warm start skips the numba check
of the kernels too, since a module is marked good only after it passed).
Kernels are referenced by ``module.qualname`` imports; a kernel that is not
importable by name (a closure, a lambda, a function of ``__main__``) makes
the loop compile in memory, without the disk cache: the result's ``cache``
attribute says which and why.

Integrator
----------
:class:`CompiledBackend` integrates with CyRK (``CyRK.nb``: C++ ports of
scipy's RK23, RK45, DOP853, Radau, BDF and LSODA), called through its ctypes
C API with the address of the generated cfunc: no Python runs during a
segment, and no copy of scipy's code is kept here.  CyRK's explicit Runge-
Kutta methods follow scipy's algorithms (tableaux, initial step, error norm,
step control, dense output at ``t_eval``), so RK45 and DOP853 give
``scipy.integrate.solve_ivp``'s states over the same right-hand side to
round-off, with the same number of evaluations.  One exception: an
external input whose piecewise-linear grid has kinks *inside* a segment
(e.g. a sampled sine) makes both step-size controllers sensitive to the
last bit of the error estimate (which CyRK and numpy sum in different
orders), so their step sequences drift apart and the results agree only to
the solvers' own accuracy there.  Implicit methods (Radau, BDF, LSODA)
differ from scipy's in their Newton iteration and Jacobian estimates and
agree to the tolerance only.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import math
import os
import sys
import threading
import warnings

import numpy as np
from control.statesp import StateSpace

from . import _cyrk_backend
from . import graph as _graph
from ._codecache import _file_bytes, _source_files, _write, cache_dir
from ._cyrk_backend import (CyRKBackend, NotCompilable, _NT, _TCAP, _cyrk,
                            _leaf_params, input_grid)
from ._inline_codegen import _Codegen, _Layout
from ..blocks._block import Block

try:                                       # numba is a default dependency
    import numba
except ImportError:                        # pragma: no cover - no numba
    numba = None

__all__ = ['available', 'compile_loop', 'CompiledLoop', 'CompiledBackend',
           'CyRKBackend',
           'NotCompilable', 'METHODS', 'cache_dir', 'COMPILE_COUNT']

#: Number of loop modules generated and loaded in this process (a params
#: change between runs does not add one; the same loop structure compiled
#: twice reuses the module).
COMPILE_COUNT = 0

#: Integration methods of :meth:`CompiledBackend.integrate` (CyRK's).
METHODS = _cyrk_backend.METHODS
# the steps per CyRK call (:meth:`CyRKBackend.integrate`), by the names the
# docs of nfblocks.simulate give them
SLICE_STEPS = _cyrk_backend.SLICE_STEPS
DEADLINE_STEPS = _cyrk_backend.DEADLINE_STEPS


def available():
    """True when numba and CyRK are installed."""
    return numba is not None and _cyrk() is not None


# ---------------------------------------------------------------------------
# Helpers of the generated modules
# ---------------------------------------------------------------------------

def _const_array(hexdata, dtype, shape):
    """A constant array from its bytes (used by the generated modules)."""
    return np.frombuffer(bytes.fromhex(hexdata), dtype=dtype).reshape(
        shape).copy()


if numba is not None:
    from numba.core import cgutils as _cgutils, types as _types
    from numba.core.imputils import impl_ret_borrowed as _borrowed
    from numba.extending import intrinsic as _intrinsic
    from numba.np.arrayobj import make_array as _make_array, \
        populate_array as _populate_array

    @_intrinsic
    def _view(typingctx, a, off, shape):
        """``a[off:off + prod(shape)].reshape(shape)`` of a 1-D C array in
        jitted code (used by the generated modules): the view's pointer,
        shape and strides written directly, without the slice's clamping
        or the runtime call behind numba's ``reshape``."""
        if not (isinstance(a, _types.Array) and a.ndim == 1
                and a.layout == 'C' and isinstance(off, _types.Integer)
                and isinstance(shape, _types.BaseTuple) and len(shape)
                and all(isinstance(s, _types.Integer) for s in shape)):
            return None
        retty = a.copy(ndim=len(shape), layout='C')

        def codegen(context, builder, sig, args):
            aryty, offty, shapety = sig.args
            ary = _make_array(aryty)(context, builder, args[0])
            out = _make_array(retty)(context, builder)
            dims = [context.cast(builder, v, t, _types.intp) for v, t in
                    zip(_cgutils.unpack_tuple(builder, args[2]), shapety)]
            itemsize = context.get_constant(
                _types.intp,
                context.get_abi_sizeof(context.get_data_type(aryty.dtype)))
            strides, acc = [], itemsize
            for d in reversed(dims):
                strides.insert(0, acc)
                acc = builder.mul(acc, d)
            start = context.cast(builder, args[1], offty, _types.intp)
            _populate_array(out, data=builder.gep(ary.data, [start]),
                            shape=dims, strides=strides,
                            itemsize=itemsize, meminfo=ary.meminfo)
            return _borrowed(context, builder, retty, out._getvalue())

        return retty(a, off, shape), codegen
else:                                      # pragma: no cover - no numba
    _view = None


def _resolve(module, qualname):
    """``module.qualname`` (used by the generated modules)."""
    obj = importlib.import_module(module)
    for part in qualname.split('.'):
        obj = getattr(obj, part)
    return obj


def _importable(fn):
    """Why ``fn`` cannot be imported by name in another process, or ''."""
    mod = getattr(fn, '__module__', None)
    qual = getattr(fn, '__qualname__', None)
    if not mod or not qual:
        return f"{fn!r} has no module or qualified name"
    if '<' in qual:
        return f"{mod}.{qual} is a closure or lambda"
    if mod == '__main__':
        return f"{qual} is defined in __main__"
    try:
        if _resolve(mod, qual) is not fn:
            return f"{mod}.{qual} does not name it"
    except (ImportError, AttributeError):
        return f"{mod}.{qual} is not importable"
    return ''


# ---------------------------------------------------------------------------
# Leaves
# ---------------------------------------------------------------------------

class _Spec:
    """What the code generator needs of one leaf."""

    __slots__ = ('leaf', 'fields', 'params', 'consts', 'update', 'output',
                 'stateout', 'offsets', 'ss')

    def __init__(self, leaf, fields, params, consts, update, output,
                 stateout):
        self.leaf, self.fields = leaf, tuple(fields)
        self.params = params          # [(name, shape)] in field order
        self.consts = consts          # {name: value}
        self.update, self.output = update, output   # python functions
        self.stateout = stateout
        self.offsets = []             # [(name, offset, shape)]
        self.ss = None                # (A, B, C, D) of a StateSpace leaf


def _spec(leaf):
    sys_ = leaf.sys
    if isinstance(sys_, Block):
        jit = sys_._jitted()
        if not jit.compiled:
            raise NotCompilable(f"block {leaf.name!r} cannot be compiled: "
                                f"{jit.reason}")
        upd, out = sys_.kernels
        specs = sys_.param_specs
        params = [(k, np.shape(s.default)) for k, s in specs.items()]
        return _Spec(leaf, sys_._fields, params, sys_.constants, upd, out,
                     out is None)
    if isinstance(sys_, StateSpace):
        if not sys_.isctime():
            raise NotCompilable(f"block {leaf.name!r} is a discrete-time "
                                f"StateSpace")
        sp = _Spec(leaf, (), [], {}, None, None, False)
        sp.ss = tuple(np.array(getattr(sys_, k), dtype=float).reshape(shape)
                      for k, shape in (('A', (leaf.nx, leaf.nx)),
                                       ('B', (leaf.nx, leaf.ni)),
                                       ('C', (leaf.no, leaf.nx)),
                                       ('D', (leaf.no, leaf.ni))))
        return sp
    raise NotCompilable(
        f"block {leaf.name!r} ({type(sys_).__name__}) is neither an "
        f"nfblocks.Block nor a control.StateSpace; the compiled backend "
        f"only runs declared Block kernels")


# options the generated modules read (set per compile, under the lock)
_cfunc_sig = None
_njit_opts = {}
_LOCK = threading.RLock()
_MODULES = {}


def _sig():
    f8p = numba.types.CPointer(numba.types.float64)
    return numba.types.void(f8p, numba.types.float64, f8p, f8p)


# ---------------------------------------------------------------------------
# compile_loop
# ---------------------------------------------------------------------------

class CompiledLoop:
    """A loop compiled to one generated module.

    Attributes
    ----------
    system : InterconnectedSystem
        The loop.
    graph : nfblocks.engine.graph.Graph
    module : module
        The generated module (``rhs`` cfunc, ``rhs_impl``, ``out_impl``,
        ``out``, ``outputs_all``).
    source : str
        Its source.
    path : str or None
        Its file in the cache folder (None when compiled in memory).
    cache : str
        ``'disk (warm)'`` (the module and numba's cache existed),
        ``'disk (new)'`` or ``'memory: <why>'``.
    schedule : list of (str, str)
        ``(leaf name, 'output' | 'update')`` in the order ``rhs`` runs them.
    nstates, ninputs, noutputs : int
    """

    def __init__(self, system, graph, specs, layout, module, source, path,
                 cache, schedule):
        self.system, self.graph, self._specs = system, graph, specs
        self._layout = layout
        self.module, self.source, self.path = module, source, path
        self.cache, self.schedule = cache, schedule
        self.nstates, self.ninputs = graph.NX, graph.NU
        self.noutputs = graph.flat.Cy.shape[0]
        self.rhs_address = module.rhs.address

    def pack(self, params=None, tgrid=None, U=None):
        """The ``args`` vector for ``params`` (dict or None: merged over the
        blocks' defaults as python-control merges them) and the input grid
        ``tgrid`` (nt,), ``U`` (ninputs, nt)."""
        lay = self._layout
        tgrid, U = input_grid(tgrid, U, self.ninputs)
        nt = tgrid.size
        a = np.zeros(lay.size(nt))
        a[_TCAP] = math.inf
        a[_NT] = nt
        merged = _leaf_params(self.system, params, [])
        for sp, (sys_, local) in zip(self._specs, merged):
            if sys_ is not sp.leaf.sys:       # pragma: no cover - defensive
                raise RuntimeError("leaf order differs from the graph's")
            if not sp.offsets:
                continue
            vals = sys_.param_values(local)
            for name, off, shape in sp.offsets:
                v = np.asarray(vals[name], dtype=float).reshape(-1)
                a[off:off + v.size] = v
        a[lay.G:lay.G + nt] = tgrid
        if self.ninputs:
            a[lay.G + nt:] = U.reshape(-1)
        return a

    def param_tuples(self, args):
        """For tests: ``{leaf name: {param: value}}`` read back from args."""
        out = {}
        for sp in self._specs:
            out[sp.leaf.name] = {
                name: (args[off] if not shape else
                       args[off:off + int(np.prod(shape))].reshape(shape))
                for name, off, shape in sp.offsets}
        return out

    def __repr__(self):
        return (f"<CompiledLoop of {self.system.name!r}: {self.nstates} "
                f"states, cache {self.cache}>")


@contextlib.contextmanager
def _quiet_ssa_check():
    """Silence numba's ``NumbaIRAssumptionWarning`` while generated code
    compiles.

    Inlining a kernel at numba's IR level when that kernel itself inlines a
    helper (the NFN's :func:`~nfblocks.blocks.regressors.sigmoid_terms`)
    trips a pedantic SSA check of numba ("variable ... is not in scope",
    numba issues 7802 and 8130) that says nothing about the code produced.
    The compiled states are checked against the scheduled backend's for
    every bundled loop by the test suite, so the warning is only noise to a
    user compiling a loop; other warnings pass through."""
    with warnings.catch_warnings():
        if numba is not None:
            from numba.core.errors import NumbaIRAssumptionWarning
            warnings.filterwarnings('ignore',
                                    category=NumbaIRAssumptionWarning)
        yield


def _load(modname, path, source, inject):
    """Import the generated module (from ``path`` or, in memory, from
    ``source`` with the kernels ``inject``-ed)."""
    global _cfunc_sig, _njit_opts
    _cfunc_sig = _sig()
    _njit_opts = dict(cache=path is not None, nogil=True)
    if path is not None:
        spec = importlib.util.spec_from_file_location(modname, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[modname] = mod
        try:
            with _quiet_ssa_check():
                spec.loader.exec_module(mod)
        except BaseException:
            sys.modules.pop(modname, None)
            raise
        return mod
    import types
    mod = types.ModuleType(modname)
    mod.__dict__.update(inject)
    sys.modules[modname] = mod
    with _quiet_ssa_check():
        exec(compile(source, f'<{modname}>', 'exec'), mod.__dict__)
    return mod


def compile_loop(loop):
    """Compile ``loop`` into one generated numba module.

    Parameters
    ----------
    loop : control.InterconnectedSystem or nfblocks.Block
        Leaves: :class:`nfblocks.Block` (kernels numba compiles) or
        continuous-time `control.StateSpace`.

    Returns
    -------
    CompiledLoop

    Raises
    ------
    NotCompilable
        Naming the first leaf that cannot be compiled and why (also for an
        algebraic loop, or when numba or CyRK is missing).
    """
    global COMPILE_COUNT
    if numba is None:
        raise NotCompilable("numba is not installed")
    if _cyrk() is None:
        raise NotCompilable("CyRK is not installed")
    try:
        graph = _graph.build(loop)
        cycle = graph.cycle_message()
        if cycle is not None:
            raise _graph.AlgebraicLoop(cycle)
        rhs_steps, updates, out_steps = graph.schedules()
    except _graph.AlgebraicLoop as exc:
        raise NotCompilable(f"algebraic loop in {loop.name!r} ({exc})") \
            from None
    system = _graph.unwrap(loop)

    # kernels importable by name in another process?  then the disk cache
    why_memory = ''
    for i, leaf in enumerate(graph.leaves):
        if isinstance(leaf.sys, Block):
            for fn in leaf.sys.kernels:
                if fn is not None and not why_memory:
                    reason = _importable(fn)
                    if reason:
                        why_memory = (f"kernel of block {leaf.name!r} is not "
                                      f"importable by name ({reason})")
        elif not isinstance(leaf.sys, StateSpace):
            for earlier in graph.leaves[:i + 1]:   # the first one that fails
                _spec(earlier)

    # a first pass without the numba check to get the source (warm start)
    specs = [_spec_nocheck(leaf) for leaf in graph.leaves]
    layout = _Layout(graph, specs)
    gen = _Codegen(graph, specs, rhs_steps, updates, out_steps, layout)
    body = gen.source()
    lines = [f"{name} = _kjit(_resolve({fn.__module__!r}, "
             f"{fn.__qualname__!r}))" for name, fn in gen.kernels.items()]

    if not why_memory:
        source = body.replace('#@KERNELS', '\n'.join(lines))
        kernel_files = _source_files(list(gen.kernels.values()))
        kernel_files[__file__] = _file_bytes(__file__)
        h = hashlib.sha256(source.encode())
        from .._version import __version__ as nfb_version
        h.update(f"{numba.__version__}|{nfb_version}|{sys.version}".encode())
        for path_ in sorted(kernel_files):
            h.update(path_.encode())
            h.update(kernel_files[path_])
        key = h.hexdigest()[:24]
        modname = f"_nfblocks_loop_{key}"
        folder = cache_dir()
        path = os.path.join(folder, f"{modname}.py")
        with _LOCK:
            mod = _MODULES.get(key)
            if mod is not None:
                return CompiledLoop(system, graph, specs, layout, mod,
                                    source, path, 'disk (in process)',
                                    _schedule_names(graph, rhs_steps,
                                                    updates))
            ok_marker = path[:-3] + '.ok'
            warm = os.path.exists(ok_marker) and os.path.exists(path)
            if not warm:
                _check_all(graph)
            try:
                os.makedirs(folder, exist_ok=True)
                _write(path, source)
            except OSError as exc:
                why_memory = f"cache folder {folder!r} not writable ({exc})"
            if not why_memory:
                try:
                    mod = _load(modname, path, source, None)
                except (ImportError, AttributeError) as exc:
                    # a kernel's module not importable here after all
                    why_memory = (f"the generated module cannot import a "
                                  f"kernel ({type(exc).__name__}: {exc})")
                else:
                    cl = CompiledLoop(
                        system, graph, specs, layout, mod, source, path,
                        'disk (warm)' if warm else 'disk (new)',
                        _schedule_names(graph, rhs_steps, updates))
                    if not warm:
                        _warm_up(cl)
                        try:
                            open(ok_marker, 'w').close()
                        except OSError:
                            pass
                    COMPILE_COUNT += 1
                    _MODULES[key] = mod
                    return cl

    # in memory: kernels injected as dispatchers, no numba disk cache
    _check_all(graph)
    source = body.replace('#@KERNELS', '# kernels injected in memory')
    from ..blocks._block import _njit
    fns = tuple(gen.kernels.values())
    memo = (source, tuple(id(fn) for fn in fns))
    with _LOCK:
        hit = _MODULES.get(memo)
        if hit is not None and all(a is b for a, b in zip(hit[1], fns)):
            mod = hit[0]
        else:
            inject = {name: _njit(fn) for name, fn in gen.kernels.items()}
            mod = _load(f"_nfblocks_loop_mem{len(_MODULES)}", None, source,
                        inject)
            _MODULES[memo] = (mod, fns)
            COMPILE_COUNT += 1
    return CompiledLoop(system, graph, specs, layout, mod, source, None,
                        f"memory: {why_memory}",
                        _schedule_names(graph, rhs_steps, updates))


def _spec_nocheck(leaf):
    """:func:`_spec` without running numba on the kernels."""
    sys_ = leaf.sys
    if isinstance(sys_, Block):
        upd, out = sys_.kernels
        params = [(k, np.shape(s.default))
                  for k, s in sys_.param_specs.items()]
        return _Spec(leaf, sys_._fields, params, sys_.constants, upd, out,
                     out is None)
    return _spec(leaf)


def _check_all(graph):
    for leaf in graph.leaves:
        _spec(leaf)


def _warm_up(cl):
    """Compile (and write numba's cache of) ``outputs_all`` once, at the
    default params (the ``rhs`` cfunc compiled when the module was
    imported; ``rhs_impl``, which the cfunc inlines, compiles on its first
    call from Python, :meth:`CompiledBackend.rhs`)."""
    mod, graph = cl.module, cl.graph
    a = cl.pack(None)
    with _quiet_ssa_check():
        mod.outputs_all(np.zeros(1), np.zeros((graph.NX, 1)),
                        np.zeros((graph.NU, 1)), a,
                        np.zeros((cl.noutputs, 1)))


def _schedule_names(graph, rhs_steps, updates):
    names = [lf.name for lf in graph.leaves]
    return ([(names[b], 'output') for b, _ in rhs_steps]
            + [(names[b], 'update') for b in updates])


# ---------------------------------------------------------------------------
# The backend
# ---------------------------------------------------------------------------

class CompiledBackend(CyRKBackend):
    """The compiled backend of :func:`nfblocks.simulate`.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        See :func:`compile_loop`.

    Raises
    ------
    NotCompilable
        Naming the first block that cannot compile and why.

    Examples
    --------
    ::

        be = CompiledBackend(loop)
        be.prepare(params, tgrid, U)
        Y, nfev, ok, message, t_reached = be.integrate(
            0.0, 1.0, x0, t_eval, math.inf, 'RK45', 1e-7, 1e-9, math.inf)
        Yout = be.outputs(t_eval, Y, U_at_t_eval)
    """

    name = 'compiled-inline'

    def __init__(self, loop):
        self.loop = compile_loop(loop)
        self.args = self.loop.pack(None)

    def outputs(self, times, X, U):
        """System outputs (noutputs, len(times)) at states ``X`` (nstates,
        len) and inputs ``U`` (ninputs, len)."""
        times, X, U = self._txu(times, X, U)
        Y = np.empty((self.loop.noutputs, times.size))
        fn = self.loop.module.outputs_all
        if fn.signatures:
            fn(times, X, U, self.args, Y)
        else:                              # its first call compiles it
            with _quiet_ssa_check():
                fn(times, X, U, self.args, Y)
        return Y

    def rhs(self, t, x, u):
        """One right-hand-side evaluation at ``(t, x, u)`` (no ``tcap``, not
        counted)."""
        dy = np.empty(self.loop.nstates)
        x, u = self._xu(x, u)
        fn = self.loop.module.rhs_impl
        if fn.signatures:
            fn(dy, float(t), x, self.args, u)
        else:                              # its first call compiles it
            with _quiet_ssa_check():
                fn(dy, float(t), x, self.args, u)
        return dy

    def output(self, t, x, u):
        """The system outputs at one ``(t, x, u)``."""
        y = np.empty(self.loop.noutputs)
        x, u = self._xu(x, u)
        fn = self.loop.module.out_impl
        if fn.signatures:
            fn(float(t), x, u, self.args, y)
        else:                              # its first call compiles it
            with _quiet_ssa_check():
                fn(float(t), x, u, self.args, y)
        return y
