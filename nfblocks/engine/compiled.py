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
step control, dense output at ``t_eval``).  Measured on the loops of
``tests/test_compiled.py`` and on the paper's scenario 1 (rtol 1e-7, atol
1e-9, restarts at breakpoints, ``tcap``): RK45 and DOP853 states agree with
``scipy.integrate.solve_ivp`` over the same right-hand side to 1e-15 to
1e-14 relative, with the same number of evaluations.  One exception: an
external input whose piecewise-linear grid has kinks *inside* a segment
(e.g. a sampled sine) makes both step-size controllers sensitive to the
last bit of the error estimate (which CyRK and numpy sum in different
orders), so their step sequences drift apart and the results agree only to
the solvers' own accuracy there (about 1e-5 relative on a test loop whose
error against a 1e-12 reference is 6e-6 for scipy itself).  Implicit
methods (Radau, BDF, LSODA) differ from scipy's in their Newton iteration
and Jacobian estimates and agree to the tolerance only.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import importlib
import importlib.util
import inspect
import math
import os
import sys
import threading
import warnings

import numpy as np
from control.statesp import StateSpace

from . import graph as _graph
from .limits import _Stopped, _check_budget, _check_failure, _check_state
from .._sigint import sigint_held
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
METHODS = ('RK23', 'RK45', 'DOP853', 'Radau', 'BDF', 'LSODA')

_HEADER = 5                        # nfev, tcap, nt, error flag, error time
_NFEV, _TCAP, _NT, _ERR, _ERRT = 0, 1, 2, 3, 4

#: Steps per CyRK call of :meth:`CompiledBackend.integrate`: between calls
#: the limits of :func:`nfblocks.simulate` are checked and Ctrl-C is seen.
SLICE_STEPS = 10000
#: Steps per CyRK call when the run has a wall-clock limit (checked between
#: calls).
DEADLINE_STEPS = 1000
#: Right-hand-side evaluations per step of the explicit methods, for
#: slicing a run with ``max_nfev`` so that it stops within one step of it.
_EVALS_PER_STEP = {'RK23': 3, 'RK45': 6, 'DOP853': 12}
_MAX_STEPS = -52                   # CyRK: MAX_STEPS_USER_EXCEEDED
_RAISED = -1000                    # ours: a block raised in the rhs


class NotCompilable(Exception):
    """The loop cannot be compiled (the message names the block and why)."""


def available():
    """True when numba and CyRK are installed."""
    return numba is not None and _cyrk() is not None


_CYRK = []


def _cyrk():
    """CyRK's ctypes C API (``CyRK.nb.numba_solver``), or None."""
    if not _CYRK:
        try:
            from CyRK.nb import numba_solver
            from CyRK.cy.pyhelpers import find_ode_method_int
            from CyRK.cy.common import MAX_SIZE
        except ImportError:                # pragma: no cover - no CyRK
            _CYRK.append(None)
        else:
            _CYRK.append((numba_solver, find_ode_method_int, float(MAX_SIZE)))
    return _CYRK[0]


def cache_dir():
    """The folder of the generated modules: ``compiled/`` in the nfblocks
    cache (``$NFBLOCKS_CACHE_DIR``, else ``$XDG_CACHE_HOME/nfblocks``, else
    ``~/.cache/nfblocks``)."""
    from .._cache import cache_root
    return str(cache_root() / 'compiled')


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


def input_grid(tgrid, U, ninputs):
    """``(tgrid (nt,), U (ninputs, nt))`` checked, as the compiled backends
    store them (a constant input held as one point, exactly)."""
    if tgrid is None:
        tgrid = np.zeros(1)
    tgrid = np.asarray(tgrid, dtype=float).reshape(-1)
    nt = tgrid.size
    if not ninputs:
        return tgrid, None
    if U is None:
        U = np.zeros((ninputs, nt))
    U = np.asarray(U, dtype=float)
    if U.ndim == 1 and ninputs == 1:
        U = U.reshape(1, -1)
    if U.shape != (ninputs, nt) or nt < 1:
        raise ValueError(
            f"U must have shape (ninputs, len(tgrid)) = "
            f"({ninputs}, {nt}), got {np.shape(U)}")
    if not np.any(np.diff(U, axis=1)):   # constant: held exactly
        tgrid, U = tgrid[:1], U[:, :1]
    return tgrid, U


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


