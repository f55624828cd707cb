"""Simulation front end with solver defaults chosen for these loops."""

from __future__ import annotations

import math
import sys as _sys
import time as _time

import numpy as np
import scipy.integrate
import control as ct

__all__ = ['simulate', 'DEFAULT_RTOL', 'DEFAULT_ATOL', 'DEFAULT_DT']

#: Default relative tolerance of :func:`simulate`.
DEFAULT_RTOL = 1e-7
#: Default absolute tolerance of :func:`simulate`.
DEFAULT_ATOL = 1e-9
#: Default output grid spacing (s) when ``T`` is a horizon.
DEFAULT_DT = 0.01


def _leaves(sys):
    inner = getattr(sys, 'system', None)    # a fastsim.FastSystem wraps one
    if isinstance(inner, ct.InputOutputSystem) and inner is not sys:
        yield from _leaves(inner)
        return
    if isinstance(sys, ct.InterconnectedSystem):
        for s in sys.syslist:
            yield from _leaves(s)
    else:
        yield sys


def solver_hints(sys):
    """Breakpoints and step bound declared by the blocks of ``sys``.

    Blocks may carry ``breakpoints`` (times where their functions jump, e.g.
    a disturbance window or a payload switch) and ``max_step`` (a step that
    resolves an oscillating signal).

    Returns
    -------
    breakpoints : tuple of float
    max_step : float (``inf`` when no block bounds it)
    """
    bps, step = set(), math.inf
    for leaf in _leaves(sys):
        bps.update(float(b) for b in getattr(leaf, 'breakpoints', ()) or ())
        step = min(step, float(getattr(leaf, 'max_step', math.inf)))
    return tuple(sorted(bps)), step


def _time_grid(T, dt):
    """Output grid from a horizon (``0, dt, ..., T``) or explicit points."""
    if np.ndim(T) == 0:
        Tf = float(T)
        if not (math.isfinite(Tf) and Tf > 0):
            raise ValueError(f"T must be a positive horizon, got {T!r}")
        dt = float(dt)
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        # whole steps that fit (the 1e-9 absorbs rounding of T / dt), and T
        # itself when it is not on the grid: the grid never passes T
        nseg = int(math.floor(Tf / dt + 1e-9))
        timepts = np.linspace(0.0, nseg * dt, nseg + 1)
        if timepts[-1] < Tf - 1e-9 * dt:
            timepts = np.append(timepts, Tf)
        else:
            timepts[-1] = Tf
        return timepts
    timepts = np.asarray(T, dtype=float).reshape(-1)
    if timepts.size < 2 or np.any(np.diff(timepts) <= 0):
        raise ValueError(
            "T must be a horizon or at least two increasing time points")
    return timepts


def _initial_state(sys, X0):
    """``X0`` as a flat array; default ``sys.x0`` (or zero)."""
    if X0 is None:
        X0 = getattr(sys, 'x0', np.zeros(sys.nstates))
    X0 = np.asarray(X0, dtype=float).reshape(-1)
    if X0.size == 1 and sys.nstates > 1:
        X0 = np.full(sys.nstates, float(X0[0]))
    if X0.shape != (sys.nstates,):
        raise ValueError(
            f"X0 must have {sys.nstates} entries, got {X0.size}")
    return X0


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
    """Prints ``label: NN%`` to stderr as the integration advances."""

    def __init__(self, label, t0, t1, stream=None):
        self.label, self.t0, self.span = label, t0, max(t1 - t0, 1e-300)
        self.stream = stream or _sys.stderr
        self.next = 0.1
        self.start = _time.perf_counter()

    def __call__(self, t):
        frac = (t - self.t0) / self.span
        if self.next < 1 and frac >= self.next:
            while self.next <= frac:
                self.next += 0.1
            print(f'\r{self.label}: {min(frac, 1):4.0%} '
                  f'({_time.perf_counter() - self.start:.1f} s)',
                  end='', file=self.stream, flush=True)

    def done(self):
        print(f'\r{self.label}: 100% '
              f'({_time.perf_counter() - self.start:.1f} s)',
              file=self.stream, flush=True)


