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

from . import graph as _graph
from . import hybrid as _hybrid
from .limits import (RunInfo, SimulationDiverged, SimulationError,  # noqa
                     SimulationInterrupted, SimulationTimeout, _HUGE,
                     _Stopped, _check_budget, _check_failure, _check_state)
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


def _check_param_names(sys, params):
    """Refuse a params key that no block declares (a typo would otherwise
    run the defaults without a word), when every nonlinear leaf is a
    :class:`~nfblocks.Block` (other systems may read undeclared params)."""
    known = set()
    for leaf in leaves(sys):
        if isinstance(leaf, Block):
            known.update(leaf.params)
        elif isinstance(leaf, ct.NonlinearIOSystem):
            return
    unknown = sorted(k for k in params if k not in known)
    if unknown:
        raise ValueError(
            f"params {unknown} are not params of any block of {sys.name!r}; "
            f"its blocks declare {sorted(known)}")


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


def _time_grid(T, dt):
    """Output grid from a horizon (``0, dt, ..., T``) or explicit points."""
    if np.ndim(T) == 0:
        try:
            Tf = float(T)
        except (TypeError, ValueError):
            raise TypeError(f"timepts must be a horizon (s) or an array of "
                            f"time points, got {T!r}") from None
        if not (math.isfinite(Tf) and Tf > 0):
            raise ValueError(f"timepts must be a positive finite horizon, "
                             f"got {T!r}")
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number, got "
                             f"{dt!r}")
        # whole steps that fit (the 1e-9 absorbs rounding of T / dt), and T
        # itself when it is not on the grid: the grid never passes T
        nseg = int(math.floor(Tf / dt + 1e-9))
        timepts = np.linspace(0.0, nseg * dt, nseg + 1)
        if timepts[-1] < Tf - 1e-9 * dt:
            timepts = np.append(timepts, Tf)
        else:
            timepts[-1] = Tf
        return timepts
    try:
        timepts = np.asarray(T, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"timepts must be a horizon (s) or an array of time "
                        f"points, got {T!r}") from None
    if timepts.size < 2 or not np.all(np.isfinite(timepts)) or np.any(
            np.diff(timepts) <= 0):
        raise ValueError(
            "timepts must be a horizon or at least two finite, strictly "
            "increasing time points")
    return timepts


def _initial_state(sys, X0):
    """``X0`` as a flat array; default ``sys.x0`` (or the blocks' x0)."""
    if X0 is None:
        X0 = initial_state(sys)
    try:
        X0 = np.asarray(X0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"initial_state must be an array of numbers, got "
                        f"{X0!r}") from None
    if X0.size == 1 and sys.nstates > 1:
        X0 = np.full(sys.nstates, float(X0[0]))
    if X0.shape != (sys.nstates,):
        raise ValueError(
            f"initial_state must have {sys.nstates} entries, got {X0.size}")
    if not np.all(np.isfinite(X0)):
        raise ValueError("initial_state must be finite")
    return X0


def _inputs(sys, U, timepts):
    """(grid, values (m, len(grid))) of the piecewise-linear inputs."""
    m = sys.ninputs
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
    elif Uarr.shape == (m, timepts.size) or (
            m == 1 and Uarr.shape == (timepts.size,)):
        vals = Uarr.reshape(m, timepts.size).copy()
        grid = timepts
    else:
        raise ValueError(
            f"inputs must be a scalar, {m} values, or an array of shape ({m}, "
            f"{timepts.size}), got shape {Uarr.shape}")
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


class _Progress:
    """``label: NN%`` on stderr.  On a terminal the line is updated in
    place every 10 %; otherwise (a log, a pipe) a run prints one line when
    it ends, and, when it runs long, one line every :attr:`HEARTBEAT`
    seconds in between, so a log shows that a long run is alive without
    filling up."""

    #: seconds between the in-between lines when not on a terminal
    HEARTBEAT = 30.0

    def __init__(self, label, t0, t1, stream=None):
        self.label, self.t0, self.span = label, t0, max(t1 - t0, 1e-300)
        self.stream = stream or _sys.stderr
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.next = 0.1
        self.start = self.last = _time.perf_counter()

    def _text(self, frac):
        return (f'{self.label}: {min(frac, 1):4.0%} '
                f'({_time.perf_counter() - self.start:.1f} s)')

    def __call__(self, t):
        frac = (t - self.t0) / self.span
        if frac >= 1:                        # done() prints the last line
            return
        if self.tty:
            if frac >= self.next:
                while self.next <= frac:
                    self.next += 0.1
                print('\r' + self._text(frac), end='', file=self.stream,
                      flush=True)
        elif _time.perf_counter() - self.last >= self.HEARTBEAT:
            self.last = _time.perf_counter()
            print(self._text(frac), file=self.stream, flush=True)

    def done(self):
        print(('\r' if self.tty else '') + self._text(1.0),
              file=self.stream, flush=True)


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
        cls = _SOLVERS.get(method, method) if isinstance(method, str) \
            else method
        if isinstance(cls, str) or not (isinstance(cls, type) and issubclass(
                cls, scipy.integrate.OdeSolver)):
            raise ValueError(f"solve_ivp_method must be one of "
                             f"{sorted(_SOLVERS)} or an OdeSolver class, got "
                             f"{method!r}")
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


