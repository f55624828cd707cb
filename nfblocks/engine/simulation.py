"""One simulation front end: :func:`simulate`, for every backend.

:func:`simulate` takes python-control's arguments (``timepts``, ``inputs``
/ ``U``, ``initial_state`` / ``X0``, ``params``, ``solve_ivp_method``,
``solve_ivp_kwargs``) in python-control's order, parses them once, and
hands the integration to a backend:

================  ============================================================
backend           evaluates the loop's right-hand side with
================  ============================================================
``'compiled'``    the loop's evaluation plan (:mod:`nfblocks.engine.plan`),
                  executed by one compiled driver that calls each block's
                  kernel entry (compiled once per block kind,
                  :mod:`nfblocks.engine.kernelcode`), integrated by CyRK's
                  compiled solvers
``'compiled-``    one generated numba module per loop with every kernel
inline'``         inlined (:mod:`nfblocks.engine.compiled`): faster per
                  evaluation, but compiled anew for each loop shape
``'scheduled'``   an explicit block order worked out once from the loop's
                  graph, each block's (jitted) kernel called from Python,
                  integrated by :func:`scipy.integrate.solve_ivp`
                  (:mod:`nfblocks.engine.scheduled`)
``'python-``      python-control's own ``_rhs`` (its fixed-point settling of
control'``        the internal signals), integrated by ``solve_ivp``
================  ============================================================

``backend='auto'`` (the default) runs compiled when numba is installed and
every block has a kernel numba compiles, and otherwise the scheduled
backend, saying once which block kept the loop from compiling.  Every
backend integrates segment by segment between the blocks' breakpoints, with
the same solver settings, and returns the same ``TimeResponseData`` with
``resp.backend``, ``resp.nfev`` and ``resp.wall_time``.
"""

from __future__ import annotations

import functools
import math
import sys as _sys
import time as _time
import warnings

import numpy as np
import scipy.integrate
import scipy.optimize
import control as ct

from .._progress import ProgressLine
from . import fixed_step as _fixed_step
from . import graph as _graph
from . import hybrid as _hybrid
from .limits import (RunInfo, SimulationDiverged, SimulationError,  # noqa
                     SimulationInterrupted, SimulationTimeout, _HUGE,
                     _Stopped, _check_budget, _check_failure, _check_state)
from .._checks import floats, real
from ..blocks._block import Block, initial_state, leaves

__all__ = ['simulate', 'solver_hints', 'BackendNotice', 'SimulationError',
           'SimulationDiverged', 'SimulationTimeout',
           'SimulationInterrupted', 'RunInfo',
           'ParamCollisionWarning', 'param_collisions', 'DEFAULT_RTOL',
           'DEFAULT_ATOL', 'DEFAULT_DT', 'BACKENDS']

#: Default relative tolerance of :func:`simulate`.
DEFAULT_RTOL = 1e-7
#: Default absolute tolerance of :func:`simulate`.
DEFAULT_ATOL = 1e-9
#: Default output grid spacing (s) when ``timepts`` is a horizon.
DEFAULT_DT = 0.01
#: Accepted values of ``backend``.
BACKENDS = ('auto', 'compiled', 'compiled-inline', 'scheduled',
            'python-control')


class _NonFinite(Exception):
    """A right-hand-side evaluation returned non-finite derivatives."""

    def __init__(self, time, signals):
        super().__init__(time)
        self.time, self.signals = float(time), signals


class ParamCollisionWarning(UserWarning):
    """Two blocks of a loop declare the same param name with different
    defaults: python-control merges a loop's params into one dict, so both
    blocks see one value."""


def param_collisions(sys):
    """``{name: [block names]}`` of the params that several blocks of
    ``sys`` declare with different defaults."""
    seen = {}
    for leaf in leaves(sys):
        if isinstance(leaf, Block):
            for key, spec in leaf.param_specs.items():
                seen.setdefault(key, []).append((leaf.name, spec.default))
    out = {}
    for key, users in seen.items():
        first = users[0][1]
        if any(np.shape(v) != np.shape(first) or not np.array_equal(v, first)
               for _, v in users[1:]):
            out[key] = [name for name, _ in users]
    return out


def declared_params(sys):
    """The params the blocks of ``sys`` declare, each bare and qualified by
    its block's name (``'rate'``, ``'b2.rate'``); None when a nonlinear
    leaf is not a :class:`~nfblocks.Block` (it may read any name)."""
    names = set()
    for leaf in leaves(sys):
        if isinstance(leaf, Block):
            names.update(leaf.params)
            names.update(f'{leaf.name}.{k}' for k in leaf.params)
        elif isinstance(leaf, ct.NonlinearIOSystem):
            return None
    return names


def _check_param_names(sys, params):
    """Refuse a params key that no block declares (a typo would otherwise
    run the defaults without a word), when every nonlinear leaf is a
    :class:`~nfblocks.Block` (other systems may read undeclared params)."""
    names = declared_params(sys)
    if names is None:
        return
    unknown = sorted(k for k in params if k not in names)
    if unknown:
        qualified = sorted(k for k in names if '.' in k)
        known = sorted(k for k in names if '.' not in k)
        example = qualified[0] if qualified else 'block.param'
        raise ValueError(
            f"params {unknown} are not params of any block of {sys.name!r}; "
            f"its blocks declare {known} (a name qualified by a "
            f"block's, such as {example!r}, sets that block's alone)")


class BackendNotice(UserWarning):
    """``backend='auto'`` could not use the fastest backend (the message
    says which block kept it from compiling)."""


def solver_hints(sys):
    """Breakpoints and step bound declared by the blocks of ``sys``.

    Blocks declare ``breakpoints`` (times where their functions jump, e.g.
    a disturbance window or a payload switch) and ``max_step`` (a step that
    resolves an oscillating signal); see :class:`nfblocks.Block`.

    Returns
    -------
    breakpoints : tuple of float
    max_step : float (``inf`` when no block bounds it)
    """
    bps, step = set(), math.inf
    for leaf in leaves(sys):
        if isinstance(leaf, Block):
            bps.update(leaf.breakpoints)
            step = min(step, leaf.max_step)
    return tuple(sorted(bps)), step


def _time_grid(T, dt, name='timepts'):
    """Output grid from a horizon (``0, dt, ..., T``) or explicit points."""
    if isinstance(T, (str, bytes)):
        raise TypeError(f"{name} must be a horizon (s) or an array of time "
                        f"points, got the string {T!r}")
    if np.ndim(T) == 0:
        try:
            Tf = float(T)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a horizon (s) or an array of "
                            f"time points, got {T!r}") from None
        if not (math.isfinite(Tf) and Tf > 0):
            raise ValueError(f"{name} must be a positive finite horizon, "
                             f"got {T!r}")
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number, got "
                             f"{dt!r}")
        # whole steps that fit (the 1e-9 absorbs rounding of T / dt), and T
        # itself when it is not on the grid: the grid never passes T
        nseg = int(math.floor(Tf / dt + 1e-9))
        try:
            timepts = np.linspace(0.0, nseg * dt, nseg + 1)
        except MemoryError:
            raise MemoryError(
                f"{name}={Tf:g} s at dt={dt:g} s is {nseg + 1:.3g} time "
                f"points, more than fit in memory; choose a larger dt or "
                f"give the time points") from None
        if timepts[-1] < Tf - 1e-9 * dt:
            timepts = np.append(timepts, Tf)
        else:
            timepts[-1] = Tf
        return timepts
    try:
        timepts = np.asarray(T, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a horizon (s) or an array of time "
                        f"points, got {T!r}") from None
    if timepts.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of time points, got "
                         f"shape {timepts.shape}")
    steps = np.diff(timepts)
    if timepts.size < (2 if name == 'timepts' else 1) or not np.all(
            np.isfinite(timepts)) or not (np.all(steps > 0) or
                                          np.all(steps < 0)):
        raise ValueError(
            f"{name} must be a horizon or at least two finite, strictly "
            f"increasing (or, for a run backwards in time, decreasing) time "
            f"points" if name == 'timepts' else
            f"{name} must be finite, strictly monotonic time points")
    return timepts


