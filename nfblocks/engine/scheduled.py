"""The scheduled backend: a loop evaluated in an explicit block order.

``control.interconnect`` builds an `InterconnectedSystem` whose right-hand
side settles the internal signals by fixed-point iteration: every block's
output function is evaluated up to ``len(syslist) + 1`` times per call (five
times for the paper's six-block loop).  `compile_interconnect` takes the
order in which every block output is computed exactly once per evaluation
from the loop's graph (:mod:`nfblocks.engine.graph`, which also defines the
feedthrough rule and what an algebraic loop is), and generates a
right-hand side that evaluates the blocks in that order into preallocated
buffers.  :func:`nfblocks.simulate` integrates it with
:func:`scipy.integrate.solve_ivp` (``backend='scheduled'``).

Evaluation contract
-------------------
An :class:`nfblocks.Block` is evaluated through its kernels (numba-compiled
when numba compiles them, see :func:`nfblocks.blocks._block.jit_kernels`):
``output(t, x, u, p, y)`` writes into a buffer of the block, ``update(t, x,
u, p, dx)`` straight into the state derivative; ``p`` is the block's
params tuple for the current params.  Any other block is called as
python-control calls it, ``outfcn(t, x, u, params)`` and ``updfcn(t, x, u,
params)``, with ``params`` the dict python-control would pass
(``InterconnectedSystem._update_params`` semantics).  ``x`` and ``u`` are
one-dimensional float arrays (views into the evaluator's buffers: blocks
must not modify them in place nor keep them).  Each output function needed
is called once per right-hand-side evaluation (a block whose output rows
depend on its own other outputs through a loop -- partial feedthrough --
can be called more than once), each update function once; outputs nobody
uses are not computed.  The buffers make an evaluator non-reentrant: do not
call the same `FastSystem` from inside one of its own blocks.  A diagram
with an algebraic loop has no schedule: `compile_interconnect` returns None
(with one `AlgebraicLoopWarning` when asked).
"""

from __future__ import annotations

import warnings

import numpy as np

from control.nlsys import NonlinearIOSystem

from .graph import (AlgebraicLoopWarning, declare_feedthrough,  # noqa: F401
                    feedthrough_matrix, register_wrapper, _AlgebraicLoop,
                    _Graph, _flatten)

__all__ = ['AlgebraicLoopWarning', 'FastSystem', 'compile_interconnect',
           'declare_feedthrough', 'feedthrough_matrix']


# ---------------------------------------------------------------------------
# Code generation
# ---------------------------------------------------------------------------

def _flat1d(value):
    return np.asarray(value).reshape(-1)


