"""Disturbance torque sources: output ``tau_d[i]`` (eq. 11).

A disturbance is described by an immutable *signal* (a function of time
that knows where it is not smooth and how fast it oscillates), and made a
block by :func:`disturbance`.  Signals add with ``+``::

    # scenario 4 of the paper: tau_d = 10 + 5 sin(18 pi t) for 10 <= t < 20
    sig = Window(Constant(10.0) + Sinusoid(5.0, 18 * np.pi), 10.0, 20.0)
    block = disturbance(sig, n=2)

The block exposes ``sys.breakpoints`` (switching times) and
``sys.max_step`` (a step bound for oscillating signals: a tenth of the
shortest period) that :func:`nfblocks.simulate` uses as solver defaults.
"""

from __future__ import annotations

import math

import numpy as np

from ._block import Block
from .._checks import floats, integer
from ._util import names, signals

__all__ = ['Constant', 'Sinusoid', 'Window', 'SignalSum', 'FunctionSignal',
           'disturbance', 'constant_disturbance']


class Signal:
    """Base class of disturbance signals: ``sig(t, n) -> (n,)``."""

    breakpoints = ()
    max_step = math.inf

    def __add__(self, other):
        if not isinstance(other, Signal):
            return NotImplemented
        return SignalSum(self, other)

    def __call__(self, t, n):       # pragma: no cover - abstract
        raise NotImplementedError

    def table(self, n):
        """The signal as rows ``[t_on, t_off, A (n), omega (n), phase (n),
        offset (n)]``: the sum over rows with ``t_on <= t < t_off`` of
        ``A sin(omega t + phase) + offset``; None when the signal is not of
        that form (a :class:`FunctionSignal`)."""
        return None


def _value(name, value):
    v = floats(name, value)
    if v.ndim > 1 or not np.all(np.isfinite(v)):
        raise ValueError(
            f"{name} must be a finite scalar or vector, got {value!r}")
    v = v.copy()
    v.setflags(write=False)
    return v


class Constant(Signal):
    """Constant torque (N m), one value for all joints or one per joint.

    Examples
    --------
    >>> Constant(20.0)(3.0, 2).tolist()
    [20.0, 20.0]
    """

    def __init__(self, value):
        self.value = _value('value', value)

    def __call__(self, t, n):
        return np.broadcast_to(self.value, (n,)).astype(float)

    def table(self, n):
        zero = np.zeros(n)
        return [np.concatenate(([-math.inf, math.inf], zero, zero, zero,
                                np.broadcast_to(self.value, (n,))))]

    def __repr__(self):
        return f'Constant({self.value.tolist()})'


class Sinusoid(Signal):
    """``amplitude * sin(omega t + phase) + offset`` (omega in rad/s).

    Examples
    --------
    >>> import numpy as np
    >>> s = Sinusoid(5.0, 18 * np.pi)      # the paper's 5 sin(18 pi t)
    >>> round(float(s.max_step), 6)        # a tenth of the 1/9 s period
    0.011111
    """

    def __init__(self, amplitude, omega, phase=0.0, offset=0.0):
        self.amplitude = _value('amplitude', amplitude)
        self.omega = _value('omega', omega)
        self.phase = _value('phase', phase)
        self.offset = _value('offset', offset)
        w = np.abs(self.omega).max() if self.omega.size else 0.0
        self.max_step = 0.1 * 2 * math.pi / w if w > 0 else math.inf

    def __call__(self, t, n):
        return np.broadcast_to(
            self.amplitude * np.sin(self.omega * t + self.phase)
            + self.offset, (n,)).astype(float)

    def table(self, n):
        b = [np.broadcast_to(v, (n,)) for v in
             (self.amplitude, self.omega, self.phase, self.offset)]
        return [np.concatenate([[-math.inf, math.inf]] + b)]

    def __repr__(self):
        return (f'Sinusoid({self.amplitude.tolist()}, {self.omega.tolist()},'
                f' {self.phase.tolist()}, {self.offset.tolist()})')


class Window(Signal):
    """``inner(t)`` for ``t_on <= t < t_off``, zero elsewhere.

    Examples
    --------
    >>> w = Window(Constant(1.0), 10.0, 20.0)
    >>> [float(w(t, 1)[0]) for t in (9.9, 10.0, 19.9, 20.0)]
    [0.0, 1.0, 1.0, 0.0]
    """

    def __init__(self, inner, t_on, t_off=math.inf):
        if not isinstance(inner, Signal):
            raise TypeError(f"inner must be a Signal, got {inner!r}")
        t_on = float(floats('t_on', t_on))
        t_off = float(floats('t_off', t_off))
        if not (math.isfinite(t_on) and t_off > t_on):
            raise ValueError(
                f"Window needs a finite t_on < t_off, got t_on={t_on}, "
                f"t_off={t_off}")
        self.inner, self.t_on, self.t_off = inner, t_on, t_off
        self.breakpoints = tuple(sorted(
            {t_on, *([t_off] if math.isfinite(t_off) else []),
             *(b for b in inner.breakpoints if t_on < b < t_off)}))
        self.max_step = inner.max_step

    def __call__(self, t, n):
        if self.t_on <= t < self.t_off:
            return self.inner(t, n)
        return np.zeros(n)

    def table(self, n):
        rows = self.inner.table(n)
        if rows is None:
            return None
        out = []
        for row in rows:
            row = row.copy()
            row[0] = max(row[0], self.t_on)
            row[1] = min(row[1], self.t_off)
            if row[1] > row[0]:
                out.append(row)
        return out

    def __repr__(self):
        return f'Window({self.inner!r}, {self.t_on}, {self.t_off})'