def _initial_state(sys, X0):
    """``X0`` as a flat array, by python-control's rules: default the
    blocks' declared ``x0`` (zero for other systems); a scalar fills every
    state; a list (or tuple) of arrays and numbers is flattened and
    concatenated; a vector shorter than the state is padded with zeros,
    with a warning when its last entry is not zero (``[x_plant, 0]``
    starts a loop's other blocks at zero)."""
    n = sys.nstates
    if X0 is None:
        return initial_state(sys)
    if isinstance(X0, (list, tuple)):
        parts = [floats('initial_state', v).reshape(-1) for v in X0]
        X0 = np.concatenate(parts) if parts else np.zeros(0)
    elif np.ndim(X0) == 0:
        X0 = np.full(n, real('initial_state', X0, finite=False))
    else:
        X0 = floats('initial_state', X0)
        if sum(d > 1 for d in X0.shape) > 1:
            raise ValueError(
                f"initial_state must be a vector (or a single row or "
                f"column) of {n} values, got shape {X0.shape}")
        X0 = X0.reshape(-1)
    if 0 < X0.size < n:
        if X0[-1] != 0:
            warnings.warn(f"X0 too short; padding with zeros (initial_state "
                          f"has {X0.size} entries, {sys.name!r} "
                          f"{n} states)", UserWarning, stacklevel=4)
        X0 = np.concatenate([X0, np.zeros(n - X0.size)])
    if X0.shape != (n,):
        raise ValueError(f"inconsistent information to determine size of "
                         f"X0: initial_state has {X0.size} entries, "
                         f"{sys.name!r} {n} states")
    if not np.all(np.isfinite(X0)):
        raise ValueError("initial_state must be finite")
    return X0


def _sized(sys, X0, U, timepts):
    """``sys``, or for a system declared without sizes (python-control's
    ``nlsys(updfcn, outfcn)``) a copy sized as python-control sizes it:
    states from ``X0``, inputs from ``U``, outputs from one evaluation of
    the output function at the start."""
    if None not in (sys.nstates, sys.ninputs, sys.noutputs):
        return sys
    nstates, ninputs = sys.nstates, sys.ninputs
    if nstates is None:
        nstates = 0 if X0 is None else np.concatenate(
            [np.asarray(v, dtype=float).reshape(-1) for v in X0]).size \
            if isinstance(X0, (list, tuple)) and X0 else np.size(X0)
    if ninputs is None:
        arr = np.asarray(_stacked(U, timepts.size), dtype=float)
        ninputs = arr.shape[0] if arr.size > 1 else arr.size
    noutputs = sys.noutputs
    if noutputs is None:
        if sys.outfcn is None:
            noutputs = nstates
        else:
            x0 = np.zeros(nstates) if X0 is None else \
                _initial_state(_Sizes(nstates, sys.name), X0)
            ugrid, uvals = _inputs(_Sizes(0, sys.name, ninputs), U, timepts)
            noutputs = np.size(sys.outfcn(timepts[0], x0, uvals[:, 0],
                                          sys.params))
    return ct.nlsys(sys.updfcn, sys.outfcn, states=nstates, inputs=ninputs,
                    outputs=noutputs, params=sys.params, dt=sys.dt,
                    name=sys.name)


class _Sizes:
    """What :func:`_initial_state` and :func:`_inputs` read of a system."""

    def __init__(self, nstates, name, ninputs=0):
        self.nstates, self.name, self.ninputs = nstates, name, ninputs


def _stacked(U, nt):
    """The inputs ``U`` as one array, python-control's way: a list (or
    tuple) whose length is not the number of time points ``nt`` is a list
    of parts, stacked in order (a number or a vector: constant rows, one
    per entry; an array with ``nt`` columns: its rows); anything else is
    returned as it is."""
    if isinstance(U, (list, tuple)) and len(U) != nt:
        rows = []
        for i, part in enumerate(U):
            try:
                arr = np.asarray(part, dtype=float)
            except (TypeError, ValueError):
                raise TypeError(f"inputs[{i}] must be numbers, got "
                                f"{part!r}") from None
            if arr.ndim == 0 or (arr.ndim == 1 and arr.size != nt):
                arr = np.outer(arr, np.ones(nt))
            elif arr.ndim == 1 or (arr.ndim == 2 and arr.shape[1] == nt):
                arr = arr.reshape(-1, nt)
            else:
                raise ValueError(
                    f"inputs[{i}] has inconsistent shape {arr.shape}: a part "
                    f"of the inputs is a number, a vector or an array with "
                    f"{nt} columns (one per time point)")
            rows.append(arr)
        U = np.vstack(rows) if rows else np.zeros((0, nt))
    return U


def _inputs(sys, U, timepts):
    """(grid, values (m, len(grid))) of the piecewise-linear inputs (``U``
    as :func:`_stacked` reads it)."""
    m, nt = sys.ninputs, timepts.size
    U = _stacked(U, nt)
    try:
        Uarr = np.asarray(U, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"inputs must be numbers, got {U!r}") from None
    if Uarr.ndim == 0:
        vals = np.full((m, 2), float(Uarr))
        grid = timepts[[0, -1]]
    elif Uarr.ndim == 1 and Uarr.shape == (m,):
        vals = np.repeat(Uarr[:, None], 2, axis=1)
        grid = timepts[[0, -1]]
    elif Uarr.shape == (m, nt) or (m == 1 and Uarr.shape == (nt,)):
        vals = Uarr.reshape(m, nt).copy()
        grid = timepts
    else:
        raise ValueError(
            f"inputs (U): Wrong shape {Uarr.shape}; give a scalar, {m} "
            f"values, or an array of shape ({m}, {nt}) (one column per time "
            f"point)")
    if not np.all(np.isfinite(vals)):
        raise ValueError("inputs must be finite")
    return np.ascontiguousarray(grid), np.ascontiguousarray(vals)


def input_function(grid, vals):
    """``u(t)``: linear interpolation of ``vals`` (m, len(grid)) on
    ``grid``, held constant outside (python-control's interpolation)."""
    last = grid.size - 1
    if vals.shape[0] == 0:
        empty = np.zeros(0)
        return lambda t: empty
    if not np.any(np.diff(vals, axis=1)):
        const = vals[:, 0].copy()
        return lambda t: const
    VT = np.ascontiguousarray(vals.T)
    gl = grid.tolist()
    import bisect

    def ufun(t):
        k = min(max(bisect.bisect_left(gl, t), 1), last)
        w = (t - gl[k - 1]) / (gl[k] - gl[k - 1])
        return VT[k - 1] * (1. - w) + VT[k] * w
    return ufun


def _segments(timepts, breakpoints):
    """Integration intervals between breakpoints inside the grid.

    Yields ``(a, b, sel, teval, last)``: the interval, the grid points it
    owns (``a <= t < b``, and ``t <= b`` for the last), and the evaluation
    times (those points, plus ``b`` itself except for the last interval,
    whose state starts the next one).
    """
    t0, tf = timepts[0], timepts[-1]
    edges = [t0] + [b for b in breakpoints if t0 < b < tf] + [tf]
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        last = k == len(edges) - 2
        sel = (timepts >= a) & ((timepts <= b) if last else (timepts < b))
        teval = timepts[sel]
        if not last:
            teval = np.append(teval, b)
        yield a, b, sel, teval, last


class _Progress(ProgressLine):
    """``label: NN%`` of a run: on a terminal the line is updated in place
    every 10 %; otherwise (a log, a pipe) a run prints one line when it
    ends, and, when it runs long, one line every :attr:`HEARTBEAT` seconds
    in between."""

    #: seconds between the in-between lines when not on a terminal
    HEARTBEAT = 30.0

    def __init__(self, label, t0, t1, stream=None):
        self.label, self.t0, self.span = label, t0, max(t1 - t0, 1e-300)
        super().__init__(self._text, stream, tty_step=0.1,
                         heartbeat=self.HEARTBEAT)

    def _text(self, frac):
        return (f'{self.label}: {min(frac, 1):4.0%} '
                f'({_time.perf_counter() - self.start:.1f} s)')

    def __call__(self, t):
        self.update((t - self.t0) / self.span)

    def done(self):
        self.close(1.0)


