"""A loop as data: the evaluation plan that one compiled driver executes.

The compiled backend makes no code per loop.  :func:`build_plan` reads a
loop through :mod:`nfblocks.engine.graph` (its leaves, the maps
``U = A Y + B u`` and ``y = Cy Y + Dy u``, the evaluation order of
:meth:`~nfblocks.engine.graph.Graph.schedules`) and writes it as two
programs of a few integer operations -- *sum these entries with these
gains into that one*, *call this block's kernel entry on these slices* --
held in arrays:

``a`` (float64, packed per run by :meth:`PlanLoop.pack`)
    ==============  =======================================================
    slots           content
    ==============  =======================================================
    ``0`` to ``7``  evaluation counter, ``tcap`` (blocks are evaluated at
                    ``min(t, tcap)``), length of the input grid, error
                    flag and its time (a kernel raised), address and
                    length of ``I``, length of ``a``
    workspace       leaf outputs ``Y``, gathered leaf inputs, a zero
                    input, the interpolated external input ``u``
    float data      each block's params (scalars, arrays flattened in C
                    order) and float constants, then the interconnect's
                    gains
    grid            the input grid: ``nt`` times, then one row of ``nt``
                    values per input, interpolated as
                    :func:`nfblocks.simulate` does
    ==============  =======================================================
``I`` (int64, made once per loop)
    the programs, each block's descriptor (sizes, where its fields are:
    :class:`~nfblocks.engine.kernelcode.Fields`) and its integer
    constants.

The kernels are reached through one compiled *entry* per block kind
(:mod:`nfblocks.engine.kernelcode`), cached on disk; the driver
(``nfblocks/engine/_driver.py``) is compiled once per install and version.
A loop of blocks already seen therefore runs compiled after only laying
out its arrays (milliseconds), and whatever changes between runs -- T, the
inputs, params, a disturbance table, a plant's link data -- is data.

The schedule semantics are the scheduled backend's: each step evaluates
one leaf's outputs (gathering its inputs when it has feedthrough, else
with a zero input); a leaf whose inputs were final at its last output
step reuses them for its update.  What is lost against the inlining
generator (``backend='compiled-inline'``, :mod:`nfblocks.engine.compiled`)
is LLVM optimising across kernels: each kernel is one indirect call, and
sizes are read at run time (``benchmarks/first_result.py`` measures it).
"""

from __future__ import annotations

import math

import numpy as np
from control.statesp import StateSpace

from . import graph as _graph
from . import kernelcode as _kc
from ._cyrk_backend import (CyRKBackend as _CyRKBackend, NotCompilable,
                            _cyrk, _leaf_params, input_grid)
from .kernelcode import driver
from ..blocks._block import Block

__all__ = ['PlanBackend', 'PlanLoop', 'build_plan', 'driver']

_HEADER = 8
_NFEV, _TCAP, _NT, _ERR, _ERRT, _IADDR, _ILEN, _ALEN = range(8)
_SUM, _CALL = 1, 2
_A, _T = 0, 1                          # target spaces

