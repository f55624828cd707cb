"""Fast simulation of interconnected block diagrams (a scheduled evaluator).

``control.interconnect`` builds an `InterconnectedSystem` whose right-hand
side settles the internal signals by fixed-point iteration: every block's
output function is evaluated up to ``len(syslist) + 1`` times per call (five
times for the paper's six-block loop).  `compile_interconnect` works out once,
from the interconnect's connection matrices and each block's *feedthrough*,
an order in which every block output is computed exactly once per
evaluation, and generates a right-hand side that evaluates the blocks in that
order into preallocated buffers.  `input_output_response` is a drop-in for
`control.input_output_response` that uses it (same arguments, same
`TimeResponseData`, same solver calls; states equal to round-off).

Feedthrough convention
----------------------
The schedule needs to know which outputs of a block depend *directly* (in
the same instant) on which of its inputs.  python-control does not record
this, so the rule is, for each leaf block (nested interconnects are
flattened to their leaves):

=======================================  =====================================
block                                    feedthrough used
=======================================  =====================================
attribute ``sys.feedthrough`` is a bool  True: every output may depend on
                                         every input; False: no output
                                         depends on any input
attribute ``sys.feedthrough`` is array   boolean, shape (noutputs, ninputs);
                                         entry [i, j] True when output i may
                                         depend directly on input j
`control.StateSpace` (and transfer       exact, from ``D != 0`` (attribute
functions, converted by interconnect)    ignored)
`NonlinearIOSystem` with ``outfcn=None`` none (outputs are states)
no inputs or no outputs                  none
anything else                            **full** (conservative default)
=======================================  =====================================

A cycle of signals that runs only through feedthrough entries is an
algebraic loop: `compile_interconnect` then returns None with one
`AlgebraicLoopWarning`, and `input_output_response` falls back to
`control.input_output_response` (which settles the loop by iteration, or
raises its own "algebraic loop detected").  A declaration must be *true*:
a block that declares no feedthrough but whose output function reads its
input gets a zero input vector in that call and the results differ from
python-control's.  `declare_feedthrough` sets and checks the attribute.

A stateful block may also carry ``sys.output_and_update``, a callable
``(t, x, u, params) -> (y, dx)`` returning exactly ``(outfcn(t, x, u,
params), updfcn(t, x, u, params))``: when the block's inputs are final at
its output step, the evaluator makes that one call instead of two (an
estimator then forms its regressor once per evaluation).

Evaluation contract
-------------------
Block functions are called as python-control calls them,
``outfcn(t, x, u, params)`` and ``updfcn(t, x, u, params)``, with ``x`` and
``u`` one-dimensional float arrays (views into the evaluator's buffers: the
blocks must not modify them in place nor keep them) and ``params`` the dict
python-control would pass (``InterconnectedSystem._update_params`` semantics:
block defaults, overridden by the interconnect's merged params, overridden by
the ``params`` of the call).  Each output function needed is called once per
right-hand-side evaluation (a block whose output rows depend on its own other
outputs through a loop -- partial feedthrough -- can be called more than
once), each update function once; outputs nobody uses are not computed.  The
buffers make an evaluator non-reentrant: do not call the same `FastSystem`
from inside one of its own blocks.
"""

from __future__ import annotations

import bisect
import copy
import warnings

import numpy as np
import scipy.integrate

import control as ct
from control.nlsys import InterconnectedSystem, NonlinearIOSystem
from control.statesp import StateSpace

from .graph import (AlgebraicLoopWarning, declare_feedthrough,  # noqa: F401
                    feedthrough_matrix, register_wrapper, _AlgebraicLoop,
                    _Graph, _flatten, _blockdiag)