class SignalSum(Signal):
    """Sum of signals (what ``a + b`` makes)."""

    def __init__(self, *terms):
        for t in terms:
            if not isinstance(t, Signal):
                raise TypeError(f"terms must be Signals, got {t!r}")
        flat = []
        for t in terms:
            flat.extend(t.terms if isinstance(t, SignalSum) else [t])
        self.terms = tuple(flat)
        self.breakpoints = tuple(sorted({b for t in flat
                                         for b in t.breakpoints}))
        self.max_step = min([t.max_step for t in flat] or [math.inf])

    def __call__(self, t, n):
        out = np.zeros(n)
        for term in self.terms:
            out = out + term(t, n)
        return out

    def table(self, n):
        rows = []
        for term in self.terms:
            part = term.table(n)
            if part is None:
                return None
            rows.extend(part)
        return rows

    def __repr__(self):
        return ' + '.join(repr(t) for t in self.terms)


class FunctionSignal(Signal):
    """A user function ``fun(t) -> (n,)`` (N m).

    Parameters
    ----------
    fun : callable
    breakpoints : sequence of float, optional
        Times where ``fun`` jumps or kinks.
    max_step : float, optional
        Largest solver step that resolves ``fun`` (s).

    Examples
    --------
    >>> FunctionSignal(lambda t: [t, -t])(2.0, 2).tolist()
    [2.0, -2.0]
    """

    def __init__(self, fun, breakpoints=(), max_step=math.inf):
        if not callable(fun):
            raise TypeError(f"fun must be callable, got {fun!r}")
        self.fun = fun
        self.breakpoints = tuple(sorted(
            float(b) for b in floats('breakpoints', breakpoints).ravel()))
        step = floats('max_step', max_step)
        if step.ndim or not step > 0:
            raise ValueError(f"max_step must be a number > 0, got "
                             f"{max_step!r}")
        self.max_step = float(step)

    def __call__(self, t, n):
        v = np.asarray(self.fun(t), dtype=float)
        return np.broadcast_to(v, (n,)).astype(float)


def disturbance(signal, n=2, *, name='disturbance', outputs=None):
    """Disturbance torque block with output ``tau_d[i]`` (N m).

    Parameters
    ----------
    signal : Signal or callable
        A :class:`Constant`, :class:`Sinusoid`, :class:`Window`, a sum of
        these, or a plain function of time (wrapped in
        :class:`FunctionSignal`).
    n : int, optional
        Number of joints (default 2).
    name : str, optional
        System name (default ``'disturbance'``).
    outputs : list of str, optional
        Override the output names.

    Returns
    -------
    sys : nfblocks.Block
        A static block with no inputs; ``sys.breakpoints`` and
        ``sys.max_step`` carry the signal's solver hints.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> d = nfb.disturbance(nfb.Window(nfb.Constant(10.0)
    ...                     + nfb.Sinusoid(5.0, 18 * np.pi), 10.0, 20.0))
    >>> d.breakpoints
    (10.0, 20.0)
    >>> d.output(5.0, [], []).tolist()
    [0.0, 0.0]
    """
    n = integer('n', n, minimum=1)
    if not isinstance(signal, Signal):
        if callable(signal):
            signal = FunctionSignal(signal)
        else:
            raise TypeError(
                f"signal must be a Signal or a callable, got {signal!r}")
    try:
        signal(0.0, n)
    except ValueError as exc:
        raise ValueError(
            f"signal does not give {n} values: {exc}") from None

    rows = signal.table(n)
    outs = names(outputs, signals('tau_d', n), 'output', 'outputs')
    doc = {'summary': f'disturbance torque {signal!r}',
           'equations': 'tau_d of eq. (11)'}
    common = dict(inputs=0, outputs=outs, feedthrough=False,
                  breakpoints=signal.breakpoints,
                  max_step=signal.max_step, name=name, doc=doc)
    if rows is None:
        return Block(None, _function_output,
                     constants={'signal': _Sampled(signal, n)}, **common)
    table = np.array(rows, dtype=float).reshape(len(rows), 2 + 4 * n)
    return Block(None, _table_output, constants={'table': table}, **common)


class _Sampled:
    """``signal(t, n)`` as a function of t (a class, so the block pickles
    when the signal does)."""

    def __init__(self, signal, n):
        self.signal, self.n = signal, n

    def __call__(self, t):
        return self.signal(t, self.n)


def _table_output(t, x, u, p, y):
    n = y.size
    T = p.table
    for i in range(n):
        y[i] = 0.0
    for k in range(T.shape[0]):
        if T[k, 0] <= t < T[k, 1]:
            for i in range(n):
                y[i] += (T[k, 2 + i] * math.sin(T[k, 2 + n + i] * t
                                                + T[k, 2 + 2 * n + i])
                         + T[k, 2 + 3 * n + i])


def _function_output(t, x, u, p, y):
    y[:] = p.signal(t)


def constant_disturbance(value, n=2, **kwargs):
    """Shorthand for ``disturbance(Constant(value), n)``.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> nfb.constant_disturbance(20.0).output(0.0, [], []).tolist()
    [20.0, 20.0]
    """
    return disturbance(Constant(value), n, **kwargs)