def _evaluator(sys, params, fast):
    """Return ``(rhs, out, kind)`` for the system."""
    from .scheduled import FastSystem
    if isinstance(sys, FastSystem):
        return sys.fast_rhs, sys.fast_out, 'scheduled'
    sys._update_params(params)
    if fast and isinstance(sys, ct.InterconnectedSystem):
        try:
            from .scheduled import compile_interconnect
        except ImportError:       # pragma: no cover - fastsim is bundled
            compile_interconnect = None
        if compile_interconnect is not None:
            fs = compile_interconnect(sys, params=params)
            if fs is not None:
                return fs.fast_rhs, fs.fast_out, 'scheduled'
    return sys._rhs, sys._out, 'python-control'


def simulate(sys, T, X0=None, U=0.0, params=None, *, method='RK45',
             rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, max_step=None,
             breakpoints=None, dt=DEFAULT_DT, fast=True, progress=False,
             solve_ivp_kwargs=None):
    """Simulate a (closed-loop) system and return its time response.

    A front end to :func:`scipy.integrate.solve_ivp` over the system's
    right-hand side that (1) uses solver defaults suited to the paper's
    loops, (2) restarts the integrator at the blocks' breakpoints (a
    disturbance window opening or closing, a payload switch) so that no
    step straddles a discontinuity (within an interval the blocks are
    evaluated at most at the left limit of its end), (3) bounds the step by the blocks'
    ``max_step`` (a tenth of the period of a fast sinusoidal disturbance)
    and (4) evaluates interconnected systems with the scheduled evaluator of
    :mod:`nfblocks.engine.scheduled` when the loop allows it.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        Any continuous-time python-control I/O system (not only nfblocks').
    T : float or array_like
        Horizon (s), giving the output grid ``0, dt, ..., T``, or the
        output time points themselves (increasing).
    X0 : array_like, optional
        Initial state; default ``sys.x0`` when the system has one
        (:func:`~nfblocks.closed_loop` sets it), else zero.
    U : float or array_like, optional
        External inputs: a constant (scalar or per input) or an array of
        shape (ninputs, len(timepts)) interpolated linearly, as in
        :func:`control.input_output_response`.
    params : dict, optional
        Parameters passed to the blocks.
    method : str, optional
        :func:`~scipy.integrate.solve_ivp` method (default ``'RK45'``: the
        loops are not stiff at the paper's gains; use ``'LSODA'`` or
        ``'Radau'`` for very high gains).
    rtol, atol : float, optional
        Tolerances (defaults 1e-7 and 1e-9: the scenarios' MSE then agree
        with a run at rtol 1e-10, atol 1e-12 to 1e-4 relative, see the
        tests).
    max_step : float, optional
        Step bound; default the smallest ``max_step`` declared by the
        blocks (none: unbounded).
    breakpoints : sequence of float, optional
        Extra restart times, added to those the blocks declare.
    dt : float, optional
        Output grid spacing when ``T`` is a horizon (default 0.01 s).
    fast : bool, optional
        Use the scheduled evaluator when possible (default True).
    progress : bool or str, optional
        Print progress to stderr (a string is used as the label).
    solve_ivp_kwargs : dict, optional
        Further keywords for :func:`~scipy.integrate.solve_ivp`.

    Returns
    -------
    response : control.TimeResponseData
        With states, inputs and the system's signal names, so
        ``response.outputs`` and ``response.states`` index like python-
        control's own responses.  Extra attributes: ``nfev`` (right-hand-
        side evaluations), ``evaluator`` (``'scheduled'`` or
        ``'python-control'``), ``segments`` (integration intervals),
        ``solver`` (the settings used).

    Examples
    --------
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> resp = nfb.simulate(loop, 2.0)
    >>> resp.outputs.shape
    (12, 201)
    >>> bool(abs(resp.outputs[loop.output_labels.index('e[1]'), -1]) < 1e-3)
    True
    """
    if not isinstance(sys, ct.InputOutputSystem) or not sys.isctime():
        raise TypeError(
            f"sys must be a continuous-time control.InputOutputSystem, got "
            f"{sys!r}")
    if not sys.nstates:
        raise ValueError("sys has no states; use sys.output() directly")
    timepts = _time_grid(T, dt)
    t0, tf = timepts[0], timepts[-1]
    X0 = _initial_state(sys, X0)
    # inputs
    m = sys.ninputs
    Uarr = np.asarray(U, dtype=float)
    if Uarr.ndim == 0:
        Ufun = (lambda t, c=np.full(m, float(Uarr)): c)
    elif Uarr.ndim == 1 and Uarr.shape == (m,):
        Ufun = (lambda t, c=Uarr.copy(): c)
    elif Uarr.shape == (m, timepts.size) or (
            m == 1 and Uarr.shape == (timepts.size,)):
        Uarr = Uarr.reshape(m, timepts.size)

        def Ufun(t):
            idx = min(max(np.searchsorted(timepts, t, side='left'), 1),
                      timepts.size - 1)
            w = (t - timepts[idx - 1]) / (timepts[idx] - timepts[idx - 1])
            return Uarr[:, idx - 1] * (1 - w) + Uarr[:, idx] * w
    else:
        raise ValueError(
            f"U must be a scalar, {m} values, or an array of shape ({m}, "
            f"{timepts.size}), got shape {Uarr.shape}")
    # solver settings
    for name, value in (('rtol', rtol), ('atol', atol)):
        if not np.all(np.asarray(value, dtype=float) > 0):
            raise ValueError(f"{name} must be > 0, got {value!r}")
    bps, hint = solver_hints(sys)
    if breakpoints is not None:
        bps = tuple(sorted(set(bps) | {float(b) for b in breakpoints}))
    if max_step is None:
        max_step = hint
    kwargs = dict(solve_ivp_kwargs or {})
    kwargs.update(method=method, rtol=rtol, atol=atol, max_step=max_step)
    rhs, out, kind = _evaluator(sys, params, fast)
    prog = None
    if progress:
        prog = _Progress(progress if isinstance(progress, str) else sys.name,
                         t0, tf)
    nfev = [0]
    tcap = [math.inf]

    def ivp_rhs(t, x):
        # within a segment the blocks see at most tcap, the left limit of
        # its end: RK45's last stages evaluate at t = b exactly, where a
        # switching block (payload schedule, disturbance window) already
        # gives its post-jump value
        nfev[0] += 1
        if prog is not None:
            prog(t)
        t = min(t, tcap[0])
        return rhs(t, x, Ufun(t))

    # integrate segment by segment
    X = np.empty((sys.nstates, timepts.size))
    x = X0
    segments = []
    for a, b, sel, teval, last in _segments(timepts, bps):
        tcap[0] = float(np.nextafter(b, a)) if not last or b in bps \
            else math.inf
        sol = scipy.integrate.solve_ivp(ivp_rhs, (a, b), x, t_eval=teval,
                                        **kwargs)
        if not sol.success:
            reached = sol.t[-1] if sol.t.size else a
            raise RuntimeError(
                f"solve_ivp failed on the interval [{a}, {b}] s after "
                f"t = {reached} s: {sol.message}")
        ys = sol.y
        x = ys[:, -1]
        X[:, sel] = ys if last else ys[:, :-1]
        segments.append((a, b))
    if prog is not None:
        prog.done()
    # outputs
    Uout = np.empty((m, timepts.size))
    Y = np.empty((sys.noutputs, timepts.size))
    for i, t in enumerate(timepts):
        Uout[:, i] = Ufun(t)
        Y[:, i] = out(t, X[:, i], Uout[:, i])
    resp = ct.TimeResponseData(
        timepts, Y, X, Uout, output_labels=sys.output_labels,
        state_labels=sys.state_labels, input_labels=sys.input_labels,
        title=f'nfblocks.simulate of {sys.name}', sysname=sys.name,
        issiso=sys.issiso(), return_x=True)
    resp.nfev = nfev[0]
    resp.evaluator = kind
    resp.segments = segments
    resp.solver = dict(kwargs)
    return resp
