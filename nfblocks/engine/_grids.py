"""The time grids, initial states and inputs of :func:`nfblocks.simulate`,
its integration segments, and the progress line of a run.

:func:`_time_grid` makes the grid of a horizon or checks given time
points, :func:`_output_grid` the grid a run fills from
``evaluation_times``; :func:`_initial_state` and :func:`_inputs` read
``initial_state`` and ``inputs`` by python-control's rules
(:func:`_sized` sizes a system declared without sizes from them), and
:func:`input_function` interpolates the inputs; :func:`_segments` cuts the
grid at the breakpoints; :class:`_Progress` is ``progress=True``'s line.
"""

from __future__ import annotations

import math
import time as _time
import warnings

import numpy as np
import control as ct

from .._progress import ProgressLine
from .._checks import floats, real
from ..blocks._block import initial_state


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