class _Codegen:
    """Builds the straight-line rhs/out functions for one schedule."""

    def __init__(self, graph):
        g = graph
        self.g = g
        NY, NU = g.NY, g.NU
        self.ZERO = NY + NU                  # index of a slot kept at 0.0
        self.sig = np.zeros(NY + NU + 1)
        G = np.zeros((g.NUL, NY + NU + 1))
        G[:, :NY] = g.flat.A
        G[:, NY:NY + NU] = g.flat.B
        self.G = G
        self.Cyd = np.zeros((g.flat.Cy.shape[0], NY + NU + 1))
        self.Cyd[:, :NY] = g.flat.Cy
        self.Cyd[:, NY:NY + NU] = g.flat.Dy
        # outputs that pick one signal each are gathered, not multiplied
        # (a NaN of one signal would reach every output through the zeros)
        rows = self.Cyd != 0
        pick = rows.sum(axis=1) == 1
        self.out_expr = '_dot(CYD, SIG)'
        if pick.all() and np.all(self.Cyd[rows] == 1.0):
            self.out_expr = 'SIG[CYI]'
        self.ns = {'SIG': self.sig, '_dot': np.dot, '_empty': np.empty,
                   '_flat': _flat1d, 'CYD': self.Cyd,
                   'CYI': np.argmax(rows, axis=1) if rows.size else
                   np.zeros(0, dtype=np.intp),
                   '_asc': np.ascontiguousarray,
                   'XE': np.zeros(0), 'CNT': [0]}
        self.uses_ext = bool(g.flat.Dy.any())
        self.gather = {}
        for leaf in g.leaves:
            self.gather[leaf.index] = self._gather_expr(leaf)
            # writable, so a block's kernel sees one argument type (the
            # kernels never write their inputs)
            self.ns[f'Z{leaf.index}'] = np.zeros(leaf.ni)

    def _gather_expr(self, leaf):
        """Python expression giving the input vector of `leaf`."""
        if leaf.ni == 0:
            return 'XE'
        g, b = self.g, leaf.index
        rows = self.G[leaf.ui:leaf.ui + leaf.ni]
        if rows[:, g.NY:g.NY + g.NU].any():
            self.uses_ext = True
        nnz = (rows != 0).sum(axis=1)
        if (nnz <= 1).all():
            idx = np.array([np.flatnonzero(r)[0] if n else self.ZERO
                            for r, n in zip(rows, nnz)], dtype=np.intp)
            gain = np.array([r[i] if n else 1.0
                             for r, n, i in zip(rows, nnz, idx)])
            if (gain == 1.0).all():
                if (np.diff(idx) == 1).all():
                    return f'SIG[{idx[0]}:{idx[-1] + 1}]'
                self.ns[f'IDX{b}'] = idx
                return f'SIG[IDX{b}]'
            self.ns[f'IDX{b}'] = idx
            self.ns[f'GAIN{b}'] = gain
            return f'(SIG[IDX{b}] * GAIN{b})'
        self.ns[f'GM{b}'] = np.ascontiguousarray(rows)
        return f'_dot(GM{b}, SIG)'

    def body(self, steps, updates, safe):
        """Lines computing the outputs in `steps`, then the updates of the
        stateful leaves in `updates` (list of leaf indices)."""
        g = self.g
        wrap = (lambda e: f'_flat({e})') if safe else (lambda e: e)
        lines = []
        if self.uses_ext and g.NU:
            lines.append(f'SIG[{g.NY}:{g.NY + g.NU}] = u')
        current = set()                    # leaves whose u<b> is final
        for b, gather, final in g.walk(steps):
            leaf = g.leaves[b]
            sl = slice(leaf.yo, leaf.yo + leaf.no)
            xexpr = f'x[{leaf.xs}:{leaf.xs + leaf.nx}]' if leaf.nx else 'XE'
            if leaf.kind == 'stateout' or (
                    leaf.kind == 'block' and leaf.sys.kernels[1] is None):
                lines.append(f'SIG[{sl.start}:{sl.stop}] = '
                             f'x[{leaf.xs}:{leaf.xs + leaf.no}]')
            else:
                if gather:
                    lines.append(f'u{b} = {self.gather[b]}')
                    if final:
                        current.add(b)
                    uexpr = f'u{b}'
                else:
                    uexpr = f'Z{b}'
                if leaf.kind == 'block':
                    # the block's output kernel writes into its buffer
                    self.ns[f'OUT{b}'] = leaf.sys._jitted().output_entry
                    self.ns[f'YB{b}'] = np.empty(leaf.no)
                    lines.append(f'OUT{b}(t, {xexpr}, {uexpr}, PT[{b}], '
                                 f'YB{b})')
                    lines.append(f'SIG[{sl.start}:{sl.stop}] = YB{b}')
                else:
                    if leaf.kind == 'fcn':
                        self.ns[f'OUT{b}'] = leaf.sys.outfcn
                        call = f'OUT{b}(t, {xexpr}, {uexpr}, P[{b}])'
                    else:
                        self.ns[f'OUT{b}'] = leaf.sys._out
                        call = f'OUT{b}(t, {xexpr}, {uexpr})'
                    lines.append(f'SIG[{sl.start}:{sl.stop}] = {wrap(call)}')
        if updates is not None:
            lines.append(f'xd = _empty({g.NX})')
            for b in updates:
                leaf = g.leaves[b]
                xexpr = f'x[{leaf.xs}:{leaf.xs + leaf.nx}]'
                if leaf.ni == 0:
                    uexpr = 'XE'
                elif b in current:
                    uexpr = f'u{b}'
                else:
                    lines.append(f'u{b} = {self.gather[b]}')
                    uexpr = f'u{b}'
                xd = f'xd[{leaf.xs}:{leaf.xs + leaf.nx}]'
                if leaf.kind == 'block':
                    self.ns[f'UPD{b}'] = leaf.sys._jitted().update_entry
                    lines.append(f'UPD{b}(t, {xexpr}, {uexpr}, PT[{b}], '
                                 f'{xd})')
                    continue
                if leaf.kind in ('fcn', 'stateout'):
                    self.ns[f'UPD{b}'] = leaf.sys.updfcn
                    call = f'UPD{b}(t, {xexpr}, {uexpr}, P[{b}])'
                else:
                    self.ns[f'UPD{b}'] = leaf.sys._rhs
                    call = f'UPD{b}(t, {xexpr}, {uexpr})'
                lines.append(f'{xd} = {wrap(call)}')
        return lines

    def build(self, rhs_steps, updates, out_steps):
        ns = self.ns
        ns['P'] = [None] * len(self.g.leaves)
        ns['PT'] = [None] * len(self.g.leaves)
        ind = '\n        '
        src = []
        for kind, steps, upd in (('rhs', rhs_steps, updates),
                                 ('out', out_steps, None)):
            ret = 'xd' if kind == 'rhs' else self.out_expr
            safe = self.body(steps, upd, True)
            fast = self.body(steps, upd, False)
            # the blocks' compiled entry points take C-contiguous vectors
            # (a solver may hand over a strided column of its states)
            contig = "    x = _asc(x)\n"
            src.append(
                f"def _{kind}_safe(t, x, u=XE):\n{contig}    "
                + '\n    '.join(safe + [f'return {ret}']) + '\n')
            count = "    CNT[0] += 1\n" if kind == 'rhs' else ''
            src.append(
                f"def _{kind}_fast(t, x, u=XE):\n{count}{contig}    try:\n        "
                + ind.join(fast + [f'return {ret}'])
                + f"\n    except (ValueError, TypeError):\n"
                f"        return _{kind}_safe(t, x, u)\n")
        self.source = '\n'.join(src)
        exec(compile(self.source, '<nfblocks.engine.scheduled>', 'exec'), ns)
        return ns['_rhs_fast'], ns['_out_fast']