class _Builder:
    """Lays out one loop's workspace, data and programs."""

    def __init__(self, graph):
        g = self.g = graph
        self.W = _HEADER
        self.L = self.W + g.NY
        self.Z = self.L + g.NUL
        self.U = self.Z + max([lf.ni for lf in g.leaves] + [0])
        self.fbase = self.U + g.NU
        self.data = _kc.Data(self.fbase)
        self.G = g.gather_map
        self.gains = {}

    # -- sources and sums ---------------------------------------------------
    def src(self, j):
        """``a`` offset of entry ``j`` of ``[Y, u]``."""
        return self.W + j if j < self.g.NY else self.U + (j - self.g.NY)

    def gain(self, value):
        if value == 1.0:
            return -1
        slot = self.gains.get(value)
        if slot is None:
            slot = self.gains[value] = self.data.float_slot(float(value))
        return slot

    def sum_op(self, prog, space, dst, terms):
        """``terms``: [(src, gain)] with src as in the driver."""
        prog.extend((_SUM, space, dst, len(terms)))
        for s, gval in terms:
            prog.extend((s, self.gain(gval)))

    def row_terms(self, row, xrow=None, xs=0):
        terms = []
        if xrow is not None:
            for j in np.flatnonzero(xrow):
                terms.append((-(xs + int(j)) - 1, float(xrow[j])))
        for j in np.flatnonzero(row):
            terms.append((self.src(int(j)), float(row[j])))
        return terms

    def gather(self, leaf, prog):
        """``a`` offset of ``leaf``'s input vector (ops appended when it
        gathers into the input workspace)."""
        if leaf.ni == 0:
            return self.Z
        run = self.g.direct_input(leaf)
        if run is not None:
            return (self.W if run[0] == 'Y' else self.U) + run[1]
        rows = self.G[leaf.ui:leaf.ui + leaf.ni]
        for i in range(leaf.ni):
            self.sum_op(prog, _A, self.L + leaf.ui + i,
                        self.row_terms(rows[i]))
        return self.L + leaf.ui

    def ss_ops(self, prog, leaf, Mx, Mu, space, offset):
        MG = Mu @ self.G[leaf.ui:leaf.ui + leaf.ni] if leaf.ni \
            else np.zeros((Mx.shape[0], self.G.shape[1]))
        for i in range(Mx.shape[0]):
            self.sum_op(prog, space, offset + i,
                        self.row_terms(MG[i], Mx[i], leaf.xs))

    def call(self, prog, entry, leaf, uoff, space, yoff, desc):
        prog.extend((_CALL, entry.address, leaf.xs, uoff, space, yoff,
                     desc))

    # -- programs -----------------------------------------------------------
    def program(self, steps, updates, leafinfo):
        """The ops of one program (the scheduled backend's semantics)."""
        g = self.g
        prog = []
        ufinal = {}
        for b, gather, final in g.walk(steps):
            leaf = g.leaves[b]
            info = leafinfo[b]
            if info['ss'] is not None:
                _, _, C, D = info['ss']
                self.ss_ops(prog, leaf, C, D, _A, self.W + leaf.yo)
            elif info['out'] is None:          # outputs are the states
                for i in range(leaf.no):
                    self.sum_op(prog, _A, self.W + leaf.yo + i,
                                [(-(leaf.xs + i) - 1, 1.0)])
            else:
                if gather:
                    uoff = self.gather(leaf, prog)
                    if final:
                        ufinal[b] = uoff
                    else:
                        ufinal.pop(b, None)
                else:
                    uoff = self.Z
                self.call(prog, info['out'], leaf, uoff, _A,
                          self.W + leaf.yo, info['desc'])
        for b in updates or ():
            leaf = g.leaves[b]
            info = leafinfo[b]
            if info['ss'] is not None:
                A, B, _, _ = info['ss']
                self.ss_ops(prog, leaf, A, B, _T, leaf.xs)
                continue
            uoff = ufinal.get(b)
            if uoff is None:
                uoff = self.gather(leaf, prog)
            self.call(prog, info['upd'], leaf, uoff, _T, leaf.xs,
                      info['desc'])
        return prog


def _statespace(leaf):
    sys_ = leaf.sys
    if not sys_.isctime():
        raise _kc.KernelError(f"block {leaf.name!r} is a discrete-time "
                              f"StateSpace")
    return tuple(np.array(getattr(sys_, k), dtype=float).reshape(shape)
                 for k, shape in (('A', (leaf.nx, leaf.nx)),
                                  ('B', (leaf.nx, leaf.ni)),
                                  ('C', (leaf.no, leaf.nx)),
                                  ('D', (leaf.no, leaf.ni))))


