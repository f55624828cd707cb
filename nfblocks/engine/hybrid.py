"""Hybrid simulation: the state and time events of a loop's blocks.

:func:`nfblocks.simulate` hands a loop whose blocks declare
:class:`~nfblocks.Events` to :func:`integrate`, which runs the backend's
integration between events:

1. At the start of a run every block's ``start`` is called (an FMU block
   resets its FMU there) and the first time event is taken.
2. The loop is integrated towards the next time event (or the end of the
   interval).  After every accepted step the indicators of every block are
   evaluated at the step's end, with the block's inputs computed from the
   loop's state; an indicator that changed sign (in its direction) is
   located on the step's dense output by bisection to a few ulps of ``t``,
   and the earliest crossing ends the integration there.
3. At a state event the blocks whose indicators crossed are updated, at a
   time event the blocks whose time event is due; their new continuous
   states replace the old ones, a block asking to stop ends the run, and
   the integration restarts from the event with a fresh step-size choice.
4. After every accepted step (and at the start, and after the events at a
   time) the blocks' ``step`` functions are asked whether they need an
   event there (a step event); those that do are updated at the step's
   end, as at a state event.

**Reading** (how a crossing is located, after FMI practice): the event
time is the right end of the final bisection bracket, where the indicator
already has its new sign, so that a restart that leaves the indicator
unchanged does not see the same crossing again.  An indicator that starts
a run (or a restart) at exactly zero has no sign: its first crossing is
the first strict sign change after it leaves zero.

Limits: two crossings inside one step are seen only when they leave the
indicator with a different sign at the step's end (an even number of
crossings in one step is missed, as in every step-end test; a
``max_step`` on the block bounds that); chattering (events piling up at
one time, a Zeno ball) stops the run with a :class:`SimulationError` after
:data:`MAX_EVENTS_AT_ONE_TIME` events within ``1e-12 (1 + |t|)`` of each
other.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import control as ct

from ..blocks._block import Block
from ..blocks._events import EventInfo, as_result
from . import graph as _graph
from .limits import _Stopped, _check_budget

__all__ = ['Hybrid', 'BlockEvent', 'integrate', 'MAX_EVENTS_AT_ONE_TIME']

#: Events within ``1e-12 (1 + |t|)`` of each other before a run is said to
#: chatter and stops.
MAX_EVENTS_AT_ONE_TIME = 100


class BlockEvent(NamedTuple):
    """One event applied during a run (``resp.block_events``).

    Attributes
    ----------
    time : float
    block : str
        The block's dotted name in the loop.
    kind : str
        ``'state'``, ``'time'`` or ``'step'``.
    crossed : tuple of int
        The block's indicators that crossed (empty at a time event).
    """

    time: float
    block: str
    kind: str
    crossed: tuple


class _EventLeaf:
    __slots__ = ('leaf', 'ev', 'zs', 'next_time')


def events_of(sys):
    """The :class:`~nfblocks.Events` a system declares: a
    :class:`~nfblocks.Block`'s ``events`` (None when it declares none, and
    for any other system: only Blocks declare events), read through the
    engine's registered wrappers as the loop's graph reads its leaves."""
    sys = _graph.unwrap(sys)
    return sys.events if isinstance(sys, Block) else None


def _subsystems(sys):
    """``sys`` and every system inside it (through nested interconnects)."""
    sys = _graph.unwrap(sys)
    yield sys
    for sub in getattr(sys, 'syslist', ()) or ():
        yield from _subsystems(sub)


class Hybrid:
    """The events of a loop's blocks, evaluated on the loop's state.

    Parameters
    ----------
    sys : control.InterconnectedSystem or nfblocks.Block
        The loop (or one block).
    ufun : callable
        ``ufun(t)``: the loop's inputs.
    graph : nfblocks.engine.graph.Graph, optional
        The loop's graph, if already built.

    Attributes
    ----------
    nz : int
        Indicators of all blocks.
    events : list of BlockEvent
        The events applied so far in this run.
    terminated : float or None
        The time a block asked to stop.
    """

    def __init__(self, sys, ufun=None, graph=None):
        self.graph = _graph.build(sys) if graph is None else graph
        self.ufun = ufun
        g = self.graph
        self.static = None
        try:
            self.order = g.schedule(np.ones(g.NY, dtype=bool))
        except _graph.AlgebraicLoop as exc:
            # no order of evaluation: python-control's fixed-point
            # evaluation of the loop's signals, where its subsystems are the
            # leaves (their inputs are then the leaves' inputs, in order)
            flat = isinstance(sys, ct.InterconnectedSystem) and all(
                not isinstance(s, ct.InterconnectedSystem)
                for s in sys.syslist) and len(sys.syslist) == len(g.leaves)
            if not flat:
                raise ValueError(
                    f"the events of {sys.name!r} need its signals, which run "
                    f"through an algebraic loop ({exc}) inside a nested "
                    f"interconnect: build the loop from its blocks in one "
                    f"control.interconnect, or break the loop with a block "
                    f"without direct feedthrough") from None
            self.order, self.static = None, sys
        self.items = []
        zs = 0
        for leaf in g.leaves:
            ev = events_of(leaf.sys)
            if ev is None:
                continue
            it = _EventLeaf()
            it.leaf, it.ev, it.zs = leaf, ev, zs
            it.next_time = math.inf
            zs += ev.n
            self.items.append(it)
        self.nz = zs
        self.names = [it.leaf.name for it in self.items]
        self.direction = np.concatenate(
            [it.ev.direction for it in self.items] or [np.zeros(0, int)])
        self.stepped = [it for it in self.items if it.ev.step is not None]
        self.first = False          # the start-of-run step check is due
        self.events = []
        self.terminated = None
        self.outputs = None         # outputs(times, X) -> Y, set by simulate
        self.nrecord = 0            # output points of the interval run
        self.Y = []                 # the outputs of the points filled so far

    @staticmethod
    def of(sys):
        """The :class:`Hybrid` of ``sys``, or None when no block declares
        events.  A loop the engine cannot read is None too, unless one of
        its blocks declares events: then the reason it cannot be read is
        raised (as a ValueError naming them), rather than running the loop
        without its events."""
        try:
            g = _graph.build(sys)
        except Exception as exc:
            owners = [b.name for b in _subsystems(sys)
                      if events_of(b) is not None]
            if owners:
                raise ValueError(
                    f"blocks {owners} of {sys.name!r} declare events, but "
                    f"the loop cannot be read to locate them: {exc}") from exc
            return None
        if all(events_of(lf.sys) is None for lf in g.leaves):
            return None
        return Hybrid(sys, graph=g)

    # ------------------------------------------------------------ signals
    def leaf_inputs(self, t, x):
        """All leaves' inputs ``U`` at ``(t, x)``, in the graph's order."""
        g = self.graph
        flat = g.flat
        u = self.ufun(t) if (self.ufun is not None and g.NU) else \
            np.zeros(g.NU)
        if self.static is not None:
            return np.asarray(self.static._compute_static_io(
                t, np.asarray(x, dtype=float), u)[0], dtype=float)
        Bu = flat.B @ u if g.NU else np.zeros(g.NUL)
        Y = np.zeros(g.NY)
        for index, _ in self.order:
            lf = g.leaves[index]
            U = flat.A[lf.ui:lf.ui + lf.ni] @ Y + Bu[lf.ui:lf.ui + lf.ni]
            Y[lf.yo:lf.yo + lf.no] = np.asarray(lf.sys._out(
                t, x[lf.xs:lf.xs + lf.nx], U), dtype=float).reshape(-1)
        return flat.A @ Y + Bu

    def _block_args(self, it, t, x, U):
        lf = it.leaf
        return (float(t), np.ascontiguousarray(x[lf.xs:lf.xs + lf.nx]),
                np.ascontiguousarray(U[lf.ui:lf.ui + lf.ni]), lf.sys.p)

    def values(self, t, x):
        """Every indicator at ``(t, x)``, shape (nz,)."""
        z = np.empty(self.nz)
        if not self.nz:
            return z
        U = self.leaf_inputs(t, x)
        for it in self.items:
            if it.ev.n:
                zz = np.empty(it.ev.n)
                it.ev.indicators(*self._block_args(it, t, x, U), zz)
                z[it.zs:it.zs + it.ev.n] = zz
        if not np.all(np.isfinite(z)):
            bad = [f'{it.leaf.name}[{k}]' for it in self.items
                   for k in range(it.ev.n) if not np.isfinite(z[it.zs + k])]
            raise ValueError(f"event indicators {bad} are not finite at "
                             f"t = {t!r}")
        return z

    # ------------------------------------------------------------ timing
    def start(self, t0, x0):
        """Call every block's ``start`` and take the first time events."""
        self.events, self.terminated, self.Y = [], None, []
        for it in self.items:
            lf = it.leaf
            nt = None
            if it.ev.start is not None:
                nt = it.ev.start(float(t0), np.array(
                    x0[lf.xs:lf.xs + lf.nx], dtype=float), lf.sys.p)
            # a time event at t0 itself is due at the start (one before t0
            # is dropped)
            nt = math.inf if nt is None or float(nt) < t0 else float(nt)
            it.next_time = min(nt, it.ev.next_fixed_time(t0, inclusive=True))
        self.first = bool(self.stepped)

    def next_time(self):
        """The earliest time event scheduled (inf: none)."""
        return min((it.next_time for it in self.items), default=math.inf)

    # ------------------------------------------------------ step checking
    def crossings(self, z_old, z_new):
        """Indicators that changed sign from ``z_old`` to ``z_new`` in their
        direction (a value of exactly zero has no sign)."""
        d = self.direction
        up = (z_old < 0) & (z_new > 0) | (z_old < 0) & (z_new == 0)
        down = (z_old > 0) & (z_new < 0) | (z_old > 0) & (z_new == 0)
        return (up & (d >= 0)) | (down & (d <= 0))

    def locate(self, t_old, t_new, z_old, sol, x_new=None):
        """The earliest crossing in ``(t_old, t_new]`` on the dense output
        ``sol``: ``(time, crossed mask)``, or ``(None, indicators at
        t_new)`` when there is none (``x_new``: the state at ``t_new``)."""
        z_new = self.values(t_new, sol(t_new) if x_new is None else x_new)
        hit = self.crossings(z_old, z_new)
        if not hit.any():
            return None, z_new
        lo, hi, z_hi = t_old, t_new, z_new
        for _ in range(200):
            if hi - lo <= 4 * np.finfo(float).eps * max(1.0, abs(hi)):
                break
            mid = 0.5 * (lo + hi)
            z_mid = self.values(mid, sol(mid))
            if self.crossings(z_old, z_mid).any():
                hi, z_hi = mid, z_mid
            else:
                lo = mid
        return hi, self.crossings(z_old, z_hi)

    # ------------------------------------------------------------ updates
    def step_events(self, t, x):
        """The blocks whose ``step`` asks for an event at ``(t, x)``."""
        if not self.stepped:
            return ()
        U = self.leaf_inputs(t, x)
        return tuple(it for it in self.stepped
                     if it.ev.step(*self._block_args(it, t, x, U)))

    def apply(self, t, x, crossed=None, stepped=()):
        """Apply the events at ``t``: the state events of ``crossed`` (nz
        mask), the step events of the blocks ``stepped`` and every time
        event due, then the events these cause -- an indicator of a block
        not updated in the pass that the jump made change sign (in its
        direction), a step event (a discrete input that changed) -- until
        none is left; returns the new loop state."""
        x = np.array(x, dtype=float)
        for _ in range(MAX_EVENTS_AT_ONE_TIME):
            z0 = self.values(t, x) if self.nz else None
            x, updated = self._apply_once(t, x, crossed, stepped)
            if not updated or self.terminated is not None:
                return x
            crossed = None
            if self.nz:
                hit = self.crossings(z0, self.values(t, x))
                for it in updated:
                    hit[it.zs:it.zs + it.ev.n] = False
                crossed = hit if hit.any() else None
            stepped = self.step_events(t, x) if self.stepped else ()
            if crossed is None and not stepped:
                return x
        self._check_chatter(t, force=True)
        return x

    def _apply_once(self, t, x, crossed, stepped):
        U = None
        tol = 1e-12 * (1.0 + abs(t))
        updated = []
        for it in self.items:
            mask = (crossed[it.zs:it.zs + it.ev.n] if crossed is not None
                    else np.zeros(it.ev.n, dtype=bool))
            due = it.next_time <= t + tol
            if not (mask.any() or due or it in stepped):
                continue
            updated.append(it)
            if U is None:
                U = self.leaf_inputs(t, x)
            lf = it.leaf
            kind = ('state' if mask.any() else 'time' if due else 'step')
            self.events.append(BlockEvent(float(t), lf.name, kind, tuple(
                int(k) for k in np.flatnonzero(mask))))
            self._check_chatter(t)
            res = EventInfo(float(t), np.array(mask), bool(due), it in stepped)
            out = None
            if it.ev.update is not None:
                out = it.ev.update(*self._block_args(it, t, x, U), res)
            out = as_result(out, lf.nx, lf.name)
            if out.x is not None:
                x[lf.xs:lf.xs + lf.nx] = out.x
            nt = math.inf if out.next_time is None else out.next_time
            it.next_time = min(nt if nt > t + tol else math.inf,
                               it.ev.next_fixed_time(t + tol))
            if out.terminate and self.terminated is None:
                self.terminated = float(t)
        return x, updated

    def record(self, times, X, first):
        """Compute the outputs at the points just filled (``first``: the
        index of the first in the interval's ``teval``), before the next
        event: a block that keeps discrete state outside ``x`` (an FMU)
        gives the outputs of the mode they belong to.  Points from
        :attr:`nrecord` on (the end of an interval that is not the last,
        which starts the next one) are not output points."""
        n = min(len(times), max(self.nrecord - first, 0))
        if self.outputs is not None and n:
            self.Y.append(np.asarray(self.outputs(np.asarray(times[:n]),
                                                  X[:, :n])))

    def recorded(self, times, X):
        """The outputs at the first ``len(times)`` points of the run (states
        ``X``): those recorded in their modes, then, for points filled but
        not recorded (a run that stopped), read now; None when nothing was
        recorded."""
        if not self.Y:
            return None
        Y = np.concatenate(self.Y, axis=1)
        n = len(times)
        if Y.shape[1] >= n:
            return Y[:, :n]
        return np.concatenate([Y, np.asarray(self.outputs(
            np.asarray(times[Y.shape[1]:]), X[:, Y.shape[1]:n]))], axis=1)

    def _check_chatter(self, t, force=False):
        n = len(self.events)
        if n <= MAX_EVENTS_AT_ONE_TIME and not force:
            return
        first = self.events[max(n - 1 - MAX_EVENTS_AT_ONE_TIME, 0)].time
        if force or t - first <= 1e-12 * (1.0 + abs(t)):
            names = sorted({e.block for e in self.events[-10:]})
            raise _Chatter(
                f"the events of {names} chatter: {MAX_EVENTS_AT_ONE_TIME} "
                f"events within {t - first:.3g} s of t = {t:.9g} (a Zeno "
                f"solution, or an update that does not move the indicator "
                f"off zero)", t)