class _Events:
    """solve_ivp's events for :func:`simulate`: located after every step of
    the scipy backends on the step's dense output, carried across
    segments."""

    def __init__(self, events):
        if callable(events):
            events = [events]
        try:
            events = list(events)
        except TypeError:
            raise TypeError(f"events must be a callable event(t, x) or a "
                            f"list of them, got {events!r}") from None
        self.fns, self.left, self.dirs = [], [], []
        for k, ev in enumerate(events):
            if not callable(ev):
                raise TypeError(f"events[{k}] must be a callable event(t, "
                                f"x), got {ev!r}")
            term = getattr(ev, 'terminal', False)
            if isinstance(term, bool) or term is None:
                term = 1 if term else math.inf
            elif isinstance(term, (int, np.integer)) and term > 0:
                term = int(term)
            else:
                raise ValueError(f"events[{k}].terminal must be a bool or "
                                 f"a positive int, got {term!r}")
            direction = getattr(ev, 'direction', 0)
            if direction not in (-1, 0, 1) and not (
                    isinstance(direction, (int, float)) and
                    math.isfinite(direction)):
                raise ValueError(f"events[{k}].direction must be a number "
                                 f"(its sign is used), got {direction!r}")
            self.fns.append(ev)
            self.left.append(term)
            self.dirs.append(float(np.sign(direction)))
        self.t_events = [[] for _ in self.fns]
        self.x_events = [[] for _ in self.fns]
        self.g = None
        self.terminated = None

    def _values(self, t, x):
        return np.array([float(ev(t, x)) for ev in self.fns])

    def start(self, t, x):
        """The values at the start of a segment."""
        self.g = self._values(t, x)

    def after_step(self, t_old, t_new, x_new, sol):
        """Record the crossings in (t_old, t_new]; the time of a terminal
        one (then later crossings are dropped), else None."""
        g_new = self._values(t_new, x_new)
        g_old, self.g = self.g, g_new
        hits = []
        for k, d in enumerate(self.dirs):
            a, b = g_old[k], g_new[k]
            up, down = a < 0 <= b, a > 0 >= b
            if not ((up and d >= 0) or (down and d <= 0)):
                continue
            if b == 0:
                root = t_new
            else:
                fn = self.fns[k]
                root = scipy.optimize.brentq(
                    lambda s: float(fn(s, sol(s))), t_old, t_new,
                    xtol=4 * np.finfo(float).eps, rtol=4 * np.finfo(float).eps)
            hits.append((root, k))
        for root, k in sorted(hits):
            self.t_events[k].append(root)
            self.x_events[k].append(np.asarray(sol(root), dtype=float))
            self.left[k] -= 1
            if self.left[k] <= 0:
                self.terminated = root
                return root
        return None

    def results(self, nx):
        return ([np.array(t, dtype=float) for t in self.t_events],
                [np.array(x, dtype=float).reshape(-1, nx)
                 for x in self.x_events])


# ---------------------------------------------------------------------------
# Backends
# ---------------------------------------------------------------------------

class _SolveIvpBackend:
    """A right-hand side in Python, integrated by scipy's solve_ivp."""

    def __init__(self, name, sys, rhs, out, update):
        self.name, self.sys = name, sys
        self._rhs, self._out, self._update = rhs, out, update
        self._ufun = None
        self._jac = None

    def prepare(self, params, tgrid, U):
        self._update(params)
        self._ufun = input_function(tgrid, U)
        self._params = params
        self._jac = None            # the loop Jacobian follows the params

    def reversed(self):
        """This backend in reversed time ``s = -t`` (a run over decreasing
        time points): ``dx/ds = -f(-s, x, u)``, outputs ``g(-s, x, u)``,
        the inputs given on the grid in ``s``; implicit methods then
        difference the right-hand side for their Jacobian."""
        rhs, out = self._rhs, self._out
        return _SolveIvpBackend(self.name, self.sys,
                                lambda s, x, u: -rhs(-s, x, u),
                                lambda s, x, u: out(-s, x, u), self._update)

    def loop_jacobian(self):
        """``jac(t, x)`` for implicit solvers, from the blocks' Jacobians."""
        if self._jac is None:
            from .jacobian import LoopJacobian
            lj = LoopJacobian(self.sys)
            lj.update_params(self._params)
            ufun = self._ufun

            def jac(t, x):
                return lj.jacobian(t, x, ufun(t))[0]
            self._jac = jac
        return self._jac

    def integrate(self, a, b, x0, t_eval, tcap, method, rtol, atol,
                  max_step, *, prog=None, use_jac=False, limits=None,
                  events=None, **kwargs):
        """solve_ivp's stepping loop (the same solver objects and dense
        output, so the same numbers), checking after every step the limits
        of :func:`simulate` (``limits``: max_state, deadline, max_nfev) and
        locating ``events`` (an :class:`_Events`); a terminal event ends
        the integration there (the columns of ``t_eval`` up to it)."""
        rhs, ufun = self._rhs, self._ufun
        nfev = [0]

        def fun(t, x):
            nfev[0] += 1
            if prog is not None:
                prog(t)
            dx = rhs(min(t, tcap), x, ufun(min(t, tcap)))
            if not math.isfinite(dx.sum()):
                # no step with these stages is ever accepted: the solver
                # would shrink its step for ever
                raise _NonFinite(t, np.flatnonzero(~np.isfinite(dx)))
            return dx
        if use_jac and 'jac' not in kwargs:
            jac = self.loop_jacobian()
            kwargs['jac'] = lambda t, x: jac(min(t, tcap), x)
        # (simulate() checked the method)
        cls = _SOLVERS[method] if isinstance(method, str) else method
        max_state, deadline, max_nfev = limits or (math.inf, math.inf,
                                                   math.inf)
        t_eval = np.asarray(t_eval, dtype=float)
        Y = np.empty((np.size(x0), t_eval.size))
        done = 0
        try:
            solver = cls(fun, a, np.asarray(x0, dtype=float), b, rtol=rtol,
                         atol=atol, max_step=max_step, **kwargs)
        except _NonFinite as exc:
            raise _Stopped('diverged', exc.time, 'the derivatives of the '
                           'states are non-finite at the start', Y[:, :0],
                           nfev[0], exc.signals) from None
        if events is not None:
            events.start(a, np.asarray(x0, dtype=float))
        try:
            while True:
                t_old = solver.t
                try:
                    message = solver.step()
                except _NonFinite as exc:
                    raise _Stopped('diverged', exc.time, 'the derivatives '
                                   'of the states became non-finite',
                                   Y[:, :done], nfev[0],
                                   exc.signals) from None
                if solver.status == 'failed':
                    _check_failure(solver.t, solver.y, message, Y[:, :done],
                                   nfev[0])
                    return Y[:, :done], nfev[0], False, message, solver.t
                y = solver.y
                _check_state(solver.t, y, max_state, Y[:, :done], nfev[0])
                sol = None
                if events is not None:
                    sol = solver.dense_output()
                    t_end = events.after_step(t_old, solver.t, y, sol)
                    if t_end is not None:
                        new = int(np.searchsorted(t_eval, t_end,
                                                  side='right'))
                        if new > done:
                            Y[:, done:new] = sol(t_eval[done:new])
                        return (Y[:, :new], nfev[0], True,
                                'A termination event occurred.', t_end)
                new = int(np.searchsorted(t_eval, solver.t, side='right'))
                if new > done:
                    if sol is None:
                        sol = solver.dense_output()
                    Y[:, done:new] = sol(t_eval[done:new])
                    done = new
                if solver.status == 'finished':
                    return Y, nfev[0], True, message, solver.t
                _check_budget(solver.t, nfev[0], max_nfev, deadline,
                              Y[:, :done])
        except KeyboardInterrupt:
            raise _Stopped('interrupted', solver.t, 'interrupted',
                           Y[:, :done], nfev[0]) from None

    def outputs(self, times, X, U):
        Y = np.empty((self.sys.noutputs, times.size))
        for i, t in enumerate(times):
            Y[:, i] = self._out(t, X[:, i], U[:, i])
        return Y


def _python_control_backend(sys):
    def update(params):
        sys._update_params(params)
    return _SolveIvpBackend('python-control', sys, sys._rhs, sys._out,
                            update)


def _scheduled_backend(sys):
    from .scheduled import FastSystem, compile_interconnect
    fs = sys if isinstance(sys, FastSystem) else \
        compile_interconnect(sys, warn=False)
    if fs is None:
        return None
    return _SolveIvpBackend('scheduled', _graph.unwrap(sys), fs.fast_rhs,
                            fs.fast_out, fs._update_params)