def _select_backend(sys, backend):
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got "
                         f"{backend!r}")
    cache = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {})
    if 'checked' not in cache:
        cache['checked'] = True
        for key, names in param_collisions(sys).items():
            warnings.warn(
                f"nfblocks.simulate: blocks {names} of {sys.name!r} declare "
                f"the param {key!r} with different defaults; python-control "
                f"gives every block one params dict, so they all see one "
                f"value (rename the param of one block)",
                ParamCollisionWarning, stacklevel=3)
    if backend == 'python-control' or not isinstance(
            _graph.unwrap(sys), ct.InterconnectedSystem) and \
            not isinstance(sys, ct.NonlinearIOSystem):
        return _cached_backend(sys, 'python-control')
    if backend in ('auto', 'compiled', 'compiled-inline'):
        be = _cached_backend(sys, 'compiled' if backend == 'auto'
                             else backend)
        if not isinstance(be, str):
            return be
        if backend != 'auto':
            raise ValueError(f"backend={backend!r}: {be}")
        warnings.warn(f"nfblocks.simulate: {be}; running on the scheduled "
                      f"backend", BackendNotice, stacklevel=3)
    be = _cached_backend(sys, 'scheduled')
    if be is None:
        if backend == 'scheduled':
            raise ValueError(
                "backend='scheduled': the loop has an algebraic loop (a "
                "cycle through direct feedthrough); use "
                "backend='python-control'")
        warnings.warn("nfblocks.simulate: the loop has an algebraic loop; "
                      "running on python-control's evaluation",
                      BackendNotice, stacklevel=3)
        be = _cached_backend(sys, 'python-control')
    return be


_IMPLICIT = ('Radau', 'BDF', 'LSODA')
_SOLVERS = {'RK23': scipy.integrate.RK23, 'RK45': scipy.integrate.RK45,
            'DOP853': scipy.integrate.DOP853, 'Radau': scipy.integrate.Radau,
            'BDF': scipy.integrate.BDF, 'LSODA': scipy.integrate.LSODA}