def _file_bytes(path):
    try:
        with open(path, 'rb') as fh:
            return fh.read()
    except (TypeError, OSError):
        return b''


def reachable(fns, modules=True):
    """The functions (and, with ``modules``, the modules) of the
    top-level packages of ``fns`` and of nfblocks that ``fns`` reference
    through their globals, followed recursively (numba dispatchers read as
    their Python functions; a module stands for its own functions), each
    once, ``fns`` first."""
    seen = set()
    stack = list(fns)
    tops = {getattr(fn, '__module__', '') .split('.')[0] for fn in fns}
    tops.add('nfblocks')

    def ours(obj):
        mod = getattr(obj, '__module__', None) or getattr(obj, '__name__', '')
        return isinstance(mod, str) and mod.split('.')[0] in tops

    while stack:
        obj = stack.pop()
        obj = getattr(obj, 'py_func', obj)          # a numba dispatcher
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        yield obj
        if inspect.isfunction(obj):
            glb = obj.__globals__
            for name in obj.__code__.co_names:
                ref = getattr(glb.get(name), 'py_func', glb.get(name))
                if (inspect.isfunction(ref) or (
                        modules and inspect.ismodule(ref))) and ours(ref):
                    stack.append(ref)
        elif inspect.ismodule(obj):
            for ref in vars(obj).values():
                ref = getattr(ref, 'py_func', ref)
                if inspect.isfunction(ref) and ours(ref) and \
                        getattr(ref, '__module__', '') == obj.__name__:
                    stack.append(ref)


def _source_files(fns):
    """``{path: bytes}`` of the files of the kernels ``fns`` and of what
    they reach (:func:`reachable`): what the compiled code was made from,
    since numba's cache does not check callees in other files."""
    files = {}
    for obj in reachable(fns):
        try:
            path = inspect.getsourcefile(obj)
        except TypeError:
            path = None
        if path and path not in files:
            files[path] = _file_bytes(path)
    return files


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


def _leaf_params(sys_, params, out):
    """Each leaf's merged params dict, as python-control merges them
    (``InterconnectedSystem._update_params``), in flattening order."""
    base = getattr(sys_, '_base_params', None)      # a scheduled wrapper
    if base:
        merged = dict(base)
        merged.update(params or {})
        params = merged
    sys_ = _graph.unwrap(sys_)
    if _graph._expandable(sys_):
        for sub in sys_.syslist:
            local = dict(sub.params)
            local.update(sys_.params)
            if params:
                local.update(params)
            _leaf_params(sub, local, out)
        return out
    local = dict(sys_.params)
    if params:
        local.update(params)
    out.append((sys_, local))
    return out


# ---------------------------------------------------------------------------
# Code generation
# ---------------------------------------------------------------------------