class _Chatter(Exception):
    """Events pile up at one time (turned into a failed run with the
    response so far by :func:`integrate`)."""

    def __init__(self, message, time):
        super().__init__(message)
        self.time = time


class _StepEvents:
    """The event check the backends run after every step: block events
    first (the earliest crossing ends the step there), then the user's
    solve_ivp-style events up to that time."""

    def __init__(self, hybrid, user):
        self.hybrid, self.user = hybrid, user
        self.z = None
        self.hit = None                    # (t, crossed) of a block event
        self.x_hit = None                  # the loop state there
        self.terminated = None

    def start(self, t, x):
        self.hit = None
        if self.hybrid.nz:
            self.z = self.hybrid.values(t, x)
        if self.user is not None:
            self.user.start(t, x)

    def after_step(self, t_old, t_new, x_new, sol):
        hyb = self.hybrid
        found = None
        if hyb.nz:
            found = hyb.locate(t_old, t_new, self.z, sol, x_new)
            if found[0] is None:
                self.z, found = found[1], None
        t_stop = found[0] if found is not None else t_new
        if self.user is not None:
            x_stop = x_new if found is None else sol(t_stop)
            r = self.user.after_step(t_old, t_stop, x_stop, sol)
            if r is not None:
                self.terminated = r
                return r
        if found is not None:
            self.hit = (found[0], found[1], ())
            self.x_hit = np.asarray(sol(found[0]), dtype=float)
            return found[0]
        if hyb.stepped:
            stepped = hyb.step_events(t_new, x_new)
            if stepped:
                self.hit = (t_new, None, stepped)
                self.x_hit = np.array(x_new, dtype=float)
                return t_new
        return None