def _compiled_backend(sys, inline=False):
    """A compiled backend (the plan driver, or with ``inline`` one
    generated module per loop), or the reason there is none (a str)."""
    try:
        from .compiled import CompiledBackend, NotCompilable
        from .plan import PlanBackend
    except ImportError as exc:                    # pragma: no cover
        return f'the compiled backend is unavailable ({exc})'
    try:
        if inline:
            return CompiledBackend(_graph.unwrap(sys))
        return PlanBackend(_graph.unwrap(sys))
    except NotCompilable as exc:
        return str(exc)


_BACKEND_CACHE_ATTR = '_nfblocks_backends'


def _cached_backend(sys, name):
    """Backends are built once per loop object and reused across runs."""
    cache = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {})
    if name not in cache:
        if name == 'compiled':
            cache[name] = _compiled_backend(sys)
        elif name == 'compiled-inline':
            cache[name] = _compiled_backend(sys, inline=True)
        elif name == 'scheduled':
            cache[name] = _scheduled_backend(sys)
        else:
            cache[name] = _python_control_backend(sys)
    return cache[name]


def _notice(sys, reason, stacklevel=4):
    """A :class:`BackendNotice`, once per loop and reason, and only for a
    loop with at least one :class:`~nfblocks.Block` (a loop of
    python-control systems alone runs where it runs best, without one)."""
    said = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {}).setdefault(
        'notices', set())
    if reason not in said and any(isinstance(leaf, Block)
                                  for leaf in leaves(sys)):
        said.add(reason)
        warnings.warn(f"nfblocks.simulate: {reason} (said once per loop; "
                      f"pass backend= to choose one and silence this)",
                      BackendNotice, stacklevel=stacklevel)


def _select_backend(sys, backend):
    """The backend that runs ``sys``: ``backend`` (one of
    :data:`BACKENDS`, ``'discrete'``: python-control's stepping of a
    discrete-time system, or ``'auto-scheduled'``: ``'auto'`` where it
    cannot be compiled, the scheduled backend or, through an algebraic
    loop, python-control's), built once per loop object."""
    cache = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {})
    if 'checked' not in cache:
        _check_sizes(sys)
        cache['checked'] = True
        for key, names in param_collisions(sys).items():
            warnings.warn(
                f"nfblocks.simulate: blocks {names} of {sys.name!r} declare "
                f"the param {key!r} with different defaults; python-control "
                f"gives every block one params dict, so they all see one "
                f"value unless each is given its own as "
                f"params={{'{names[0]}.{key}': ...}}",
                ParamCollisionWarning, stacklevel=3)
    if backend == 'discrete':
        if backend not in cache:
            cache[backend] = _DiscreteBackend(sys)
        return cache[backend]
    if backend == 'python-control' or not isinstance(
            _graph.unwrap(sys), ct.InterconnectedSystem) and \
            not isinstance(sys, ct.NonlinearIOSystem):
        return _cached_backend(sys, 'python-control')
    auto = backend in ('auto', 'auto-scheduled')
    if backend == 'auto-scheduled' or backend == 'auto' and not all(
            leaf.compilable for leaf in leaves(sys) if isinstance(leaf, Block)):
        backend = 'scheduled'          # by the block's own declaration
    if backend in ('auto', 'compiled', 'compiled-inline'):
        be = _cached_backend(sys, 'compiled' if backend == 'auto'
                             else backend)
        if not isinstance(be, str):
            return be
        if backend != 'auto':
            raise ValueError(f"backend={backend!r}: {be}")
        _notice(sys, f"{be}; running on the scheduled backend")
    be = _cached_backend(sys, 'scheduled')
    if be is None:
        if not auto:
            raise ValueError(
                "backend='scheduled': the loop has an algebraic loop (a "
                "cycle through direct feedthrough); use "
                "backend='python-control'")
        _notice(sys, "the loop has an algebraic loop; running on "
                "python-control's evaluation")
        be = _cached_backend(sys, 'python-control')
    return be


class _DiscreteBackend:
    """A discrete-time system stepped as python-control steps it:
    ``x[k+1] = f(t[k], x[k], u(t[k]))`` at the output times, with the run
    limits of :func:`simulate` checked after each step."""

    name = 'python-control'

    def __init__(self, sys):
        self.sys = sys
        self._ufun = None

    def prepare(self, params, tgrid, U):
        self.sys._update_params(params)
        self._ufun = input_function(tgrid, U)

    def integrate(self, a, b, x0, t_eval, tcap, method, rtol, atol,
                  max_step, *, prog=None, limits=None, **ignored):
        max_state, deadline, max_nfev = limits
        Y = np.empty((np.size(x0), len(t_eval)))
        x = np.asarray(x0, dtype=float)
        for k, t in enumerate(t_eval):
            Y[:, k] = x
            if max_state < math.inf:
                _check_state(t, x, max_state, Y[:, :k], k)
            if k + 1 < len(t_eval):
                x = np.asarray(self.sys._rhs(t, x, self._ufun(t)),
                               dtype=float).reshape(-1)
                _check_budget(t, k + 1, max_nfev, deadline, Y[:, :k + 1])
                if prog is not None:
                    prog(t)
        return Y, len(t_eval) - 1, True, None, float(t_eval[-1])

    def outputs(self, times, X, U):
        Y = np.empty((self.sys.noutputs, times.size))
        for i, t in enumerate(times):
            Y[:, i] = self.sys._out(t, X[:, i], U[:, i])
        return Y


_IMPLICIT = ('Radau', 'BDF', 'LSODA')
_SOLVERS = {'RK23': scipy.integrate.RK23, 'RK45': scipy.integrate.RK45,
            'DOP853': scipy.integrate.DOP853, 'Radau': scipy.integrate.Radau,
            'BDF': scipy.integrate.BDF, 'LSODA': scipy.integrate.LSODA,
            **_fixed_step.SOLVERS}


#: python-control's keyword aliases of ``input_output_response``: name ->
#: (alias, legacy alias; the legacy one warns PendingDeprecationWarning).
_ALIASES = {'timepts': ('T', None), 'inputs': ('U', 'u'),
            'initial_state': ('X0', 'x0'),
            'return_states': ('return_x', None),
            'evaluation_times': ('t_eval', None)}


def _given(value, default):
    """Whether an argument was given (differs from its default)."""
    if value is default:
        return False
    try:
        return not (np.ndim(value) == 0 and np.ndim(default) == 0
                    and bool(value == default))
    except (TypeError, ValueError):
        return True


def _keywords(kwargs, args, defaults):
    """Fold python-control's aliases in ``kwargs`` into ``args`` (in place)
    and return the integration method named by ``solve_ivp_method`` or
    ``method``; anything left is an unrecognized keyword, as in
    python-control."""
    for name, (alias, legacy) in _ALIASES.items():
        for kw in (legacy, alias):
            if kw is None or kw not in kwargs:
                continue
            if kw == legacy:
                warnings.warn(f"alias `{kw}` is legacy name; use `{name}` "
                              f"instead", PendingDeprecationWarning,
                              stacklevel=3)
            value = kwargs.pop(kw)
            if _given(args[name], defaults[name]) and \
                    value is not args[name]:
                raise TypeError(f"multiple values for parameter `{name}` "
                                f"(via {kw})")
            args[name] = value
    method, alias = kwargs.pop('solve_ivp_method', None), \
        kwargs.pop('method', None)
    if method is not None and alias is not None:
        raise ValueError("ivp_method specified more than once "
                         "(solve_ivp_method and method)")
    if kwargs:
        raise TypeError(f"simulate() got unrecognized keyword(s): "
                        f"{', '.join(sorted(kwargs))}")
    return alias if method is None else method