# ---------------------------------------------------------------------------
# FastSystem
# ---------------------------------------------------------------------------

@register_wrapper
class FastSystem(NonlinearIOSystem):
    """An interconnect evaluated by an explicit schedule.

    Made by `compile_interconnect`; a `NonlinearIOSystem` with the same
    name, signals, states, timebase and params as the interconnect it was
    made from (`system`), so python-control's own functions accept it.

    Attributes
    ----------
    system : InterconnectedSystem
        The original interconnect (its blocks are shared, not copied).
    schedule : list of (str, str)
        ``(block name, 'output' | 'update')`` in evaluation order of `rhs`.
    rhs_count : int
        Number of right-hand-side evaluations so far, through `rhs` or
        `fast_rhs` (reset with ``rhs_count = 0``).
    fast_rhs, fast_out : callable
        ``fast_rhs(t, x, u)`` and ``fast_out(t, x, u)``: `rhs` and `out`
        without argument conversion, for solvers -- ``x`` must be a 1-D
        float ndarray of length nstates, ``u`` one of length ninputs (it
        may be omitted when ninputs == 0).  ``fast_rhs`` returns a new
        array each call.
    source : str
        The generated evaluation code (for inspection).
    """

    def __init__(self, system, graph, rhs_steps, updates, out_steps,
                 params=None):
        self.system = system
        self._graph = graph
        self._steps = (list(rhs_steps), list(updates), list(out_steps))
        self._cg = _Codegen(graph)
        self._rhs_fast, self._out_fast = self._cg.build(
            rhs_steps, updates, out_steps)
        self.fast_rhs, self.fast_out = self._rhs_fast, self._out_fast
        self._cnt = self._cg.ns['CNT']
        self.source = self._cg.source
        names = [lf.name for lf in graph.leaves]
        self.schedule = ([(names[b], 'output') for b, _ in rhs_steps]
                         + [(names[b], 'update') for b in updates])

        def updfcn(t, x, u, params):
            self._update_params(params)
            return self.rhs(t, x, u)

        def outfcn(t, x, u, params):
            self._update_params(params)
            return self.out(t, x, u)

        self._base_params = dict(params) if params else {}
        merged = dict(system.params)
        merged.update(self._base_params)
        super().__init__(
            updfcn, outfcn, inputs=list(system.input_labels),
            outputs=list(system.output_labels),
            states=list(system.state_labels), dt=system.dt,
            name=system.name, params=merged)
        self._update_params(None)

    # python-control's hooks ------------------------------------------------
    def _update_params(self, params):
        local = dict(self._base_params)
        if params:
            local.update(params)
        self.system._update_params(local)
        P = self._cg.ns['P']
        PT = self._cg.ns['PT']
        for leaf in self._graph.leaves:
            P[leaf.index] = getattr(leaf.sys, '_current_params', None)
            if leaf.kind == 'block':
                PT[leaf.index] = leaf.sys.p
        self._current_params = getattr(self.system, '_current_params', {})

    def _rhs(self, t, x, u):
        return self.rhs(t, x, u)

    def _out(self, t, x, u):
        return self.out(t, x, u)

    # public ------------------------------------------------------------------
    @property
    def rhs_count(self):
        return self._cnt[0]

    @rhs_count.setter
    def rhs_count(self, value):
        self._cnt[0] = int(value)

    def rhs(self, t, x, u=None):
        """State derivative (or next state) at (t, x, u); equals the
        interconnect's ``_rhs`` with the current params."""
        x = np.array(x, dtype=float, ndmin=1).reshape(-1)
        u = (self._cg.ns['XE'] if u is None
             else np.array(u, dtype=float, ndmin=1).reshape(-1))
        return self._rhs_fast(t, x, u)

    def out(self, t, x, u=None):
        """System outputs at (t, x, u); equals the interconnect's ``_out``."""
        x = np.array(x, dtype=float, ndmin=1).reshape(-1)
        u = (self._cg.ns['XE'] if u is None
             else np.array(u, dtype=float, ndmin=1).reshape(-1))
        return self._out_fast(t, x, u)

    def __str__(self):
        order = ', '.join(f'{n}.{k}' for n, k in self.schedule)
        return (f"FastSystem of {self.system.name!r} ({self.nstates} states)"
                f"\nSchedule: {order}")