def integrate(be, hyb, a, b, x0, teval, tcap, method, rtol, atol, max_step,
              *, events=None, limits=None, **extra):
    """``be.integrate`` from ``a`` to ``b`` with the events of ``hyb``: the
    same arguments and return value ``(Y, nfev, ok, message, reached)``.

    ``Y`` has a column for each point of ``teval`` reached; a point at a
    time event holds the state after the event.  A block asking to stop
    ends the integration there (``hyb.terminated`` is its time), as a
    terminal user event does (``events.terminated``).  The ``limits``
    (max_state, deadline, max_nfev) hold across the restarts at events, and
    events that chatter end the run as a failure with the states so far.
    """
    step = _StepEvents(hyb, events)
    teval = np.asarray(teval, dtype=float)
    Y = np.empty((np.size(x0), teval.size))
    done, nfev, t, message = 0, 0, float(a), ''
    max_state, deadline, max_nfev = limits or (math.inf, math.inf, math.inf)
    x = np.array(x0, dtype=float)

    def applied(t, x, crossed=None, stepped=()):
        try:
            x = hyb.apply(t, x, crossed, stepped)
        except _Chatter as exc:
            raise _Stopped('failed', exc.time, str(exc), Y[:, :done],
                           nfev) from None
        except KeyboardInterrupt:
            raise _Stopped('interrupted', t, 'interrupted', Y[:, :done],
                           nfev) from None
        _check_budget(t, nfev, max_nfev, deadline, Y[:, :done])
        return x

    if hyb.first:                  # the step events at the start of a run
        hyb.first = False
        stepped = hyb.step_events(t, x)
        if stepped:
            x = applied(t, x, None, stepped)
            if hyb.terminated is not None:
                return Y[:, :0], 0, True, 'a block asked to stop', t
    while True:
        tn = hyb.next_time()
        end = min(b, tn)
        if end > t:
            # the points before end, then end itself (its column is dropped:
            # a point at end is filled after the events there)
            k = int(np.searchsorted(teval, end, side='left'))
            te = np.append(teval[done:k], end)
            try:
                ys, nf, ok, message, reached = be.integrate(
                    t, end, x, te, tcap, method, rtol, atol, max_step,
                    events=step, limits=(max_state, deadline, max_nfev - nfev),
                    **extra)
            except _Stopped as exc:
                exc.Y = np.concatenate([Y[:, :done], exc.Y[:, :k - done]],
                                       axis=1)
                exc.nfev += nfev
                raise
            nfev += nf
            m = min(ys.shape[1], k - done)
            Y[:, done:done + m] = ys[:, :m]
            hyb.record(teval[done:done + m], Y[:, done:done + m], done)
            done += m
            if not ok or step.terminated is not None:
                return Y[:, :done], nfev, ok, message, reached
            if step.hit is not None:
                t, crossed, stepped = step.hit
                x = applied(t, step.x_hit, crossed, stepped)
                if hyb.terminated is not None:
                    return Y[:, :done], nfev, True, 'a block asked to stop', t
                continue
            x = np.ascontiguousarray(ys[:, -1])
            t = end
        if tn <= t:                           # a time event at t
            x = applied(t, x)
            if hyb.terminated is not None:
                return Y[:, :done], nfev, True, 'a block asked to stop', t
            if t < b:
                continue
        Y[:, done:] = x[:, None]              # the points at b
        hyb.record(teval[done:], Y[:, done:], done)
        return Y, nfev, True, message, b