def _solver_options(solve_ivp_kwargs, method, given):
    """Split ``solve_ivp_kwargs`` as python-control does: ``method`` and
    ``t_eval`` are its own (``solve_ivp_method`` and ``evaluation_times``
    win over them), ``rtol``, ``atol``, ``max_step`` and ``events`` are
    simulate()'s keywords (``given``: their values, None when not given;
    naming one in both places is an error), ``dense_output`` has no effect
    on the response; the rest go to the scipy solver.  Returns
    ``(method, given, options)``."""
    if solve_ivp_kwargs is None:
        return method, given, {}
    if not isinstance(solve_ivp_kwargs, dict):
        raise TypeError(f"solve_ivp_kwargs must be a dict, got "
                        f"{solve_ivp_kwargs!r}")
    options, given = dict(solve_ivp_kwargs), dict(given)
    inner = options.pop('method', None)
    method = inner if method is None else method
    for key in ('rtol', 'atol', 'max_step', 'events', 't_eval'):
        if key not in options:
            continue
        value = options.pop(key)
        if key == 't_eval':
            if _given(given['evaluation_times'], 'T'):
                raise ValueError("t_eval specified more than once "
                                 "(evaluation_times and solve_ivp_kwargs)")
            given['evaluation_times'] = value
        elif given[key] is not None:
            raise TypeError(f"{key} given twice (as a keyword of simulate() "
                            f"and in solve_ivp_kwargs)")
        else:
            given[key] = value
    options.pop('dense_output', None)
    for key in ('args', 'vectorized'):
        if key in options:
            raise TypeError(f"solve_ivp_kwargs: simulate() does not take "
                            f"{key!r} (params go in params=; the blocks are "
                            f"evaluated one time point at a time)")
    return method, given, options


def _check_sizes(sys):
    """python-control's check that a system's functions return as many
    values as it declares, for every leaf that is not a
    :class:`~nfblocks.Block` or a ``StateSpace`` (a Block's kernels write
    into arrays of the declared sizes): each is probed once, at t = 0 with
    zero states and inputs and its default params; a function that raises
    there is left to the run to report."""
    for leaf in leaves(sys):
        if isinstance(leaf, (Block, ct.StateSpace)) or not isinstance(
                leaf, ct.NonlinearIOSystem):
            continue
        x0, u0 = np.zeros(leaf.nstates), np.zeros(leaf.ninputs)
        probes = [('outputs', 'output', leaf._out, leaf.noutputs)]
        if leaf.nstates and leaf.updfcn is not None:
            probes.append(('states', 'update', leaf._rhs, leaf.nstates))
        for what, kind, fn, n in probes:
            try:
                with np.errstate(all='ignore'), warnings.catch_warnings():
                    warnings.simplefilter('ignore')
                    got = np.size(fn(0.0, x0, u0))
            except Exception:                       # noqa: BLE001
                continue
            if got != n:
                raise RuntimeError(
                    f"inconsistent size of {what}: system {leaf.name!r} "
                    f"declares {n} {what}, its {kind} function returned "
                    f"{got} value{'s' if got != 1 else ''}")


