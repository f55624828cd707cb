"""Run limits, the errors a run can end with, and what a run reports.

Every backend of :func:`nfblocks.simulate` (and the events engine) checks
the same limits with the same functions and stops the same way
(:class:`_Stopped`, turned into one of the public errors below by
:func:`nfblocks.simulate`, with the response so far); every response
carries one :class:`RunInfo`.  This module imports no other part of the
engine.
"""

from __future__ import annotations

import dataclasses
import time as _time

import numpy as np

__all__ = ['RunInfo', 'SimulationError', 'SimulationDiverged',
           'SimulationTimeout', 'SimulationInterrupted']

#: A solver failure at a state this large (or non-finite) counts as
#: divergence: the stages of the next step overflow.
_HUGE = 1e100


@dataclasses.dataclass(frozen=True)
class RunInfo:
    """What ran, once per response (``resp.run_info``).

    Attributes
    ----------
    backend : str
        The backend that integrated (``'compiled'``, ``'compiled-inline'``,
        ``'scheduled'``, ``'python-control'``; ``'cosimulation'`` for
        :func:`nfblocks.cosimulate`).
    nfev : int
        Right-hand-side evaluations (for a co-simulation: the slaves'
        ``fmi2DoStep`` calls).
    wall_time : float
        Seconds from the call to the response, preparing the backend
        included.
    compile_time : float
        Of ``wall_time``, the seconds spent building the backend in this
        call: compiling or loading compiled code (0.0 when the loop's
        backend was built by an earlier call).
    cache : str or None
        Where the compiled code came from in this call: ``'disk (warm)'``,
        ``'disk (new)'`` (compiled now), ``'disk (in process)'`` (loaded
        earlier in this process), ``'memory: <why>'``; None for a backend
        without compiled loop code, or one built by an earlier call.

    Examples
    --------
    >>> import nfblocks as nfb, nfblocks.paper.scenarios as sc
    >>> resp = nfb.simulate(sc.build(1, 'nfn', T=0.5).system, 0.5,
    ...                     backend='scheduled')
    >>> info = resp.run_info
    >>> info.backend, info.nfev == resp.nfev, info.wall_time > 0
    ('scheduled', True, True)
    """

    backend: str
    nfev: int
    wall_time: float
    compile_time: float = 0.0
    cache: str | None = None

    def as_dict(self):
        """The fields as a plain dict (for JSON)."""
        return dataclasses.asdict(self)


class SimulationError(RuntimeError):
    """A run that could not finish; ``err.response`` is the response up to
    the last output time reached (a ``TimeResponseData``, possibly with no
    time points), ``err.time`` the time the solver reached."""

    def __init__(self, message, time=None, response=None):
        super().__init__(message)
        self.time, self.response = time, response


class SimulationDiverged(SimulationError):
    """A state became non-finite or larger than ``max_state``, or an
    output non-finite while the states were not; ``err.signals`` names
    the offending states (outputs)."""

    def __init__(self, message, time=None, response=None, signals=()):
        super().__init__(message, time, response)
        self.signals = list(signals)


class SimulationTimeout(SimulationError):
    """The run took longer than ``max_wall_time`` or more right-hand-side
    evaluations than ``max_nfev``."""


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run: ``err.response`` keeps what was computed (a
    ``KeyboardInterrupt``, so a script still stops)."""

    def __init__(self, message, time=None, response=None):
        super().__init__(message)
        self.time, self.response = time, response


class _Stopped(Exception):
    """Internal: a backend ended a segment early (kind, time, message,
    partial states at the first ``ncols`` evaluation times, nfev)."""

    def __init__(self, kind, time, message, Y, nfev, signals=()):
        super().__init__(message)
        self.kind, self.time, self.Y, self.nfev = kind, time, Y, nfev
        self.signals = signals


def _check_state(t, y, max_state, Y, nfev):
    """Stop as diverged when the state ``y`` at ``t`` is non-finite or
    larger than ``max_state`` (``Y``: the columns of the segment so far)."""
    bad = ~np.isfinite(y) | (np.abs(y) > max_state)
    if bad.any():
        raise _Stopped('diverged', t, 'the state became non-finite'
                       if not np.isfinite(y).all() else
                       f'|x| exceeded max_state = {max_state:g}', Y, nfev,
                       np.flatnonzero(bad))


def _check_failure(t, y, message, Y, nfev):
    """A solver failure at a state past :data:`_HUGE` is divergence: the
    step control failed because the stages overflowed."""
    if not np.all(np.abs(y) < _HUGE):
        raise _Stopped('diverged', t, f'the state grew past {_HUGE:g} and '
                       f'the solver failed ({message})', Y, nfev,
                       np.flatnonzero(~(np.abs(y) < _HUGE)))


def _check_budget(t, nfev, max_nfev, deadline, Y):
    """Stop as timed out past ``max_nfev`` evaluations or the wall-clock
    ``deadline`` (:func:`time.perf_counter`)."""
    if nfev > max_nfev:
        raise _Stopped('timeout', t, f'more than max_nfev = {max_nfev:g} '
                       f'right-hand-side evaluations', Y, nfev)
    if _time.perf_counter() > deadline:
        raise _Stopped('timeout', t, 'the run exceeded max_wall_time', Y,
                       nfev)
