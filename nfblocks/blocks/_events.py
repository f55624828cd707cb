"""The hybrid part of the block contract: :class:`Events`.

A block that jumps -- a ball bouncing on a table, a Model Exchange FMU
with state or time events -- declares ``events=Events(...)``:

================  ============================================================
declaration       meaning
================  ============================================================
``indicators``    ``indicators(t, x, u, p, z)`` writes the block's ``n``
                  event indicators into ``z``; a **state event** happens
                  where one crosses zero (in its ``direction``)
``direction``     per indicator: ``-1`` falling only, ``+1`` rising only,
                  ``0`` either way
``times``         fixed **time events** (sorted floats)
``update``        ``update(t, x, u, p, info)`` at each event of the block:
                  returns an :class:`EventResult` (new continuous states,
                  a request to stop, the next time event) or None (nothing
                  changes)
``start``         optional ``start(t0, x0, p)`` at the start of every run:
                  a block that keeps discrete state outside ``x`` (an FMU)
                  resets it here; returns the first time event it
                  schedules, or None
``step``          optional ``step(t, x, u, p) -> bool`` after every
                  accepted solver step, at the start of a run and after
                  the events at a time: True asks for an event of the block
                  right there (a **step event**: FMI's
                  ``fmi2CompletedIntegratorStep``, or a discrete input that
                  changed)
================  ============================================================

Discrete states of a Python block are best kept as states with zero
derivative that ``update`` sets: the block stays a pure function of
``(t, x, u, p)`` between events, copies and pickles like any block, and
every backend sees them.  (An FMU keeps its discrete states itself; its
block resets the FMU in ``start``.)

Events are located and applied by :func:`nfblocks.simulate` on the
scheduled and python-control backends (a loop with events runs on the
scheduled backend when ``backend='auto'``); python-control's own
``input_output_response`` ignores them.

Examples
--------
A ball bouncing on a table (restitution 0.8), its height and velocity as
states:

>>> import numpy as np, nfblocks as nfb
>>> def fall(t, x, u, p, dx):
...     dx[0] = x[1]
...     dx[1] = -p.g
>>> def height(t, x, u, p, z):
...     z[0] = x[0]
>>> def bounce(t, x, u, p, info):
...     return nfb.EventResult(x=[0.0, -p.e * x[1]])
>>> ball = nfb.Block(fall, None, inputs=[], outputs=['h', 'v'],
...                  states=['h', 'v'], params={'g': 9.81, 'e': 0.8},
...                  x0=[1.0, 0.0], name='ball',
...                  events=nfb.Events(height, n=1, direction=-1,
...                                    update=bounce))
>>> resp = nfb.simulate(ball, np.linspace(0, 1, 11), rtol=1e-10,
...                     atol=1e-12)
>>> t1 = np.sqrt(2 / 9.81)                  # the first impact
>>> bool(abs(resp.block_events[0].time - t1) < 1e-8)
True
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numpy as np

from .._checks import integer

__all__ = ['Events', 'EventInfo', 'EventResult']


class EventInfo(NamedTuple):
    """What happened at an event, as ``update`` sees it.

    Attributes
    ----------
    time : float
        The event time.
    crossed : ndarray of bool, shape (n,)
        Which of the block's indicators crossed zero there (all False at a
        time event).
    time_event : bool
        Whether one of the block's time events is due.
    step_event : bool
        Whether the block's ``step`` asked for this event.
    """

    time: float
    crossed: np.ndarray
    time_event: bool
    step_event: bool = False


class EventResult(NamedTuple):
    """What ``update`` returns.

    Attributes
    ----------
    x : array_like or None
        The block's continuous states after the event (None: unchanged).
    terminate : bool
        Stop the run at the event (the response ends there).
    next_time : float or None
        The next time event the block schedules (None: none, besides its
        fixed ``times``).
    """

    x: Optional[np.ndarray] = None
    terminate: bool = False
    next_time: Optional[float] = None


class Events:
    """A block's events (see the module docstring).

    Parameters
    ----------
    indicators : callable, optional
        ``indicators(t, x, u, p, z)``: write the ``n`` indicators into
        ``z``.  Required when ``n > 0``.
    n : int, optional
        Number of indicators (default 1 with ``indicators``, else 0).
    direction : int or sequence of int, optional
        ``-1``, ``0`` or ``+1`` for all indicators or one per indicator
        (default 0: either way).
    update : callable, optional
        ``update(t, x, u, p, info) -> EventResult or None`` (default: no
        change at events; time events then only split the integration).
    times : sequence of float, optional
        Fixed time events.
    start : callable, optional
        ``start(t0, x0, p) -> float or None``: called at the start of each
        run; returns the first time event scheduled (or None).
    step : callable, optional
        ``step(t, x, u, p) -> bool``: called after every accepted step (and
        at the start of a run, and after the events at a time); True asks
        for an event of the block there.  Its time is that of the step's
        end, so a step event is located only to the step size.

    Raises
    ------
    TypeError, ValueError
        A function that is not callable, a negative ``n``, a direction not
        in {-1, 0, 1}, a non-finite time event.
    """

    def __init__(self, indicators=None, *, n=None, direction=0, update=None,
                 times=(), start=None, step=None):
        for what, fn in (('indicators', indicators), ('update', update),
                         ('start', start), ('step', step)):
            if fn is not None and not callable(fn):
                raise TypeError(f"Events: {what} must be callable or None, "
                                f"got {fn!r}")
        if n is None:
            n = 1 if indicators is not None else 0
        n = integer('Events: n', n, minimum=0)
        if n and indicators is None:
            raise ValueError(f"Events: n = {n} indicators need an "
                             f"indicators function")
        d = np.array(direction, dtype=float).reshape(-1)
        if d.size == 1:
            d = np.full(n, d[0])
        if d.size != n or not np.all(np.isin(d, (-1.0, 0.0, 1.0))):
            raise ValueError(f"Events: direction must be -1, 0 or +1, for "
                             f"all {n} indicators or one each, got "
                             f"{direction!r}")
        ts = np.array(sorted(float(t) for t in times), dtype=float)
        if not np.all(np.isfinite(ts)):
            raise ValueError(f"Events: times must be finite, got {times!r}")
        self.indicators, self.n, self.update = indicators, n, update
        self.direction = d.astype(np.int64)
        self.direction.setflags(write=False)
        ts.setflags(write=False)
        self.times, self.start, self.step = ts, start, step

    def __repr__(self):
        return (f"Events(n={self.n}, direction={self.direction.tolist()}, "
                f"times={self.times.tolist()})")

    def next_fixed_time(self, t, inclusive=False):
        """The first of :attr:`times` after ``t`` (at or after it with
        ``inclusive``, as at the start of a run; inf: none)."""
        k = int(np.searchsorted(self.times, t, side='left' if inclusive else 'right'))
        return float(self.times[k]) if k < self.times.size else math.inf


def as_result(value, nx, name):
    """``update``'s return value as an :class:`EventResult`, checked."""
    if value is None:
        return EventResult()
    if not isinstance(value, EventResult):
        raise TypeError(f"the events update of block {name!r} must return "
                        f"an EventResult or None, got {value!r}")
    x = value.x
    if x is not None:
        x = np.array(x, dtype=float).reshape(-1)
        if x.shape != (nx,) or not np.all(np.isfinite(x)):
            raise ValueError(f"the events update of block {name!r} returned "
                             f"x = {value.x!r}; it must be {nx} finite "
                             f"values")
    nt = value.next_time
    if nt is not None:
        nt = float(nt)
        if math.isnan(nt):
            raise ValueError(f"the events update of block {name!r} returned "
                             f"next_time = nan")
    return EventResult(x, bool(value.terminate), nt)