def simulate(sys, timepts=None, inputs=0.0, initial_state=None, params=None,
             ignore_errors=False, transpose=False, return_states=False,
             squeeze=None, solve_ivp_kwargs=None, evaluation_times='T', *,
             backend='auto', rtol=None, atol=None, max_step=None,
             breakpoints=None, dt=DEFAULT_DT, progress=False,
             max_state='auto', max_wall_time=None, max_nfev=None,
             events=None, **kwargs):
    """Simulate a (closed-loop) system and return its time response.

    :func:`control.input_output_response` with every one of its arguments
    (in its order, with its meanings and aliases), on faster backends, and
    in addition: (1) solver defaults suited to the paper's loops, (2)
    restarts of the integrator at the blocks' breakpoints (a disturbance
    window opening or closing, a payload switch), so that no step
    straddles a discontinuity (within an interval the blocks are evaluated
    at most at the left limit of its end), (3) a step bound from the
    blocks' ``max_step`` (a tenth of the period of a fast sinusoidal
    disturbance), (4) run limits, (5) the blocks' events and (6) the choice
    of backend.

    Parameters
    ----------
    sys : control.NonlinearIOSystem or list of them
        Any python-control I/O system (not only nfblocks'): continuous
        time, with or without states, or discrete time (stepped as
        python-control steps it).  A list gives a
        ``control.TimeResponseList``, one response per system.
    timepts : float or array_like
        The time points (finite, strictly increasing) at which ``inputs``
        are given and, by default, the response is returned; or a horizon
        (s), giving the grid ``0, dt, ..., T``.  Strictly decreasing time
        points run the system backwards in time from ``initial_state`` at
        ``timepts[0]``, as solve_ivp does (on the scipy backends, without
        events; implicit methods then difference their Jacobian).  Alias
        ``T``.
    inputs : float, array_like or list, optional
        External inputs: a constant (scalar or one value per input) or an
        array of shape (ninputs, len(timepts)), interpolated linearly
        between the time points; or, as in python-control, a list of
        parts stacked in order (a number or a vector: constant rows; an
        array with len(timepts) columns: its rows).  Alias ``U`` (legacy
        ``u``).
    initial_state : array_like or list, optional
        Initial state; default the blocks' declared ``x0`` (zero for
        systems that are not :class:`~nfblocks.Block`).  As in
        python-control, a scalar fills every state, a list of arrays and
        numbers is flattened and concatenated, and a vector shorter than
        the state is padded with zeros (with a ``UserWarning`` when its
        last entry is not zero).  Alias ``X0`` (legacy ``x0``, with
        python-control's ``PendingDeprecationWarning``).
    params : dict, optional
        Parameters passed to the blocks (python-control's params: one dict
        for every block; each :class:`~nfblocks.Block` takes the names it
        declares).  One built loop serves a whole sweep.  When every
        nonlinear block is a :class:`~nfblocks.Block`, a name that no block
        declares is an error.
    ignore_errors : bool, optional
        If True, a run that cannot finish (diverged, a limit reached, the
        solver failed) returns the response up to the last time point
        reached, with ``response.success`` False and the reason in
        ``response.message`` (worded as python-control words it,
        ``'solve_ivp failed: ...'``, whichever backend ran), instead of
        raising.  Ctrl-C still raises.
    transpose : bool, optional
        Return the arrays of the response (and of its tuple form) with time
        as the first axis (MATLAB's and ``scipy.signal.lsim``'s layout).
    return_states : bool, optional
        The response unpacks as ``(t, y, x)`` instead of ``(t, y)``; the
        states are in ``response.states`` either way.  Alias ``return_x``.
    squeeze : bool, optional
        True: the outputs of a single-output system as a 1-D array; False:
        always 2-D; None (default): python-control's setting
        ``config.defaults['control.squeeze_time_response']``.
    solve_ivp_kwargs : dict, optional
        Keywords for :func:`scipy.integrate.solve_ivp`, as in
        python-control: ``method``, ``t_eval``, ``rtol``, ``atol``,
        ``max_step`` and ``events`` mean what the arguments of the same
        names here mean (naming one in both places is an error;
        ``solve_ivp_method`` and ``evaluation_times`` win over ``method``
        and ``t_eval``); ``dense_output`` changes nothing in the
        response; any other (``first_step``, ``jac``, ``min_step``, ...)
        goes to the scipy solver, so ``backend='auto'`` then runs the
        scheduled backend.
    evaluation_times : array_like, optional
        The times at which the response is returned (default ``'T'``: the
        time points ``timepts``), within ``[timepts[0], timepts[-1]]``; the
        run starts at ``timepts[0]`` either way.  Alias ``t_eval``.
    backend : {'auto', 'compiled', 'compiled-inline', 'scheduled', \
'python-control'}
        See the module docstring.  ``'auto'`` runs ``'compiled'`` when every
        block compiles and the solver settings are CyRK's, else
        ``'scheduled'``; it never picks ``'compiled-inline'``.  When it
        cannot use the compiled backend it says why in one
        :class:`BackendNotice` per loop and reason, for a loop with at
        least one :class:`~nfblocks.Block` (naming a backend silences
        it).  A discrete-time system is stepped by python-control's
        evaluation (``'auto'`` or ``'python-control'``).
    solve_ivp_method : str or scipy.integrate.OdeSolver, optional
        Integration method: scipy's ``'RK45'`` (default: the loops are not
        stiff at the paper's gains), ``'RK23'``, ``'DOP853'``, ``'Radau'``,
        ``'BDF'``, ``'LSODA'``, the fixed-step ``'Euler'``, ``'Heun'`` and
        ``'RK4'`` (Simulink's ode1, ode2 and ode4,
        :mod:`nfblocks.engine.fixed_step`), or an OdeSolver class;
        python-control's keyword.  Implicit methods (``'Radau'``,
        ``'BDF'``, ``'LSODA'``) get the loop Jacobian assembled from the
        blocks' Jacobians on the scheduled and python-control backends.
        A fixed-step method steps by ``max_step`` exactly (required: given,
        or declared by a block), ignores ``rtol`` and ``atol``, and runs on
        the scheduled and python-control backends (``backend='auto'`` runs
        it on the scheduled one; the compiled backends run CyRK's methods
        only).  Its steps start afresh at the start of each integration
        interval: at ``timepts[0]``, at every breakpoint and after every
        block event, the steps are ``h`` from there, and the last one
        before the next restart is shortened to end on it (so with
        breakpoints the steps are not one grid ``timepts[0] + k h``).
        Alias ``method``.
    rtol, atol : float, optional
        Tolerances, default 1e-7 and 1e-9 (:data:`DEFAULT_RTOL`,
        :data:`DEFAULT_ATOL`): the scenarios' MSE then agree with a run at
        rtol 1e-10, atol 1e-12 to 1e-4 relative.  These are tighter than
        python-control's (scipy's 1e-3 and 1e-6), which is why nfblocks'
        answers are closer to the exact ones;
        ``simulate(..., rtol=1e-3, atol=1e-6)`` runs at python-control's.
    max_step : float, optional
        Step bound (the step of a fixed-step method); default the smallest
        ``max_step`` declared by the blocks (none: unbounded, an error for
        a fixed-step method).
    breakpoints : sequence of float, optional
        Extra restart times, added to those the blocks declare.
    dt : float, optional
        Output grid spacing when ``timepts`` is a horizon (default 0.01 s;
        for a discrete-time system its sampling time); when it does not
        divide the horizon the last interval is shorter: the grid always
        ends exactly at ``T``.
    progress : bool or str, optional
        Print progress to stderr (a string is used as the label).
    max_state : float, None or 'auto', optional
        The run stops with :class:`SimulationDiverged` when a state becomes
        non-finite or larger than this in magnitude.  ``'auto'`` (default):
        1e8 for a continuous-time system (past it, a blow-up only stalls the
        solver), no check for a discrete-time one (stepped exactly, as by
        python-control).  None: no bound, but for a continuous-time system
        non-finite states, and a solver failure at a state larger than
        1e100, still stop the run as diverged.
    max_wall_time, max_nfev : float, optional
        Stop with :class:`SimulationTimeout` after this many seconds or
        right-hand-side evaluations (default: no limit).  The scipy
        backends check every limit after each step.  The compiled
        backends integrate in CyRK calls of at most as many steps as the
        ``max_nfev`` left pays for (so a run stops after that many
        accepted steps, plus the evaluations of the steps rejected on the
        way), 1000 steps with ``max_wall_time``
        (``nfblocks.engine.compiled.DEADLINE_STEPS``), else 10000
        (``SLICE_STEPS``), and check the limits, ``max_state`` and Ctrl-C
        between calls and at the end of each interval; each call starts
        with a fresh step size, so a run with limits agrees with one
        without to the solver's tolerance.
    events : callable or list of callables, optional
        :func:`scipy.integrate.solve_ivp`'s events: functions
        ``event(t, x)`` of the time and the loop's state vector (in
        ``sys.state_labels`` order) whose zero crossings are located (to
        ``4 * eps`` in time, on the solver's dense output), with optional
        attributes ``terminal`` (True, or the number of crossings after
        which the run ends) and ``direction`` (> 0: only upward
        crossings, < 0: only downward).  Crossings are located across
        breakpoints; an event that is zero at the start is not counted.
        A terminal event ends the run there: the response then stops at
        the last output time before it, with ``resp.terminated_at``
        set.  The crossings are in ``resp.t_events`` and ``resp.x_events``
        (one array per event, as in solve_ivp).  The compiled backend does
        not locate events: ``backend='auto'`` then runs the scheduled
        one.

        The blocks' own events (:class:`~nfblocks.Events`: state events,
        time events, an update of the states at each) are located and
        applied whether or not ``events`` is given; see
        :mod:`nfblocks.engine.hybrid`.  A loop with them runs on the
        scheduled backend when ``backend='auto'``.

    Returns
    -------
    response : control.TimeResponseData
        With states, inputs and the system's signal names, and
        python-control's title, ``success`` and ``message``.  Extra
        attributes, the same whatever ran: ``run_info`` (a
        :class:`~nfblocks.engine.limits.RunInfo`: backend, evaluations,
        wall time, compile time, where the compiled code came from), and
        of it on their own ``backend`` (the backend's
        name), ``nfev`` (right-hand-side evaluations), ``wall_time`` (s),
        ``segments`` (integration intervals), ``solver`` (the settings
        used), ``params``, ``t_events`` and ``x_events`` (with
        ``events``; else None), ``block_events`` (the blocks' events
        applied, a list of :class:`~nfblocks.engine.hybrid.BlockEvent`;
        empty without them) and ``terminated_at`` (the time of a terminal
        event, or of a block's request to stop; else None).

    Raises
    ------
    SimulationDiverged, SimulationTimeout, SimulationError
        The run could not finish (diverged, a limit reached, the solver
        failed), unless ``ignore_errors``; ``err.response`` is the response
        up to the last output time reached and ``err.time`` the time the
        solver reached.  They are ``RuntimeError`` s, as python-control's.
    SimulationInterrupted
        Ctrl-C during the run (a ``KeyboardInterrupt``), with the partial
        response in ``err.response``.
    RuntimeError
        A system that is not a :class:`~nfblocks.Block` returns more or
        fewer outputs (or derivatives) than it declares.
    TypeError
        An unrecognized keyword, or a keyword given twice (as itself and
        an alias).

    Notes
    -----
    The backends are built once per loop object and kept on it (a loop
    seen again compiles nothing); they hold buffers, so do not simulate one
    loop object from several threads at once: give each thread its own
    copy (``copy.deepcopy(loop)`` or a pickle round trip, which drop the
    kept backends; :func:`nfblocks.sweep` does this for its workers).

    A system without states is evaluated at the output times (its time
    events and the blocks' events are applied in between, by the scipy
    backends); one whose ``evaluation_times`` start after ``timepts[0]``
    is integrated from ``timepts[0]``, as in python-control.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> resp = nfb.simulate(loop, 2.0, backend='scheduled')
    >>> resp.outputs.shape, resp.backend
    ((12, 201), 'scheduled')
    >>> bool(abs(resp.outputs[loop.output_labels.index('e[1]'), -1]) < 1e-3)
    True

    The same call as python-control's, with its keywords:

    >>> import control as ct, numpy as np
    >>> lag = ct.nlsys(lambda t, x, u, p: -x + u, None, inputs=1, states=1)
    >>> t, y, x = nfb.simulate(lag, np.linspace(0, 1, 11), 1.0, [0],
    ...                        return_x=True, rtol=1e-3, atol=1e-6)
    >>> y.shape, x.shape, bool(abs(y[-1] - (1 - np.exp(-1))) < 1e-3)
    ((11,), (1, 11), True)
    """
    start = _time.perf_counter()
    args = dict(timepts=timepts, inputs=inputs, initial_state=initial_state,
                return_states=return_states,
                evaluation_times=evaluation_times)
    method = _keywords(kwargs, args, _SIGNATURE_DEFAULTS)
    if isinstance(sys, (list, tuple)):
        return ct.TimeResponseList([simulate(
            each, args['timepts'], args['inputs'], args['initial_state'],
            params, ignore_errors, transpose, args['return_states'], squeeze,
            solve_ivp_kwargs, args['evaluation_times'], backend=backend,
            rtol=rtol, atol=atol, max_step=max_step, breakpoints=breakpoints,
            dt=dt, progress=progress, max_state=max_state,
            max_wall_time=max_wall_time, max_nfev=max_nfev, events=events,
            solve_ivp_method=method) for each in sys])
    method, given, options = _solver_options(
        solve_ivp_kwargs, method,
        dict(rtol=rtol, atol=atol, max_step=max_step, events=events,
             evaluation_times=args['evaluation_times']))
    rtol, atol, max_step, events, t_eval = (
        given[k] for k in ('rtol', 'atol', 'max_step', 'events',
                           'evaluation_times'))
    rtol = DEFAULT_RTOL if rtol is None else rtol
    atol = DEFAULT_ATOL if atol is None else atol
    method = method or 'RK45'
    if not (method in _SOLVERS if isinstance(method, str) else isinstance(
            method, type) and issubclass(method, scipy.integrate.OdeSolver)):
        raise ValueError(f"solve_ivp_method must be one of "
                         f"{sorted(_SOLVERS)} or an OdeSolver class, got "
                         f"{method!r}")
    timepts = args['timepts']
    if timepts is None:
        raise TypeError("simulate() needs timepts (a horizon or time points)")
    if not isinstance(sys, ct.NonlinearIOSystem):
        raise TypeError(
            f"sys must be a control.NonlinearIOSystem (a StateSpace, an "
            f"nlsys, an interconnect; control.ss converts a transfer "
            f"function), got {sys!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got "
                         f"{backend!r}")
    discrete = sys.isdtime(strict=True)
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"params must be a dict, got {params!r}")
    if params:
        _check_param_names(sys, params)
    if discrete:
        if backend not in ('auto', 'python-control'):
            raise ValueError(
                f"backend={backend!r}: {sys.name!r} is a discrete-time "
                f"system, stepped by python-control's evaluation (pass "
                f"backend='auto' or 'python-control')")
        if events is not None or _hybrid_of(sys) is not None:
            raise ValueError(f"{sys.name!r} is a discrete-time system: "
                             f"events are located in continuous time only")
        if sys.dt is not True:
            dt = sys.dt
    timepts = _time_grid(timepts, dt)
    sys = _sized(sys, args['initial_state'], args['inputs'], timepts)
    X0 = _initial_state(sys, args['initial_state'])
    ugrid, uvals = _inputs(sys, args['inputs'], timepts)
    # a run backwards in time (decreasing time points) integrates in
    # s = -t: dx/ds = -f(-s, x, u), on the scipy backends
    sign = -1.0 if timepts[-1] < timepts[0] else 1.0
    if sign < 0:
        if discrete:
            raise ValueError(f"Time steps `T` must be equal to sampling "
                             f"time: {sys.name!r} is a discrete-time system, "
                             f"stepped forward only")
        if backend in ('compiled', 'compiled-inline'):
            raise ValueError(f"backend={backend!r} integrates forward in "
                             f"time only; pass backend='scheduled' for "
                             f"decreasing time points")
        if events is not None or _hybrid_of(sys) is not None:
            raise ValueError("events are located forward in time only: "
                             "give increasing time points")
        backend = 'auto-scheduled' if backend == 'auto' else backend
        timepts, ugrid = -timepts, -ugrid     # increasing in s
        if not (isinstance(t_eval, str) and t_eval == 'T'):
            t_eval = -np.asarray(t_eval, dtype=float)
    grid, skip = _output_grid(sys, timepts, t_eval, discrete)
    t0, tf = grid[0], grid[-1]
    for name, value in (('rtol', rtol), ('atol', atol)):
        arr = np.asarray(value, dtype=float)
        if not np.all(arr > 0) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be > 0 and finite, got {value!r}")
    bps, hint = solver_hints(sys)
    if breakpoints is not None:
        extra = np.asarray(list(breakpoints), dtype=float).reshape(-1)
        if not np.all(np.isfinite(extra)):
            raise ValueError(f"breakpoints must be finite, got "
                             f"{breakpoints!r}")
        bps = tuple(sorted(set(bps) | set(extra.tolist())))
    bps = tuple(sorted(sign * b for b in bps))
    if discrete:
        if breakpoints is not None:
            raise ValueError(f"{sys.name!r} is a discrete-time system: it "
                             f"is stepped at its sample times, without "
                             f"breakpoints")
        bps = ()
    fixed = _SOLVERS.get(method) if isinstance(method, str) else method
    if not discrete and issubclass(fixed, _fixed_step.FixedStep):
        # its step, checked before anything runs (None: none given and
        # no block declares one)
        max_step = fixed.step_of(hint if max_step is None and
                                 hint < math.inf else max_step)
    if max_step is None:
        max_step = hint
    evs = None if events is None else _Events(events)
    hyb = _hybrid_of(sys)
    if (evs is not None or hyb is not None) and \
            backend in ('auto', 'compiled', 'compiled-inline'):
        if backend != 'auto':
            raise ValueError(
                f"backend={backend!r} does not locate events" + (
                    f" (blocks {hyb.names} declare events)" if hyb is not None
                    else "") + "; pass backend='scheduled' (or 'auto')")
        backend = 'auto-scheduled'
    if backend in ('compiled', 'compiled-inline') and \
            not _compiled_method(method):
        from .compiled import METHODS
        what = f"the fixed-step method {fixed.__name__!r}" if issubclass(
            fixed, _fixed_step.FixedStep) else f"method {method!r}"
        raise ValueError(f"backend={backend!r} integrates with CyRK's "
                         f"methods {METHODS} only, not {what}; pass "
                         f"backend='scheduled' (or 'auto')")
    if backend == 'auto' and (options or not _compiled_method(method)):
        backend = 'auto-scheduled'    # scipy's solvers, scipy's options
    t_build = _time.perf_counter()
    known = [id(b) for b in sys.__dict__.get(_BACKEND_CACHE_ATTR,
                                             {}).values()]
    be = _select_backend(sys, 'discrete' if discrete else backend)
    if sign < 0:
        be = be.reversed()
    t_build = _time.perf_counter() - t_build
    built = id(be) not in known
    if progress and t_build > 1.0:
        label = progress if isinstance(progress, str) else sys.name
        print(f'{label}: prepared the {be.name} backend in {t_build:.1f} s '
              f'(compiled code is cached per block kind: known blocks in a '
              f'new loop compile nothing)', file=_sys.stderr, flush=True)
    be.prepare(params, ugrid, uvals)
    prog = None
    if progress:
        prog = _Progress(progress if isinstance(progress, str)
                         else sys.name, t0, tf)
    try:
        X = np.empty((sys.nstates, grid.size))
    except MemoryError:
        raise MemoryError(
            f"{grid.size:.3g} time points of {sys.nstates} states do not fit "
            f"in memory; choose a larger dt or fewer time points") from None
    x = X0
    segments = []
    nfev = 0
    extra = {'prog': prog}
    if not be.name.startswith('compiled'):
        extra['use_jac'] = method in _IMPLICIT and sign > 0
        extra['events'] = evs
        extra.update(options)
    elif options:
        raise ValueError(f"the compiled backend takes no solve_ivp_kwargs "
                         f"(got {sorted(options)}); pass "
                         f"backend='scheduled'")
    if isinstance(max_state, str) and max_state == 'auto':
        max_state = None if discrete else 1e8
    for name, value in (('max_state', max_state),
                        ('max_wall_time', max_wall_time),
                        ('max_nfev', max_nfev)):
        if value is not None and (isinstance(value, (bool, str, bytes))
                                  or not (np.ndim(value) == 0
                                          and float(value) > 0)):
            raise ValueError(f"{name} must be a positive number or None, got "
                             f"{value!r}")
    max_state = math.inf if max_state is None else float(max_state)
    deadline = math.inf if max_wall_time is None else \
        start + float(max_wall_time)
    nfev_limit = math.inf if max_nfev is None else float(max_nfev)
    ufun = input_function(ugrid, uvals)
    done = 0                          # grid points filled so far
    def inputs_at(times):
        """The system inputs (ninputs, len(times)) at ``times``."""
        Us = np.empty((sys.ninputs, len(times)))
        for i, tt in enumerate(times):
            Us[:, i] = ufun(tt)
        return Us

    if hyb is None:
        run = be.integrate
    else:
        hyb.ufun = ufun
        hyb.outputs = lambda times, Xs: be.outputs(
            np.asarray(times, dtype=float), Xs, inputs_at(times))
        hyb.start(t0, X0)
        run = functools.partial(_hybrid.integrate, be, hyb)

    def response(message=None):
        """The response at the output times of the grid points reached
        (all of them unless ``message`` says why the run stopped)."""
        times, Xs = grid[skip:done], X[:, skip:done]
        Us = inputs_at(times)
        Ys = hyb.recorded(grid[:done], X[:, :done]) if hyb is not None \
            else None
        if Ys is not None:
            Ys = Ys[:, skip:]
        elif times.size:
            Ys = be.outputs(times, Xs, Us)
        else:
            Ys = np.empty((sys.noutputs, 0))
        resp = ct.TimeResponseData(
            sign * times, Ys, Xs, Us, output_labels=sys.output_labels,
            state_labels=sys.state_labels, input_labels=sys.input_labels,
            title=f'Input/output response for {sys.name}',
            sysname=sys.name, issiso=sys.issiso(), transpose=transpose,
            return_x=args['return_states'], squeeze=squeeze, params=params,
            plot_inputs=sys.ninputs > 0, success=message is None,
            message=message)
        _set_run_info(resp, be, nfev, start, t_build if built else 0.0,
                      built)
        resp.segments = [(sign * a, sign * b) for a, b in segments]
        resp.solver = dict(options, method=method, rtol=rtol, atol=atol,
                           max_step=max_step)
        _attach_events(resp, evs, sys.nstates, hyb)
        return resp

    def stop(kind, when, message, Ypart, signals=()):
        nonlocal done
        k = Ypart.shape[1]
        idx = np.flatnonzero(sel)[:k]
        X[:, idx] = Ypart[:, :idx.size]
        done = int(idx[-1]) + 1 if idx.size else done
        names = [sys.state_labels[i] for i in signals]
        text = (f"nfblocks.simulate of {sys.name!r} stopped at t = "
                f"{sign * when:.6g} s ({be.name} backend): {message}"
                + (f"; states {names[:8]}" if names else ''))
        if kind == 'timeout' and when > t0:
            pace = (_time.perf_counter() - start) / (when - t0)
            text += (f"; at this pace the whole run would take about "
                     f"{pace * (tf - t0):.3g} s (a stiff loop, one whose "
                     f"step size collapsed, may run faster with "
                     f"solve_ivp_method='Radau' or 'BDF')")
        resp = response(f"solve_ivp failed: {text}")
        if ignore_errors and kind != 'interrupted':
            return resp
        text += (f"; err.response holds the run up to t = "
                 f"{sign * (grid[done - 1] if done else t0):.6g} s")
        if kind == 'diverged':
            raise SimulationDiverged(text, sign * when, resp, names)
        if kind == 'timeout':
            raise SimulationTimeout(text, sign * when, resp)
        if kind == 'interrupted':
            raise SimulationInterrupted(text, sign * when, resp)
        raise SimulationError(text, sign * when, resp)

    extra['limits'] = (max_state, deadline, nfev_limit)
    if grid.size == 1 or (sys.nstates == 0 and evs is None and hyb is None):
        # nothing to integrate: the outputs at the output times
        X[:, :] = X0[:, None]
        done = grid.size
    for a, b, sel, teval, last in (() if done else _segments(grid, bps)):
        tcap = float(np.nextafter(b, a)) if not last or b in bps \
            else math.inf
        if hyb is not None:
            hyb.nrecord = teval.size if last else teval.size - 1
        try:
            ys, nf, ok, message, reached = run(
                a, b, x, teval, tcap, method, rtol, atol, max_step, **extra)
        except _Stopped as exc:
            nfev += exc.nfev
            return stop(exc.kind, exc.time, str(exc), exc.Y, exc.signals)
        nfev += nf
        if not ok:
            return stop('failed', reached, f"the solver failed on the "
                        f"interval [{a}, {b}] s: {message}", ys)
        if (evs is not None and evs.terminated is not None) or (
                hyb is not None and hyb.terminated is not None):
            idx = np.flatnonzero(sel)[:ys.shape[1]]
            X[:, idx] = ys[:, :idx.size]
            done = int(idx[-1]) + 1 if idx.size else done
            segments.append((a, reached))
            break
        x = np.ascontiguousarray(ys[:, -1])
        X[:, sel] = ys if last else ys[:, :-1]
        done = int(np.flatnonzero(sel)[-1]) + 1 if sel.any() else done
        segments.append((a, b))
        if not last and (nfev > nfev_limit
                         or _time.perf_counter() > deadline):
            return stop('timeout', b, 'the run exceeded max_nfev or '
                        'max_wall_time', np.empty((sys.nstates, 0)))
    if prog is not None:
        prog.done()
    resp = response()
    finite = np.isfinite(resp.y).all(axis=0) if resp.y.size else ()
    if discrete or all(finite):
        return resp
    # finite states, non-finite outputs: a block's output function returned
    # NaN or inf; the response is cut at the first such time
    k = int(np.argmin(finite))
    names = [sys.output_labels[i]
             for i in np.flatnonzero(~np.isfinite(resp.y[:, k]))]
    when = grid[skip + k]
    text = (f"nfblocks.simulate of {sys.name!r}: outputs {names[:8]} are "
            f"not finite at t = {sign * when:.6g} s although the states "
            f"are ({be.name} backend): an output function returned NaN or "
            f"inf there")
    done = skip + k
    part = response(f"solve_ivp failed: {text}")
    if ignore_errors:
        return part
    raise SimulationDiverged(
        text + (f"; err.response holds the run up to t = "
                f"{sign * grid[done - 1]:.6g} s" if done else
                "; err.response holds no time point"), sign * when, part,
        names)