def _literal(value, where):
    """Source of a constant number (or None, str, tuple of those)."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, str)):
        return repr(value)
    if isinstance(value, int):
        return repr(value)
    if isinstance(value, float):
        if math.isfinite(value):
            return repr(value)
        return f"float({repr(value)!r})"
    if isinstance(value, tuple):
        inner = ', '.join(_literal(v, where) for v in value)
        return f"({inner},)" if value else '()'
    raise NotCompilable(f"{where} is a {type(value).__name__}, which the "
                        f"compiled backend cannot bake into code")


def _term(gain, ref):
    if gain == 1.0:
        return ref
    if gain == -1.0:
        return f"-{ref}"
    return f"{float(gain)!r} * {ref}"


def _v(base, off, size):
    """Source of the vector view ``base[off:off + size]`` (see
    :func:`_view`)."""
    return f"_view({base}, {off}, ({size},))"


def _sum_expr(row, NY, xrow=None, xs=0):
    """Literal expression of ``xrow . x[xs:] + row . [Y, u]`` (W holds
    Y)."""
    terms = []
    if xrow is not None:
        for j in np.flatnonzero(xrow):
            terms.append(_term(xrow[j], f"x[{xs + j}]"))
    for j in np.flatnonzero(row):
        ref = f"W[{j}]" if j < NY else f"u[{j - NY}]"
        terms.append(_term(row[j], ref))
    if not terms:
        return '0.0'
    expr = terms[0]
    for t in terms[1:]:
        expr += f" - {t[1:]}" if t.startswith('-') else f" + {t}"
    return expr


class _Layout:
    """Offsets of the ``args`` vector."""

    def __init__(self, graph, specs):
        off = _HEADER
        for sp in specs:
            sp.offsets = []
            for name, shape in sp.params:
                size = int(np.prod(shape)) if shape else 1
                sp.offsets.append((name, off, shape))
                off += size
        self.params_end = off
        self.W = off
        off += graph.NY
        self.L = off
        off += graph.NUL
        self.Z = off
        off += max([lf.ni for lf in graph.leaves] + [0])
        self.U = off
        off += graph.NU
        self.G = off                         # grid starts here
        self.NU = graph.NU

    def size(self, nt):
        return self.G + nt * (1 + self.NU)


class _Codegen:
    """Generates the module source for one loop."""

    def __init__(self, graph, specs, rhs_steps, updates, out_steps, layout):
        self.g, self.specs, self.lay = graph, specs, layout
        self.rhs_steps, self.updates = rhs_steps, updates
        self.out_steps = out_steps
        self.G = graph.gather_map
        self.tuple_names = {}            # fields -> class name
        self.kernels = {}                # global name -> python function

    # -- pieces -----------------------------------------------------------
    def tuple_class(self, fields):
        name = self.tuple_names.get(fields)
        if name is None:
            name = f"BP{len(self.tuple_names)}"
            self.tuple_names[fields] = name
        return name

    def kernel(self, b, kind, fn):
        name = f"K{b}_{kind}"
        self.kernels[name] = fn
        return name

    def ptuple(self, sp):
        """Expression building leaf ``sp``'s named tuple from ``a``."""
        b = sp.leaf.index
        vals = []
        for name, off, shape in sp.offsets:
            if not shape:
                vals.append(f"a[{off}]")
            else:
                vals.append(f"_view(a, {off}, "
                            f"{tuple(int(s) for s in shape)!r})")
        for name in sp.consts:
            vals.append(f"C{b}_{name}")
        cls = self.tuple_class(sp.fields)
        return f"{cls}({', '.join(vals)}{',' if len(vals) == 1 else ''})"

    def ss_lines(self, leaf, Mx, Mu, target, offset):
        """Literal sums ``target[offset + i] = (Mx x + Mu U)_i`` of a
        StateSpace leaf (``U = G [Y, u]``): its outputs (C, D) or its state
        derivative (A, B)."""
        g = self.g
        MG = Mu @ self.G[leaf.ui:leaf.ui + leaf.ni] if leaf.ni \
            else np.zeros((Mx.shape[0], self.G.shape[1]))
        return [f"{target}[{offset + i}] = "
                f"{_sum_expr(MG[i], g.NY, Mx[i], leaf.xs)}"
                for i in range(Mx.shape[0])]

    def gather(self, leaf, lines):
        """Input expression of ``leaf`` (lines appended when it gathers
        into the input workspace)."""
        if leaf.ni == 0:
            return _v('Z', 0, 0)
        run = self.g.direct_input(leaf)
        if run is not None:
            return _v('W' if run[0] == 'Y' else 'u', run[1], leaf.ni)
        NY = self.g.NY
        rows = self.G[leaf.ui:leaf.ui + leaf.ni]
        for i in range(leaf.ni):
            lines.append(f"L[{leaf.ui + i}] = {_sum_expr(rows[i], NY)}")
        return _v('L', leaf.ui, leaf.ni)

    def body(self, steps, updates, lines, dy='dy'):
        """Output steps then updates (the scheduled backend's semantics:
        each step evaluates one leaf's outputs; a leaf whose inputs were
        final at its last output step reuses them for its update)."""
        g = self.g
        specs = self.specs
        used = sorted({b for b, _ in steps} | set(updates or ()))
        for b in used:
            if specs[b].ss is not None:
                continue
            lines.append(f"p{b} = {self.ptuple(specs[b])}")
        uexpr_final = {}
        for b, gather, final in g.walk(steps):
            leaf, sp = g.leaves[b], specs[b]
            xs = _v('x', leaf.xs, leaf.nx)
            ys = _v('W', leaf.yo, leaf.no)
            if sp.ss is not None:
                # y = C x + D U, U = G [Y, u]: one literal sum per output
                lines += self.ss_lines(leaf, sp.ss[2], sp.ss[3], 'W',
                                       leaf.yo)
            elif sp.stateout:
                lines.append(f"for i in range({leaf.no}):")
                lines.append(f"    W[{leaf.yo} + i] = x[{leaf.xs} + i]")
            elif sp.output is not None:
                if gather:
                    uexpr = self.gather(leaf, lines)
                    if final:
                        uexpr_final[b] = uexpr
                    else:
                        uexpr_final.pop(b, None)
                else:
                    uexpr = _v('Z', 0, leaf.ni)
                k = self.kernel(b, 'out', sp.output)
                lines.append(f"{k}(t, {xs}, {uexpr}, p{b}, {ys})")
        for b in updates or ():
            leaf, sp = g.leaves[b], specs[b]
            if sp.ss is not None:
                # dx = A x + B U: one literal sum per state
                lines += self.ss_lines(leaf, sp.ss[0], sp.ss[1], dy, leaf.xs)
                continue
            xs = _v('x', leaf.xs, leaf.nx)
            uexpr = uexpr_final.get(b)
            if uexpr is None:
                uexpr = self.gather(leaf, lines)
            k = self.kernel(b, 'upd', sp.update)
            lines.append(f"{k}(t, {xs}, {uexpr}, p{b}, "
                         f"{_v(dy, leaf.xs, leaf.nx)})")

    # -- module -------------------------------------------------------------
    def source(self, kernel_lines_marker='#@KERNELS'):
        g, lay = self.g, self.lay
        NX, NU = g.NX, g.NU
        NYS = g.flat.Cy.shape[0]
        ws = [f"W = {_v('a', lay.W, g.NY)}",
              f"L = {_v('a', lay.L, g.NUL)}",
              f"Z = {_v('a', lay.Z, lay.U - lay.Z)}"]
        rhs = list(ws)
        self.body(self.rhs_steps, self.updates, rhs)
        out = list(ws)
        self.body(self.out_steps, None, out)
        Cyd = np.hstack([g.flat.Cy, g.flat.Dy])
        for i in range(Cyd.shape[0]):
            out.append(f"y[{i}] = {_sum_expr(Cyd[i], g.NY)}")

        consts = []
        for sp in self.specs:
            b = sp.leaf.index
            for name, value in sp.consts.items():
                where = f"constant {name!r} of block {sp.leaf.name!r}"
                if isinstance(value, np.ndarray) and value.ndim > 0:
                    if value.dtype.kind not in 'biuf':
                        raise NotCompilable(
                            f"{where} is an array of dtype {value.dtype}")
                    arr = np.ascontiguousarray(value)
                    dt = arr.dtype.newbyteorder('<').str
                    arr = arr.astype(dt)
                    consts.append(
                        f"C{b}_{name} = _const_array({arr.tobytes().hex()!r}"
                        f", {dt!r}, {tuple(arr.shape)!r})")
                else:
                    if isinstance(value, np.ndarray):
                        value = value.item()
                    consts.append(f"C{b}_{name} = {_literal(value, where)}")
        tuples = [f"{name} = _namedtuple('BlockParams', {list(fields)!r})"
                  for fields, name in self.tuple_names.items()]

        ind = '\n    '
        interp = []
        if NU:
            interp = [
                "",
                "@_inline",
                "def interp(t, a, u):",
                f"    nt = int(a[{_NT}])",
                "    if nt == 1:",
                f"        for i in range({NU}):",
                f"            u[i] = a[{lay.G + 1} + i]",
                "        return",
                f"    g = a[{lay.G}:{lay.G} + nt]",
                "    lo, hi = 0, nt",
                "    while lo < hi:",
                "        mid = (lo + hi) // 2",
                "        if g[mid] < t:",
                "            lo = mid + 1",
                "        else:",
                "            hi = mid",
                "    idx = min(max(lo, 1), nt - 1)",
                "    w = (t - g[idx - 1]) / (g[idx] - g[idx - 1])",
                f"    for i in range({NU}):",
                f"        k = {lay.G} + nt * (1 + i) + idx",
                "        u[i] = a[k - 1] * (1 - w) + a[k] * w",
            ]
        call_interp = "interp(t, a, u)" if NU else "pass"
        src = [
            '"""Generated by nfblocks.engine.compiled (do not edit)."""',
            "import numba as _numba",
            "import numpy as _np",
            "from numba import carray as _carray",
            "from collections import namedtuple as _namedtuple",
            "from math import nan as _nan",
            "from nfblocks.blocks._block import _njit as _kjit",
            "from nfblocks.engine.compiled import (_const_array, _resolve,"
            " _view, _cfunc_sig, _njit_opts)",
            "",
            "_njit = _numba.njit(**_njit_opts)",
            "_inline = _numba.njit(inline='always', **_njit_opts)",
            "",
            kernel_lines_marker,
            "",
            *tuples,
            *consts,
            *interp,
            "",
            "",
            "@_inline",
            "def rhs_impl(dy, t, x, a, u):",
            "    " + ind.join(rhs + ['return']),
            "",
            "",
            "@_inline",
            "def out_impl(t, x, u, a, y):",
            "    " + ind.join(out + ['return']),
            "",
            "",
            "@_numba.cfunc(_cfunc_sig, **_njit_opts)",
            "def rhs(dy_p, t, y_p, a_p):",
            f"    a = _carray(a_p, ({lay.G} + int(a_p[{_NT}]) * {1 + NU},))",
            f"    a[{_NFEV}] += 1.0",
            f"    if t > a[{_TCAP}]:",
            f"        t = a[{_TCAP}]",
            f"    u = {_v('a', lay.U, NU)}",
            f"    dy = _carray(dy_p, ({NX},))",
            "    try:",
            f"        {call_interp}",
            f"        rhs_impl(dy, t, _carray(y_p, ({NX},)), a, u)",
            "    except Exception:",
            "        # a kernel raised: flag it (the backend reports a",
            "        # failure) and make the step unusable",
            f"        if a[{_ERR}] == 0.0:",
            f"            a[{_ERR}] = 1.0",
            f"            a[{_ERRT}] = t",
            f"        for i in range({NX}):",
            "            dy[i] = _nan",
            "",
            "",
            "@_njit",
            "def out(t, x, a, y):",
            f"    u = {_v('a', lay.U, NU)}",
            f"    {call_interp}",
            "    out_impl(t, x, u, a, y)",
            "",
            "",
            "@_njit",
            "def outputs_all(times, X, U, a, Y):",
            f"    x = _np.empty({NX})",
            f"    u = _np.empty({NU})",
            f"    y = _np.empty({NYS})",
            "    for k in range(times.size):",
            f"        for i in range({NX}):",
            "            x[i] = X[i, k]",
            f"        for i in range({NU}):",
            "            u[i] = U[i, k]",
            "        out_impl(times[k], x, u, a, y)",
            f"        for i in range({NYS}):",
            "            Y[i, k] = y[i]",
            "",
        ]
        return '\n'.join(src)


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
    every bundled loop (``tests/test_contract.py``), so the warning is only
    noise to a user compiling a loop; other warnings pass through."""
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


def _write(path, source):
    """Write ``source`` to ``path`` unless it already holds it (keeping its
    time stamp, which numba's cache index checks)."""
    try:
        with open(path, encoding='utf-8') as fh:
            if fh.read() == source:
                return False
    except OSError:
        pass
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(source)
    os.replace(tmp, path)
    return True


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

class _Result:
    """One CyRK result, freed (``c_free``) when the last array on its
    storage is garbage collected: the states at ``t_eval`` are handed on
    without a copy."""

    __slots__ = ('ptr', 'free', '__array_interface__')

    def __init__(self, ptr, free):
        self.ptr, self.free = ptr, free
        self.__array_interface__ = None

    def array(self, address, rows, cols):
        """The ``(rows, cols)`` float64 array at ``address`` (CyRK's
        storage), owned by this result."""
        self.__array_interface__ = {
            'data': (address, False), 'shape': (rows, cols),
            'typestr': '<f8', 'version': 3}
        return np.asarray(self)

    def __del__(self):
        if self.ptr:
            ptr, self.ptr = self.ptr, None
            self.free(ptr)


def _within(Y, max_state):
    """Whether every entry of ``Y`` is finite with ``|y| <= max_state`` (two
    reductions, no temporary array)."""
    lo, hi = float(Y.min()), float(Y.max())
    return (math.isfinite(lo) and math.isfinite(hi) and -max_state <= lo
            and hi <= max_state)


class CyRKBackend:
    """What the compiled backends share: a loop laid out in a float
    ``args`` vector (``self.loop`` with ``nstates``, ``ninputs``,
    ``noutputs``, ``rhs_address``, ``pack`` and ``cache``), integrated by
    CyRK through the address of its right-hand side.  A subclass builds
    ``self.loop`` and evaluates ``outputs``, ``rhs`` and ``output``."""

    name = None

    @property
    def cache(self):
        """Where the compiled code came from (see the loop's ``cache``)."""
        return self.loop.cache

    def prepare(self, params, tgrid, U):
        """Pack ``params`` (dict or None) and the input grid ``tgrid`` (nt,),
        ``U`` (ninputs, nt) into the args vector of the next runs."""
        self.args = self.loop.pack(params, tgrid, U)

    def integrate(self, a, b, x0, t_eval, tcap, method, rtol, atol,
                  max_step, *, limits=None, prog=None):
        """Integrate from ``a`` to ``b`` (> a) from ``x0``.

        CyRK integrates in slices of at most :data:`SLICE_STEPS` steps
        (:data:`DEADLINE_STEPS` with a wall-clock limit; with ``max_nfev``,
        no more steps than the budget left pays for at the method's
        evaluations per step, then at those measured; rejected steps add
        to them),
        each resuming from the last accepted step of the one before (the
        same state; the step size is chosen afresh), so that between
        slices the limits of :func:`nfblocks.simulate` are checked and
        Ctrl-C is seen (during a slice, CyRK runs in C).

        Parameters
        ----------
        limits : tuple (max_state, deadline, max_nfev), optional
            The run stops (:class:`~nfblocks.engine.simulation._Stopped`,
            with the columns of ``t_eval`` reached) when a state is
            non-finite or larger than ``max_state``, when
            ``time.perf_counter()`` passes ``deadline`` or after more than
            ``max_nfev`` right-hand-side evaluations.
        prog : callable, optional
            Called with the time reached after each slice.

        Returns
        -------
        Y : ndarray, shape (nstates, len(t_eval))
            States at ``t_eval`` (the columns reached, when it fails): the
            transpose of the solver's rows (one per time), not a copy.
        nfev : int
            Right-hand-side evaluations.
        ok : bool
        message : str
            The solver's message.
        t_reached : float
            The last time the solver reached.
        """
        cy, find_method, max_size = _cyrk()
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got "
                             f"{method!r}")
        a, b = float(a), float(b)
        if not b > a:
            raise ValueError(f"b must be > a, got a={a}, b={b}")
        nx = self.loop.nstates
        x0 = np.ascontiguousarray(x0, dtype=float).reshape(-1)
        if x0.shape != (nx,):
            raise ValueError(f"x0 must have {nx} entries, got {x0.size}")
        te = np.ascontiguousarray(t_eval, dtype=float).reshape(-1)
        rt = np.ascontiguousarray(rtol, dtype=float).reshape(-1)
        at = np.ascontiguousarray(atol, dtype=float).reshape(-1)
        for nm, v in (('rtol', rt), ('atol', at)):
            if v.size not in (1, nx) or not np.all(v > 0):
                raise ValueError(f"{nm} must be > 0, a scalar or one per "
                                 f"state, got {v!r}")
        ms = float(max_step) if max_step is not None else math.inf
        if not ms > 0:
            raise ValueError(f"max_step must be > 0, got {max_step!r}")
        if not math.isfinite(ms):
            ms = max_size
        max_state, deadline, max_nfev = limits or (math.inf, math.inf,
                                                   math.inf)
        args = self.args
        args[_TCAP] = math.inf if tcap is None else float(tcap)
        mcode = int(find_method(method))
        YT = None                     # rows: the states at te[:done]
        done, nfev, t, x = 0, 0, a, x0
        # evaluations per accepted step: the method's, then as measured
        # (rejected steps cost evaluations too)
        per_step = float(_EVALS_PER_STEP.get(method, 1))
        with sigint_held() as interrupted:
            while True:
                steps = SLICE_STEPS if not math.isfinite(deadline) \
                    else DEADLINE_STEPS
                if math.isfinite(max_nfev):
                    # no more steps than the budget left pays for (a new
                    # slice restarts the step size, so the slices are not
                    # made finer than that)
                    left = max_nfev - nfev
                    steps = min(steps, int(left // per_step) + 1)
                steps = max(int(steps), 1)
                Ys, nf, status, message, t, x = self._slice(
                    cy, t, b, x, te[done:], mcode, rt, at, ms, steps)
                if status == _MAX_STEPS:
                    per_step = max(per_step, nf / steps)
                nfev += nf
                k = Ys.shape[0]
                if done == 0 and status != _MAX_STEPS:
                    YT = Ys                   # the whole run in one slice
                else:
                    if YT is None:
                        YT = np.empty((te.size, nx))
                    YT[done:done + k] = Ys
                if status == _RAISED and k:
                    # a kernel raised: the points past it are NaN, the run
                    # ends at the last finite one
                    good = np.isfinite(Ys).all(axis=1)
                    k = int(np.argmin(good)) if not good.all() else k
                    Ys = Ys[:k]
                    YT[done:done + k] = Ys
                if k and not _within(Ys, max_state):
                    row = int(np.flatnonzero(~(np.isfinite(Ys) & (
                        np.abs(Ys) <= max_state)).all(axis=1))[0])
                    _check_state(float(te[done + row]), Ys[row], max_state,
                                 YT[:done + row].T, nfev)
                done += k
                if prog is not None:
                    prog(t)
                Y = YT[:done].T
                if interrupted:            # also when the slice finished
                    raise _Stopped('interrupted', t, 'interrupted', Y, nfev)
                if status != _MAX_STEPS:
                    ok = status >= 0 and t >= b
                    if not ok and status != _RAISED:
                        _check_failure(t, x, message, Y, nfev)
                    return Y, nfev, ok, message, t
                _check_state(t, x, max_state, Y, nfev)
                _check_budget(t, nfev, max_nfev, deadline, Y)

    def _slice(self, cy, a, b, x0, te, mcode, rt, at, ms,
               steps=SLICE_STEPS):
        """One CyRK call of at most ``steps`` steps: the states at
        the points of ``te`` reached (one row each), nfev, CyRK's status
        code and message, the time reached and the state there."""
        nx = self.loop.nstates
        args = self.args
        args[_NFEV] = 0.0
        # storage for the points of te reserved at once (not grown by
        # doubling), up to 64 MB
        rows = min(te.size + 1, max(1, (1 << 26) // (8 * (nx + 1))))
        ptr = cy.c_numba_cysolve_ivp(
            self.loop.rhs_address, a, b, x0.ctypes.data, nx, mcode, rows, 0,
            args.ctypes.data, args.nbytes, int(steps), 2000, False,
            te.ctypes.data if te.size else None, te.size, None, None, 0,
            rt.ctypes.data, rt.size, at.ctypes.data, at.size, ms, 0.0, True)
        if not ptr:
            raise RuntimeError("CyRK returned no result")
        result = _Result(ptr, cy.c_free)  # frees it when the last array goes
        status = int(cy.c_get_status(ptr))
        size = int(cy.c_get_size(ptr))
        ndy = int(cy.c_get_num_dy(ptr))
        if size:                      # CyRK's storage itself, not a copy
            Y = result.array(ctypes.cast(cy.c_get_y_ptr(ptr),
                                         ctypes.c_void_p).value, size, ndy)
        else:
            Y = np.empty((0, nx))
        t_reached = float(cy.c_get_t_now(ptr))
        if not a <= t_reached <= b:           # failed before a step
            t_reached = float(np.ctypeslib.as_array(
                cy.c_get_t_ptr(ptr), shape=(size,))[-1]) if size else a
        ynow = cy.c_get_y_now(ptr)
        if ynow:
            x = np.ctypeslib.as_array(ynow, shape=(nx,)).copy()
        else:                                 # pragma: no cover
            x = Y[-1].copy() if size else x0.copy()
        argp = ctypes.cast(cy.c_get_args_ptr(ptr),
                           ctypes.POINTER(ctypes.c_double))
        nfev = int(argp[_NFEV])
        buf = ctypes.create_string_buffer(512)
        cy.c_get_msg_buf(ptr, ctypes.addressof(buf), 512)
        message = buf.value.decode('utf-8', 'replace')
        if argp[_ERR]:
            status = _RAISED
            message = (f"a block raised an exception in the right-hand "
                       f"side at t = {argp[_ERRT]!r} (call rhs() there "
                       f"to see it); solver: {message}")
        return Y, nfev, status, message, t_reached, x

    def _xu(self, x, u):
        """``x``, ``u`` as C float vectors of the loop's sizes (the
        generated code reads them without bounds checks)."""
        x = np.ascontiguousarray(x, dtype=float).reshape(-1)
        u = np.ascontiguousarray(u, dtype=float).reshape(-1)
        for name, v, n in (('x', x, self.loop.nstates),
                           ('u', u, self.loop.ninputs)):
            if v.size != n:
                raise ValueError(f"{name} must have {n} entries, got "
                                 f"{v.size}")
        return x, u

    def _txu(self, times, X, U):
        """``times``, ``X`` (nstates, n), ``U`` (ninputs, n) as C float
        arrays for the compiled output functions."""
        times = np.ascontiguousarray(times, dtype=float).reshape(-1)
        n = times.size
        X = np.ascontiguousarray(np.asarray(X, dtype=float).reshape(
            self.loop.nstates, n))
        U = np.ascontiguousarray(np.asarray(U, dtype=float).reshape(
            self.loop.ninputs, n))
        return times, X, U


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