def compile_interconnect(sys, params=None, *, warn=True):
    """Work out an explicit evaluation order for an interconnect.

    Parameters
    ----------
    sys : NonlinearIOSystem
        Usually the result of `control.interconnect` (nested interconnects,
        `StateSpace` and transfer-function blocks, signal gains included);
        any other I/O system is treated as a single block.
    params : dict, optional
        Parameter values that override the interconnect's own (merged)
        params for every evaluation of the result; the ``params`` of a later
        `input_output_response` call override these in turn.
    warn : bool, default True
        Issue the one-line `AlgebraicLoopWarning` when returning None.

    Returns
    -------
    FastSystem or None
        None when the diagram has an algebraic loop (a cycle through direct
        feedthrough, under the feedthrough rule of this module's docstring)
        or structure this evaluator does not understand.

    Raises
    ------
    TypeError
        If `sys` is not a `NonlinearIOSystem`.
    ValueError
        If a block's ``feedthrough`` attribute has the wrong form.

    Examples
    --------
    >>> import numpy as np, control as ct
    >>> from nfblocks.engine import scheduled as fastsim
    >>> plant = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x,
    ...                  states=1, inputs=['u'], outputs=['y'], name='plant')
    >>> plant = fastsim.declare_feedthrough(plant, False)
    >>> ctrl = ct.nlsys(None, lambda t, x, u, p: 2.0 * (1.0 - u),
    ...                 inputs=['y'], outputs=['u'], name='ctrl')
    >>> loop = ct.interconnect([plant, ctrl], outlist=['y'], name='loop')
    >>> fast = fastsim.compile_interconnect(loop)
    >>> fast.schedule
    [('plant', 'output'), ('ctrl', 'output'), ('plant', 'update')]
    >>> bool(np.allclose(fast.rhs(0.0, [0.5]), loop._rhs(0.0, [0.5], [])))
    True
    >>> import nfblocks as nfb
    >>> resp = nfb.simulate(loop, np.linspace(0, 5, 51), backend='scheduled')
    >>> round(float(resp.outputs[0, -1]), 3), resp.backend
    (0.667, 'scheduled')
    """
    if isinstance(sys, FastSystem):
        sys = sys.system
    if not isinstance(sys, NonlinearIOSystem):
        raise TypeError(
            f"sys must be a control.NonlinearIOSystem (e.g. the result of "
            f"control.interconnect), got {type(sys)!r}")
    try:
        flat = _flatten(sys, ())
        graph = _Graph(flat)
        loop = graph.cycle_message()
        if loop is not None:
            raise _AlgebraicLoop(loop)
        rhs_steps, updates, out_steps = graph.schedules()
        return FastSystem(sys, graph, rhs_steps, updates, out_steps, params)
    except _AlgebraicLoop as exc:
        if warn:
            warnings.warn(
                f"nfblocks.engine.scheduled: algebraic loop in {sys.name!r} ({exc}); "
                f"using python-control's own evaluation",
                AlgebraicLoopWarning, stacklevel=2)
        return None