_SIGNATURE_DEFAULTS = {'timepts': None, 'inputs': 0.0, 'initial_state': None,
                       'return_states': False, 'evaluation_times': 'T'}


def _compiled_method(method):
    """Whether the compiled backends integrate with ``method``."""
    try:
        from .compiled import METHODS
    except ImportError:                           # pragma: no cover
        return False
    return isinstance(method, str) and method in METHODS


def _output_grid(sys, timepts, t_eval, discrete):
    """The grid the run fills and how many of its first points are not
    output times: ``evaluation_times`` (default ``timepts``), starting
    with ``timepts[0]`` (the state at which the run starts) when they do
    not; a discrete-time system is stepped at its output times, which must
    be evenly spaced by its sampling time (as in python-control)."""
    if isinstance(t_eval, str) and t_eval == 'T':
        grid = timepts
    elif t_eval is None:
        raise ValueError(
            "evaluation_times=None (the solver's own steps) is not taken: "
            "give the output times (default: timepts)")
    else:
        grid = _time_grid(np.atleast_1d(t_eval), None, 'evaluation_times')
        if grid.size > 1 and grid[1] < grid[0]:
            raise ValueError("evaluation_times must run the same way as "
                             "timepts (both increasing, or both decreasing)")
        span = max(abs(timepts[0]), abs(timepts[-1]), 1.0) * 1e-12
        if grid[0] < timepts[0] - span or grid[-1] > timepts[-1] + span:
            raise ValueError(
                f"evaluation_times must lie within timepts, [{timepts[0]:g}, "
                f"{timepts[-1]:g}] s, got [{grid[0]:g}, {grid[-1]:g}] s")
    if discrete:
        steps = np.diff(grid)
        if steps.size and not np.allclose(steps, steps[0]):
            raise ValueError("parameter `t_eval`: time values must be "
                             "equally spaced (a discrete-time system)")
        if steps.size and sys.dt is not True and \
                not np.isclose(steps[0], sys.dt):
            raise ValueError(f"Time steps `T` must be equal to sampling "
                             f"time: {steps[0]:g} s, {sys.name!r} samples "
                             f"every {sys.dt:g} s")
        return grid, 0
    if grid[0] > timepts[0]:
        return np.concatenate([timepts[:1], grid]), 1
    return grid, 0