class PlanLoop:
    """A loop laid out for the driver.

    Attributes
    ----------
    system : InterconnectedSystem
    graph : nfblocks.engine.graph.Graph
    I : ndarray of int64
        The programs, descriptors and integer constants.
    entries : list of (str, str, Entry)
        ``(block, 'update' | 'output', entry)`` of every kernel used.
    cache : str
        ``'disk (warm)'`` when every entry came from the disk cache,
        ``'disk (in process)'`` when all were loaded in this process
        already, ``'disk (new)'`` when one was compiled, ``'memory: ...'``
        when one compiles in memory (the first such reason).
    compile_seconds : float
        Time spent compiling or loading entries for this loop.
    schedule : list of (str, str)
    nstates, ninputs, noutputs : int
    """

    def __init__(self, loop, *, status=True):
        import time
        t0 = time.perf_counter()
        g = _graph.build(loop)
        cycle = g.cycle_message()
        if cycle is not None:
            raise _kc.KernelError(f"algebraic loop in {loop.name!r} "
                                  f"({cycle})")
        try:
            rhs_steps, updates, out_steps = g.schedules()
        except _graph.AlgebraicLoop as exc:
            raise _kc.KernelError(f"algebraic loop in {loop.name!r} "
                                  f"({exc})") from None
        self.system = _graph.unwrap(loop)
        self.graph = g
        blocks = []
        for leaf in g.leaves:
            if isinstance(leaf.sys, Block) and not leaf.sys.compilable:
                raise _kc.KernelError(f"block {leaf.name!r} cannot be "
                                      f"compiled: {leaf.sys._jitted().reason}")
            if isinstance(leaf.sys, Block):
                blocks.append(leaf.sys)
            elif not isinstance(leaf.sys, StateSpace):
                raise _kc.KernelError(
                    f"block {leaf.name!r} ({type(leaf.sys).__name__}) is "
                    f"neither an nfblocks.Block nor a control.StateSpace; "
                    f"the compiled backend only runs declared Block "
                    f"kernels")
        how = []
        ents = dict(zip([id(b) for b in blocks],
                        _kc.entries_of(blocks, status=status, how=how,
                                       also=driver)))
        drv = driver()
        bld = _Builder(g)
        info = []
        self.entries = []
        self._slots = []               # per leaf: [(param, offset, size)]
        self._fields = []
        for leaf in g.leaves:
            sys_ = leaf.sys
            if isinstance(sys_, StateSpace):
                info.append({'ss': _statespace(leaf), 'out': None,
                             'upd': None, 'desc': -1})
                self._slots.append([])
                self._fields.append(None)
                continue
            upd, out = ents[id(sys_)]
            fields = _kc.Fields(sys_)
            vals = dict(sys_.param_values(None))
            vals.update(sys_.constants)
            start = bld.data.nfloat
            desc = bld.data.descriptor(sys_, fields, vals)
            slots = []
            for name, spec in sys_.param_specs.items():
                kind, _ = fields.kinds[fields.names.index(name)]
                if kind not in ('f', 'F'):
                    raise _kc.KernelError(
                        f"param {name!r} of block {leaf.name!r} is not a "
                        f"float or a float array")
            # the params come first among the fields, in declaration
            # order: their float offsets follow from the start
            off = bld.fbase + start
            for name, spec in sys_.param_specs.items():
                size = int(np.size(spec.default))
                slots.append((name, off, size))
                off += size
            self._slots.append(slots)
            self._fields.append(fields)
            info.append({'ss': None, 'out': out, 'upd': upd, 'desc': desc})
            for role, e in (('update', upd), ('output', out)):
                if e is not None:
                    self.entries.append((leaf.name, role, e))
        rhs = bld.program(rhs_steps, updates, info)
        out = bld.program(out_steps, None, info)
        Cyd = np.hstack([g.flat.Cy, g.flat.Dy])
        for i in range(Cyd.shape[0]):
            bld.sum_op(out, _T, i, bld.row_terms(Cyd[i]))
        data = bld.data
        self._G = bld.fbase + data.nfloat          # the input grid's start
        # I: a header, the two programs, then the descriptors and integer
        # arrays, whose offsets were taken before the header and programs
        # were known (shift them)
        shift = 6 + 1 + len(rhs) + 1 + len(out)
        head = [6, 6 + 1 + len(rhs), g.NX, g.NU, bld.U, self._G]
        progs = [len(rhs)] + _shift_desc(rhs, shift) + [len(out)] + \
            _shift_desc(out, shift)
        self.I = np.concatenate([np.array(head + progs, dtype=np.int64),
                                 _shift_refs(data.finish(), data, shift)])
        self._template = np.zeros(self._G)
        self._template[bld.fbase:self._G] = data.float_array()
        self._template[_TCAP] = math.inf
        self.nstates, self.ninputs = g.NX, g.NU
        self.noutputs = g.flat.Cy.shape[0]
        self.driver = drv
        self.rhs_address = drv.rhs.address
        names = [lf.name for lf in g.leaves]
        self.schedule = ([(names[b], 'output') for b, _ in rhs_steps]
                         + [(names[b], 'update') for b in updates])
        caches = how
        mem = [c for c in caches if c.startswith('memory')]
        if mem:
            self.cache = mem[0]
        elif any(c == 'disk (new)' for c in caches):
            self.cache = 'disk (new)'
        elif caches and all(c == 'disk (warm)' for c in caches):
            self.cache = 'disk (warm)'
        else:
            self.cache = 'disk (in process)'
        self.compile_seconds = time.perf_counter() - t0

    def pack(self, params=None, tgrid=None, U=None):
        """The float data ``a`` for ``params`` (dict or None: merged over
        the blocks' defaults as python-control merges them) and the input
        grid ``tgrid`` (nt,), ``U`` (ninputs, nt)."""
        tgrid, U = input_grid(tgrid, U, self.ninputs)
        nt = tgrid.size
        G = self._G
        a = np.empty(G + nt * (1 + self.ninputs))
        a[:G] = self._template
        merged = _leaf_params(self.system, params, [])
        for slots, (sys_, local) in zip(self._slots, merged):
            if not slots:
                continue
            vals = sys_.param_values(local)
            for name, off, size in slots:
                a[off:off + size] = np.asarray(vals[name],
                                               dtype=float).reshape(-1)
        a[G:G + nt] = tgrid
        if self.ninputs:
            a[G + nt:] = U.reshape(-1)
        a[_NT] = nt
        a[_IADDR] = float(self.I.ctypes.data)
        a[_ILEN] = float(self.I.size)
        a[_ALEN] = float(a.size)
        return a

    def __repr__(self):
        return (f"<PlanLoop of {self.system.name!r}: {self.nstates} "
                f"states, {len(self.entries)} kernel entries, cache "
                f"{self.cache}>")