__all__ = ['AlgebraicLoopWarning', 'FastSystem', 'compile_interconnect',
           'declare_feedthrough', 'feedthrough_matrix',
           'input_output_response']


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
        self.ns = {'SIG': self.sig, '_dot': np.dot, '_empty': np.empty,
                   '_flat': _flat1d, 'CYD': self.Cyd,
                   'XE': np.zeros(0), 'CNT': [0]}
        self.ns['XE'].setflags(write=False)
        self.uses_ext = bool(g.flat.Dy.any())
        self.gather = {}
        for leaf in g.leaves:
            self.gather[leaf.index] = self._gather_expr(leaf)
            self.ns[f'Z{leaf.index}'] = z = np.zeros(leaf.ni)
            z.setflags(write=False)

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

    def _srcs_valid(self, leaf, valid):
        rows = self.G[leaf.ui:leaf.ui + leaf.ni, :self.g.NY]
        return bool(valid[(rows != 0).any(axis=0)].all())

    def body(self, steps, updates, safe):
        """Lines computing the outputs in `steps`, then the updates of the
        stateful leaves in `updates` (list of leaf indices)."""
        g = self.g
        wrap = (lambda e: f'_flat({e})') if safe else (lambda e: e)
        lines = []
        if self.uses_ext and g.NU:
            lines.append(f'SIG[{g.NY}:{g.NY + g.NU}] = u')
        valid = np.zeros(g.NY, dtype=bool)
        dep_i = g.dep.astype(np.int64)
        current = set()                    # leaves whose u<b> is final
        fused = set()                      # leaves updated with the output
        last = {b: k for k, (b, _) in enumerate(steps)}
        for k, (b, gather) in enumerate(steps):
            leaf = g.leaves[b]
            sl = slice(leaf.yo, leaf.yo + leaf.no)
            xexpr = f'x[{leaf.xs}:{leaf.xs + leaf.nx}]' if leaf.nx else 'XE'
            both = getattr(leaf.sys, 'output_and_update', None)
            if (updates is not None and both is not None and gather
                    and leaf.kind == 'fcn' and leaf.nx and last[b] == k
                    and b in updates and self._srcs_valid(leaf, valid)):
                # inputs final: one call gives the output and the update
                self.ns[f'BOTH{b}'] = both
                lines.append(f'u{b} = {self.gather[b]}')
                lines.append(f'y{b}, d{b} = BOTH{b}(t, {xexpr}, u{b}, '
                             f'P[{b}])')
                lines.append(f'SIG[{sl.start}:{sl.stop}] = {wrap(f"y{b}")}')
                current.add(b)
                fused.add(b)
            elif leaf.kind == 'stateout':
                lines.append(f'SIG[{sl.start}:{sl.stop}] = '
                             f'x[{leaf.xs}:{leaf.xs + leaf.no}]')
            else:
                if gather:
                    final = self._srcs_valid(leaf, valid)
                    lines.append(f'u{b} = {self.gather[b]}')
                    if final:
                        current.add(b)
                    uexpr = f'u{b}'
                else:
                    uexpr = f'Z{b}'
                if leaf.kind == 'fcn':
                    self.ns[f'OUT{b}'] = leaf.sys.outfcn
                    call = f'OUT{b}(t, {xexpr}, {uexpr}, P[{b}])'
                else:
                    self.ns[f'OUT{b}'] = leaf.sys._out
                    call = f'OUT{b}(t, {xexpr}, {uexpr})'
                lines.append(f'SIG[{sl.start}:{sl.stop}] = {wrap(call)}')
            blocked = (dep_i @ (~valid).astype(np.int64)) > 0
            valid[sl] |= ~blocked[sl]
        if updates is not None:
            lines.append(f'xd = _empty({g.NX})')
            for b in updates:
                leaf = g.leaves[b]
                xexpr = f'x[{leaf.xs}:{leaf.xs + leaf.nx}]'
                if b in fused:
                    lines.append(f'xd[{leaf.xs}:{leaf.xs + leaf.nx}] = '
                                 f'{wrap(f"d{b}")}')
                    continue
                if leaf.ni == 0:
                    uexpr = 'XE'
                elif b in current:
                    uexpr = f'u{b}'
                else:
                    lines.append(f'u{b} = {self.gather[b]}')
                    uexpr = f'u{b}'
                if leaf.kind in ('fcn', 'stateout'):
                    self.ns[f'UPD{b}'] = leaf.sys.updfcn
                    call = f'UPD{b}(t, {xexpr}, {uexpr}, P[{b}])'
                else:
                    self.ns[f'UPD{b}'] = leaf.sys._rhs
                    call = f'UPD{b}(t, {xexpr}, {uexpr})'
                lines.append(f'xd[{leaf.xs}:{leaf.xs + leaf.nx}] = '
                             f'{wrap(call)}')
        return lines

    def build(self, rhs_steps, updates, out_steps):
        ns = self.ns
        ns['P'] = [None] * len(self.g.leaves)
        ind = '\n        '
        src = []
        for kind, steps, upd in (('rhs', rhs_steps, updates),
                                 ('out', out_steps, None)):
            ret = 'xd' if kind == 'rhs' else '_dot(CYD, SIG)'
            safe = self.body(steps, upd, True)
            fast = self.body(steps, upd, False)
            src.append(
                f"def _{kind}_safe(t, x, u=XE):\n    "
                + '\n    '.join(safe + [f'return {ret}']) + '\n')
            count = "    CNT[0] += 1\n" if kind == 'rhs' else ''
            src.append(
                f"def _{kind}_fast(t, x, u=XE):\n{count}    try:\n        "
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
        for leaf in self._graph.leaves:
            P[leaf.index] = getattr(leaf.sys, '_current_params', None)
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
    >>> resp = fastsim.input_output_response(loop, np.linspace(0, 5, 51))
    >>> round(float(resp.outputs[0, -1]), 3), resp.sim_path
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
        stateful = [lf for lf in graph.leaves if lf.nx > 0]
        seed = np.zeros(graph.NY, dtype=bool)
        for lf in stateful:
            if lf.ni:
                seed |= graph.Anz[lf.ui:lf.ui + lf.ni].any(axis=0)
        rhs_steps = graph.schedule(graph.closure(seed))
        out_seed = (flat.Cy != 0).any(axis=0)
        out_steps = graph.schedule(graph.closure(out_seed))
        return FastSystem(sys, graph, rhs_steps,
                          [lf.index for lf in stateful], out_steps, params)
    except _AlgebraicLoop as exc:
        if warn:
            warnings.warn(
                f"nfblocks.engine.scheduled: algebraic loop in {sys.name!r} ({exc}); "
                f"using python-control's own evaluation",
                AlgebraicLoopWarning, stacklevel=2)
        return None


# ---------------------------------------------------------------------------
# input_output_response
# ---------------------------------------------------------------------------

def _counting_proxy(sys):
    """A shallow copy of `sys` whose ``_rhs`` counts its calls."""
    proxy = copy.copy(sys)
    count = [0]
    rhs = sys._rhs

    def counted(t, x, u):
        count[0] += 1
        return rhs(t, x, u)
    proxy._rhs = counted
    return proxy, count


def _aliases():
    from control.config import _process_kwargs, _process_param
    from control.timeresp import _timeresp_aliases
    return _process_kwargs, _process_param, _timeresp_aliases


def input_output_response(
        sys, timepts=None, inputs=0., initial_state=0., params=None,
        ignore_errors=False, transpose=False, return_states=False,
        squeeze=None, solve_ivp_kwargs=None, evaluation_times='T',
        **kwargs):
    """`control.input_output_response` through the scheduled evaluator.

    Same arguments (including the aliases ``T``, ``U``, ``X0``,
    ``return_x``, ``t_eval`` and ``solve_ivp_method``), the same solver call
    and the same `TimeResponseData` (labels, time points, squeeze and
    transpose handling).  `sys` may be an interconnect or a `FastSystem`
    from `compile_interconnect` (compile once when running many
    simulations of the same diagram).  Discrete-time and static systems are
    passed to python-control with the compiled evaluator; diagrams with an
    algebraic loop to python-control as they are (one
    `AlgebraicLoopWarning`).

    Returns
    -------
    TimeResponseData
        As python-control's, plus two attributes: ``nfev`` (number of
        right-hand-side evaluations) and ``sim_path`` ('scheduled' or
        'python-control').
    """
    raw = dict(params=params, ignore_errors=ignore_errors,
               transpose=transpose, return_states=return_states,
               squeeze=squeeze, solve_ivp_kwargs=solve_ivp_kwargs,
               evaluation_times=evaluation_times, **kwargs)
    if isinstance(sys, (list, tuple)):
        from control.timeresp import TimeResponseList
        return TimeResponseList([
            input_output_response(s, timepts, inputs, initial_state, **raw)
            for s in sys])
    if not isinstance(sys, NonlinearIOSystem):
        raise TypeError("System of type ", type(sys), " not valid")

    fast = sys if isinstance(sys, FastSystem) else \
        compile_interconnect(sys, warn=True)
    if fast is None or not fast.isctime() or fast.nstates == 0:
        if fast is None:
            target, count = _counting_proxy(sys)
        else:
            target, count = fast, None
            fast.rhs_count = 0
        resp = ct.input_output_response(
            target, timepts, inputs, initial_state, **raw)
        resp.nfev = count[0] if count is not None else fast.rhs_count
        resp.sim_path = 'python-control' if fast is None else 'scheduled'
        return resp

    try:
        _process_kwargs, _process_param, aliases = _aliases()
    except ImportError:                           # pragma: no cover
        fast.rhs_count = 0
        resp = ct.input_output_response(
            fast, timepts, inputs, initial_state, **raw)
        resp.nfev, resp.sim_path = fast.rhs_count, 'scheduled'
        return resp
    return _simulate_ctime(fast, timepts, inputs, initial_state, params,
                           ignore_errors, transpose, return_states, squeeze,
                           solve_ivp_kwargs, evaluation_times, kwargs,
                           _process_kwargs, _process_param, aliases)


def _simulate_ctime(fast, timepts, inputs, initial_state, params,
                    ignore_errors, transpose, return_states, squeeze,
                    solve_ivp_kwargs, evaluation_times, kwargs,
                    _process_kwargs, _process_param, aliases):
    """The continuous-time branch of python-control's input_output_response,
    with the scheduled rhs and a cheap input interpolation."""
    from control.nlsys import _process_vector_argument
    from control.timeresp import TimeResponseData, _check_convert_array

    kwargs = dict(kwargs)
    _process_kwargs(kwargs, aliases)
    T = _process_param('timepts', timepts, kwargs, aliases)
    U = _process_param('inputs', inputs, kwargs, aliases, sigval=0.)
    X0 = _process_param('initial_state', initial_state, kwargs, aliases,
                        sigval=0.)
    return_x = _process_param('return_states', return_states, kwargs,
                              aliases, sigval=False)
    t_eval = _process_param('evaluation_times', evaluation_times, kwargs,
                            aliases, sigval='T')

    ivp_kwargs = dict(solve_ivp_kwargs) if solve_ivp_kwargs else {}
    method = kwargs.pop('solve_ivp_method', None)
    alt = kwargs.pop('method', None)
    if method:
        if alt:
            raise ValueError("ivp_method specified more than once")
        ivp_kwargs['method'] = method
    elif alt:
        ivp_kwargs['method'] = alt
    if ivp_kwargs.get('method', None) is None:
        ivp_kwargs['method'] = 'RK45'
    if kwargs:
        raise TypeError("unrecognized keyword(s): ", str(kwargs))

    n_t = len(T)
    if ivp_kwargs.get('t_eval'):
        if isinstance(t_eval, str) and t_eval == 'T':
            t_eval = ivp_kwargs.pop('t_eval')
        else:
            raise ValueError("t_eval specified more than once")
    if isinstance(t_eval, str) and t_eval == 'T':
        t_eval = T

    # Inputs: a list of per-signal pieces is broadcast along time and stacked
    if isinstance(U, (tuple, list)) and len(U) != n_t:
        pieces = []
        for k, piece in enumerate(U):
            piece = np.array(piece)
            if piece.ndim == 0 or (piece.ndim == 1
                                   and piece.shape[0] != T.shape[0]):
                piece = np.outer(piece, np.ones_like(T))
            elif not ((piece.ndim == 1 and piece.shape[0] == T.shape[0])
                      or (piece.ndim == 2 and piece.shape[1] == T.shape[0])):
                raise ValueError(f"Input element {k} has inconsistent shape")
            pieces.append(piece)
        U = np.vstack(pieces)
    ninputs = fast.ninputs
    shapes = ([(n_t,), (1, n_t)] if ninputs is None or ninputs == 1
              else [(ninputs, n_t)])
    U = _check_convert_array(U, shapes, 'Parameter `U`: ', squeeze=False)
    U = U.reshape(-1, n_t)
    ninputs = U.shape[0]

    X0, nstates = _process_vector_argument(X0, "X0", fast.nstates)
    fast._update_params(params)
    noutputs = np.shape(fast._out(T[0], X0, U[:, 0]))[0]
    if fast.noutputs is not None and fast.noutputs != noutputs:
        raise RuntimeError(
            f"inconsistent size of outputs; system specified "
            f"{fast.noutputs}, output function returned {noutputs}")

    # u(t): python-control's linear interpolation (same arithmetic)
    Tl = [T[k] for k in range(n_t)]
    UT = np.ascontiguousarray(U.T)
    last = n_t - 1

    def ufun(t):
        k = min(max(bisect.bisect_left(Tl, t), 1), last)
        a = (t - Tl[k - 1]) / (Tl[k] - Tl[k - 1])
        return UT[k - 1] * (1. - a) + UT[k] * a

    rhs_fast = fast._rhs_fast
    if ninputs == 0:
        fun = rhs_fast                     # u defaults to the empty vector
    else:
        def fun(t, x):
            return rhs_fast(t, x, ufun(t))

    fast.rhs_count = 0
    soln = scipy.integrate.solve_ivp(
        fun, (T[0], T[-1]), X0, t_eval=t_eval, vectorized=False,
        **ivp_kwargs)
    nfev = fast.rhs_count
    if not soln.success:
        message = "solve_ivp failed: " + soln.message
        if not ignore_errors:
            raise RuntimeError(message)
    else:
        message = None

    u = np.zeros((ninputs, len(soln.t)))
    y = np.zeros((noutputs, len(soln.t)))
    out_fast = fast._out_fast
    for k, t in enumerate(soln.t):
        u[:, k] = ufun(t)
        y[:, k] = out_fast(t, np.array(soln.y[:, k]), u[:, k])

    sys0 = fast.system
    resp = TimeResponseData(
        soln.t, y, soln.y, u, params=params, issiso=sys0.issiso(),
        output_labels=sys0.output_labels, input_labels=sys0.input_labels,
        state_labels=sys0.state_labels, sysname=sys0.name,
        title="Input/output response for " + sys0.name,
        transpose=transpose, return_x=return_x, squeeze=squeeze,
        success=soln.success, message=message)
    resp.nfev = nfev
    resp.sim_path = 'scheduled'
    return resp