def _set_run_info(resp, be, nfev, start, compile_time, built):
    """``resp.run_info`` (and its fields ``backend``, ``nfev``,
    ``wall_time`` as attributes of their own, as before)."""
    info = RunInfo(backend=be.name, nfev=int(nfev),
                   wall_time=_time.perf_counter() - start,
                   compile_time=float(compile_time),
                   cache=getattr(be, 'cache', None) if built else None)
    resp.run_info = info
    resp.backend, resp.nfev, resp.wall_time = (info.backend, info.nfev,
                                               info.wall_time)


def _attach_events(resp, evs, nx, hyb=None):
    resp.t_events = resp.x_events = resp.terminated_at = None
    resp.block_events = [] if hyb is None else list(hyb.events)
    if evs is not None:
        resp.t_events, resp.x_events = evs.results(nx)
        resp.terminated_at = evs.terminated
    if hyb is not None and hyb.terminated is not None:
        resp.terminated_at = hyb.terminated


def _hybrid_of(sys):
    """The loop's :class:`~nfblocks.engine.hybrid.Hybrid` (kept on it), or
    None when no block declares events."""
    cache = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {})
    if 'hybrid' not in cache:
        cache['hybrid'] = _hybrid.Hybrid.of(sys)
    return cache['hybrid']