def _shift_desc(prog, shift):
    """The program with its descriptor offsets (last word of each call)
    moved by ``shift``."""
    out = list(prog)
    k = 0
    while k < len(out):
        if out[k] == _SUM:
            k += 4 + 2 * out[k + 3]
        else:
            out[k + 6] += shift
            k += 7
    return out


def _shift_refs(Ibody, data, shift):
    """``Ibody`` with its references to integer arrays moved by
    ``shift``."""
    out = Ibody.copy()
    for idx, _ in data._arrays:
        out[idx] += shift
    return out


def build_plan(loop, *, status=True):
    """Lay out ``loop`` for the driver (:class:`PlanLoop`), compiling the
    kernel entries that are not cached yet.

    Raises
    ------
    nfblocks.engine.kernelcode.KernelError
        Naming the leaf that cannot run compiled and why.
    """
    return PlanLoop(loop, status=status)


class PlanBackend(_CyRKBackend):
    """The compiled backend of :func:`nfblocks.simulate`: a
    :class:`PlanLoop` executed by the driver and integrated by CyRK (the
    integration loop of :class:`nfblocks.engine.compiled.CyRKBackend`).

    Parameters
    ----------
    loop : control.InterconnectedSystem
        Leaves: :class:`nfblocks.Block` or continuous-time
        `control.StateSpace`.
    status : bool, optional
        Print the one line before compiling kernels (default True).

    Raises
    ------
    nfblocks.engine.compiled.NotCompilable
        Naming the first block that cannot run compiled and why.
    """

    name = 'compiled'

    def __init__(self, loop, *, status=True):
        if _cyrk() is None:
            raise NotCompilable("CyRK is not installed")
        try:
            self.loop = build_plan(loop, status=status)
        except _kc.KernelError as exc:
            raise NotCompilable(str(exc)) from None
        self.args = self.loop.pack(None)

    def _failed(self, what, t, x, u):
        """A kernel raised: raise its own exception, from python-control's
        evaluation of the loop at the same point."""
        sys_ = self.loop.system
        if what == 'rhs':
            sys_._rhs(t, x, u)
        else:
            sys_._out(t, x, u)
        raise RuntimeError(f"a block raised an exception in the {what} of "
                           f"{sys_.name!r} at t = {t!r}")

    def outputs(self, times, X, U):
        """System outputs (noutputs, len(times)) at states ``X`` and inputs
        ``U`` (columns at ``times``)."""
        times, X, U = self._txu(times, X, U)
        n = times.size
        Y = np.empty((self.loop.noutputs, n))
        if self.loop.driver.outputs_all(times, X, U, self.args, Y):
            for k in range(n):
                y = np.empty(self.loop.noutputs)
                if self.loop.driver.out_impl(times[k], X[:, k].copy(),
                                             U[:, k].copy(), self.args, y):
                    self._failed('outputs', float(times[k]), X[:, k],
                                 U[:, k])
        return Y

    def rhs(self, t, x, u):
        """One right-hand-side evaluation at ``(t, x, u)`` (no ``tcap``, not
        counted)."""
        dy = np.empty(self.loop.nstates)
        x, u = self._xu(x, u)
        if self.loop.driver.rhs_impl(dy, float(t), x, self.args, u):
            self._failed('rhs', float(t), x, u)
        return dy

    def output(self, t, x, u):
        """The system outputs at one ``(t, x, u)``."""
        y = np.empty(self.loop.noutputs)
        x, u = self._xu(x, u)
        if self.loop.driver.out_impl(float(t), x, u, self.args, y):
            self._failed('outputs', float(t), x, u)
        return y
