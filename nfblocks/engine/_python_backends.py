"""The backends of :func:`nfblocks.simulate` whose right-hand side runs in
Python, and the events they locate.

:class:`_SolveIvpBackend` integrates a right-hand side in Python (the
scheduled backend's or python-control's evaluation) with scipy's
solve_ivp stepping loop, checking the run limits after every step and
locating the events of ``simulate(events=...)`` (:class:`_Events`);
:class:`_DiscreteBackend` steps a discrete-time system as python-control
steps it.  :data:`_SOLVERS` are the integration methods by name.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.integrate
import scipy.optimize

from . import fixed_step as _fixed_step
from ._grids import input_function
from .limits import _Stopped, _check_budget, _check_failure, _check_state


class _NonFinite(Exception):
    """A right-hand-side evaluation returned non-finite derivatives."""

    def __init__(self, time, signals):
        super().__init__(time)
        self.time, self.signals = float(time), signals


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