def simulate(sys, timepts=None, inputs=0.0, initial_state=None, params=None,
             *, backend='auto', solve_ivp_method=None, solve_ivp_kwargs=None,
             rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, max_step=None,
             breakpoints=None, dt=DEFAULT_DT, progress=False,
             max_state=1e8, max_wall_time=None, max_nfev=None, events=None,
             T=None, U=None, X0=None, method=None):
    """Simulate a (closed-loop) system and return its time response.

    A front end to the backends of :mod:`nfblocks.engine` with
    python-control's arguments, that (1) uses solver defaults suited to the
    paper's loops, (2) restarts the integrator at the blocks' breakpoints (a
    disturbance window opening or closing, a payload switch) so that no
    step straddles a discontinuity (within an interval the blocks are
    evaluated at most at the left limit of its end), (3) bounds the step by
    the blocks' ``max_step`` (a tenth of the period of a fast sinusoidal
    disturbance) and (4) runs on the fastest backend available.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        Any continuous-time python-control I/O system (not only nfblocks').
    timepts : float or array_like
        Horizon (s), giving the output grid ``0, dt, ..., T``, or the
        output time points themselves (finite, strictly increasing).  Alias
        ``T``.
    inputs : float or array_like, optional
        External inputs: a constant (scalar or per input) or an array of
        shape (ninputs, len(timepts)) interpolated linearly, as in
        :func:`control.input_output_response`.  Alias ``U``.
    initial_state : array_like, optional
        Initial state; default the blocks' declared ``x0`` (zero for
        blocks that are not :class:`~nfblocks.Block`).  Alias ``X0``.
    params : dict, optional
        Parameters passed to the blocks (python-control's params: one dict
        for every block; each :class:`~nfblocks.Block` takes the names it
        declares).  One built loop serves a whole sweep.  When every
        nonlinear block is a :class:`~nfblocks.Block`, a name that no block
        declares is an error.
    backend : {'auto', 'compiled', 'compiled-inline', 'scheduled', \
'python-control'}
        See the module docstring.  ``'auto'`` runs ``'compiled'`` when every
        block compiles, else ``'scheduled'``; it never picks
        ``'compiled-inline'``.
    solve_ivp_method : str, optional
        Integration method (default ``'RK45'``: the loops are not stiff at
        the paper's gains).  Implicit methods (``'Radau'``, ``'BDF'``,
        ``'LSODA'``) get the loop Jacobian assembled from the blocks'
        Jacobians on the scheduled and python-control backends.  Alias
        ``method``.
    solve_ivp_kwargs : dict, optional
        Further keywords for :func:`scipy.integrate.solve_ivp`.
    rtol, atol : float, optional
        Tolerances (defaults 1e-7 and 1e-9: the scenarios' MSE then agree
        with a run at rtol 1e-10, atol 1e-12 to 1e-4 relative).
    max_step : float, optional
        Step bound; default the smallest ``max_step`` declared by the
        blocks (none: unbounded).
    breakpoints : sequence of float, optional
        Extra restart times, added to those the blocks declare.
    dt : float, optional
        Output grid spacing when ``timepts`` is a horizon (default 0.01 s);
        when it does not divide the horizon the last interval is shorter:
        the grid always ends exactly at ``T``.
    progress : bool or str, optional
        Print progress to stderr (a string is used as the label).
    max_state : float or None, optional
        The run stops with :class:`SimulationDiverged` when a state becomes
        non-finite or larger than this in magnitude (default 1e8; None: no
        bound: non-finite states, and a solver failure at a state larger
        than 1e100, still stop it as diverged).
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
        With states, inputs and the system's signal names.  Extra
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
        failed); ``err.response`` is the response up to the last output
        time reached and ``err.time`` the time the solver reached.
    SimulationInterrupted
        Ctrl-C during the run (a ``KeyboardInterrupt``), with the partial
        response in ``err.response``.

    Notes
    -----
    The backends are built once per loop object and kept on it (a loop
    seen again compiles nothing); they hold buffers, so do not simulate one
    loop object from several threads at once: give each thread its own
    copy (``copy.deepcopy(loop)`` or a pickle round trip, which drop the
    kept backends; :func:`nfblocks.sweep` does this for its workers).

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
    """
    start = _time.perf_counter()
    for alias, value, name in ((T, timepts, 'timepts'), (U, None, 'inputs'),
                               (X0, initial_state, 'initial_state')):
        if alias is not None and value is not None and name != 'inputs':
            raise TypeError(f"{name} given twice (as {name} and its alias)")
    if T is not None:
        timepts = T
    if U is not None:
        inputs = U
    if X0 is not None:
        initial_state = X0
    if method is not None:
        if solve_ivp_method is not None:
            raise TypeError("solve_ivp_method given twice (as method too)")
        solve_ivp_method = method
    method = solve_ivp_method or 'RK45'
    if timepts is None:
        raise TypeError("simulate() needs timepts (a horizon or time points)")
    if not isinstance(sys, ct.InputOutputSystem) or not sys.isctime():
        raise TypeError(
            f"sys must be a continuous-time control.InputOutputSystem, got "
            f"{sys!r}")
    if not sys.nstates:
        raise ValueError("sys has no states; use sys.output() directly")
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"params must be a dict, got {params!r}")
    if params:
        _check_param_names(sys, params)
    timepts = _time_grid(timepts, dt)
    t0, tf = timepts[0], timepts[-1]
    X0 = _initial_state(sys, initial_state)
    ugrid, uvals = _inputs(sys, inputs, timepts)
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
        backend = 'scheduled'
    t_build = _time.perf_counter()
    known = [id(b) for b in sys.__dict__.get(_BACKEND_CACHE_ATTR,
                                             {}).values()]
    be = _select_backend(sys, backend)
    t_build = _time.perf_counter() - t_build
    built = id(be) not in known
    if progress and t_build > 1.0:
        label = progress if isinstance(progress, str) else sys.name
        print(f'{label}: prepared the {be.name} backend in {t_build:.1f} s '
              f'(compiled code is cached per block kind: known blocks in a '
              f'new loop compile nothing)', file=_sys.stderr, flush=True)
    be.prepare(params, ugrid, uvals)
    kwargs = dict(solve_ivp_kwargs or {})
    for key in ('method', 'rtol', 'atol', 'max_step', 't_eval', 'events'):
        if key in kwargs:
            raise TypeError(f"pass {key} to simulate() itself, not in "
                            f"solve_ivp_kwargs")
    for key in ('dense_output', 'args', 'vectorized'):
        if key in kwargs:
            raise TypeError(f"solve_ivp_kwargs: simulate() does not take "
                            f"{key!r} (the response holds the states at "
                            f"timepts; params go in params=)")
    prog = None
    if progress:
        prog = _Progress(progress if isinstance(progress, str)
                         else sys.name, t0, tf)
    X = np.empty((sys.nstates, timepts.size))
    x = X0
    segments = []
    nfev = 0
    extra = {'prog': prog}
    if not be.name.startswith('compiled'):
        extra['use_jac'] = method in _IMPLICIT
        extra['events'] = evs
        extra.update(kwargs)
    elif kwargs:
        raise ValueError(f"the compiled backend takes no solve_ivp_kwargs "
                         f"(got {sorted(kwargs)}); pass "
                         f"backend='scheduled'")
    for name, value in (('max_state', max_state),
                        ('max_wall_time', max_wall_time),
                        ('max_nfev', max_nfev)):
        if value is not None and (isinstance(value, bool) or not (
                np.ndim(value) == 0 and float(value) > 0)):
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

    def partial():
        """The response up to the last grid point reached."""
        Uo = inputs_at(timepts[:done])
        Yo = hyb.recorded(timepts[:done], X[:, :done]) if hyb is not None \
            else None
        if Yo is None:
            Yo = be.outputs(timepts[:done], X[:, :done], Uo) if done \
                else np.empty((sys.noutputs, 0))
        resp = ct.TimeResponseData(
            timepts[:done], Yo, X[:, :done], Uo,
            output_labels=sys.output_labels, state_labels=sys.state_labels,
            input_labels=sys.input_labels, sysname=sys.name,
            title=f'nfblocks.simulate of {sys.name} (partial)',
            issiso=sys.issiso(), return_x=True, params=params,
            plot_inputs=sys.ninputs > 0, success=False)
        _set_run_info(resp, be, nfev, start, t_build if built else 0.0,
                      built)
        resp.segments = list(segments)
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
                f"{when:.6g} s ({be.name} backend): {message}"
                + (f"; states {names[:8]}" if names else '')
                + f"; err.response holds the run up to t = "
                f"{timepts[done - 1] if done else t0:.6g} s")
        if kind == 'timeout' and when > t0:
            pace = (_time.perf_counter() - start) / (when - t0)
            text += (f"; at this pace the whole run would take about "
                     f"{pace * (tf - t0):.3g} s (a stiff loop, one whose "
                     f"step size collapsed, may run faster with "
                     f"solve_ivp_method='Radau' or 'BDF')")
        resp = partial()
        if kind == 'diverged':
            raise SimulationDiverged(text, when, resp, names)
        if kind == 'timeout':
            raise SimulationTimeout(text, when, resp)
        if kind == 'interrupted':
            raise SimulationInterrupted(text, when, resp)
        raise SimulationError(text, when, resp)

    extra['limits'] = (max_state, deadline, nfev_limit)
    for a, b, sel, teval, last in _segments(timepts, bps):
        tcap = float(np.nextafter(b, a)) if not last or b in bps \
            else math.inf
        if hyb is not None:
            hyb.nrecord = teval.size if last else teval.size - 1
        try:
            ys, nf, ok, message, reached = run(
                a, b, x, teval, tcap, method, rtol, atol, max_step, **extra)
        except _Stopped as exc:
            nfev += exc.nfev
            stop(exc.kind, exc.time, str(exc), exc.Y, exc.signals)
        nfev += nf
        if not ok:
            stop('failed', reached, f"the solver failed on the interval "
                 f"[{a}, {b}] s: {message}", ys)
        if (evs is not None and evs.terminated is not None) or (
                hyb is not None and hyb.terminated is not None):
            idx = np.flatnonzero(sel)[:ys.shape[1]]
            X[:, idx] = ys[:, :idx.size]
            done = int(idx[-1]) + 1 if idx.size else done
            timepts, X = timepts[:done], X[:, :done]
            segments.append((a, reached))
            break
        x = np.ascontiguousarray(ys[:, -1])
        X[:, sel] = ys if last else ys[:, :-1]
        done = int(np.flatnonzero(sel)[-1]) + 1 if sel.any() else done
        segments.append((a, b))
        if not last and (nfev > nfev_limit
                         or _time.perf_counter() > deadline):
            stop('timeout', b, 'the run exceeded max_nfev or '
                 'max_wall_time', np.empty((sys.nstates, 0)))
    if prog is not None:
        prog.done()
    Uout = inputs_at(timepts)
    Y = hyb.recorded(timepts, X) if hyb is not None else None
    if Y is None:
        Y = be.outputs(timepts, X, Uout)
    resp = ct.TimeResponseData(
        timepts, Y, X, Uout, output_labels=sys.output_labels,
        state_labels=sys.state_labels, input_labels=sys.input_labels,
        title=f'nfblocks.simulate of {sys.name}', sysname=sys.name,
        issiso=sys.issiso(), return_x=True, params=params,
        plot_inputs=sys.ninputs > 0)
    _set_run_info(resp, be, nfev, start, t_build if built else 0.0, built)
    resp.segments = segments
    resp.solver = dict(kwargs, method=method, rtol=rtol, atol=atol,
                       max_step=max_step)
    _attach_events(resp, evs, sys.nstates, hyb)
    return resp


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
